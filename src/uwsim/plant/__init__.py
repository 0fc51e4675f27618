"""The plant layer: the vehicle in MuJoCo.

simulator (owns MjModel and MjData, the state in Fossen's conventions), water (the
passive-callback engine) with water_kernel (its arithmetic, from dynamics.terms) and
native (that arithmetic compiled), actuation, actuators and allocation, vehicle_files
(a vehicle folder read into VehicleParams), mjutil (the callback slot, compiling),
geoms (what the recorders draw). Imports the dynamics, never the controllers or the app.
"""
