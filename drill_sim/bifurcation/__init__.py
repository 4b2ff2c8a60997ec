"""Bifurcation diagrams: result types, the diagram (equilibrium and periodic branches
with their bifurcation points), its plots and the two-parameter stability map.
"""
