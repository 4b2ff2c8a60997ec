"""Claims about drill_sim.rig.plant.RigPlant, without any ROS graph: the amplifier
(saturation at voltage_limit, section 3.1; the command timeout), commands acting at the
time they were sent for, hold and kick (figure 4.18c), the sensors, determinism, and the
same trajectory as drill_sim.simulate."""

import math

import numpy as np
import pytest

from drill_sim import make_model, simulate
from drill_sim.measure.sensors import quantize_angle
from drill_sim.model.inputs import InputError
from drill_sim.model.parameters import load_parameters
from drill_sim.rig.plant import TRUE_STATE_NAMES, CommandRejected, RigPlant, map_state

OMEGA_U, OMEGA_L = TRUE_STATE_NAMES.index("omega_u"), TRUE_STATE_NAMES.index("omega_l")


def _texts(samples, kind=None):
    return [n.text for n in samples.notices if kind is None or n.kind == kind]


def test_a_constant_voltage_gives_the_trajectory_of_drill_sim_simulate(torsional_params):
    """3 V from rest for 3 s, 1 kHz ticks, no timeout: the true state at every tick is
    drill_sim.simulate's to 1e-8 (stick-slip included: same stick phases), and the
    encoder angles are its angles quantised (section 3.1)."""
    plant = RigPlant(torsional_params, rate=1000.0, command_timeout=0.0)
    plant.command(0.0, 3.0)
    s = plant.advance(3000, true_state=True)
    np.testing.assert_allclose(s.t, np.arange(1, 3001) / 1000.0, rtol=0, atol=1e-15)
    # the reference runs past the last tick: a run's last step, cut at its end, agrees
    # only to the tolerance (about 1e-7 here), and the plant's steps are not cut there
    ref = simulate(make_model(torsional_params), 4.0, 3.0).sample(s.t)
    for name in ("theta_u", "omega_u", "omega_l"):
        col = s.true_state[:, TRUE_STATE_NAMES.index(name)]
        assert np.max(np.abs(col - ref[name])) < 1e-8, name
    assert np.array_equal(s.stick_lower, ref.stick_lower) and s.stick_lower.any()
    np.testing.assert_array_equal(s.theta_u, quantize_angle(
        s.true_state[:, 0], torsional_params.encoder_counts_upper))
    np.testing.assert_allclose(s.brake_torque, ref.T_flb, atol=1e-8)
    np.testing.assert_array_equal(s.voltage, 3.0)
    assert plant.t == pytest.approx(3.0) and plant.n_ticks == 3000


def test_the_full_model_follows_drill_sim_simulate_too(full_params):
    plant = RigPlant(full_params, command_timeout=0.0)
    plant.command(0.0, 3.7)
    s = plant.advance(2000, true_state=True)
    ref = simulate(make_model(full_params), 3.0, 3.7).sample(s.t)
    assert np.max(np.abs(s.true_state[:, OMEGA_L] - ref["omega_l"])) < 1e-5
    assert np.max(np.abs(s.true_state[:, 2] - ref["x"])) < 1e-8


def test_commands_beyond_the_amplifier_range_are_saturated_with_one_warning(torsional_params):
    """8 V applies 5 V (voltage_limit); the warning comes once until a command within
    the range, then again for the next one outside."""
    plant = RigPlant(torsional_params)
    plant.command(0.0, 8.0)
    a = plant.advance(10)
    np.testing.assert_array_equal(a.voltage, 5.0)
    assert _texts(a, "saturated") == ["motor_voltage = 8 V saturated at +-5 V as the "
                                      "amplifier does"]
    plant.command(plant.t, -9.0)
    b = plant.advance(10)
    np.testing.assert_array_equal(b.voltage, -5.0)
    assert _texts(b) == []
    plant.command(plant.t, 2.0)
    plant.command(plant.t + 0.0045, 6.5)
    c = plant.advance(10)
    np.testing.assert_array_equal(c.voltage, [2.0] * 4 + [5.0] * 6)
    assert _texts(c, "saturated") == ["motor_voltage = 6.5 V saturated at +-5 V as the "
                                      "amplifier does"]


def test_a_nan_or_infinite_command_is_rejected_naming_it_and_the_last_one_stays(
        torsional_params):
    plant = RigPlant(torsional_params)
    plant.command(0.0, 2.0)
    for bad in (math.nan, math.inf, -math.inf, "2"):
        with pytest.raises(CommandRejected, match=f"motor_voltage = {bad!r} V rejected: not "
                           "a finite number; keeping 2 V") as err:
            plant.command(0.0, bad)
        assert err.value.notice.level == "warning"
    np.testing.assert_array_equal(plant.advance(20).voltage, 2.0)
    assert (plant.counts.received, plant.counts.rejected) == (5, 4)
    with pytest.raises(InputError, match="t = nan s"):
        plant.command(math.nan, 1.0)


