"""The dynamics layer: Fossen's equations and what they need, with no simulator.

frames (every frame conversion), params (a vehicle's numbers), terms (the force terms,
written once), currents, prediction (the MPCs' CasADi model), fossen (the independent
numpy reference), numeric (CasADi Functions evaluated on numpy buffers). Imports only
the package's foundation (errors, config) and never MuJoCo.
"""
