"""The experiment's per-plant state machine without ROS: samples in, commands out.

A :class:`SweepController` runs one :class:`drill_sim.experiment.sweep.SweepPlan` (or one
voltage schedule) on one plant (sections 4.3.1, 5.3.1). Per step it commands the swept
value (and a hold/kick perturbation), waits the settle window, collects omega_l and r
over the record window and reduces them with :func:`drill_sim.experiment.sweep.classify_step`.

The swept quantity (:data:`SWEPT`, the ``quantity`` parameter) is the motor voltage of
an open-loop plant (``motor_voltage``, V; the thesis's experiment) or the speed
set-point of a controller closed around the plant (``speed_setpoint``, rad/s; the
closed-loop experiment: an equilibrium step is stick-slip suppressed, a limit cycle or
a stuck disc is not). A step's value is in :attr:`SweepStep.voltage` either way.

Time is the plant's own: the windows are measured on the stamps of the samples the node
passes in (simulated time in sim-time mode, wall time otherwise), so several
free-running plants can be driven at once, each at its own pace. Wall time (``clock``,
monotonic seconds) only bounds the waits: the start and stall checks (:meth:`check`) and
the voltage heartbeat (:meth:`heartbeat`).

Inputs: :meth:`on_speed` (a lower-disc speed sample at plant time t), :meth:`on_radius`
(an r sample), :meth:`heartbeat`; ``links()`` tells how many subscribers the
motor_voltage and experiment_progress topics have ("commands matched"). Each input
returns :class:`Actions`: commands (topic, value), step events (JSON-ready dicts: "lead_in",
"step_start", "record_start", "step_end" with the CSV row, "schedule_start", "done"),
lines for the log, whether to stamp progress, and an error if the run cannot go on.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drill_sim.experiment.sweep import (
    FIRST_SETTLE,
    SETTLE,
    StepResult,
    SweepError,
    SweepPlan,
    SweepStep,
    classify_step,
    parse_directions,
    parse_perturbations,
    plan_sweep,
    resume_plans,
    split_plan,
)
from drill_sim.io.topics import HOLD_LOWER, KICK_LOWER, MOTOR_VOLTAGE, SPEED_SETPOINT
from drill_sim.model.inputs import InputError, VoltageSchedule, read_schedule
from drill_sim.model.parameters import PARAMETERS as RIG_PARAMETERS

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
#: wall s to work off what was queued before it did (see SweepController.commands_matched)
PROGRESS_MATCH_S = 5.0
LIVE_S = 1.0
BAD_WARN_S = 5.0   # wall s between two warnings about malformed samples


@dataclass(frozen=True)
class Swept:
    """A quantity a sweep steps: its name, the topic it is commanded on, its unit;
    ``resend``: re-sent as a heartbeat (the plant's command timeout; a controller keeps
    its set-point); ``amplifier``: checked against the amplifier's voltage_limit."""

    name: str
    topic: str
    unit: str
    resend: bool
    amplifier: bool

    def suppressed(self, cls: str) -> bool | None:
        """Closed loop: was stick-slip suppressed in a step of class ``cls`` (an
        equilibrium: yes; a limit cycle or a stuck disc: no)? None in open loop."""
        return None if self.amplifier else cls == "equilibrium"


#: the quantities a sweep can step (the ``quantity`` parameter)
SWEPT = {
    "voltage": Swept("voltage", MOTOR_VOLTAGE, "V", resend=True, amplifier=True),
    "setpoint": Swept("setpoint", SPEED_SETPOINT, "rad/s", resend=False, amplifier=False),
}


def swept(name: str) -> Swept:
    try:
        return SWEPT[name]
    except KeyError:
        raise SweepError(f"parameter 'quantity' = {name!r}: must be one of "
                         f"{', '.join(SWEPT)}") from None


#: the experiment's parameters (the experiment node's ROS parameters): name -> (default,
#: description)
PARAMETERS = {
    "quantity": ("voltage", "the swept quantity: voltage (motor_voltage of the plants, V) | "
                 "setpoint (speed_setpoint of a controller node beside each plant, rad/s: "
                 "the closed-loop sweep)"),
    "voltages": ([0.0], "values of the sweep, V (rad/s with quantity setpoint; run ascending "
                 "for up, descending for down)"),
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
    "voltage_limit": (RIG_PARAMETERS["voltage_limit"].default,
                      "reject voltages beyond +- this, V (the plant's amplifier)"),
    "stall_timeout": (15.0, "error if a plant's filtered stream stops this long, s (wall)"),
    "start_timeout": (60.0, "error if a plant is not publishing after this long, s (wall)"),
    "command_subscribers": (1, "before the first command, wait (start_timeout) until each "
                            "plant's motor_voltage has this many subscribers: 1 = the "
                            "plant, 2 = the plant and a recorder"),
    "output": ("", "node mode (ros2 run ... --ros-args): write the results CSV here"),
    "skip_steps": ("", "comma-separated indexes of steps recorded by an earlier run "
                   "(drill-rig experiment --resume): not run again, the plants are led "
                   "onto their branch by lead-in steps (sweep.resume_plans)"),
}

