"""With a monotone lower friction law the Lyapunov functions (4.22), (5.7) never increase."""

import numpy as np

from drill_sim import load_parameters, make_model, simulate
from drill_sim.equilibria.lyapunov import lyapunov
from drill_sim.equilibria.points import equilibrium, equilibrium_set


def test_V_t_of_4_22_does_not_increase_and_the_rig_converges():
    p = load_parameters("torsional", {"friction_law": "coulomb_viscous"})
    m = make_model(p)
    eq = equilibrium(p, 3.0)
    r = simulate(m, 60.0, 3.0)
    tr = r.sample(np.linspace(0.0, 60.0, 30001))
    V = lyapunov(m, tr.states, eq.omega, eq.alpha)
    assert np.max(np.diff(V)) <= 1e-10 * V[0]
    assert V[-1] < 1e-6 * V[0]


def test_V_i_of_5_7_does_not_increase_towards_the_equilibrium_set():
    p = load_parameters("full", {"friction_law": "coulomb_viscous"})
    m = make_model(p)
    u = 0.1
    y0 = np.array([0.0, 0.5, 1e-3, -5e-4, 0.0, 3.0, 0.0, 0.01])
    r = simulate(m, 120.0, u, y0=y0)
    tr = r.sample(np.linspace(0.0, 120.0, 40001))
    rest = equilibrium_set(p, u)
    for a_eq in (rest.alpha_min, 0.5 * (rest.alpha_min + rest.alpha_max), rest.alpha_max):
        V = lyapunov(m, tr.states, 0.0, a_eq)
        assert np.max(np.diff(V)) <= 1e-10 * V[0], a_eq
    # the lower disc sticks; the overdamped upper disc creeps towards the edge
    # alpha_max of the set (5.5), where its holding torque reaches T_su + dT_su
    assert tr.stick_lower[-1]
    assert abs(tr["omega_u"][-1]) < 2e-3
    assert 0.0 < tr["alpha"][-1] - rest.alpha_max < 0.05
