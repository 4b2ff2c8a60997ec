"""The plant node in closed loop over real DDS (issue 11 items 1-3, issue 15 items 1-2):
a controller (test/controller_probe.py, in this process or a subprocess) answers the
plant's joint_states samples on joint_commands, and the plant process applies every
answer at the tick after the sample it answers, in lock-step bit for bit what the
in-process loop (drill_sim.control.closed_loop.run_closed_loop) gives; the clock rules of
use_sim_time and the real-time stamps."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy")

from controller_probe import ControllerProbe  # noqa: E402
from ros_harness import Probe, domain_id  # noqa: E402

from drill_rig import interface  # noqa: E402
from drill_rig.processes import start_node  # noqa: E402
from drill_sim.control.closed_loop import run_closed_loop  # noqa: E402
from drill_sim.control.laws import make_controller  # noqa: E402
from drill_sim.model.parameters import load_parameters  # noqa: E402
from drill_sim.rig.plant import RigPlant  # noqa: E402

RATE = 1000.0
NS = 1_000_000        # ns per tick at RATE
WAIT = 60.0           # s of wall time any one wait may take on a loaded machine
TORSIONAL = "torsional"


@contextlib.contextmanager
def _plant(domain: int, *args, ros=()):
    proc = start_node("plant", ["--config", TORSIONAL, *args, "--ros-args", *ros],
                      domain_id=domain)
    try:
        proc.wait_ready(WAIT)
        yield proc
    finally:
        proc.stop()


@contextlib.contextmanager
def _controller(domain: int, answer, **kw):
    c = ControllerProbe(domain, answer, **kw)
    try:
        yield c
    finally:
        c.close()


def _diagnostics(probe) -> list:
    from diagnostic_msgs.msg import DiagnosticArray

    box = []
    probe.node.create_subscription(DiagnosticArray, interface.DIAGNOSTICS, box.append, 10)
    return box


def _values(msg) -> dict:
    return {kv.key: kv.value for kv in msg.status[0].values}


def _counts_when(ctl, box, n: int) -> dict:
    """The plant's /diagnostics values once they count ``n`` commands received."""
    ctl.spin_until(lambda: box and int(_values(box[-1])["commands_received"]) >= n, WAIT,
                   f"/diagnostics to count {n} commands")
    return _values(box[-1])


def _acted_at_next_tick(ctl) -> tuple[int, int]:
    """(answers whose voltage is the effort of the tick after their sample, answers).
    The next tick is the next sample received (in real time a dropped lag moves the
    epoch, so the stamps of two ticks may differ by more than a tick)."""
    stamps = [stamp for stamp, *_ in ctl.samples]
    assert stamps == sorted(set(stamps))                   # none lost, doubled, reordered
    after = {a: b[3] for a, b in zip(stamps, ctl.samples[1:])}
    on_time = sum(after.get(stamp) == u for stamp, u in ctl.sent.items())
    print(f"answers at the tick after their sample: {on_time} of {len(ctl.sent)}")
    return on_time, len(ctl.sent)


def _distinct(t, theta_u, theta_l):
    """An answer that names its sample: 1 V + 1e-4 V per tick (k up to 20000 in range)."""
    return 1.0 + 1e-4 * round(t * RATE)


# ---------------------------------------------------------------------- lock-step
def test_in_lockstep_every_answer_acts_at_the_tick_after_its_sample_counted_on_both_sides():
    domain = domain_id(40)
    with _plant(domain, "--lockstep"), _controller(domain, _distinct) as ctl:
        box = _diagnostics(ctl)
        ctl.spin_until(lambda: len(ctl.sent) >= 800, WAIT, "800 answers")
        ctl.enabled = False
        n = len(ctl.sent)
        counts = _counts_when(ctl, box, n)
        ctl.spin_until(lambda: len(ctl.samples) > n + 5, WAIT, "the plant to go on alone")
        on_time, sent = _acted_at_next_tick(ctl)
    assert (on_time, sent) == (n, n)
    assert counts["commands_received"] == counts["commands_applied"] == str(n)
    assert (counts["commands_superseded"], counts["commands_late"],
            counts["commands_rejected"]) == ("0", "0", "0")
    assert counts["lockstep"] == "true"
    # no sample lost or doubled: consecutive ticks from the first
    stamps = [s[0] for s in ctl.samples]
    assert stamps == list(range(NS, NS * (len(stamps) + 1), NS))


