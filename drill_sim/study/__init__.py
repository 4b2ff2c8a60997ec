"""Parameter studies: many bifurcation diagrams, steady states or equilibrium quantities
over a grid or a random sample of parameter sets, computed as independent tasks on Dask.

:mod:`~drill_sim.study.spec` reads and validates a study spec (YAML), :mod:`.points`
turns it into the list of points, :mod:`.tasks` computes one point (a pure function),
:mod:`.runner` runs the points in this process or on a Dask cluster and writes the
results as they finish (:mod:`.store`), :mod:`.plot` draws them.
"""