@dataclass
class Actions:
    """What the node does after one input."""

    commands: list[tuple[str, float]] = field(default_factory=list)  # (topic, value)
    events: list[dict] = field(default_factory=list)
    log: list[str] = field(default_factory=list)
    progress: bool = False         # publish an experiment_progress stamp at this sample
    error: str | None = None       # the experiment cannot go on


@dataclass
class _Samples:
    t: list = field(default_factory=list)
    x: list = field(default_factory=list)

    def clear(self) -> None:
        self.t.clear()
        self.x.clear()


class SweepController:
    """One plan (or ``schedule``) on one plant; see the module docstring.

    ``command_subscribers``: subscribers of the swept quantity's topic needed before the
    first command (1: the plant or the controller, 2: and a recorder); ``links()`` ->
    (those subscribers, experiment_progress subscribers); ``thresholds``: keyword
    arguments of classify_step; ``topic``: the speed samples' topic, for messages;
    ``quantity``: the swept quantity (a name of :data:`SWEPT`).
    """

    def __init__(self, plan: SweepPlan, schedule: VoltageSchedule | None = None, *,
                 command_subscribers: int = 1,
                 links: Callable[[], tuple[int, int]] = lambda: (1, 1),
                 thresholds: dict | None = None, topic: str = "joint_states_filtered",
                 clock: Callable[[], float] = time.monotonic, quantity: str = "voltage"):
        self.swept = swept(quantity)
        self.plan, self.ns, self.schedule = plan, plan.namespace, schedule
        self.command_subscribers = command_subscribers
        self.links, self.thresholds, self.topic = links, dict(thresholds or {}), topic
        self.clock = clock
        self.omega, self.r = _Samples(), _Samples()
        self.k = -1                # index into plan.steps
        self.phase = "wait"        # wait | settle | record | done
        self.t_phase = math.nan    # plant time the phase started
        self.t_last = math.nan     # plant time of the last speed sample
        self.t_progress = -math.inf
        self.wall_last = self.wall_start = clock()
        self.wall_matched: float | None = None   # see commands_matched
        self.wall_live: float | None = None
        self.n_msgs = 0
        self.n_bad, self._bad_warned = 0, -math.inf
        self.results: list[StepResult] = []
        self._sched_i = -1         # index of the schedule value last sent
        self.u_now, self.t_sent, self.wall_sent = 0.0, -math.inf, -math.inf

    @property
    def done(self) -> bool:
        return self.phase == "done"

    # ---------------------------------------------------------------- inputs
    def bad(self, text: str) -> str | None:
        """A malformed sample was skipped: counted; the warning to log (at most one per
        BAD_WARN_S of wall time), else None. The experiment goes on."""
        self.n_bad += 1
        now = self.clock()
        if now - self._bad_warned > BAD_WARN_S:
            self._bad_warned = now
            return f"{text} ({self.n_bad} bad samples so far)"
        return None

    def on_speed(self, t: float, w: float) -> Actions:
        """A finite lower-disc speed ``w`` (rad/s) at plant time ``t`` (s)."""
        out = Actions()
        if self.done:
            return out
        self.n_msgs += 1
        self.wall_last = self.clock()
        if self.t_last == self.t_last and t < self.t_last:
            # the plant went back in time (reset or restarted): the history is lost
            out.error = (f"plant {self.ns}: time went back from {self.t_last:.3f} s to "
                         f"{t:.3f} s (plant reset or restarted during the experiment)")
            return out
        self.t_last = t
        if self.phase == "record":
            self.omega.t.append(t)
            self.omega.x.append(w)
        if self.schedule is not None:
            self._advance_schedule(t, out)
        else:
            self._advance(t, w, out)
        if self.done:
            return out
        if self.swept.resend and t - self.t_sent >= RESEND:
            self._command(self.swept.topic, self.u_now, out)  # the plant's timeout heartbeat
        if t - self.t_progress >= PROGRESS_PERIOD:
            self.t_progress = t
            out.progress = True
        return out

    def on_radius(self, t: float, r: float) -> None:
        """A radial displacement sample r (m) at plant time t: kept while recording."""
        if self.phase == "record" and math.isfinite(r):
            self.r.t.append(t)
            self.r.x.append(r)

    def heartbeat(self) -> Actions:
        """Re-send the voltage if RESEND_WALL s of wall time passed (see RESEND)."""
        out = Actions()
        if self.swept.resend and self.phase not in ("wait", "done") \
                and self.clock() - self.wall_sent >= RESEND_WALL:
            self._command(self.swept.topic, self.u_now, out)
        return out

    def commands_matched(self) -> bool:
        """True once the run may send its first command: motor_voltage has
        command_subscribers subscribers (the plant, and with 2 its recorder), so the
        command is neither published into the void nor missing from the bag; the plant
        paces on our progress (or PROGRESS_MATCH_S passed: a real-time plant does not);
        and then LIVE_S of wall time passed, in which the samples queued before the plant
        paced on us are worked off. Until then the run waits, processing (and reporting
        the progress of) the samples that arrive."""
        now = self.clock()
        n_commands, n_progress = self.links()
        if n_commands < self.command_subscribers:
            return False
        if self.wall_matched is None:
            self.wall_matched = now
        if n_progress == 0 and now - self.wall_matched < PROGRESS_MATCH_S:
            return False
        if self.wall_live is None:
            self.wall_live = now
        return now - self.wall_live >= LIVE_S

    # ---------------------------------------------------------------- the steps
    def event(self, kind: str, t: float, **data) -> dict:
        """The payload of an experiment event at plant time ``t``: the current step's
        fields (in a sweep) and ``data``."""
        step = self.plan.steps[self.k] if 0 <= self.k < len(self.plan.steps) else None
        payload = {"event": kind, "namespace": self.ns, "t": t}
        if step is not None and self.schedule is None:
            payload.update(step=step.index, voltage=step.voltage, direction=step.direction,
                           settle=step.settle, record=step.record,
                           perturbation=str(step.perturbation or ""))
        payload.update(data)
        return payload

    def error_event(self, message: str) -> dict | None:
        """The "error" event of a failed experiment, unless this run is done."""
        return None if self.done else self.event("error", self.t_last, message=message)

    def _command(self, topic: str, value: float, out: Actions) -> None:
        out.commands.append((topic, float(value)))
        if topic == self.swept.topic:
            self.u_now, self.t_sent = float(value), self.t_last
            self.wall_sent = self.clock()

    def _start_step(self, t: float, out: Actions) -> None:
        self.k += 1
        if self.k >= len(self.plan.steps):
            self._finish(t, out, n_steps=len(self.results))
            return
        step = self.plan.steps[self.k]
        self._command(self.swept.topic, step.voltage, out)
        if step.perturbation is not None:
            topic = HOLD_LOWER if step.perturbation.kind == "hold" else KICK_LOWER
            self._command(topic, step.perturbation.value, out)
        self.phase, self.t_phase = "settle", t
        out.events.append(self.event("lead_in" if step.lead_in else "step_start", t))
        out.log.append(f"{self.ns}: step {step.index} {step.direction} {self._value(step)}"
                       + (" (lead-in)" if step.lead_in else "") + f" at t = {t:.1f} s")

    def _advance(self, t: float, w: float, out: Actions) -> None:
        if self.phase == "wait":
            if self.commands_matched():
                self._start_step(t, out)
            return
        step = self.plan.steps[self.k]
        if self.phase == "settle" and t - self.t_phase >= step.settle:
            if step.lead_in:
                self._start_step(t, out)
                return
            self.phase, self.t_phase = "record", t
            self.omega.clear()
            self.r.clear()
            self.omega.t.append(t)      # the record starts with this sample
            self.omega.x.append(w)
            out.events.append(self.event("record_start", t))
        elif self.phase == "record" and t - self.t_phase >= step.record:
            self._finish_step(step, t, out)
            self._start_step(t, out)

    def _finish_step(self, step: SweepStep, t: float, out: Actions) -> None:
        tt, w = np.asarray(self.omega.t), np.asarray(self.omega.x)
        r = None
        if len(self.r.t) >= 2:
            r = np.interp(tt, np.asarray(self.r.t), np.asarray(self.r.x))
        try:
            res = classify_step(step.voltage, step.direction, tt, w, r, namespace=self.ns,
                                step=step.index, perturbation=step.perturbation,
                                **self.thresholds)
        except ValueError as exc:
            out.error = (f"plant {self.ns}: step {step.index} at {step.voltage:g} "
                         f"{self.swept.unit} "
                         f"could not be classified: {exc}")
            return
        self.results.append(res)
        out.events.append(self.event("step_end", t, result=res.row()))
        suppressed = self.swept.suppressed(res.cls)
        verdict = "" if suppressed is None else \
            (" (stick-slip suppressed)" if suppressed else " (NOT suppressed)")
        out.log.append(
            f"{self.ns}: {self._value(step)} {step.direction}: {res.cls}{verdict}, mean "
            f"omega_l {res.omega_l_mean:.3f} rad/s" + (f", period {res.period:.2f} s"
                                                       if res.cls == "limit_cycle" else ""))

    def _value(self, step: SweepStep) -> str:
        """``u = 3 V`` or ``setpoint = 5 rad/s``: the step's value for the log."""
        name = "u" if self.swept.name == "voltage" else self.swept.name
        return f"{name} = {step.voltage:g} {self.swept.unit}"

    def _advance_schedule(self, t: float, out: Actions) -> None:
        s = self.schedule
        if self.phase == "wait":
            if not self.commands_matched():
                return
            self.phase, self.t_phase = "settle", t   # schedule time 0 = this sample
            out.events.append(self.event("schedule_start", t, n_rows=int(s.t.size),
                                         t_end=float(s.t[-1])))
        tau = t - self.t_phase
        i = int(np.searchsorted(s.t, tau, side="right") - 1)
        if i != self._sched_i and i >= 0:
            self._command(MOTOR_VOLTAGE, s.u[i], out)
            self._sched_i = i
        if tau >= s.t[-1]:
            self._command(MOTOR_VOLTAGE, 0.0, out)
            self._finish(t, out, schedule_end=True)

    def _finish(self, t: float, out: Actions, **data) -> None:
        """The run is over: the "done" event (the plant no longer paces on us)."""
        self.phase = "done"
        out.events.append(self.event("done", t, **data))

    # ---------------------------------------------------------------- watchdog
    def check(self, start_timeout: float, stall_timeout: float) -> str | None:
        """An error text if the plant's samples never came (``start_timeout`` wall s),
        stopped (``stall_timeout``) or its commands were not matched in time; else None."""
        if self.done:
            return None
        now = self.clock()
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
            have = self.links()[0]
            who = "plant" if self.swept.amplifier else "controller"
            return (f"plant {self.ns}: {self.swept.topic} has {have} of "
                    f"{self.command_subscribers} subscribers ({who}, recorder) "
                    f"after {start_timeout:g} s")
        return None


