"""The experiment orchestrator: bifurcation sweeps (sections 4.3.1, 5.3.1) on running plants.

``ExperimentNode`` drives one or more plants, each in its own namespace, through the
steps of a :class:`drill_sim.experiment.sweep.SweepPlan`: per step it publishes the voltage on
``<ns>/motor_voltage`` (and a hold/kick perturbation), waits the settle window, collects
the filtered omega_l (``<ns>/joint_states_filtered``, lower disc velocity) and r
(``<ns>/lateral_filtered``) over the record window and reduces them with
:func:`drill_sim.experiment.sweep.classify_step`.

Time is the plant's own: the windows are measured on the header stamps of the filtered
messages of that plant (simulated time in ``--sim-time`` mode, wall time otherwise), so
several free-running plants can be driven at once, each at its own pace. Every wait is
bounded in wall time: a plant whose filtered stream stops for ``stall_timeout`` s fails
the run with an error naming its namespace.

Step events go to ``<ns>/experiment_event`` (std_msgs/String, one JSON object per event:
``{"event": "step_start"|"record_start"|"step_end"|"lead_in"|"done"|"error", "namespace",
"step", "voltage", "direction", "t", ...}``; ``step_end`` carries the CSV row), so a bag
of the run can be cut into steps.

``drill-rig experiment`` (:func:`main`) starts the plants, filters (and recorders) as
child processes, runs the node in this process, writes the CSV and the plot and stops the
children by PID. ``--attach NS1,NS2`` drives plants that are already running (on this or
another machine of the same ROS domain) and starts nothing. ``--schedule FILE.csv`` plays a
``t,u`` voltage schedule into motor_voltage instead of a sweep (identification records).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drill_rig import interface as itf
from drill_sim.experiment.sweep import (
    FIRST_SETTLE,
    SETTLE,
    StepResult,
    SweepError,
    SweepPlan,
    SweepStep,
    classify_step,
    default_namespaces,
    parse_directions,
    parse_perturbations,
    parse_voltages,
    plan_sweep,
    plot_experiment,
    split_plan,
    voltage_range,
    write_results_csv,
)
from drill_sim.model.inputs import InputError, VoltageSchedule, read_schedule

PROG = "drill-rig experiment"
#: the voltage is re-sent every RESEND s of plant time and every RESEND_WALL s of wall
#: time: the plant falls back to 0 V after its command_timeout (1 s of plant time by
#: default) without a command. Unpaced, the plant runs up to max_ahead (0.5 s) past our
#: progress stamp, in batches of 0.2 s, and may read a progress stamp before the commands
#: sent ahead of it: RESEND + 0.5 + 0.2 must stay well below the 1 s timeout
RESEND = 0.1
RESEND_WALL = 0.05
#: plant time between two experiment_progress stamps, s (the plant's max_ahead is 0.5 s)
PROGRESS_PERIOD = 0.05
#: before the first command: wall s to wait for the plant to pace on our progress, then
#: wall s to work off what was queued before it did (see _PlantRun.commands_matched)
PROGRESS_MATCH_S = 5.0
LIVE_S = 1.0

#: the node's parameters: name -> (default, description)
NODE_PARAMETERS = {
    "voltages": ([0.0], "voltages of the sweep, V (run ascending for up, descending for down)"),
    "directions": (["up", "down"], "sweep directions, each at most once: up, down"),
    "settle": (SETTLE, "settle window per step, s of plant time"),
    "first_settle": (FIRST_SETTLE, "settle window of the first step of each run, s"),
    "record": (0.0, "record window per step, s; 0: 50 s, 100 s below 1 V (section 4.3.1)"),
    "record_low": (0.0, "record window below 1 V, s; 0: 100 s, or record if that is set"),
    "perturbation": ("none", "per-step perturbation: none | hold:SECONDS | kick:RAD_PER_S, "
                     "or per direction: up=hold:0.5,down=kick:4"),
    "namespaces": (["/rig1"], "plant namespaces; the sweep is split over them"),
    "schedule": ("", "t,u CSV played into motor_voltage instead of a sweep"),
    "signal": ("filtered", "omega_l and r from: filtered (joint_states_filtered, "
               "lateral_filtered: what the rig's sensors give) | true (joint_states_true: the "
               "plants need publish_true_state:=true)"),
    "voltage_limit": (5.0, "reject voltages beyond +- this, V (the plant's amplifier)"),
    "stall_timeout": (15.0, "error if a plant's filtered stream stops this long, s (wall)"),
    "start_timeout": (60.0, "error if a plant is not publishing after this long, s (wall)"),
    "command_subscribers": (1, "before the first command, wait (start_timeout) until each "
                            "plant's motor_voltage has this many subscribers: 1 = the "
                            "plant, 2 = the plant and a recorder"),
    "output": ("", "node mode (ros2 run ... --ros-args): write the results CSV here"),
}


class ExperimentError(RuntimeError):
    """The experiment cannot go on (a plant stopped, bad parameters); names the plant."""


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


@dataclass
class _Samples:
    t: list = field(default_factory=list)
    x: list = field(default_factory=list)

    def clear(self):
        self.t.clear()
        self.x.clear()


class _PlantRun:
    """One plan on one plant: a state machine advanced by that plant's message stamps."""

    def __init__(self, node, plan: SweepPlan, schedule: VoltageSchedule | None = None):
        self.node, self.plan, self.ns = node, plan, plan.namespace
        self.schedule = schedule
        qos_c, qos_s = itf.command_qos(), itf.sensor_qos()
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, String

        self._Float64, self._String = Float64, String
        name = lambda topic: f"{self.ns.rstrip('/')}/{topic}"  # noqa: E731
        self.pub_u = node.create_publisher(Float64, name(itf.MOTOR_VOLTAGE), qos_c)
        self.pub_hold = node.create_publisher(Float64, name(itf.HOLD_LOWER), qos_c)
        self.pub_kick = node.create_publisher(Float64, name(itf.KICK_LOWER), qos_c)
        self.pub_event = node.create_publisher(String, name(itf.EXPERIMENT_EVENT),
                                               itf.event_qos())
        # the plant (unpaced sim time) stays within max_ahead of what we have processed
        self.pub_progress = node.create_publisher(JointState, name(itf.EXPERIMENT_PROGRESS),
                                                  qos_s)
        self._progress = JointState()
        self.t_progress = -math.inf
        self.wall_matched: float | None = None   # see commands_matched
        self.wall_live: float | None = None
        self.true_state = node.p["signal"] == "true"
        if self.true_state:
            self.topic = name(itf.TRUE_STATE)
            node.create_subscription(JointState, self.topic, self._on_true, qos_s)
        else:
            self.topic = name(itf.JOINT_STATES_FILTERED)
            node.create_subscription(JointState, self.topic, self._on_joints, qos_s)
            node.create_subscription(JointState, name(itf.LATERAL_FILTERED),
                                     self._on_lateral, qos_s)
        self.omega, self.r = _Samples(), _Samples()
        self.k = -1                # index into plan.steps
        self.phase = "wait"        # wait | settle | record | done
        self.t_phase = math.nan    # plant time the phase started
        self.t_last = math.nan     # plant time of the last filtered sample
        self.wall_last = time.monotonic()
        self.wall_start = self.wall_last
        self.n_msgs = 0
        self.n_bad, self._bad_warned = 0, -math.inf
        self.results: list[StepResult] = []
        self._sched_i = -1         # index of the schedule value last sent
        self.u_now, self.t_sent, self.wall_sent = 0.0, -math.inf, -math.inf

    # ---------------------------------------------------------------- messages in
    def _bad(self, text: str) -> None:
        """A malformed sample: skipped and counted, the experiment goes on (warned once
        per 5 s of wall time)."""
        self.n_bad += 1
        now = time.monotonic()
        if now - self._bad_warned > 5.0:
            self._bad_warned = now
            self.node.get_logger().warning(f"{text} ({self.n_bad} bad samples so far)")

    def _on_joints(self, msg) -> None:
        if self.phase == "done":
            return
        t = _stamp(msg)
        try:
            i = list(msg.name).index(itf.JOINTS[1])
            w = float(msg.velocity[i])
        except (ValueError, IndexError):
            self._bad(f"{self.topic}: message without a velocity for {itf.JOINTS[1]!r} "
                      f"(names {list(msg.name)}, {len(msg.velocity)} velocities) skipped")
            return
        if not math.isfinite(w) or not math.isfinite(t):
            self._bad(f"{self.topic}: non-finite sample omega_l = {w!r} at t = {t!r} s "
                      f"skipped")
            return
        self.n_msgs += 1
        self.wall_last = time.monotonic()
        if self.t_last == self.t_last and t < self.t_last:
            # the plant went back in time (reset or restarted): the history is lost
            self.node.fail(f"plant {self.ns}: time went back from {self.t_last:.3f} s to "
                           f"{t:.3f} s (plant reset or restarted during the experiment)")
            return
        self.t_last = t
        if self.phase == "record":
            self.omega.t.append(t)
            self.omega.x.append(w)
        self._advance(t, w)
        if self.phase == "done":
            return
        if t - self.t_sent >= RESEND:
            self._publish(self.pub_u, self.u_now)   # the plant's command_timeout heartbeat
        if t - self.t_progress >= PROGRESS_PERIOD:
            self.t_progress = t
            self._progress.header.stamp = msg.header.stamp
            self.pub_progress.publish(self._progress)

    def _on_true(self, msg) -> None:
        """joint_states_true: omega_l, and r = hypot(x, y) of the lateral joints."""
        names = list(msg.name)
        if self.phase == "record" and itf.LATERAL_JOINTS[0] in names:
            ix, iy = (names.index(j) for j in itf.LATERAL_JOINTS)
            if len(msg.position) > max(ix, iy):
                self.r.t.append(_stamp(msg))
                self.r.x.append(math.hypot(msg.position[ix], msg.position[iy]))
        self._on_joints(msg)

    def _on_lateral(self, msg) -> None:
        if self.phase != "record" or len(msg.position) < 3:
            return
        r = float(msg.position[2])
        if math.isfinite(r):
            self.r.t.append(_stamp(msg))
            self.r.x.append(r)

    # ---------------------------------------------------------------- commands out
    def _publish(self, pub, value: float) -> None:
        pub.publish(self._Float64(data=float(value)))
        if pub is self.pub_u:
            self.u_now, self.t_sent = float(value), self.t_last
            self.wall_sent = time.monotonic()

    def heartbeat(self, now: float) -> None:
        """Re-send the voltage if RESEND_WALL s of wall time passed (see RESEND)."""
        if self.phase not in ("wait", "done") and now - self.wall_sent >= RESEND_WALL:
            self._publish(self.pub_u, self.u_now)

    def event(self, kind: str, t: float, **data) -> None:
        step = self.plan.steps[self.k] if 0 <= self.k < len(self.plan.steps) else None
        payload = {"event": kind, "namespace": self.ns, "t": t}
        if step is not None and self.schedule is None:
            payload.update(step=step.index, voltage=step.voltage, direction=step.direction,
                           settle=step.settle, record=step.record,
                           perturbation=str(step.perturbation or ""))
        payload.update(data)
        self.pub_event.publish(self._String(data=json.dumps(payload, allow_nan=True)))

    def _start_step(self, t: float) -> None:
        self.k += 1
        if self.k >= len(self.plan.steps):
            self._finish(t, n_steps=len(self.results))
            return
        step = self.plan.steps[self.k]
        self._publish(self.pub_u, step.voltage)
        if step.perturbation is not None:
            pub = self.pub_hold if step.perturbation.kind == "hold" else self.pub_kick
            self._publish(pub, step.perturbation.value)
        self.phase, self.t_phase = "settle", t
        self.event("lead_in" if step.lead_in else "step_start", t)
        self.node.get_logger().info(
            f"{self.ns}: step {step.index} {step.direction} u = {step.voltage:g} V"
            + (" (lead-in)" if step.lead_in else "") + f" at t = {t:.1f} s")

    def _advance(self, t: float, w: float) -> None:
        if self.schedule is not None:
            self._advance_schedule(t)
            return
        if self.phase == "wait":
            if self.commands_matched():
                self._start_step(t)
            return
        step = self.plan.steps[self.k]
        if self.phase == "settle" and t - self.t_phase >= step.settle:
            if step.lead_in:
                self._start_step(t)
                return
            self.phase, self.t_phase = "record", t
            self.omega.clear()
            self.r.clear()
            self.omega.t.append(t)      # the record starts with this sample
            self.omega.x.append(w)
            self.event("record_start", t)
        elif self.phase == "record" and t - self.t_phase >= step.record:
            self._finish_step(step, t)
            self._start_step(t)

    def _finish_step(self, step: SweepStep, t: float) -> None:
        tt, w = np.asarray(self.omega.t), np.asarray(self.omega.x)
        r = None
        if len(self.r.t) >= 2:
            r = np.interp(tt, np.asarray(self.r.t), np.asarray(self.r.x))
        try:
            res = classify_step(step.voltage, step.direction, tt, w, r, namespace=self.ns,
                                step=step.index, perturbation=step.perturbation,
                                **self.node.thresholds)
        except ValueError as exc:
            self.node.fail(f"plant {self.ns}: step {step.index} at {step.voltage:g} V "
                           f"could not be classified: {exc}")
            return
        self.results.append(res)
        self.event("step_end", t, result=res.row())
        self.node.get_logger().info(
            f"{self.ns}: u = {step.voltage:g} V {step.direction}: {res.cls}, mean omega_l "
            f"{res.omega_l_mean:.3f} rad/s" + (f", period {res.period:.2f} s"
                                               if res.cls == "limit_cycle" else ""))

    def _advance_schedule(self, t: float) -> None:
        s = self.schedule
        if self.phase == "wait":
            if not self.commands_matched():
                return
            self.phase, self.t_phase = "settle", t   # schedule time 0 = this sample
            self.event("schedule_start", t, n_rows=int(s.t.size), t_end=float(s.t[-1]))
        tau = t - self.t_phase
        i = int(np.searchsorted(s.t, tau, side="right") - 1)
        if i != self._sched_i and i >= 0:
            self._publish(self.pub_u, s.u[i])
            self._sched_i = i
        if tau >= s.t[-1]:
            self._publish(self.pub_u, 0.0)
            self._finish(t, schedule_end=True)

    def _finish(self, t: float, **data) -> None:
        """The run is over: the "done" event, and the plant no longer paces on us."""
        self.phase = "done"
        self.event("done", t, **data)
        self.node.destroy_publisher(self.pub_progress)

    def commands_matched(self) -> bool:
        """True once the run may send its first command: motor_voltage has
        command_subscribers subscribers (the plant, and with 2 its recorder), so the
        command is neither published into the void nor missing from the bag; the plant
        paces on our progress (or PROGRESS_MATCH_S passed: a real-time plant does not);
        and then LIVE_S of wall time passed, in which the samples queued before the plant
        paced on us are worked off. Until then the run waits, processing (and reporting
        the progress of) the samples that arrive."""
        now = time.monotonic()
        if self.pub_u.get_subscription_count() < self.node.p["command_subscribers"]:
            return False
        if self.wall_matched is None:
            self.wall_matched = now
        if (self.pub_progress.get_subscription_count() == 0
                and now - self.wall_matched < PROGRESS_MATCH_S):
            return False
        if self.wall_live is None:
            self.wall_live = now
        return now - self.wall_live >= LIVE_S

    # ---------------------------------------------------------------- watchdog
    def check(self, now: float, start_timeout: float, stall_timeout: float) -> str | None:
        if self.phase == "done":
            return None
        if self.n_msgs == 0:
            if now - self.wall_start > start_timeout:
                return (f"plant {self.ns}: no message on {self.topic} within "
                        f"{start_timeout:g} s (is the plant and its filter running in this "
                        f"ROS domain?)")
            return None
        if now - self.wall_last > stall_timeout:
            return (f"plant {self.ns}: {self.topic} stopped for {now - self.wall_last:.0f} s "
                    f"at plant time {self.t_last:.1f} s (plant or filter died?)")
        if self.phase == "wait" and now - self.wall_start > start_timeout:
            have = self.pub_u.get_subscription_count()
            return (f"plant {self.ns}: motor_voltage has {have} of "
                    f"{self.node.p['command_subscribers']} subscribers (plant, recorder) "
                    f"after {start_timeout:g} s")
        return None

    @property
    def done(self) -> bool:
        return self.phase == "done"


