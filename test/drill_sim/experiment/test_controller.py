"""The experiment's state machine without ROS (drill_sim.experiment.controller), driven
with synthetic samples on plant time and a fake wall clock: the start gate, lead-in,
settle and record windows, perturbations, step classification, schedules, the
heartbeat and the start/stall checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drill_sim.experiment.controller import (
    LIVE_S,
    PARAMETERS,
    PROGRESS_MATCH_S,
    RESEND,
    SweepController,
    check_config,
    make_plans,
)
from drill_sim.experiment.sweep import (
    Perturbation,
    SweepError,
    SweepPlan,
    SweepStep,
    plan_sweep,
    split_plan,
)
from drill_sim.model.inputs import InputError, VoltageSchedule


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def _controller(plan, schedule=None, links=(1, 1), **kw):
    clock = Clock()
    box = {"links": links}
    ctl = SweepController(plan, schedule, links=lambda: box["links"], clock=clock, **kw)
    return ctl, clock, box


def _run(ctl, clock, t, w, live=True):
    """Feed samples (t, w); the wall clock moves LIVE_S past the start gate at once.
    Returns every Actions, in order."""
    out = []
    for tk, wk in zip(t, w):
        out.append(ctl.on_speed(float(tk), float(wk)))
        if live and ctl.phase == "wait":
            clock.now += LIVE_S          # the gate's wall-time wait passes
    return out


def _events(actions):
    return [e for a in actions for e in a.events]


def _commands(actions):
    return [c for a in actions for c in a.commands]


def test_a_sweep_commands_each_voltage_and_classifies_each_record():
    plan = SweepPlan((SweepStep(0.1, "up", settle=2.0, record=5.0, index=0),
                      SweepStep(5.0, "up", settle=2.0, record=5.0, index=1)), "/rig1")
    ctl, clock, _ = _controller(plan)
    t = np.arange(0, 20, 0.01)
    # stuck during the first step, steady rotation at 8.8 rad/s from the second on
    w = np.where(t < 8.0, 0.0, 8.8)
    actions = _run(ctl, clock, t, w)
    events = _events(actions)
    assert [e["event"] for e in events] == ["step_start", "record_start", "step_end",
                                            "step_start", "record_start", "step_end", "done"]
    starts = [e["t"] for e in events if e["event"] == "step_start"]
    assert starts[0] == pytest.approx(0.01)            # the first sample after the gate
    records = [e["t"] for e in events if e["event"] == "record_start"]
    assert records[0] == pytest.approx(starts[0] + 2.0, abs=0.011)
    assert [r.cls for r in ctl.results] == ["stuck", "equilibrium"]
    assert ctl.results[1].omega_l_mean == pytest.approx(8.8)
    assert ctl.results[1].t_end - ctl.results[1].t_start == pytest.approx(5.0, abs=0.011)
    ends = [e for e in events if e["event"] == "step_end"]
    assert ends[1]["result"]["class"] == "equilibrium" and ends[1]["voltage"] == 5.0
    voltages = [v for topic, v in _commands(actions) if topic == "motor_voltage"]
    assert voltages[0] == 0.0               # before the first step: 0 V, as a heartbeat
    assert [v for k, v in enumerate(voltages) if k == 0 or v != voltages[k - 1]] == [
        0.0, 0.1, 5.0]
    assert ctl.done and ctl.on_speed(30.0, 1.0).events == []   # nothing after done


def test_the_voltage_is_resent_every_resend_s_of_plant_time_and_progress_stamped():
    plan = SweepPlan((SweepStep(2.0, "up", settle=50.0, record=5.0),), "/rig1")
    ctl, clock, _ = _controller(plan)
    actions = _run(ctl, clock, np.arange(0, 10, 0.001), np.zeros(10_000))
    sends = [a for a in actions if ("motor_voltage", 2.0) in a.commands]
    assert 10 / RESEND * 0.9 < len(sends) < 10 / RESEND * 1.1
    assert 10 / 0.05 * 0.9 < sum(a.progress for a in actions) < 10 / 0.05 * 1.1
    # in wall time too (heartbeat): only once RESEND_WALL passed since the last send
    assert ctl.heartbeat().commands == []
    clock.now += 0.06
    assert ctl.heartbeat().commands == [("motor_voltage", 2.0)]
    assert ctl.heartbeat().commands == []


def test_lead_in_steps_are_settled_but_not_recorded_and_perturbations_are_sent():
    hold = Perturbation("hold", 0.5)
    plan = SweepPlan((SweepStep(1.0, "up", settle=1.0, record=0.0, lead_in=True, index=3),
                      SweepStep(1.5, "up", settle=1.0, record=2.0, perturbation=hold,
                                index=4)), "/rig2")
    ctl, clock, _ = _controller(plan)
    actions = _run(ctl, clock, np.arange(0, 6, 0.01), np.full(600, 3.0))
    events = _events(actions)
    assert [e["event"] for e in events] == ["lead_in", "step_start", "record_start",
                                            "step_end", "done"]
    assert events[1]["perturbation"] == "hold:0.5" and events[1]["step"] == 4
    commands = _commands(actions)
    i = commands.index(("motor_voltage", 1.5))
    assert commands[i + 1] == ("hold_lower", 0.5)
    assert [r.step for r in ctl.results] == [4]


def test_the_first_command_waits_for_the_subscribers_and_the_plant_pacing():
    plan = SweepPlan((SweepStep(1.0, "up", settle=1.0, record=1.0),), "/rig1")
    ctl, clock, box = _controller(plan, links=(0, 0), command_subscribers=2)
    # until then only the 0 V heartbeat goes out, and the run waits
    assert set(_commands(_run(ctl, clock, [0.0, 0.1], [0, 0], live=False))) == {
        ("motor_voltage", 0.0)}
    clock.now += 1.0
    assert "motor_voltage has 0 of 2" in ctl.check(start_timeout=0.5, stall_timeout=1e9)
    box["links"] = (2, 0)                   # matched, but the plant does not pace on us
    ctl.on_speed(0.2, 0.0)
    clock.now += PROGRESS_MATCH_S           # a real-time plant: we stop waiting for it
    ctl.on_speed(0.3, 0.0)
    assert ctl.phase == "wait"
    clock.now += LIVE_S                     # and the queued samples are worked off
    first = ctl.on_speed(0.4, 0.0)
    assert first.commands[0] == ("motor_voltage", 1.0) and ctl.phase == "settle"
    assert [e["event"] for e in first.events] == ["step_start"]


def test_a_schedule_is_played_on_plant_time_and_ends_at_0_v():
    schedule = VoltageSchedule(t=np.array([0.0, 2.0, 4.0]), u=np.array([1.0, 2.5, 0.5]))
    ctl, clock, _ = _controller(SweepPlan((), "/rig1"), schedule)
    t = 10.0 + np.arange(0, 6, 0.01)
    actions = _run(ctl, clock, t, np.zeros(t.size))
    levels = []
    for k, a in enumerate(actions):
        for _, v in a.commands:
            if not levels or levels[-1][1] != v:
                levels.append((t[k], v))
    assert [v for _, v in levels] == [0.0, 1.0, 2.5, 0.5, 0.0]   # 0 V: the heartbeat
    t_start = _events(actions)[0]["t"]
    assert levels[1][0] == t_start
    assert levels[2][0] - t_start == pytest.approx(2.0, abs=0.011)
    assert levels[3][0] - t_start == pytest.approx(4.0, abs=0.011)
    events = _events(actions)
    assert events[0]["event"] == "schedule_start" and events[0]["n_rows"] == 3
    assert events[-1]["event"] == "done" and events[-1]["schedule_end"]
    assert "voltage" not in events[0] and ctl.done


def test_the_radius_is_kept_only_while_recording_and_enters_the_result():
    plan = SweepPlan((SweepStep(4.0, "up", settle=1.0, record=2.0),), "/rig1")
    ctl, clock, _ = _controller(plan)
    ctl.on_radius(0.0, 9.0)                 # before the record: dropped
    for tk in np.arange(0, 4, 0.01):
        ctl.on_speed(float(tk), 5.0)
        ctl.on_radius(float(tk), 1e-3)
        ctl.on_radius(float(tk), math.nan)  # non-finite: dropped
        if ctl.phase == "wait":
            clock.now += LIVE_S
    assert ctl.results[0].r_mean == pytest.approx(1e-3)


def test_time_going_back_and_unclassifiable_records_are_errors_naming_the_plant():
    plan = SweepPlan((SweepStep(1.0, "up", settle=0.5, record=0.0),), "/dying")
    ctl, clock, _ = _controller(plan)
    _run(ctl, clock, [5.0, 5.1], [0.0, 0.0])
    back = ctl.on_speed(4.0, 0.0)
    assert "plant /dying: time went back from 5.100 s to 4.000 s" in back.error
    assert ctl.error_event("boom")["event"] == "error"
    out = _run(ctl, clock, [5.2, 5.7, 5.8], [0.0, 0.0, 0.0])
    errors = [a.error for a in out if a.error]
    assert errors and "plant /dying: step 0 at 1 V could not be classified" in errors[0]
    assert ctl.done and ctl.error_event("boom") is None


def test_the_watchdog_names_a_plant_that_never_came_or_stopped():
    plan = SweepPlan((SweepStep(1.0, "up", settle=100.0, record=1.0),), "/rig9")
    ctl, clock, _ = _controller(plan, topic="/rig9/joint_states_filtered")
    assert ctl.check(start_timeout=5.0, stall_timeout=3.0) is None
    clock.now += 6.0
    assert "plant /rig9: no message on /rig9/joint_states_filtered within 5 s" in ctl.check(
        start_timeout=5.0, stall_timeout=3.0)
    ctl.on_speed(1.0, 0.0)
    assert ctl.check(start_timeout=60.0, stall_timeout=3.0) is None
    clock.now += 4.0
    assert "stopped for 4 s at plant time 1.0 s" in ctl.check(start_timeout=60.0,
                                                              stall_timeout=3.0)


def test_bad_samples_are_counted_and_warned_at_most_every_5_s():
    ctl, clock, _ = _controller(SweepPlan((), "/rig1"))
    assert ctl.bad("x") == "x (1 bad samples so far)"
    assert ctl.bad("x") is None
    clock.now += 5.1
    assert ctl.bad("x") == "x (3 bad samples so far)"
    assert ctl.n_bad == 3 and ctl.n_msgs == 0


def _params(**kw):
    return {**{k: v for k, (v, _) in PARAMETERS.items()}, **kw}


def test_the_parameters_are_checked_naming_the_value_and_split_into_plans():
    with pytest.raises(SweepError, match="7 V is outside the amplifier range"):
        check_config(_params(voltages=[1.0, 7.0]))
    with pytest.raises(SweepError, match="'namespaces'"):
        check_config(_params(namespaces=["rig1"]))
    with pytest.raises(SweepError, match="'command_subscribers' = 0"):
        check_config(_params(command_subscribers=0))
    with pytest.raises(SweepError, match="'stall_timeout' = 0"):
        check_config(_params(stall_timeout=0.0))
    p = _params(voltages=[1.0, 2.0], namespaces=["/up", "/down"], settle=3.0, record=4.0)
    plans = make_plans(p, check_config(p))
    expected = split_plan(plan_sweep([1.0, 2.0], ("up", "down"), settle=3.0, record=4.0),
                          2, ["/up", "/down"])
    assert plans == expected and [pl.namespace for pl in plans] == ["/up", "/down"]


def test_a_schedule_beyond_the_amplifier_is_refused_naming_the_row(tmp_path):
    (tmp_path / "s.csv").write_text("t,u\n0,1\n1,9\n")
    with pytest.raises(InputError, match="row 3"):
        check_config(_params(schedule=str(tmp_path / "s.csv")))


def test_a_closed_loop_sweep_steps_the_setpoint_and_says_whether_stick_slip_is_suppressed():
    """quantity "setpoint": the steps go to speed_setpoint (rad/s, not limited by the
    amplifier, not re-sent: a controller holds its set-point); an equilibrium is
    suppressed stick-slip, a limit cycle is not."""
    plan = SweepPlan((SweepStep(8.0, "up", settle=2.0, record=5.0, index=0),
                      SweepStep(3.0, "up", settle=2.0, record=20.0, index=1)), "/rig1")
    ctl, clock, _ = _controller(plan, quantity="setpoint")
    t = np.arange(0, 32, 0.01)
    # steady at 8 rad/s in the first step, stick-slip (0..6 rad/s, 2 s period) after
    w = np.where(t < 8.0, 8.0, 3.0 + 3.0 * np.sin(np.pi * t))
    actions = _run(ctl, clock, t, w)
    assert _commands(actions) == [("speed_setpoint", 8.0), ("speed_setpoint", 3.0)]
    assert [r.cls for r in ctl.results] == ["equilibrium", "limit_cycle"]
    lines = [line for a in actions for line in a.log if "mean omega_l" in line]
    assert "setpoint = 8 rad/s up: equilibrium (stick-slip suppressed)" in lines[0]
    assert "setpoint = 3 rad/s up: limit_cycle (NOT suppressed)" in lines[1]
    clock.now += 10.0
    assert ctl.heartbeat().commands == []
    p = {k: v for k, (v, _) in PARAMETERS.items()}
    assert check_config({**p, "quantity": "setpoint", "voltages": [8.0]})["quantity"] == \
        "setpoint"
    with pytest.raises(SweepError, match="outside the amplifier range"):
        check_config({**p, "voltages": [8.0]})
    with pytest.raises(SweepError, match="'quantity' = 'torque'"):
        check_config({**p, "quantity": "torque"})
