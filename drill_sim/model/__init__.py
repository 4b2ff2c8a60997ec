"""The rig as equations: parameters (tables 4.1, 5.1), friction laws, the torsional (4.1)
and torsional + lateral (5.1) models, and the inputs that drive them (voltages,
perturbations).
"""