def _check_config(p: dict) -> dict:
    """Validate the node parameters; SweepError/InputError naming the value."""
    vs = [float(v) for v in p["voltages"]]
    if not vs:
        raise SweepError("parameter 'voltages' is empty")
    limit = float(p["voltage_limit"])
    for v in vs:
        if not math.isfinite(v):
            raise SweepError(f"parameter 'voltages': {v!r} is not finite")
        if abs(v) > limit:
            raise SweepError(f"voltage {v:g} V is outside the amplifier range +-{limit:g} V")
    for name in ("settle", "first_settle", "record", "record_low", "stall_timeout",
                 "start_timeout"):
        v = p[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or v < 0 or (name.endswith("timeout") and v == 0):
            raise SweepError(f"parameter {name!r} = {v!r}: must be a finite number "
                             f"{'> 0' if name.endswith('timeout') else '>= 0'}")
    n = p["command_subscribers"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SweepError(f"parameter 'command_subscribers' = {n!r}: must be an integer >= 1")
    if p["signal"] not in ("filtered", "true"):
        raise SweepError(f"parameter 'signal' = {p['signal']!r}: must be filtered or true")
    namespaces = [str(n) for n in p["namespaces"]]
    if not namespaces or any(not n.startswith("/") or n.endswith("/") and n != "/"
                             or " " in n for n in namespaces):
        raise SweepError(f"parameter 'namespaces' = {namespaces!r}: absolute names like "
                         f"/rig1 expected")
    if len(set(namespaces)) != len(namespaces):
        raise SweepError(f"parameter 'namespaces' = {namespaces!r}: duplicates")
    perturbation = parse_perturbations(str(p["perturbation"]))
    directions = parse_directions(",".join(p["directions"]))
    schedule = None
    if p["schedule"]:
        schedule = read_schedule(p["schedule"])
        bad = np.flatnonzero(np.abs(schedule.u) > limit)
        if bad.size:
            raise InputError(f"{p['schedule']}: row {bad[0] + 2}: u = {schedule.u[bad[0]]!r} "
                             f"V is outside the amplifier range +-{limit:g} V")
    return dict(voltages=vs, directions=directions, perturbation=perturbation,
                namespaces=namespaces, schedule=schedule)


def make_plans(p: dict, checked: dict) -> list[SweepPlan]:
    """The per-plant plans of a parameter set (see split_plan for how it is split)."""
    if checked["schedule"] is not None:
        return [SweepPlan((), ns) for ns in checked["namespaces"]]
    plan = plan_sweep(checked["voltages"], checked["directions"], settle=p["settle"],
                      record=p["record"] or None, first_settle=p["first_settle"],
                      perturbation=checked["perturbation"],
                      record_low=p["record_low"] or None)
    return split_plan(plan, len(checked["namespaces"]), checked["namespaces"])


def _node_class():
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.node import Node

    class ExperimentNode(Node):
        """The orchestrator node (see the module docstring). Parameters: NODE_PARAMETERS;
        they are read once at start; later changes are refused with a reason."""

        def __init__(self, **kwargs):
            super().__init__("experiment", **kwargs)
            for name, (default, desc) in NODE_PARAMETERS.items():
                from rcl_interfaces.msg import ParameterDescriptor

                self.declare_parameter(name, default, ParameterDescriptor(description=desc))
            unknown = [n for n in (getattr(self, "_parameter_overrides", {}) or {})
                       if n not in NODE_PARAMETERS and n not in ("use_sim_time",)
                       and not n.startswith("qos_overrides.")]
            if unknown:
                raise SweepError(f"unknown parameter(s) {unknown}: known are "
                                 f"{sorted(NODE_PARAMETERS)}")
            self.p = {n: self.get_parameter(n).value for n in NODE_PARAMETERS}
            checked = _check_config(self.p)
            self.plans = make_plans(self.p, checked)
            self.thresholds: dict = {}
            self.error: str | None = None
            self.runs = [_PlantRun(self, plan, checked["schedule"]) for plan in self.plans]
            self.add_on_set_parameters_callback(self._refuse)

        def _refuse(self, params):
            names = [p.name for p in params]
            return SetParametersResult(
                successful=False,
                reason=f"{names}: the experiment reads its parameters once at start; "
                       f"start a new experiment to change them")

        def fail(self, message: str) -> None:
            if self.error is None:
                self.error = message
                self.get_logger().error(message)
                for run in self.runs:
                    if not run.done:
                        run.event("error", run.t_last, message=message)

        @property
        def finished(self) -> bool:
            return self.error is not None or all(r.done for r in self.runs)

        def watchdog(self) -> None:
            now = time.monotonic()
            for run in self.runs:
                msg = run.check(now, self.p["start_timeout"], self.p["stall_timeout"])
                if msg:
                    self.fail(msg)
                    return

        @property
        def results(self) -> list[StepResult]:
            rows = [res for run in self.runs for res in run.results]
            return sorted(rows, key=lambda r: r.step)

    return ExperimentNode


def make_executor(context=None):
    """EventsExecutor where rclpy has it (sustains ~10k msg/s, ros-notes.md), else the
    single-threaded one."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    except ImportError:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)


FLUSH_TIMEOUT_S = 5.0   # wall s to wait for the last commands and events to be acknowledged


def flush_publishers(node) -> None:
    """Wait (bounded) until the subscribers (plant, recorder) acknowledged the last
    commands and events, e.g. "done", before the node is destroyed: a sample that is still
    in flight when its writer goes away is lost for them."""
    from rclpy.duration import Duration

    for run in node.runs:
        for pub in (run.pub_u, run.pub_event):
            if pub.get_subscription_count():
                pub.wait_for_all_acked(Duration(seconds=FLUSH_TIMEOUT_S))


def run_node(parameters: dict, context=None, alive=None,
             progress=None, stop=None, info: dict | None = None):
    """Run an ExperimentNode with ``parameters`` until it finishes or fails; returns
    (results, error). ``alive()``: optional check of the child processes, returning an
    error text when one died. rclpy must be initialised (``context``)."""
    from rclpy.parameter import Parameter

    cls = _node_class()
    overrides = [Parameter(k, value=v) for k, v in parameters.items()]
    node = cls(parameter_overrides=overrides, context=context)
    if info is not None:
        info.update(node.p)
    executor = make_executor(context)
    executor.add_node(node)
    try:
        next_check = time.monotonic()
        while not node.finished:
            if stop is not None and stop():
                raise KeyboardInterrupt
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            for run in node.runs:
                run.heartbeat(now)
            if now >= next_check:
                next_check = now + 0.5
                node.watchdog()
                if alive is not None and node.error is None:
                    dead = alive()
                    if dead:
                        node.fail(dead)
                if progress is not None:
                    progress(node)
        flush_publishers(node)
        return node.results, node.error
    finally:
        executor.remove_node(node)
        node.destroy_node()


# ============================================================================ CLI
class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (project rule)
        raise SweepError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="Run a bifurcation experiment (sections 4.3.1, 5.3.1) "
                "on simulated plants: starts plant(s), filter(s), optionally recorder(s), "
                "sweeps the voltage, writes a CSV and the experimental diagram.")
    p.add_argument("--config", help="rig configuration: torsional, full or a YAML path")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--voltages", help="V1,V2,... (V)")
    g.add_argument("--range", nargs=3, metavar=("A", "B", "STEP"), help="A to B by STEP (V)")
    g.add_argument("--schedule", help="t,u CSV played into motor_voltage (identification)")
    p.add_argument("--directions", default="up,down", help="up,down | up | down")
    p.add_argument("--settle", type=float, default=SETTLE, help="settle window per step, s")
    p.add_argument("--first-settle", type=float, default=FIRST_SETTLE,
                   help="settle window of the first step of each run, s")
    p.add_argument("--record", type=float, default=None,
                   help="record window per step, s (default: 50 s, 100 s below 1 V)")
    p.add_argument("--record-low", type=float, default=None,
                   help="record window below 1 V, s (default: 100 s, or --record if given)")
    p.add_argument("--perturb", default="none", help="hold:SECONDS | kick:RAD_PER_S at every "
                   "step, or per direction: up=hold:0.5[,down=kick:4]")
    p.add_argument("--plants", type=int, default=None,
                   help="number of plants to split the sweep over (default: one per direction)")
    p.add_argument("--attach", help="NS1,NS2: drive running plants, start nothing")
    p.add_argument("--sim-time", action="store_true", help="plants run in simulated time")
    p.add_argument("--rate", type=float, default=None, help="plant sample rate, Hz")
    p.add_argument("--bag", help="record a bag per plant into this folder")
    p.add_argument("--output", help="results CSV (required for a sweep)")
    p.add_argument("--plot", help="experimental bifurcation diagram (PNG)")
    p.add_argument("--stall-timeout", type=float, default=15.0,
                   help="error if a plant stops publishing this long, s")
    return p


def _fail(message: str) -> int:
    print(f"drill-rig: error: {message}", file=sys.stderr)
    return 2


def parse_args(argv) -> tuple[argparse.Namespace, dict]:
    """Parse and validate; returns (args, node parameters). SweepError on bad input."""
    args = build_parser().parse_args(argv)
    if args.voltages is None and args.range is None and args.schedule is None:
        raise SweepError("one of --voltages, --range or --schedule is required")
    if args.config is None and args.attach is None:
        raise SweepError("--config is required (unless --attach drives running plants)")
    if args.schedule is not None and args.perturb not in ("none", ""):
        raise SweepError("--perturb has no meaning with --schedule")
    if args.voltages is not None:
        voltages = parse_voltages(args.voltages)
    elif args.range is not None:
        voltages = voltage_range(*args.range)
    else:
        voltages = [0.0]
    directions = parse_directions(args.directions)
    if args.attach is not None:
        if args.plants is not None:
            raise SweepError("--plants and --attach exclude each other")
        namespaces = [n.strip() for n in args.attach.split(",")]
    else:
        n = args.plants if args.plants is not None else (1 if args.schedule else len(directions))
        if n < 1 or n > 16:
            raise SweepError(f"--plants {n}: must be between 1 and 16")
        namespaces = default_namespaces(n)
    for name in ("settle", "first_settle", "record", "record_low", "stall_timeout", "rate"):
        v = getattr(args, name)
        if v is not None and (not math.isfinite(v) or v < 0 or (name == "rate" and v == 0)):
            raise SweepError(f"--{name.replace('_', '-')} {v!r}: must be a finite number >= 0")
    if args.schedule is None and args.output is None:
        raise SweepError("--output FILE.csv is required for a sweep")
    if args.schedule is not None and args.bag is None and args.attach is None:
        raise SweepError("--schedule needs --bag DIR (the record is the product)")
    if args.output is not None and Path(args.output).suffix.lower() != ".csv":
        raise SweepError(f"--output {args.output!r}: expected a .csv file name")
    if args.bag is not None and Path(args.bag).exists() and any(Path(args.bag).iterdir()):
        raise SweepError(f"--bag {args.bag!r}: folder exists and is not empty")
    params = {"voltages": voltages, "directions": list(directions), "settle": args.settle,
              "first_settle": args.first_settle, "record": args.record or 0.0,
              "record_low": args.record_low or 0.0,
              "perturbation": args.perturb, "namespaces": namespaces,
              "schedule": args.schedule or "", "stall_timeout": args.stall_timeout,
              "command_subscribers": 2 if args.bag is not None and args.attach is None else 1}
    return args, params


def _load_config(args):
    from drill_sim.model.parameters import ParameterError, load_parameters

    try:
        return args.config, load_parameters(args.config)
    except (ParameterError, OSError) as exc:
        raise SweepError(f"--config {args.config!r}: {exc}") from None


def run_ros_node(ros_args: list[str]) -> int:
    """Node mode: ``experiment --ros-args -p voltages:=[...] -p namespaces:=[/rig1] ...``
    drives plants that are already running (as ``ros2 run drill_rig experiment`` would);
    parameters from the command line, CSV to the ``output`` parameter."""
    import rclpy
    from rclpy.exceptions import ParameterException

    context = rclpy.Context()
    try:
        rclpy.init(context=context, args=["experiment", "--ros-args", *ros_args])
    except Exception as exc:  # noqa: BLE001 - rcl's argument errors, one line
        return _fail(f"--ros-args: {exc}")
    stopped: list[int] = []
    old = {s: signal.signal(s, lambda n, f: stopped.append(n))
           for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        info: dict = {}
        results, error = run_node({}, context=context, stop=lambda: bool(stopped), info=info)
    except KeyboardInterrupt:
        return 130
    except (ExperimentError, SweepError, InputError, ParameterException, TypeError) as exc:
        return _fail(str(exc))
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if context.ok():
            rclpy.shutdown(context=context)
    out = info.get("output", "")
    if results and out:
        write_results_csv(out, results)
    if error:
        print(f"drill-rig: error: {error}", file=sys.stderr)
        return 1
    print(f"{PROG}: {len(results)} steps" + (f" -> {out}" if out and results else ""))
    return 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        build_parser().print_help()
        return 0
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        if argv[:i]:
            return _fail(f"{argv[:i]}: give either the command-line options or --ros-args "
                         f"parameters (node mode), not both")
        return run_ros_node(argv[i + 1:])
    try:
        args, params = parse_args(argv)
        rig = None
        if args.config is not None:
            config_path, rig = _load_config(args)
            params["voltage_limit"] = float(rig.voltage_limit)
        checked = _check_config({**{k: v for k, (v, _) in NODE_PARAMETERS.items()}, **params})
        plans = make_plans({**{k: v for k, (v, _) in NODE_PARAMETERS.items()}, **params},
                           checked)
    except (SweepError, InputError, ValueError) as exc:
        return _fail(str(exc))
    return run_experiment(args, params, plans, config_path if rig else None, rig)


READY_TIMEOUT_S = 60.0   # a loaded 2-core machine may take this long to start rclpy


def start_plants(config: str, namespaces, sim_time: bool, bag: str | None = None,
                 rate: float | None = None, echo=None, domain_id: int | None = None,
                 plant_ros_args=(), experiment: bool = True, true_state: bool = False):
    """Start recorder (with ``bag``: one bag per plant, ``bag/<ns>``), filter and plant
    in each namespace as child processes (drill_rig.processes), waiting for each to be
    ready. With several plants in simulated time each plant's ``/clock`` is remapped to
    ``<ns>/clock`` (for its plant, filter and recorder), so the plants' clocks do not mix.
    In simulated time each plant starts its clock once its filter, recorder and (with
    ``experiment``, for run_node in this process) the experiment are matched; with a bag
    the plant starts only once the recorder is matched to the filter's outputs.
    ``true_state``: the plants also publish joint_states_true (publish_true_state).
    Returns the ProcessGroup (the caller stops it); on a start-up failure everything
    started so far is stopped and ProcessError raised."""
    from drill_rig.processes import ProcessGroup, subscriber_gate

    group = ProcessGroup(echo=echo, domain_id=domain_id)
    if bag is not None:
        Path(bag).mkdir(parents=True, exist_ok=True)
    try:
        for ns in namespaces:
            clock = ["-r", f"{itf.CLOCK}:={ns}{itf.CLOCK}"] if len(namespaces) > 1 else []
            sim_ros = (["-p", "use_sim_time:=true"] if sim_time else []) + clock
            if bag is not None:
                rec = ["--output", str(Path(bag) / ns.strip("/")), "--namespace", ns.strip("/")]
                group.start("recorder", rec + (["--sim-time"] if sim_time else []),
                            ros_args=clock).wait_ready(READY_TIMEOUT_S)
            filt = group.start("filter", namespace=ns, ros_args=sim_ros)
            filt.wait_ready(READY_TIMEOUT_S)
            if bag is not None:
                # the plant's clock waits for its own subscribers, not for the recorder
                # on the filter's outputs: a late DDS match there lost the first second
                # of joint_states_filtered/lateral_filtered for the bag
                filt.wait_for_output(r"filter: outputs matched by [1-9]\d* and [1-9]",
                                     READY_TIMEOUT_S)
            plant = ["--config", str(config)] + (["--sim-time"] if sim_time else [])
            if rate is not None:
                plant += ["--rate", repr(float(rate))]
            gate = (["-p", "wait_for_subscribers:="
                     f"{subscriber_gate(bag is not None, experiment=experiment)}"]
                    if sim_time else [])
            truth = ["-p", "publish_true_state:=true"] if true_state else []
            group.start("plant", plant, namespace=ns,
                        ros_args=clock + gate + truth + list(plant_ros_args)
                        ).wait_ready(READY_TIMEOUT_S)
    except BaseException:
        group.stop_all()
        raise
    return group


def _dead_check(group):
    def dead():
        gone = group.dead()
        if gone:
            p = gone[0]
            return (f"{p.name} (pid {p.pid}) exited with code {p.returncode} during the "
                    f"experiment; its last output: {p.output(last=3).strip()!r}")
        return None
    return dead


def run_experiment(args, params: dict, plans, config_path, rig) -> int:
    """Start the children (unless --attach), run the node, write CSV and plot."""
    import rclpy

    from drill_rig.processes import ProcessError

    group = None
    results, error = [], None
    stopped: list[int] = []

    def on_signal(signum, _frame):
        # only note it: raising inside an rclpy callback would surface as a RuntimeError
        stopped.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    t_wall = time.monotonic()
    try:
        if args.attach is None:
            group = start_plants(config_path, [p.namespace for p in plans], args.sim_time,
                                 bag=args.bag, rate=args.rate, echo=sys.stderr)
            if stopped:
                raise KeyboardInterrupt
        if params["schedule"]:
            print(f"{PROG}: playing {params['schedule']} into "
                  f"{', '.join(p.namespace for p in plans)}", flush=True)
        else:
            print(f"{PROG}: {len(plans)} plant(s) {', '.join(p.namespace for p in plans)}; "
                  f"longest run {max(p.duration for p in plans):.0f} s of plant time",
                  flush=True)
        context = rclpy.Context()
        rclpy.init(context=context)
        try:
            results, error = run_node(params, context=context,
                                      alive=_dead_check(group) if group is not None else None,
                                      stop=lambda: bool(stopped))
        finally:
            rclpy.shutdown(context=context)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted; stopping the plants", file=sys.stderr)
        return 130
    except (ExperimentError, SweepError, ProcessError, InputError) as exc:
        return _fail(str(exc))
    finally:
        if group is not None:
            group.stop_all()
        for s, h in old.items():
            signal.signal(s, h)
    wall = time.monotonic() - t_wall
    if results:
        write_results_csv(args.output, results)
        if args.plot:
            plot_experiment(results, args.plot, title=f"{rig.model if rig else ''} "
                            "experimental bifurcation diagram (figure 4.17)")
    if error:
        print(f"drill-rig: error: {error}", file=sys.stderr)
        if results:
            print(f"{PROG}: {len(results)} finished steps written to {args.output}",
                  file=sys.stderr)
        return 1
    if params["schedule"]:
        print(f"{PROG}: schedule {params['schedule']} played in {wall:.0f} s wall"
              + (f"; the record (applied_voltage, sensors, true state) is in {args.bag}"
                 if args.bag else ""))
        return 0
    for r in results:
        print(f"  {r.namespace:6s} {r.direction:4s} u = {r.voltage:5.2f} V  {r.cls:12s} "
              f"omega_l mean {r.omega_l_mean:7.3f}  max {r.omega_l_max_mean:7.3f}  "
              f"min {r.omega_l_min_mean:7.3f} rad/s" +
              (f"  T = {r.period:5.2f} s" if r.cls == "limit_cycle" else ""))
    print(f"{PROG}: {len(results)} steps in {wall:.0f} s wall -> {args.output}"
          + (f", {args.plot}" if args.plot else "") + (f", bag {args.bag}" if args.bag else ""))
    return 0


__all__ = ["NODE_PARAMETERS", "ExperimentError", "make_plans", "run_node", "main",
           "build_parser", "parse_args"]
