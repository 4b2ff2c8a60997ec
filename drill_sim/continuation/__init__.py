"""Continuation and what it finds: the pseudo-arclength engine for equilibria and periodic
orbits (engine), the result types of a branch and its bifurcation points (results), and
the bifurcation types, each defined once: test function, location, record, drawing
(bifurcation_types).
"""