def test_each_command_acts_from_the_tick_after_the_time_it_was_sent_for(torsional_params):
    """At 100 Hz: a command for the time of sample k acts from sample k+1 on (the sample
    at k has been taken); one for a time between ticks acts from the next tick; several
    for one instant: the last acts and the others count as superseded."""
    plant = RigPlant(torsional_params, rate=100.0, command_timeout=0.0)
    plant.advance(2)                        # samples at 0.01, 0.02
    plant.command(0.02, 1.0)                # answers sample 2
    plant.command(0.045, 1.5)               # between ticks 4 and 5
    plant.command(0.06, 2.0)
    plant.command(0.06, 2.5)                # same instant: supersedes 2.0
    plant.command(0.01, 3.0)                # dated in the past: acts at once ...
    s = plant.advance(8, true_state=True)   # ... before 1.0 (time order)
    np.testing.assert_allclose(s.t, [0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10])
    np.testing.assert_array_equal(s.voltage, [1.0, 1.0, 1.5, 2.5, 2.5, 2.5, 2.5, 2.5])
    assert plant.counts.superseded == 2     # 3.0 and 1.0 both at t = 0.02, 2.0 at 0.06
    assert [e.t for e in s.events if e.kind == "voltage_step"] == pytest.approx(
        [0.02, 0.02, 0.045, 0.06, 0.06])


def test_the_voltage_falls_to_zero_exactly_at_the_command_timeout(torsional_params):
    plant = RigPlant(torsional_params, command_timeout=0.5)
    plant.command(0.0, 3.0)
    s = plant.advance(1000, true_state=True)
    expected = np.where(s.t < 0.5 - 1e-12, 3.0, 0.0)
    np.testing.assert_array_equal(s.voltage, expected)
    assert [(n.t, n.text) for n in s.notices] == [
        (pytest.approx(0.5), "no motor_voltage for 0.5 s: voltage falls from 3 V to 0 V")]
    assert [e.t for e in s.events if e.kind == "voltage_step"] == pytest.approx([0.0, 0.5])
    assert plant.status().timed_out
    plant.command(plant.t, 2.0)
    again = plant.advance(5)
    assert _texts(again) == ["motor_voltage resumed: 2 V"]
    np.testing.assert_array_equal(again.voltage, 2.0)
    assert not plant.status().timed_out
    plant.command_timeout = 0.0             # never
    np.testing.assert_array_equal(plant.advance(2000).voltage, 2.0)


def test_a_hold_stops_the_lower_disc_for_its_duration_and_a_kick_meanwhile_is_refused(
        torsional_params):
    """Figure 4.18c's perturbations: held for 0.5 s at 5 V the lower disc stands still
    (omega_l exactly 0) from the hold to its end, then slips again; a kick while held is
    refused; a kick afterwards adds its rad/s to omega_l at its time."""
    plant, twin = (RigPlant(torsional_params, command_timeout=0.0) for _ in range(2))
    for p in (plant, twin):                 # the same script: the same state
        p.command(0.0, 5.0)
        p.advance(2000)
        t_hold = p.t
        p.hold(t_hold, 0.5)
        p.kick(t_hold + 0.1, 3.0)
        s = p.advance(1000, true_state=True)
    w_l = s.true_state[:, OMEGA_L]
    held = s.t <= t_hold + 0.5 - 1e-9
    assert np.all(w_l[held] == 0.0) and np.all(s.stick_lower[held])
    assert np.all(w_l[~held][5:] > 0.0)
    assert _texts(s) == [f"holding the lower disc for 0.5 s from t = {t_hold:.6f} s",
                         "kick_lower = 3 rad/s rejected: the lower disc is held until "
                         f"t = {t_hold + 0.5:.3f} s"]
    t_kick = plant.t
    plant.kick(t_kick, 2.0)
    assert len(plant.advance(0)) == 0       # queued: nothing happens without a tick
    k, free = plant.advance(1, true_state=True), twin.advance(1, true_state=True)
    jump = k.true_state[0, OMEGA_L] - free.true_state[0, OMEGA_L]
    assert jump == pytest.approx(2.0, abs=0.05)
    assert [(e.t, e.detail) for e in k.events if e.kind == "kick"] == [(t_kick, 2.0)]
    assert _texts(k) == [f"kick of 2 rad/s to the lower disc at t = {t_kick:.6f} s"]
    for bad in (0.0, -1.0, math.nan):
        with pytest.raises(CommandRejected, match=f"hold_lower = {bad!r} s rejected"):
            plant.hold(plant.t, bad)
    with pytest.raises(CommandRejected, match="kick_lower = nan rad/s rejected"):
        plant.kick(plant.t, math.nan)


def test_same_seed_same_samples_in_any_batches_and_another_seed_other_noise(full_params):
    def run(params, batches):
        plant = RigPlant(params, command_timeout=0.0)
        plant.command(0.0, 3.0)
        parts = [plant.advance(n) for n in batches]
        return {f: np.concatenate([getattr(p, f) for p in parts])
                for f in ("t", "theta_u", "theta_l", "x0", "y0", "brake_force", "voltage")}

    a, b = run(full_params, [1500]), run(full_params, [1, 499, 1000])
    for field in a:
        np.testing.assert_array_equal(a[field], b[field], err_msg=field)
    other = run(full_params.replace(sensor_seed=full_params.sensor_seed + 1), [1500])
    assert not np.array_equal(a["x0"], other["x0"])
    np.testing.assert_array_equal(a["theta_u"], other["theta_u"])


