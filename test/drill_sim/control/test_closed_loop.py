"""Claims about drill_sim.control.closed_loop: run_closed_loop is the loop of the
lock-step contract (advance N ticks, answer the last sample, the answer acts from the
next tick, 0 V before the first answer), and with either tuned law a start from rest to
5 rad/s on the torsional configuration ends without stick-slip within 2 % of the
set-point, while open loop at the voltage of that equilibrium sticks."""

import numpy as np
import pytest

from drill_sim.control.closed_loop import run_closed_loop
from drill_sim.control.laws import ControlLaw, make_controller
from drill_sim.equilibria.branches import voltage_of_speed
from drill_sim.model.inputs import InputError
from drill_sim.rig.plant import RigPlant

SETPOINT = 5.0


class Counter(ControlLaw):
    """A test law (not registered): answers sample k with 0.001 * k V."""

    name = "counter"

    def reset(self):
        self.k = 0

    def step(self, t, theta_u, theta_l):
        self.k += 1
        return 0.001 * round(t * 1000)


def test_every_10_answers_samples_10_20_and_the_answer_acts_from_the_next_tick(
        torsional_params):
    plant = RigPlant(torsional_params, rate=1000.0)
    run = run_closed_loop(plant, Counter(0.01), n_ticks=105, every=10)
    np.testing.assert_allclose(run.command_t, np.arange(10, 101, 10) / 1000.0, atol=1e-15)
    assert run.t.size == 105 and run.every == 10
    k = np.round(run.t * 1000).astype(int)
    # tick k applies the answer to the last multiple of 10 before it; 0 V up to tick 10
    expected = 0.001 * (10 * ((k - 1) // 10))
    np.testing.assert_allclose(run.voltage, expected, atol=1e-15)
    assert run.voltage[k == 10] == 0.0 and run.voltage[k == 11] == pytest.approx(0.010)


def test_the_run_is_the_contract_loop_bit_for_bit(torsional_params):
    """The same law written out as the contract's three lines gives identical samples."""
    run = run_closed_loop(RigPlant(torsional_params), make_controller(
        "soft_torque", 0.002, setpoint=SETPOINT), duration=2.0)
    plant, law = RigPlant(torsional_params), make_controller("soft_torque", 0.002,
                                                              setpoint=SETPOINT)
    theta_u = []
    for _ in range(1000):
        s = plant.advance(2)
        u = law.step(s.t[-1], s.theta_u[-1], s.theta_l[-1])
        plant.command(s.t[-1], u)
        theta_u.append(s.theta_u)
    assert run.every == 2
    assert np.array_equal(run.theta_u, np.concatenate(theta_u))


def test_bad_arguments_are_refused(torsional_params):
    plant, law = RigPlant(torsional_params), make_controller("pi_speed", 0.001)
    with pytest.raises(InputError, match="either duration"):
        run_closed_loop(plant, law)
    with pytest.raises(InputError, match="every = 0"):
        run_closed_loop(plant, law, 1.0, every=0)


@pytest.fixture(params=["pi_speed", "soft_torque"])
def from_rest(request, from_rest_run):
    """30 s from rest with the shipped tuning (config/controllers.yaml), true state kept
    (conftest: computed once per session)."""
    return from_rest_run(request.param)


def test_each_tuned_law_from_rest_never_sticks_after_the_transient_and_stays_within_2pc(
        from_rest):
    """Over the last 10 s of 30 s: no stick phase, omega_l within 5 rad/s +- 2 %; and
    after the first slip (the transient's break-away) the lower disc never sticks
    again."""
    a = from_rest.assess(window=10.0, band=0.02)
    assert a.suppressed, a.summary()
    assert a.stick_count == 0 and 4.9 <= a.omega_min <= a.omega_max <= 5.1
    stick = from_rest.stick_lower
    first_slip = np.argmax(~stick)
    assert not stick[first_slip:].any()
    assert np.abs(from_rest.voltage).max() <= 5.0


def test_open_loop_at_the_equilibrium_voltage_sticks(torsional_params):
    """The voltage that holds 5 rad/s (2.904 V), from rest, without feedback: stick-slip
    over the last 10 s of 60 s (the equilibrium coexists with the stick-slip cycle)."""
    u = float(voltage_of_speed(torsional_params, SETPOINT))
    assert u == pytest.approx(2.904, abs=1e-3)
    plant = RigPlant(torsional_params, command_timeout=0.0)
    plant.command(0.0, u)
    s = plant.advance(60000, true_state=True)
    last = s.t > 50.0
    stick = s.stick_lower[last]
    assert np.count_nonzero(stick[1:] & ~stick[:-1]) >= 1
    assert s.true_state[last, 5].max() > 2 * SETPOINT
