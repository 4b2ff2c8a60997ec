"""The closed-form lower-stick phase solves (4.1) with omega_l = 0 exactly."""

import numpy as np
import pytest

from drill_sim import load_parameters, make_model, simulate
from drill_sim.measure.cycles import stick_slip_metrics
from drill_sim.simulate.simulator import Simulator
from drill_sim.simulate.stick_phase import TorsionalStickPhase


@pytest.mark.parametrize("s_u,w0", [(1, 4.0), (-1, -2.0)])
def test_closed_form_satisfies_the_stick_equations(torsional, s_u, w0):
    ph = TorsionalStickPhase(torsional, 2.0, [0.3, -1.1, w0, 0.0], 2.5, s_u)
    t = np.linspace(2.0, 3.0, 201)
    Y = ph.states(t)
    assert np.allclose(Y[0], [0.3, -1.1, w0, 0.0])
    h = 1e-6
    dY = (ph.states(t + h) - ph.states(t - h)) / (2 * h)
    for y, dy in zip(Y, dY):
        f = torsional.rhs(y.tolist(), 2.5, s_u, 0)
        assert np.allclose(dy, f, rtol=1e-6, atol=1e-8)


def test_underdamped_upper_disc_is_handled():
    # a light, stiff upper part makes the eigenvalues complex
    p = load_parameters("torsional").replace(J_u=10.0, b_u=0.1, db_u=0.0, k_theta=2.0)
    m = make_model(p)
    ph = TorsionalStickPhase(m, 0.0, [0.0, 0.0, 1.0, 0.0], 1.0, 1)
    assert ph.complex
    t = np.linspace(0.0, 5.0, 11)
    dY = (ph.states(t + 1e-6) - ph.states(t - 1e-6)) / 2e-6
    for y, dy in zip(ph.states(t), dY):
        assert np.allclose(dy, m.rhs(y.tolist(), 1.0, 1, 0), rtol=1e-6, atol=1e-8)


def test_closed_form_and_numerical_stick_phases_give_the_same_orbit(torsional):
    class NumericalStick(Simulator):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.model = make_model(torsional.params)
            self.model.closed_form_stick = False

    exact = stick_slip_metrics(simulate(torsional, 60.0, 3.0, rtol=1e-10))
    numeric = stick_slip_metrics(simulate(torsional, 60.0, 3.0, rtol=1e-10,
                                          simulator_class=NumericalStick))
    assert exact.period == pytest.approx(numeric.period, rel=1e-9)
    assert exact.stick_duration == pytest.approx(numeric.stick_duration, rel=1e-8)
    assert exact.omega_l_max == pytest.approx(numeric.omega_l_max, rel=1e-9)
