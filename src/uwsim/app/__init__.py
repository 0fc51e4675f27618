"""The application layer: scenario files, the run loop, records, plots and the CLI.

scenario (validated scenario files), world (the MJCF scene), runner (the loop: plant,
controller, allocator, recorders), recording (MCAP, Rerun), plots, runfolder and repair
(run folders, killed runs), cli (``uwsim``). May import every other layer.
"""