# ------------------------------------------------------------------ configuration
def check_config(p: dict) -> dict:
    """Validate the experiment's parameters (the node's NODE_PARAMETERS); SweepError or
    InputError naming the value. Returns the parsed voltages, directions, perturbation,
    namespaces and schedule."""
    quantity = swept(p.get("quantity", "voltage"))
    vs = [float(v) for v in p["voltages"]]
    if not vs:
        raise SweepError("parameter 'voltages' is empty")
    limit = float(p["voltage_limit"])
    for v in vs:
        if not math.isfinite(v):
            raise SweepError(f"parameter 'voltages': {v!r} is not finite")
        if quantity.amplifier and abs(v) > limit:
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
    if p["schedule"] and not quantity.amplifier:
        raise SweepError("parameter 'schedule' plays voltages: it needs quantity voltage")
    if p["schedule"]:
        schedule = read_schedule(p["schedule"])
        bad = np.flatnonzero(np.abs(schedule.u) > limit)
        if bad.size:
            raise InputError(f"{p['schedule']}: row {bad[0] + 2}: u = {schedule.u[bad[0]]!r} "
                             f"V is outside the amplifier range +-{limit:g} V")
    return dict(voltages=vs, directions=directions, perturbation=perturbation,
                namespaces=namespaces, schedule=schedule, quantity=quantity.name)