def _lockstep_run(domain: int, n_answers: int, sleep: float = 0.0, every: int = 1):
    """The samples (stamp ns, theta_u, theta_l, effort) of a lock-step run of a PI speed
    law answering every ``every``-th sample, up to its ``n_answers``-th answer."""
    law = make_controller("pi_speed", every / RATE, setpoint=5.0)
    ros = ["-p", f"lockstep_period:={every / RATE}"] if every > 1 else []
    with _plant(domain, "--lockstep", ros=ros), _controller(
            domain, law.step, sleep=sleep, every=every) as ctl:
        ctl.spin_until(lambda: len(ctl.sent) >= n_answers, WAIT, f"{n_answers} answers")
        n = n_answers * every
        return np.array(ctl.samples[:n]), dict(list(ctl.sent.items())[:n_answers])


def _in_process(n_ticks: int, every: int = 1):
    plant = RigPlant(load_parameters(TORSIONAL), rate=RATE)
    law = make_controller("pi_speed", every / RATE, setpoint=5.0)
    return run_closed_loop(plant, law, n_ticks=n_ticks, every=every)


def test_lockstep_equals_the_in_process_closed_loop_and_two_runs_are_identical():
    n = 1000
    first, answers = _lockstep_run(domain_id(41), n)
    second, _ = _lockstep_run(domain_id(41), n)
    ref = _in_process(n)
    np.testing.assert_array_equal(first, second)             # bit for bit, run after run
    np.testing.assert_array_equal(first[:, 0], np.round(ref.t * 1e9))
    np.testing.assert_allclose(first[:, 1], ref.theta_u, rtol=0, atol=1e-12)
    np.testing.assert_allclose(first[:, 2], ref.theta_l, rtol=0, atol=1e-12)
    np.testing.assert_allclose(first[:, 3], ref.voltage, rtol=0, atol=1e-12)
    np.testing.assert_allclose(list(answers.values()), ref.command_u[:n], rtol=0, atol=1e-12)
    assert np.abs(ref.voltage).max() > 0.05    # the law has moved the rig: a test that can fail


def test_a_100_hz_controller_on_the_1_kHz_plant_answers_every_10th_sample_in_lockstep():
    every = 10
    got, answers = _lockstep_run(domain_id(42), 60, every=every)
    ref = _in_process(60 * every, every=every)
    assert sorted(answers) == [k * every * NS for k in range(1, 61)]
    np.testing.assert_allclose(got[:, 1:4], np.column_stack(
        (ref.theta_u, ref.theta_l, ref.voltage)), rtol=0, atol=1e-12)


def test_a_controller_that_sleeps_5_ms_per_sample_gives_the_same_trajectory_only_slower():
    n = 200
    start = time.monotonic()
    got, _ = _lockstep_run(domain_id(43), n, sleep=0.005)
    wall = time.monotonic() - start
    ref = _in_process(n)
    np.testing.assert_allclose(got[:, 1:4], np.column_stack(
        (ref.theta_u, ref.theta_l, ref.voltage)), rtol=0, atol=1e-12)
    assert wall > n * 0.005                  # it waited for every answer


