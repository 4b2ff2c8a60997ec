"""The plant node over real DDS: a controller-like test node publishes voltages and
perturbations to a plant running as its own process (simulated-time mode, so the runs
are faster than real time) and checks what the rig's sensors report against drill_sim
and the thesis (sections 3.1, 4.3, figures 4.18c and 5.22)."""

from __future__ import annotations

import contextlib
import math
import re
import time

import numpy as np
import pytest

pytest.importorskip("rclpy")

from ros_harness import Probe, domain_id, stamp_s  # noqa: E402

from drill_rig import interface  # noqa: E402
from drill_rig.processes import start_node  # noqa: E402
from drill_sim import load_parameters, make_model, simulate  # noqa: E402
from drill_sim.equilibria.points import equilibrium  # noqa: E402

RATE = 250.0           # Hz: fewer messages per simulated second, same physics
DT = 1.0 / RATE
PACE = 6.0             # x real time: what the Python probe takes in without loss
KICK_PACE = 0.4        # x real time while the test waits to kick in a stick phase
TIMEOUT = 5.0          # s of simulated time: the controller repeats far more often
WAIT = 60.0            # s of wall time any one wait may take on a loaded machine


def _start_plant(config: str, domain: int, extra=()):
    """A plant in sim time that also publishes joint_states_true (the tests read the
    exact state there)."""
    extra = list(extra)
    truth = ["-p", "publish_true_state:=true"]
    if "--ros-args" in extra:
        k = extra.index("--ros-args") + 1
        extra[k:k] = truth
    else:
        extra += ["--ros-args", *truth]
    proc = start_node("plant", ["--config", config, "--sim-time", "--rate", str(RATE),
                                "--real-time-factor", str(PACE),
                                "--command-timeout", str(TIMEOUT), *extra],
                      domain_id=domain)
    try:
        proc.wait_ready(WAIT)
    except Exception:
        proc.stop()
        raise
    return proc


@contextlib.contextmanager
def _plant_and_probe(config: str, domain: int, topics, extra=()):
    """A plant process (see _start_plant) and a probe subscribed to ``topics`` (name,
    message type), once the plant listens for commands and its simulated time has passed
    0.1 s; both stopped on exit."""
    proc = _start_plant(config, domain, extra)
    probe = Probe(domain)
    try:
        for name, kind in topics:
            probe.sub(name, kind)
        probe.wait_for_subscriber(interface.MOTOR_VOLTAGE, WAIT)
        probe.wait_sim_time(interface.TRUE_STATE, 0.1, WAIT)
        yield proc, probe
    finally:
        probe.close()
        proc.stop()


