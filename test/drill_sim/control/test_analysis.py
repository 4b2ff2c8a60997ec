"""Claims about drill_sim.control.analysis: the closed loop's equilibrium is the open
loop's at the set-point with the controller states at rest, its Jacobian is that of the
augmented vector field, Hopf points lie where the critical pair crosses the imaginary
axis, and the Hopf gain from the eigenvalues separates the simulated runs from rest."""

import numpy as np
import pytest

from drill_sim.control.analysis import (
    loop_equilibrium,
    loop_jacobian,
    loop_map,
    map_class,
    scan,
    simulate_from_rest,
)
from drill_sim.control.laws import LINEAR_INPUTS, make_controller
from drill_sim.equilibria.branches import equilibrium_states, voltage_of_speed
from drill_sim.equilibria.stability import reduced_indices, reduced_names, vector_field
from drill_sim.model.models import make_model

LAWS = ["pi_speed", "soft_torque"]


@pytest.mark.parametrize("name", LAWS)
@pytest.mark.parametrize("w", [3.0, 5.0, 7.0])
def test_the_equilibrium_at_set_point_w_turns_both_discs_at_w_with_the_open_loop_voltage(
        torsional_params, name, w):
    e = loop_equilibrium(torsional_params, make_controller(name, 0.001, setpoint=w))
    model = make_model(torsional_params)
    assert e.omega == pytest.approx(w, abs=1e-10)
    assert e.state[model.state_names.index("omega_u")] == pytest.approx(w, abs=1e-10)
    assert e.state[model.state_names.index("omega_l")] == pytest.approx(w, abs=1e-10)
    np.testing.assert_allclose(e.state, equilibrium_states(torsional_params, w)[0], atol=1e-10)
    assert e.voltage == pytest.approx(float(voltage_of_speed(torsional_params, w)), abs=1e-12)
    assert e.within_limit


def test_a_set_point_beyond_the_amplifier_range_is_flagged(torsional_params):
    e = loop_equilibrium(torsional_params, make_controller("pi_speed", 0.001, setpoint=9.0))
    assert e.voltage > torsional_params.voltage_limit and not e.within_limit


@pytest.mark.parametrize("name", LAWS)
def test_the_jacobian_is_that_of_the_augmented_field(torsional_params, name):
    """Central differences of [plant slip field with u = C xc + D y + F r; A xc + B y + E r]."""
    law = make_controller(name, 0.001, setpoint=5.0)
    lin = law.linear()
    e = loop_equilibrium(torsional_params, law)
    model = make_model(torsional_params)
    idx = reduced_indices(model)
    pick = [reduced_names(model).index(n) for n in LINEAR_INPUTS]
    m = len(idx)

    def field(z):
        Y = e.state.copy()
        Y[idx] = z[:m]
        y = z[:m][pick]
        xc = z[m:]
        u = lin.C @ xc + lin.D @ y + lin.F * 5.0
        return np.concatenate([vector_field(model, Y, u, 1)[0, idx],
                               lin.A @ xc + lin.B @ y + lin.E * 5.0])

    z0 = np.concatenate([e.state[idx], e.controller_state])
    np.testing.assert_allclose(field(z0), 0.0, atol=1e-9)      # an equilibrium
    J = np.empty((z0.size, z0.size))
    for k in range(z0.size):
        h = 1e-6 * max(1.0, abs(z0[k]))
        zp, zm = z0.copy(), z0.copy()
        zp[k] += h
        zm[k] -= h
        J[:, k] = (field(zp) - field(zm)) / (2 * h)
    np.testing.assert_allclose(loop_jacobian(torsional_params, law, e.state, e.voltage), J,
                               rtol=1e-6, atol=1e-6)


def test_the_set_point_scan_finds_the_hopf_point_where_the_pair_crosses(torsional_params):
    law = make_controller("soft_torque", 0.001)
    s = scan(torsional_params, law, "setpoint", np.linspace(1.0, 5.0, 9))
    assert law.setpoint == 0.0                                  # left as it was
    assert s.stable[-1] and not s.stable[0]
    h = s.hopf[-1]
    assert 2.0 < h.value < 2.5 and h.frequency > 0.5
    law.set(setpoint=h.value)
    ev = loop_equilibrium(torsional_params, law).eigenvalues
    crit = ev[np.abs(ev.imag) > 1e-6]
    assert np.min(np.abs(crit.real)) < 1e-7


@pytest.mark.slow      # bench/slow_checks.sh: 30-70 s (two 30 s runs from rest)
def test_the_hopf_gain_separates_the_simulated_runs(torsional_params, from_rest_run):
    """pi_speed at 5 rad/s: the eigenvalues put a Hopf point at kp = -0.585 V s/rad (the
    motor's back-EMF damping over-compensated below it); the shipped kp = -0.454 above it
    suppresses stick-slip from rest, kp = -0.65 below it does not."""
    law = make_controller("pi_speed", 0.001, setpoint=5.0)
    s = scan(torsional_params, law, "kp", np.linspace(-0.7, -0.3, 9))
    assert len(s.hopf) == 1
    hopf = s.hopf[0].value
    assert -0.6 < hopf < -0.57
    stable_side = from_rest_run("pi_speed").assess()
    assert law.kp > hopf and stable_side.suppressed
    law.set(kp=-0.65)
    unstable_side = simulate_from_rest(torsional_params, law, 30.0)
    assert not unstable_side.suppressed, unstable_side.summary()


def test_the_map_from_eigenvalues_only_is_stable_where_the_scan_is(torsional_params):
    law = make_controller("soft_torque", 0.001, setpoint=5.0)
    x = np.linspace(1.0, 5.0, 5)
    m = loop_map(torsional_params, law, "setpoint", x, "impedance", [0.03, 0.06])
    s = scan(torsional_params, law, "setpoint", x)
    assert m.stable.shape == (2, 5)
    assert np.array_equal(m.stable[1], s.stable)
    assert (m.classes == "").all()


def test_map_classes_combine_stability_and_the_run():
    class A:
        def __init__(self, n):
            self.stick_count = n
    assert map_class(True, A(0)) == "stable" and map_class(True, A(3)) == "both"
    assert map_class(False, A(2)) == "stick_slip" and map_class(False, A(0)) == "unstable"