def _killable_controller(domain: int, voltage: float) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(Path(__file__).parents[2]), *sys.path]), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.Popen([sys.executable, str(Path(__file__).parents[2] / "controller_probe.py"),
                             str(domain), "--voltage", str(voltage), "--seconds", "60"],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def test_a_killed_controller_is_reported_the_voltage_falls_to_0_V_and_a_new_one_attaches():
    domain = domain_id(44)
    child = _killable_controller(domain, 3.0)
    try:
        with _plant(domain, "--lockstep", "--command-timeout", "0.2",
                    ros=["-p", "lockstep_timeout:=0.5"]) as plant:
            watch = ControllerProbe(domain, lambda *a: 0.0, topic=None, name="test_watch")
            try:
                box = _diagnostics(watch)
                watch.spin_until(lambda: watch.samples and watch.samples[-1][3] == 3.0, WAIT,
                                 "the subprocess controller's 3 V")
                mark = plant.mark()
                child.send_signal(signal.SIGKILL)     # by PID, mid-run
                child.wait(10)
                plant.wait_for_output(r"did not answer sample \d+ within 0.5 s", WAIT, mark)
                watch.spin_until(lambda: watch.samples[-1][3] == 0.0, WAIT,
                                 "0 V after the command timeout")
                watch.spin_until(lambda: box and "did not answer" in box[-1].status[0].message,
                                 WAIT, "the report on /diagnostics")
                with _controller(domain, lambda *a: 1.5, name="test_new_controller") as new:
                    seen = _diagnostics(new)
                    new.spin_until(lambda: len(new.sent) >= 50, WAIT, "the new controller")
                    assert new.samples[-1][3] == 1.5
                    new.spin_until(lambda: seen and _values(seen[-1])["controllers"] == "1",
                                   WAIT, "the new controller registered")
                    assert "did not answer" not in seen[-1].status[0].message
            finally:
                watch.close()
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(10)


def test_nan_or_out_of_range_joint_commands_are_rejected_naming_the_value_keeping_the_last():
    domain = domain_id(45)
    bad = {5: float("nan"), 7: 9.0, 9: float("-inf")}   # sample k -> a refused answer (V)

    def answer(t, theta_u, theta_l):
        k = round(t * RATE)
        return bad.get(k, 2.0 + 0.01 * k)

    with _plant(domain, "--lockstep") as plant, _controller(domain, answer) as ctl:
        box = _diagnostics(ctl)
        ctl.spin_until(lambda: len(ctl.sent) >= 20, WAIT, "20 answers")
        ctl.enabled = False          # past k = 300 the answers would leave the +-5 V range
        counts = _counts_when(ctl, box, len(ctl.sent))
        plant.wait_for_output(r"joint_commands effort = nan V rejected", WAIT)
        plant.wait_for_output(r"joint_commands effort = 9\.0 V rejected: beyond the "
                              r"amplifier's range \+-5 V", WAIT)
        effort = {round(stamp / NS): e for stamp, *_, e in ctl.samples}
    assert counts["commands_rejected"] == "3"
    # the answer to the last sample waits for the next tick
    assert int(counts["commands_received"]) - 3 - int(counts["commands_applied"]) in (0, 1)
    for k in bad:                         # the last valid answer (of sample k - 1) stays
        assert effort[k + 1] == effort[k] == 2.0 + 0.01 * (k - 1)
    assert effort[12] == 2.0 + 0.01 * 11


# ---------------------------------------------------------------------- free-running modes
def _answer_every_sample(proc, domain: int, n: int):
    """A controller answering each sample of the plant ``proc`` with a distinct voltage:
    (answers that acted at the tick after their sample, answers, the plant's counts,
    the answers seen as the effort of a tick)."""
    epoch = int(proc.status()["detail"]["stamp_epoch_ns"])     # 0 in simulated time
    with _controller(domain, _distinct, epoch_ns=epoch) as ctl:
        box = _diagnostics(ctl)
        ctl.spin_until(lambda: len(ctl.sent) >= n, WAIT, f"{n} answers")
        ctl.enabled = False
        sent = len(ctl.sent)
        counts = _counts_when(ctl, box, sent)
        on_time, _ = _acted_at_next_tick(ctl)
        # every applied answer shows as the effort of some tick; none acted twice
        shown = {e for *_, e in ctl.samples} & set(ctl.sent.values())
    return on_time, sent, counts, shown


def _check_accounting(on_time, sent, counts, shown) -> None:
    received, applied, superseded, late = (int(counts[f"commands_{k}"]) for k in (
        "received", "applied", "superseded", "late"))
    assert received == sent
    assert counts["commands_rejected"] == "0"
    assert applied + superseded == received           # none dropped
    assert superseded <= late                         # only late ones meet at one tick
    assert len(shown) == applied                      # each applied one acted at a tick
    assert on_time >= received - late                 # the rest acted at the next tick
    assert on_time > 0


@pytest.mark.parametrize("mode", ["real_time", "paced_sim_time"])
def test_a_1_kHz_controller_has_its_answers_applied_at_the_tick_after_the_sample(mode):
    """Free-running modes do not wait for a controller: an answer that comes after the
    next tick was computed acts at the first tick after it is taken and is counted late
    (on an idle machine none is; the figures are in docs/ros-interface.md)."""
    domain = domain_id(46 if mode == "real_time" else 47)
    args = () if mode == "real_time" else ("--sim-time", "--real-time-factor", "1")
    with _plant(domain, *args) as proc:
        _check_accounting(*_answer_every_sample(proc, domain, 1000))


def test_in_real_time_a_10_ms_hiccup_of_the_controller_loses_no_answer():
    """The plant waits for an answer it expects up to ANSWER_BEHIND ticks, then catches
    up waiting a round trip per tick: the answers to the samples around a 10 ms stall of
    the controller (at its 500th answer) all act at the tick after their sample."""
    domain = domain_id(49)
    stalled: list[int] = []
    calls = []

    def stall_once(t, theta_u, theta_l):
        calls.append(t)
        if len(calls) == 500:
            stalled.append(round(t * RATE))
            time.sleep(0.010)
        return _distinct(t, theta_u, theta_l)

    with _plant(domain) as proc:
        epoch = int(proc.status()["detail"]["stamp_epoch_ns"])
        with _controller(domain, stall_once, epoch_ns=epoch) as ctl:
            ctl.spin_until(lambda: len(calls) >= 560, WAIT, "60 answers after the stall")
            ctl.enabled = False
            stamps = [stamp for stamp, *_ in ctl.samples]
    after = {a: b[3] for a, b in zip(stamps, ctl.samples[1:])}
    around = [stamp for stamp in ctl.sent
              if -20 <= (stamp - epoch) // NS - stalled[0] <= 40 and stamp in after]
    assert len(around) == 61
    late = [(stamp - epoch) // NS for stamp in around if after[stamp] != ctl.sent[stamp]]
    assert late == []


def test_unpaced_sim_time_paced_on_the_controllers_stamps_applies_every_answer_on_time():
    domain = domain_id(48)
    with _plant(domain, "--sim-time", ros=["-p", "pace_topic:=joint_commands",
                                           "-p", "max_ahead:=0.0005", "-p",
                                           "wait_for_subscribers:=joint_states,joint_commands"]
                ) as proc:
        on_time, sent, counts, shown = _answer_every_sample(proc, domain, 500)
    _check_accounting(on_time, sent, counts, shown)
    # held from t = 0 to its controller: at most the first answer can be late
    assert on_time >= sent - 1
    assert int(counts["commands_superseded"]) == 0


# ---------------------------------------------------------------------- time (issue 15)
def _status_detail(proc, accept, what: str) -> dict:
    return proc.wait_status(None, WAIT, accept=lambda s: accept(s["detail"]))["detail"]


def test_use_sim_time_without_a_clock_source_says_what_it_waits_for_then_follows_clock():
    domain = domain_id(49)
    with _plant(domain, ros=["-p", "use_sim_time:=true", "-r", "__ns:=/follower"]) as plant:
        detail = _status_detail(plant, lambda d: "waiting_for" in d, "the waiting reason")
        assert "/clock" in detail["waiting_for"] and "sim_time is false" in detail["waiting_for"]
        plant.wait_for_output(r"waiting for /clock", WAIT)
        assert plant.status()["state"] == "starting"
        # a simulated-time plant in another namespace is the clock source (/clock is
        # absolute), also when told use_sim_time itself: it never waits on itself
        with _plant(domain, "--sim-time", "--real-time-factor", "1",
                    ros=["-p", "use_sim_time:=true", "-r", "__ns:=/source"]) as source:
            source.wait_for_output(r"is the /clock source", WAIT)
            probe = Probe(domain)
            try:
                from sensor_msgs.msg import JointState

                probe.sub("/source/joint_states", JointState)
                probe.sub("/follower/joint_states", JointState)
                probe.wait_sim_time("/source/joint_states", 0.5, WAIT)
                plant.wait_status("ready", WAIT)
                plant.wait_for_output(r"/clock is running", WAIT)
                probe.spin_until(lambda: probe.last_stamp("/follower/joint_states") > 0.5,
                                 WAIT, "the follower's samples on /clock time")
                # the follower's stamps are /clock time (the source's simulated time, not
                # the wall clock, not its own time from 0)
                source = probe.last_stamp("/source/joint_states")
                follower = probe.last_stamp("/follower/joint_states")
                assert 0.5 < follower < source + 0.1 < 1e6
            finally:
                probe.close()


def test_real_time_stamps_are_the_node_clock_and_convert_back_with_the_epoch():
    domain = domain_id(50)
    with _plant(domain) as plant:
        probe = Probe(domain)
        try:
            from sensor_msgs.msg import JointState

            delays = []
            probe.node.create_subscription(
                JointState, interface.JOINT_STATES, lambda m: delays.append(
                    probe.node.get_clock().now().nanoseconds
                    - (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec)),
                interface.sensor_qos())
            probe.spin_until(lambda: len(delays) >= 500, WAIT, "500 samples")
            epoch = int(plant.status()["detail"]["stamp_epoch_ns"])
        finally:
            probe.close()
    delay_s = np.median(delays) * 1e-9
    assert 0 <= delay_s < 0.5         # a few ms on an idle machine (ros2 topic delay)
    assert abs(epoch - time.time_ns()) < 600e9   # the epoch is the start, on the system clock


def test_plant_help_lists_every_node_parameter_with_its_default_and_the_voltage_range():
    from drill_rig.nodes.plant import PLANT_PARAMETERS, parser

    text = " ".join(parser().format_help().split())
    for row in PLANT_PARAMETERS:
        default = (str(row.default).lower() if isinstance(row.default, bool) else
                   repr(row.default) if isinstance(row.default, str) else f"{row.default:g}")
        assert f"{row.name} [{default}]: {' '.join(row.description.split())}" in text
    for name in ("pace_topic", "max_ahead", "lockstep", "lockstep_period", "lockstep_timeout"):
        assert f"{name} [" in text
    assert "+-voltage_limit (the amplifier's range, a rig parameter: torsional 5 V" in text
    assert "after command_timeout plant seconds without a command the voltage falls to 0 V" \
        in text