def make_plans(p: dict, checked: dict) -> list[SweepPlan]:
    """The per-plant plans of a parameter set (see split_plan for how it is split)."""
    if checked["schedule"] is not None:
        return [SweepPlan((), ns) for ns in checked["namespaces"]]
    plan = plan_sweep(checked["voltages"], checked["directions"], settle=p["settle"],
                      record=p["record"] or None, first_settle=p["first_settle"],
                      perturbation=checked["perturbation"],
                      record_low=p["record_low"] or None)
    plans = split_plan(plan, len(checked["namespaces"]), checked["namespaces"])
    done = parse_steps(p.get("skip_steps", ""))
    return resume_plans(plans, done) if done else plans


def parse_steps(text: str) -> set[int]:
    """'0,1,5' -> {0, 1, 5}; InputError naming a bad entry."""
    out = set()
    for item in (part.strip() for part in str(text or "").split(",")):
        if item:
            try:
                out.add(int(item))
            except ValueError:
                raise InputError(f"skip_steps = {text!r}: {item!r} is not a step "
                                 "index") from None
    return out


__all__ = ["SweepController", "Actions", "PARAMETERS", "SWEPT", "Swept", "swept",
           "check_config", "make_plans", "RESEND",
           "RESEND_WALL", "PROGRESS_PERIOD", "PROGRESS_MATCH_S", "LIVE_S"]
