"""Bifurcation diagrams: the diagram of a configuration (equilibrium and periodic
branches with their bifurcation points, as continued by drill_sim.continuation), its
plots and the two-parameter stability map.
"""