@pytest.fixture(scope="module")
def rig():
    """A torsional plant process and a probe subscribed to its outputs."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    topics = [(interface.JOINT_STATES, JointState), (interface.TRUE_STATE, JointState),
              (interface.APPLIED_VOLTAGE, Float64)]
    with _plant_and_probe("torsional", domain_id(30), topics) as running:
        yield running


def _reset(probe: Probe) -> float:
    """Rig to rest; the simulation time of the reset (from the service's answer)."""
    from std_srvs.srv import Trigger

    probe.repeat = None
    probe.spin_for(0.3)           # commands still in flight arrive before the reset
    answer = probe.call(Trigger, interface.RESET, Trigger.Request(), WAIT)
    assert answer.success, answer.message
    t = float(re.search(r"t = ([0-9.]+) s", answer.message).group(1))
    probe.clear()
    return t


def _command(probe: Probe, u: float) -> None:
    """Publish u now and keep publishing it (~20 Hz wall) like a controller."""
    probe.pub(interface.MOTOR_VOLTAGE, u)
    probe.repeat = lambda: probe.pub(interface.MOTOR_VOLTAGE, u)


def _true(probe: Probe, t_from: float = -1.0):
    """True-state samples after t_from: t, theta_u, theta_l, omega_u, omega_l."""
    rows = [(stamp_s(m), *m.position[:2], *m.velocity[:2])
            for m in probe.msgs(interface.TRUE_STATE) if stamp_s(m) > t_from]
    return np.array(rows).reshape(-1, 5)


def _start_of_motion(probe: Probe, t_reset: float) -> float:
    """Simulation time at which the voltage was applied: the last sample at rest."""
    def moving() -> bool:
        last = probe.last(interface.TRUE_STATE)   # (messages sent before the reset may
        return (last is not None and stamp_s(last) > t_reset   # still come in)
                and last.velocity[0] != 0.0)
    probe.spin_until(moving, WAIT, "the upper disc to move")
    tr = _true(probe, t_reset)
    return tr[np.flatnonzero(tr[:, 3] != 0.0)[0], 0] - DT


def test_quantised_angles_have_the_mean_speed_of_the_model_at_5_V(rig):
    """At 5 V the rig settles on the equilibrium (4.5): the encoder angles (whole counts,
    section 3.1) advance at omega_eq, and follow drill_sim's simulation of the same run."""
    _, probe = rig
    params = load_parameters("torsional")
    t_reset = _reset(probe)
    _command(probe, 5.0)
    t_cmd = _start_of_motion(probe, t_reset)
    probe.wait_sim_time(interface.JOINT_STATES, t_cmd + 20.0, WAIT)

    js = [(stamp_s(m), *m.position) for m in probe.msgs(interface.JOINT_STATES)]
    js = np.array([r for r in js if r[0] > t_cmd])
    t, q_u, q_l = js.T
    # every reading is a whole number of encoder counts
    for q, counts in ((q_u, params.encoder_counts_upper), (q_l, params.encoder_counts_lower)):
        n = q * counts / (2 * math.pi)
        assert np.max(np.abs(n - np.round(n))) < 1e-6
    gaps = np.flatnonzero(np.abs(np.diff(t) - DT) > 1e-6)
    assert not gaps.size, f"samples lost or out of order after t = {t[gaps[:5]]} s"

    a, b = np.searchsorted(t, [t_cmd + 10.0, t_cmd + 20.0 - 1e-9])
    omega_eq = equilibrium(params, 5.0).omega
    for q in (q_u, q_l):
        mean_speed = (q[b] - q[a]) / (t[b] - t[a])
        assert mean_speed == pytest.approx(omega_eq, rel=0.01)
    # the same run simulated by drill_sim directly: equal to within the encoder step
    ref = simulate(make_model(params), 20.0, 5.0).sample(t[a:b + 1] - t_cmd)
    assert np.max(np.abs(q_u[a:b + 1] - ref["theta_u"])) < 2e-3
    assert np.max(np.abs(q_l[a:b + 1] - ref.theta_l)) < 2e-3


def test_commands_beyond_the_amplifier_range_are_saturated(rig):
    """8 V gives what 5 V gives (voltage_limit, section 3.1): applied_voltage is 5 V and
    the upper disc speeds up exactly as drill_sim's 5 V run."""
    proc, probe = rig
    t_reset = _reset(probe)
    _command(probe, 8.0)
    t_cmd = _start_of_motion(probe, t_reset)
    probe.wait_sim_time(interface.TRUE_STATE, t_cmd + 1.0, WAIT)
    applied = [m.data for m in probe.msgs(interface.APPLIED_VOLTAGE)]
    assert max(applied) == 5.0
    tr = _true(probe, t_cmd)[: int(RATE)]
    ref = simulate(make_model(load_parameters("torsional")), 1.0, 5.0).sample(tr[:, 0] - t_cmd)
    assert np.allclose(tr[:, 3], ref["omega_u"], atol=1e-4)
    proc.wait_for_output(r"motor_voltage = 8 V saturated at \+-5 V", 10.0)


def test_a_nan_or_infinite_command_is_rejected_and_the_plant_keeps_running(rig):
    proc, probe = rig
    _reset(probe)
    _command(probe, 2.0)
    probe.spin_for(0.5)
    for bad in (math.nan, math.inf, -math.inf):
        probe.pub(interface.MOTOR_VOLTAGE, bad)
    proc.wait_for_output(r"motor_voltage = nan V rejected: not a finite number; keeping 2 V",
                         WAIT)
    # applied_voltage (no stamp; sent at a change and every 0.1 s of plant time): what
    # comes in over the next half second of plant time after the warning is 2 V
    n_before = len(probe.received[interface.APPLIED_VOLTAGE])
    probe.wait_sim_time(interface.TRUE_STATE, probe.last_stamp(interface.TRUE_STATE) + 0.5,
                        WAIT)
    probe.spin_for(0.2)
    assert proc.alive()
    later = [m.data for m in probe.msgs(interface.APPLIED_VOLTAGE)[n_before:]]
    assert len(later) >= 3 and set(later) == {2.0}, later


def test_applied_voltage_comes_at_a_change_every_0_1_s_and_at_once_to_a_late_subscriber(rig):
    """applied_voltage is not sent every tick: at a change, then every
    APPLIED_KEEPALIVE_S (0.1 s) of plant time, so over 2 s about 20 messages instead of
    500; a subscriber that joins late gets the voltage without waiting for a change."""
    from std_msgs.msg import Float64

    from drill_rig.nodes.plant import APPLIED_KEEPALIVE_S

    _, probe = rig
    _reset(probe)
    _command(probe, 2.0)
    applied = interface.APPLIED_VOLTAGE
    probe.spin_until(lambda: 2.0 in [m.data for m in probe.msgs(applied)], WAIT, "2 V")
    t0 = probe.last_stamp(interface.TRUE_STATE)
    n0 = len(probe.received[applied])
    probe.wait_sim_time(interface.TRUE_STATE, t0 + 2.0, WAIT)
    got = [m.data for m in probe.msgs(applied)[n0:]]
    expected = (probe.last_stamp(interface.TRUE_STATE) - t0) / APPLIED_KEEPALIVE_S
    assert expected - 3 <= len(got) <= expected + 4, len(got)
    assert set(got) == {2.0}
    late = Probe(domain_id(30), name="test_probe_late")
    try:
        late.sub(applied, Float64)
        deadline = time.monotonic() + WAIT
        while not late.received[applied]:     # the probe keeps commanding 2 V meanwhile
            assert time.monotonic() < deadline, "no applied_voltage for a late subscriber"
            late.spin_for(0.01)
            probe.spin_for(0.01)
        assert late.msgs(applied)[0].data == 2.0
    finally:
        late.close()


def test_without_commands_the_voltage_falls_to_zero_after_the_timeout(rig):
    """One 3 V command, then silence: the amplifier input falls to 0 V command_timeout
    (0.5 s of simulated time) later, the upper disc brakes hard and the rig comes to rest."""
    proc, probe = rig
    results = probe.set_parameters("plant", {"command_timeout": 0.5})
    assert results[0].successful, results[0].reason
    try:
        t_reset = _reset(probe)
        probe.pub(interface.MOTOR_VOLTAGE, 3.0)          # once
        t_cmd = _start_of_motion(probe, t_reset)
        probe.wait_sim_time(interface.TRUE_STATE, t_cmd + 6.0, WAIT)
        tr = _true(probe, t_cmd)
        accel = np.diff(tr[:, 3]) / DT
        t_drop = tr[1:, 0][np.flatnonzero(accel < -10.0)[0]]
        assert t_drop - DT == pytest.approx(t_cmd + 0.5, abs=1.5 * DT)
        assert np.all(tr[-10:, 3:5] == 0.0), "the rig is not at rest at 0 V"
        proc.wait_for_output(r"no motor_voltage for 0.5 s: voltage falls from 3 V to 0 V", 10)
    finally:
        probe.set_parameters("plant", {"command_timeout": TIMEOUT})


def _stick_slip(probe: Probe, t_from: float) -> bool:
    """The lower disc sticks (omega_l exactly 0) at some sample after t_from."""
    tr = _true(probe, t_from)
    assert tr.shape[0] > RATE, "too few samples"
    return bool(np.any(tr[:, 4] == 0.0))


def test_at_3_V_a_kick_and_a_hold_move_the_rig_between_its_two_attractors(rig):
    """Figure 4.18c: at 3 V the equilibrium and the stick-slip limit cycle coexist.
    Started from rest the rig falls into stick-slip; a 5 rad/s kick of the lower disc
    while it sticks puts it on the steady rotation at omega_eq (4.5); holding the lower
    disc for 0.5 s throws it back onto stick-slip."""
    proc, probe = rig
    omega_eq = equilibrium(load_parameters("torsional"), 3.0).omega
    t_reset = _reset(probe)
    _command(probe, 3.0)
    probe.wait_sim_time(interface.TRUE_STATE, t_reset + 8.0, WAIT)
    assert _stick_slip(probe, t_reset + 4.0), "no stick-slip from rest at 3 V"
    swing = np.ptp(_true(probe, t_reset + 4.0)[:, 4])

    def stuck_now() -> bool:
        last = probe.last(interface.TRUE_STATE)
        return last is not None and last.velocity[1] == 0.0
    # slowed down, the kick reaches the plant inside the 0.7 s stick phase even when a
    # loaded machine delays it by a second; a kick that came too late is tried again
    assert probe.set_parameters("plant", {"real_time_factor": KICK_PACE})[0].successful
    try:
        for _ in range(3):
            probe.spin_until(lambda: not stuck_now(), WAIT, "a slip phase")
            probe.spin_until(stuck_now, WAIT, "a stick phase of the lower disc")
            mark = proc.mark()
            probe.pub(interface.KICK_LOWER, 5.0)
            line = proc.wait_for_output(r"kick of 5 rad/s to the lower disc at t = ", WAIT,
                                        since=mark)
            t_kick = float(re.search(r"t = ([0-9.]+) s", line).group(1))
            probe.wait_sim_time(interface.TRUE_STATE, t_kick, WAIT)
            at_kick = _true(probe, t_kick - DT / 2)[0]   # the sample just before the kick
            assert at_kick[0] == pytest.approx(t_kick)
            if at_kick[4] == 0.0:
                break
        else:
            raise AssertionError("three kicks came after the stick phase")
    finally:
        probe.set_parameters("plant", {"real_time_factor": PACE})
    probe.wait_sim_time(interface.TRUE_STATE, t_kick + 12.0, WAIT)
    steady = _true(probe, t_kick + 7.0)
    assert not _stick_slip(probe, t_kick + 7.0), "still stick-slip after the kick"
    assert np.mean(steady[:, 3]) == pytest.approx(omega_eq, rel=0.01)
    assert np.ptp(steady[:, 4]) < 0.25 * swing

    mark = proc.mark()
    probe.pub(interface.HOLD_LOWER, 0.5)
    line = proc.wait_for_output(r"holding the lower disc for 0.5 s from t = ", WAIT,
                                since=mark)
    t_hold = float(re.search(r"t = ([0-9.]+) s", line).group(1))
    probe.wait_sim_time(interface.TRUE_STATE, t_hold + 10.0, WAIT)
    assert _stick_slip(probe, t_hold + 4.0), "no stick-slip after the hold"
    assert np.ptp(_true(probe, t_hold + 4.0)[:, 4]) > 0.8 * swing


def test_bad_input_on_every_interface_gets_a_clear_answer_and_the_plant_keeps_running(rig):
    from std_srvs.srv import SetBool

    proc, probe = rig
    _reset(probe)
    unknown = probe.set_parameters("plant", {"no_such_parameter": 1.0})[0]
    assert not unknown.successful and "no_such_parameter" in unknown.reason
    above = probe.set_parameters("plant", {"T_cl": 0.5})[0]
    assert not above.successful
    assert "'T_cl' = 0.5" in above.reason and "T_sl" in above.reason
    wrong_type = probe.set_parameters("plant", {"T_sl": "high"})[0]
    assert not wrong_type.successful
    negative_rate = probe.set_parameters("plant", {"rate": -5.0})[0]
    assert not negative_rate.successful and "-5.0" in negative_rate.reason
    bad_model = probe.set_parameters("plant", {"model": "quadruple"})[0]
    assert not bad_model.successful and "quadruple" in bad_model.reason

    answer = probe.call(SetBool, interface.SET_LATERAL_FIXED, SetBool.Request(data=False))
    assert not answer.success and "torsional" in answer.message

    probe.pub(interface.HOLD_LOWER, -1.0)
    probe.pub(interface.KICK_LOWER, math.nan)
    proc.wait_for_output(r"hold_lower = -1.0 s rejected", WAIT)
    proc.wait_for_output(r"kick_lower = nan rad/s rejected", WAIT)
    t_now = probe.last_stamp(interface.TRUE_STATE)
    probe.wait_sim_time(interface.TRUE_STATE, t_now + 0.5, WAIT)
    assert proc.alive()


def test_a_rig_parameter_changed_at_run_time_rebuilds_the_model_keeping_the_state(rig):
    """A higher Coulomb level of the brake (T_cl, the normal-force scenario) set while
    the rig turns at 5 V: from the state at the change on, the plant follows drill_sim's
    simulation with the new value, not the old one."""
    proc, probe = rig
    params = load_parameters("torsional")
    t_reset = _reset(probe)
    _command(probe, 5.0)
    probe.wait_sim_time(interface.TRUE_STATE, t_reset + 6.0, WAIT)
    mark = proc.mark()
    results = probe.set_parameters("plant", {"T_cl": 0.2})
    assert results[0].successful, results[0].reason
    try:
        line = proc.wait_for_output(r"model rebuilt at t = ", WAIT, since=mark)
        t_change = float(re.search(r"t = ([0-9.]+) s", line).group(1))
        probe.wait_sim_time(interface.TRUE_STATE, t_change + 2.0, WAIT)
    finally:
        probe.set_parameters("plant", {"T_cl": params.T_cl})
    tr = _true(probe, t_change - DT / 2)
    assert tr[0, 0] == pytest.approx(t_change, abs=1e-6)
    tr = tr[tr[:, 0] <= t_change + 2.0]
    _, th_u, th_l, w_u, w_l = tr[0]
    y0 = [th_u, th_l - th_u, w_u, w_l]
    for T_cl, close in ((0.2, True), (params.T_cl, False)):
        model = make_model(params.replace(T_cl=T_cl))
        ref = simulate(model, 2.0, 5.0, y0=y0).sample(tr[:, 0] - t_change)
        gap = np.max(np.abs(ref["omega_l"] - tr[:, 4]))
        assert (gap < 1e-3) if close else (gap > 0.1), (T_cl, gap)


@pytest.fixture(scope="module")
def full_rig():
    from sensor_msgs.msg import JointState

    with _plant_and_probe("full", domain_id(31), [(interface.TRUE_STATE, JointState)],
                          ["--ros-args", "-p", "lateral_fixed:=true"]) as running:
        yield running


def test_releasing_the_lateral_constraints_at_3_7_V_makes_the_torsional_vibration_die_out(
        full_rig):
    """Figure 5.22: with x/y fixed the rig at 3.7 V is in torsional stick-slip; releasing
    the constraints lets the lateral damper take energy out and the discs rotate steadily."""
    from std_srvs.srv import SetBool

    _, probe = full_rig
    t_reset = _reset(probe)
    _command(probe, 3.7)
    probe.wait_sim_time(interface.TRUE_STATE, t_reset + 15.0, WAIT)
    fixed = _true(probe, t_reset + 5.0)
    assert np.any(fixed[:, 4] == 0.0), "no stick-slip with the constraints fixed"
    answer = probe.call(SetBool, interface.SET_LATERAL_FIXED, SetBool.Request(data=False))
    assert answer.success, answer.message
    t_release = probe.last_stamp(interface.TRUE_STATE)
    probe.wait_sim_time(interface.TRUE_STATE, t_release + 30.0, WAIT)
    late = _true(probe, t_release + 25.0)
    assert np.all(late[:, 4] > 1.0), "the lower disc still sticks"
    swing_fixed = np.ptp(fixed[:, 4])
    assert np.ptp(late[:, 4]) < 0.15 * swing_fixed
    released = [m for m in probe.msgs(interface.TRUE_STATE) if stamp_s(m) > t_release + 1]
    assert max(math.hypot(*m.position[2:4]) for m in released) > 1e-4   # it whirls


def test_in_simulated_time_the_clock_waits_for_the_named_subscribers():
    """wait_for_subscribers: nothing is published (and simulated time does not move) until
    joint_states and applied_voltage have a subscriber each, so a recorder that DDS
    discovers seconds late still gets the run from t = 0. By default the plant publishes
    the rig's sensors only: no joint_states_true."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    domain = domain_id(35)
    proc = start_node("plant", ["--config", "torsional", "--sim-time", "--rate", str(RATE),
                                "--ros-args", "-p",
                                "wait_for_subscribers:=joint_states,applied_voltage:1"],
                      domain_id=domain)
    probe = Probe(domain)
    try:
        proc.wait_ready(WAIT)
        probe.sub(interface.JOINT_STATES, JointState)
        probe.sub(interface.TRUE_STATE, JointState)
        probe.wait_for_subscriber(interface.MOTOR_VOLTAGE, WAIT)
        probe.spin_until(lambda: probe.node.count_publishers(interface.JOINT_STATES) > 0,
                         WAIT, "the plant's joint_states publisher")   # discovery is done
        probe.spin_for(2.0)
        assert probe.msgs(interface.JOINT_STATES) == []
        probe.sub(interface.APPLIED_VOLTAGE, Float64)
        probe.spin_until(lambda: len(probe.received[interface.APPLIED_VOLTAGE]) > 10
                         and len(probe.received[interface.JOINT_STATES]) > 10, WAIT,
                         "applied_voltage and joint_states after subscribing")
        first = stamp_s(probe.msgs(interface.JOINT_STATES)[0])
        assert first == pytest.approx(DT, abs=0.5 * DT)
        proc.wait_for_output("subscribers matched after", WAIT)
        assert probe.msgs(interface.TRUE_STATE) == []
    finally:
        probe.close()
        proc.stop()


def test_the_plant_reports_starting_until_its_gate_opens_then_ready_on_its_status_topic():
    """~/status (drill_rig.transport.status): "starting" while the clock waits for a
    joint_states subscriber, "ready" once the plant ticks, with its model."""
    from sensor_msgs.msg import JointState

    from drill_rig.transport.status import StatusWatcher

    domain = domain_id(35)
    proc = start_node("plant", ["--config", "torsional", "--sim-time", "--rate", str(RATE),
                                "--ros-args", "-p", "wait_for_subscribers:=joint_states"],
                      domain_id=domain)
    probe = Probe(domain, name="test_probe_status")
    try:
        proc.wait_ready(WAIT)
        watcher = StatusWatcher(probe.node, ["/plant"])
        assert watcher.wait(["/plant"], "starting", probe.spin_for, WAIT) == []
        probe.spin_for(1.0)
        assert watcher.state("/plant") == "starting"
        probe.sub(interface.JOINT_STATES, JointState)
        assert watcher.wait(["/plant"], "ready", probe.spin_for, WAIT) == []
        assert watcher.statuses["/plant"]["detail"]["model"] == "torsional"
        probe.spin_until(lambda: bool(probe.msgs(interface.JOINT_STATES)), WAIT,
                         "joint_states after ready")
    finally:
        probe.close()
        proc.stop()