def test_reset_returns_to_rest_at_zero_volts_and_restarts_the_noise(torsional_params):
    plant = RigPlant(torsional_params)
    fresh = RigPlant(torsional_params).advance(100)
    plant.command(0.0, 4.0)
    plant.advance(1500)
    plant.command(plant.t, 2.0)             # queued, then dropped by the reset
    message = plant.reset()
    assert message == f"rig at rest at t = {plant.t:.6f} s, 0 V until the next command"
    s = plant.advance(100, true_state=True)
    assert not s.true_state.any() and not s.voltage.any()
    np.testing.assert_array_equal(s.x0, fresh.x0)      # torsional LVDTs: noise only
    np.testing.assert_allclose(s.t, 1.5 + np.arange(1, 101) / 1000.0)
    assert plant.status().commanded_voltage == 0.0


def test_a_parameter_change_keeps_the_state_time_and_noise_stream(torsional_params):
    plant = RigPlant(torsional_params, command_timeout=0.0)
    twin = RigPlant(torsional_params, command_timeout=0.0)
    for p in (plant, twin):
        p.command(0.0, 5.0)
        p.advance(1000)
    y = plant.sim.y.copy()
    message = plant.set_parameters(torsional_params.replace(T_cl=0.2))
    assert message == "model rebuilt at t = 1.000000 s (torsional)"
    np.testing.assert_array_equal(plant.sim.y, y)
    a, b = plant.advance(500, true_state=True), twin.advance(500, true_state=True)
    np.testing.assert_array_equal(a.y0, b.y0)          # the noise went on, not restarted
    ref = simulate(make_model(torsional_params.replace(T_cl=0.2)), 0.5, 5.0, y0=y)
    gap = np.abs(a.true_state[:, OMEGA_L] - ref.sample(a.t - 1.0)["omega_l"])
    assert gap.max() < 1e-4 and np.abs(a.true_state[:, OMEGA_L] - b.true_state[
        :, OMEGA_L]).max() > 0.01
    np.testing.assert_array_equal(a.voltage, 5.0)


def test_a_config_switch_maps_the_state_and_the_lateral_constraints_are_services(
        torsional_params, full_params):
    plant = RigPlant(torsional_params)
    with pytest.raises(InputError, match="torsional model .* has no lateral constraints"):
        plant.set_lateral(False)
    plant.command(0.0, 4.0)
    plant.advance(500)
    before = plant.sim.y.copy()
    plant.set_parameters(full_params)
    y = plant.sim.y
    assert plant.model.name == "full" and y.shape == (8,)
    assert list(y[[0, 1, 4, 5]]) == list(before) and not y[[2, 3, 6, 7]].any()
    assert plant.set_lateral(False) == "lateral constraints released at t = 0.500 s"
    assert not plant.status().lateral_fixed
    assert plant.set_lateral(True).startswith("lateral constraints fixed")
    old = make_model(torsional_params)
    np.testing.assert_array_equal(map_state(plant.model, y, old), y[[0, 1, 4, 5]])


def test_a_rate_change_ticks_on_from_the_current_time_and_advance_to_stops_there(
        torsional_params):
    plant = RigPlant(torsional_params, rate=1000.0)
    plant.advance(10)
    plant.set_rate(250.0)
    s = plant.advance_to(0.03)
    np.testing.assert_allclose(s.t, [0.014, 0.018, 0.022, 0.026, 0.030])
    assert len(plant.advance_to(0.0301)) == 0
    for bad in (0.0, -1.0, math.inf):
        with pytest.raises(InputError, match="rate"):
            plant.set_rate(bad)
    with pytest.raises(InputError, match="n_ticks = -1"):
        plant.advance(-1)


def test_every_command_is_counted_applied_superseded_or_late_and_acts_at_its_tick():
    """A command dated at a tick acts from the next one; two at one instant: the later
    wins (superseded); one dated before the last computed tick acts at the next (late)."""
    plant = RigPlant(load_parameters("torsional"), rate=1000.0)
    s = plant.advance(2)
    plant.command(s.t[-1], 1.0)                 # answers sample 2: acts from tick 3
    s = plant.advance(2)
    assert s.voltage.tolist() == [1.0, 1.0]
    plant.command(s.t[0], 2.0)                  # answers sample 3, tick 4 is computed: late
    plant.command(s.t[-1], 3.0)                 # answers sample 4, same instant: wins
    s = plant.advance(1)
    assert s.voltage.tolist() == [3.0]
    c = plant.counts
    assert (c.received, c.applied, c.superseded, c.late, c.rejected) == (3, 2, 1, 1, 0)
    plant.refuse()
    assert (c.received, c.rejected) == (4, 1)
    assert plant.tick_at_or_before(0.0054) == plant.tick_at_or_before(0.005) == 5 / 1000.0
    assert plant.tick_at_or_before(0.005 - 1e-9) == 5 / 1000.0     # a stamp's rounding
