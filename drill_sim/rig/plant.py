"""The rig plant as a plain object: commands in, the sensors' samples out, tick by tick.

What the plant node (``drill_rig.nodes.plant``) runs, without ROS: the amplifier
(:mod:`drill_sim.rig.amplifier`: saturation at ``voltage_limit``, the command timeout),
hold and kick of the lower disc (figure 4.18c), fixing and releasing the lateral
constraints (figure 5.22), the streaming simulator
(:class:`~drill_sim.simulate.simulator.Simulator` with ``keep_dense=False``) and the
sensors of section 3.1 (:class:`~drill_sim.measure.sensors.Sensors`). Like a
ros2_control hardware component it has two moves: commands are queued with the plant
time they arrived for (:meth:`RigPlant.command`, :meth:`~RigPlant.hold`,
:meth:`~RigPlant.kick`), and :meth:`RigPlant.advance` runs ticks, applying each queued
command at its time, and returns the samples (:class:`PlantSamples`) with what happened
(:class:`~drill_sim.rig.amplifier.Notice`, simulator events) as data. A ROS node, a
lock-step loop and an in-process closed loop are three drivers of one object::

    plant = RigPlant(load_parameters("torsional"), rate=1000.0)
    plant.command(plant.t, 3.0)             # answers the sample at plant.t
    samples = plant.advance(100)            # 0.1 s: samples.t, .theta_u, .voltage, ...

Ticks: tick k is at ``t_base + k / rate`` (``t_base`` moves to the current time when
the rate changes), so stamps carry no accumulated rounding.

When an action acts: one dated ``a`` (a command, the end of a hold, the command
timeout) acts at ``a``: the simulator is advanced to ``a``, the action applied, then on
to the next tick, and every sample at a tick ``t >= a`` shows it (state, mode, applied
voltage). An action dated at or before the current time acts now (the sample at the
current time has been taken); a voltage command dated before it is counted late
(``counts.late``: the tick after its date has been computed without it). Actions of
one instant act in this order: the end of a hold, the command timeout, then the commands
in the order they arrived; a voltage command followed by another at the same instant
never acts (``counts.superseded``); every other one is ``counts.applied``.

What it is sent cannot break it (docs/robustness.md). Commands are checked at the
boundary: a voltage must be a finite number (then saturated at ``voltage_limit``), a
hold lasts ``0 < s <= HOLD_MAX_S``, a kick is at most :func:`kick_limit` (KICK_FACTOR
times the largest speed the motor can drive the rig to); a refusal is a
CommandRejected whose notice names the value and the reason. The rig parameters have
their plausible ranges (:data:`drill_sim.model.parameters.PARAMETERS`). Whatever still
fails inside a tick (an overflow or other arithmetic error, a SimulationError such as
a step size underflow, a tick needing more than MAX_STEPS_PER_TICK integrator steps, a
state that is not finite or beyond STATE_LIMITS) trips the plant: :meth:`advance`
returns the samples up to the last good tick with an "error" notice of kind "fault"
naming the cause, and the rig is at rest at 0 V (``fault`` holds the notice; commands
are refused, the ticks go on at rest) until :meth:`reset`.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass

import numpy as np

from drill_sim.io.topics import HOLD_LOWER, KICK_LOWER, MOTOR_VOLTAGE, SET_LATERAL_FIXED
from drill_sim.measure.sensors import SensorConfig, Sensors
from drill_sim.model.inputs import FixLateral, Hold, InputError, Kick, ReleaseLateral, Voltage
from drill_sim.model.models import make_model
from drill_sim.model.parameters import RigParameters
from drill_sim.rig.amplifier import Amplifier, CommandRejected, Notice, check_timeout
from drill_sim.simulate.simulator import Event, Segment, SimulationError, Simulator, Trajectory

#: columns of :attr:`PlantSamples.true_state`
TRUE_STATE_NAMES = ("theta_u", "theta_l", "x", "y", "omega_u", "omega_l", "xdot", "ydot")

HOLD_MAX_S = 3600.0        # longest hold of the lower disc, s (an hour of plant time)
KICK_FACTOR = 5.0          # a kick is at most this many times the largest reachable speed
KICK_CAP = 1000.0          # rad/s: the kick limit when no viscous friction bounds the speed
#: simulator steps one tick may take before it counts as "taking far too long" (at some
#: 20 us a step, about 0.4 s of wall time for one tick)
MAX_STEPS_PER_TICK = 20_000
#: |state entry| beyond which the state is not physical (a disc at 10^4 rad/s spins at
#: some 95000 rpm, a lateral excursion of 1 m leaves the rig): trips the plant
STATE_LIMITS = {"alpha": 1e4, "omega_u": 1e4, "omega_l": 1e4, "x": 1.0, "y": 1.0,
                "xdot": 1e3, "ydot": 1e3}
#: what counts as a numerical failure inside a tick (InputError, a ValueError, too:
#: a state the simulator refuses)
TICK_FAILURES = (SimulationError, ArithmeticError, ValueError)


def max_speed(params: RigParameters) -> float:
    """The largest steady speed the motor can drive the rig to, rad/s: k_m u_max over the
    viscous friction of both discs (3.26, 4.2), inf if there is none."""
    b = params.b_u - abs(params.db_u) + params.b_l
    return params.k_m * params.voltage_limit / b if b > 0 else math.inf


def kick_limit(params: RigParameters) -> float:
    """The largest kick accepted, rad/s: KICK_FACTOR x :func:`max_speed`, at most KICK_CAP."""
    return min(KICK_FACTOR * max_speed(params), KICK_CAP)


@dataclass
class PlantSamples:
    """The samples of one :meth:`RigPlant.advance`, one entry per tick, SI units.

    t: tick times, s. theta_u, theta_l: quantised encoder angles, rad. x0, y0: LVDT
    readings in the fixed frame, m (noise only for the torsional model, whose disc does
    not move laterally). brake_force: brake force sensor, N; brake_torque: T_flb, N m.
    voltage: the voltage the amplifier applies at each tick (after saturation and
    timeout), V. stick_upper, stick_lower: the discs stick at the tick. true_state:
    (n, 8) exact state in :data:`TRUE_STATE_NAMES` order, or None unless asked for.
    notices: what the plant reports (saturation, timeout, holds, kicks); events: the
    simulator's events (stick, slip, voltage steps, ...).
    """

    t: np.ndarray
    theta_u: np.ndarray
    theta_l: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    brake_force: np.ndarray
    brake_torque: np.ndarray
    voltage: np.ndarray
    stick_upper: np.ndarray
    stick_lower: np.ndarray
    true_state: np.ndarray | None
    notices: tuple[Notice, ...]
    events: tuple[Event, ...]

    def __len__(self) -> int:
        return self.t.size


@dataclass
class CommandCounts:
    """Voltage commands: received (valid or not), rejected (not a finite number, or
    refused by the caller: :meth:`RigPlant.refuse`), applied (acted at a tick), superseded
    (followed by another at the same instant, so they never acted) and late (dated
    before the last tick already computed: they act from the next tick on, at once).
    Every valid command is applied or superseded once its time has come."""

    received: int = 0
    rejected: int = 0
    applied: int = 0
    superseded: int = 0
    late: int = 0


@dataclass(frozen=True)
class PlantStatus:
    """The plant at its current time, for diagnostics."""

    t: float
    n_ticks: int
    model: str
    stick_upper: bool
    stick_lower: bool
    lateral_fixed: bool
    held: bool
    applied_voltage: float
    commanded_voltage: float
    timed_out: bool
    fault: str = ""              # the cause of a trip, until reset ("" = none)


def check_rate(rate: float) -> float:
    rate = float(rate)
    if not (math.isfinite(rate) and rate > 0):
        raise InputError(f"rate = {rate!r} Hz: must be a positive number")
    return rate


def map_state(old_model, y, new_model) -> np.ndarray:
    """A state of ``old_model`` as a state of ``new_model`` (same names kept, others 0)."""
    out = new_model.rest_state()
    for i, name in enumerate(new_model.state_names):
        if name in old_model.state_names:
            out[i] = y[old_model.state_names.index(name)]
    return out


class RigPlant:
    """The simulated rig driven tick by tick; see the module docstring.

    ``params``: the rig; ``rate``: ticks per second of plant time (Hz);
    ``command_timeout``: plant seconds without a voltage command before the amplifier
    falls to 0 V (0 = never).
    """

    def __init__(self, params: RigParameters, rate: float = 1000.0,
                 command_timeout: float = 1.0) -> None:
        self.params = params
        self.model = make_model(params)
        self.sim = Simulator(self.model, keep_dense=False)
        # load the compiled kernel and its cached machine code now (about a second the
        # first time in a process), not at the first tick, which a real-time plant would
        # then have to drop as lag: one tick of a throwaway simulator at rest
        Simulator(self.model, keep_dense=False).advance(1e-3, Voltage.make(0.0, 1.0))
        self.sensors = Sensors(SensorConfig.from_parameters(params))
        self.amplifier = Amplifier(params.voltage_limit, command_timeout)
        self.volt = Voltage.make(0.0, params.voltage_limit)   # what the simulator applies
        self.hold_end: float | None = None
        self.counts = CommandCounts()
        self.n_ticks = 0
        self._rate = check_rate(rate)
        self._t_base = 0.0                 # tick k is at t_base + k / rate
        self._k = 0
        self._queue: list[tuple[float, int, str, float]] = []   # (t, arrival, kind, value)
        self._arrivals = 0
        self._accepted = 0.0               # the last valid voltage queued, V
        self._notices: list[Notice] = []   # to report with the next samples
        self._stick = (True, True)         # at the last tick
        self._next_due = math.inf          # earliest pending action
        self.fault: Notice | None = None   # the trip, until reset

    # ------------------------------------------------------------------ clock
    @property
    def t(self) -> float:
        """Plant time of the last tick (the last sample taken), s."""
        return self._t_base + self._k / self._rate

    @property
    def rate(self) -> float:
        """Ticks per second of plant time, Hz."""
        return self._rate

    def set_rate(self, rate: float) -> None:
        """Tick at ``rate`` Hz from the current time on."""
        rate = check_rate(rate)
        self._t_base, self._k, self._rate = self.t, 0, rate

    def tick_at_or_before(self, t: float) -> float:
        """The time of the last tick at or before plant time ``t`` (s) on the current tick
        grid, exactly as :meth:`advance` computes it (a time within 1e-3 of a tick of a
        tick counts as that tick: stamps are rounded to the nanosecond). Dating a
        command there makes it act from the next tick on, as a sample-and-hold does."""
        k = math.floor((float(t) - self._t_base) * self._rate + 1e-3)
        return self._t_base + k / self._rate

    @property
    def command_timeout(self) -> float:
        return self.amplifier.timeout

    @command_timeout.setter
    def command_timeout(self, seconds: float) -> None:
        self.amplifier.timeout = check_timeout(seconds)
        self._next_due = self._due()

    # ------------------------------------------------------------------ commands
    def command(self, t: float, voltage: float) -> None:
        """Queue the motor voltage ``voltage`` (V) for plant time ``t`` (s);
        CommandRejected (with the warning) if it is not a finite number."""
        self.counts.received += 1
        try:
            u = self.amplifier.check(t, voltage, self._accepted)
            self._refuse_if_tripped(t, MOTOR_VOLTAGE, u, "V", "voltage_rejected")
        except CommandRejected:
            self.counts.rejected += 1
            raise
        self._accepted = u
        if t < self.t:
            self.counts.late += 1
        self._push(t, "voltage", u)

    def refuse(self) -> None:
        """Count a voltage command the caller refused before :meth:`command` (a stamped
        command out of range, without the joint): received and rejected."""
        self.counts.received += 1
        self.counts.rejected += 1

    def hold(self, t: float, seconds: float) -> None:
        """Queue a hold of the lower disc for ``seconds`` from plant time ``t``
        (figure 4.18c); CommandRejected unless ``0 < seconds <= HOLD_MAX_S``."""
        if not (_is_number(seconds) and math.isfinite(seconds) and 0 < seconds <= HOLD_MAX_S):
            raise CommandRejected(Notice(t, "warning", "hold_rejected",
                                         f"{HOLD_LOWER} = {seconds!r} s rejected: the hold "
                                         "duration must be a number of seconds in "
                                         f"(0, {HOLD_MAX_S:g}]"))
        self._refuse_if_tripped(t, HOLD_LOWER, seconds, "s", "hold_rejected")
        self._push(t, "hold", float(seconds))

    def kick(self, t: float, delta_omega: float) -> None:
        """Queue a kick adding ``delta_omega`` rad/s to omega_l at plant time ``t``;
        CommandRejected unless it is a finite number of at most :func:`kick_limit` (a
        kick while the lower disc is held is refused when it comes due, with a warning
        notice)."""
        if not (_is_number(delta_omega) and math.isfinite(delta_omega)):
            raise CommandRejected(Notice(t, "warning", "kick_rejected",
                                         f"{KICK_LOWER} = {delta_omega!r} rad/s rejected: "
                                         "not a finite number"))
        limit = kick_limit(self.params)
        if abs(delta_omega) > limit:
            raise CommandRejected(Notice(
                t, "warning", "kick_rejected", f"{KICK_LOWER} = {delta_omega!r} rad/s "
                f"rejected: beyond +-{limit:.4g} rad/s, {KICK_FACTOR:g} times the largest "
                f"speed the motor can drive this rig to ({max_speed(self.params):.4g} rad/s "
                f"at {self.params.voltage_limit:g} V)"))
        self._refuse_if_tripped(t, KICK_LOWER, delta_omega, "rad/s", "kick_rejected")
        self._push(t, "kick", float(delta_omega))

    def _refuse_if_tripped(self, t: float, topic: str, value, unit: str, kind: str) -> None:
        if self.fault is not None:
            raise CommandRejected(Notice(
                t, "warning", kind, f"{topic} = {value!r} {unit} rejected: the plant tripped "
                f"at t = {self.fault.t:.6f} s ({self.fault.text}); call reset to resume"))

    def _push(self, t: float, kind: str, value: float) -> None:
        if not (_is_number(t) and math.isfinite(t)):
            raise InputError(f"command time t = {t!r} s: must be a finite number")
        bisect.insort(self._queue, (float(t), self._arrivals, kind, value))
        self._arrivals += 1
        self._next_due = min(self._next_due, float(t))

    # ------------------------------------------------------------------ ticks
    def advance(self, n_ticks: int, true_state: bool = False) -> PlantSamples:
        """Run ``n_ticks`` ticks, applying the queued commands at their times; the
        samples (with the exact state when ``true_state``). A numerical failure trips the
        plant (module docstring): then fewer samples come back, the last good ones, with
        the fault notice."""
        if isinstance(n_ticks, bool) or not isinstance(n_ticks, (int, np.integer)) \
                or n_ticks < 0:
            raise InputError(f"n_ticks = {n_ticks!r}: must be an integer >= 0")
        n = int(n_ticks)
        sim, rate, model = self.sim, self._rate, self.model
        times = np.empty(n)
        Y = np.empty((n, model.n))
        seg_idx = np.empty(n, dtype=int)
        segments: list[Segment] = []
        keys: dict = {}
        notices, self._notices = self._notices, []
        k0, done, cause = self._k, n, None
        # the ticks up to the next due action go to the simulator as one block
        # (Simulator.advance_ticks); a tick with an action due runs the action first.
        # A failure trips the plant at the last good tick.
        try:
            i = 0
            while i < n:
                done = i
                t_next = self._t_base + (self._k + 1) / rate
                if self._next_due <= t_next:
                    ts = (t_next,)
                    self._k += 1
                    self._run_due(t_next, notices)
                    sim.step_limit = sim.n_steps + MAX_STEPS_PER_TICK
                    sim.advance(t_next, self.volt)
                    block, runs = sim.y[None, :], [(0, sim.mode)]
                    m = 1
                else:
                    ts = self._t_base + (self._k + 1 + np.arange(n - i)) / rate
                    m = int(np.searchsorted(ts, self._next_due, side="left"))
                    try:
                        block, runs = sim.advance_ticks(ts[:m], self.volt,
                                                        steps_per_tick=MAX_STEPS_PER_TICK)
                    except TICK_FAILURES as exc:      # keep the ticks before the failure
                        block, runs = exc.partial
                        m = exc.ticks_done
                        self._store_block(i, ts, m, block, runs, times, Y, seg_idx,
                                          segments, keys)
                        self._k += m
                        done = i + m
                        raise
                    self._k += m
                self._store_block(i, ts, m, block, runs, times, Y, seg_idx, segments, keys)
                i += m
            done = n
        except TICK_FAILURES as exc:
            cause = f"{type(exc).__name__}: {exc}"
        bad = _unphysical(model.state_names, Y[:done])
        if bad is not None:
            done, cause = bad[0], f"state not physical at t = {times[bad[0]]!r} s: {bad[1]}"
        events = tuple(sim.events)
        sim.events.clear()                   # streaming: the events are handed out here
        if cause is not None:
            self._k = k0 + done              # the last good tick
            self._trip(cause, notices)
            times, Y, seg_idx = times[:done], Y[:done], seg_idx[:done]
            # segments are numbered in order of first use: the used ones are a prefix
            segments = segments[:int(seg_idx.max()) + 1] if done else []
        self.n_ticks += done
        return self._samples(Trajectory.build(model, times, Y, seg_idx, segments),
                             true_state, tuple(notices), events)

    def _store_block(self, i, ts, m, block, runs, times, Y, seg_idx, segments, keys) -> None:
        """Ticks i .. i+m-1 of an advance: their times ``ts[:m]``, states ``block`` and
        mode ``runs`` (Simulator.advance_ticks) into the arrays of the samples."""
        times[i:i + m] = ts[:m]
        Y[i:i + m] = block[:m]
        for r, (first, mode) in enumerate(runs):
            end = runs[r + 1][0] if r + 1 < len(runs) else m
            key = (mode, id(self.volt))
            if key not in keys:
                keys[key] = len(segments)
                t_first = float(ts[first])
                segments.append(Segment(t_first, t_first, mode, self.volt))
            seg_idx[i + first:i + end] = keys[key]

    def trip(self, cause: str) -> Notice:
        """Put the rig into its safe state now (at rest, 0 V, commands refused until
        :meth:`reset`) because of ``cause``; the fault notice, for the caller to report."""
        self._trip(cause, [])
        return self.fault

    def _trip(self, cause: str, notices: list[Notice]) -> None:
        self._rest()
        self.fault = Notice(self.t, "error", "fault", f"plant tripped at t = {self.t:.6f} s: "
                            f"{cause}; the rig is at rest at 0 V, commands are refused "
                            "until reset")
        notices.append(self.fault)

    def advance_to(self, t: float, true_state: bool = False) -> PlantSamples:
        """Run every tick up to plant time ``t`` (s); see :meth:`advance`."""
        n = math.floor((float(t) - self.t) * self._rate + 1e-9)
        return self.advance(max(n, 0), true_state)

    def _pending(self) -> tuple[float, float, float]:
        """When the next end of a hold, command timeout and queued command act (inf: none)."""
        hold = self.hold_end if self.hold_end is not None else math.inf
        command = self._queue[0][0] if self._queue else math.inf
        return hold, self.amplifier.timeout_at(), command

    def _due(self) -> float:
        return min(self._pending())

    def _run_due(self, t: float, notices: list[Notice]) -> None:
        """Apply every action dated up to tick time ``t``, in time order."""
        sim = self.sim
        last_voltage_at = None
        while True:
            hold, timeout, command = self._pending()
            first = min(hold, timeout, command)
            if first > t:
                break
            if first > sim.t:
                sim.advance(first, self.volt)
            if hold == first:
                sim.release_hold(self.volt)
                self.hold_end = None
            elif timeout == first:
                notices.append(self.amplifier.time_out(sim.t, self.volt.constant))
                self._set_voltage(self.amplifier.output)
            else:
                _, _, kind, value = self._queue.pop(0)
                if kind == "voltage":
                    self.counts.applied += 1
                    if last_voltage_at == sim.t:
                        self.counts.superseded += 1
                        self.counts.applied -= 1
                    last_voltage_at = sim.t
                    notices += self.amplifier.apply(sim.t, value)
                    self._set_voltage(self.amplifier.output)
                else:
                    notices += self._perturb(kind, value)
        self._next_due = self._due()

    def _perturb(self, kind: str, value: float) -> list[Notice]:
        sim = self.sim
        if kind == "hold":
            sim.apply(Hold(sim.t, value), self.volt)
            self.hold_end = sim.t + value
            return [Notice(sim.t, "info", "hold", f"holding the lower disc for {value:g} s "
                           f"from t = {sim.t:.6f} s")]
        if self.hold_end is not None:
            return [Notice(sim.t, "warning", "kick_rejected",
                           f"{KICK_LOWER} = {value:g} rad/s rejected: the lower disc is held "
                           f"until t = {self.hold_end:.3f} s")]
        sim.apply(Kick(sim.t, value), self.volt)
        return [Notice(sim.t, "info", "kick", f"kick of {value:g} rad/s to the lower disc at "
                       f"t = {sim.t:.6f} s")]

    def _set_voltage(self, u: float) -> None:
        volt = Voltage.make(u, self.params.voltage_limit)
        if volt.constant != self.volt.constant:   # same value: keep the object (look-ahead)
            self.volt = volt
            self.sim.voltage_step(volt)

    def _samples(self, tr: Trajectory, true_state: bool, notices: tuple,
                 events: tuple) -> PlantSamples:
        theta_u, theta_l = tr["theta_u"], tr.theta_l
        if self.model.has_lateral:
            x, y, xdot, ydot = tr["x"], tr["y"], tr["xdot"], tr["ydot"]
        else:
            x = y = xdot = ydot = np.zeros(tr.t.size)
        reading = self.sensors.read(tr.t, theta_u, theta_l, tr.T_flb, x, y)
        if tr.t.size:
            self._stick = (bool(tr.stick_upper[-1]), bool(tr.stick_lower[-1]))
        true = (np.column_stack((theta_u, theta_l, x, y, tr["omega_u"], tr["omega_l"],
                                 xdot, ydot)) if true_state else None)
        return PlantSamples(t=tr.t, theta_u=reading.theta_u, theta_l=reading.theta_l,
                            x0=reading.x0, y0=reading.y0, brake_force=reading.brake_force,
                            brake_torque=tr.T_flb, voltage=tr.u, stick_upper=tr.stick_upper,
                            stick_lower=tr.stick_lower, true_state=true, notices=notices,
                            events=events)

    # ------------------------------------------------------------------ state changes
    def reset(self) -> str:
        """Rest (angles, speeds, lateral state 0), no hold, no queued commands, 0 V until
        the next command, a trip cleared; the message to report."""
        self._rest()
        was = self.fault
        self.fault = None
        return (f"rig at rest at t = {self.t:.6f} s, 0 V until the next command"
                + (f" (trip of t = {was.t:.6f} s cleared)" if was is not None else ""))

    def _rest(self) -> None:
        """At rest at the last tick's time, nothing held or queued, 0 V."""
        fixed = self.sim.fixed
        self.sim = Simulator(self.model, t0=self.t, keep_dense=False,
                             lateral_fixed=fixed if self.model.has_lateral else None)
        self.sensors.reset()
        self.hold_end = None
        self._queue.clear()
        self.amplifier.reset()
        self._accepted = 0.0
        self.volt = Voltage.make(0.0, self.params.voltage_limit)
        self._next_due = self._due()

    def set_lateral(self, fixed: bool) -> str:
        """Fix (True) or release (False) the x/y constraints now (figure 5.22); the
        message to report. InputError for the torsional model, which has none."""
        if not self.model.has_lateral:
            raise InputError(f"{SET_LATERAL_FIXED}: the torsional model (model: torsional) "
                             "has no lateral constraints; use the full config (model: full)")
        fixed = bool(fixed)
        self.sim.apply((FixLateral if fixed else ReleaseLateral)(self.sim.t), self.volt)
        return (f"lateral constraints {'fixed' if fixed else 'released'} at "
                f"t = {self.sim.t:.3f} s")

    def set_parameters(self, params: RigParameters, lateral_changed: bool = False) -> str:
        """A new model from ``params`` with the same state, hold, command and time (the
        sensors' noise stream goes on); the message to report. ``lateral_changed``:
        take ``params.lateral_fixed`` instead of keeping the current constraints."""
        old_model, old_sim = self.model, self.sim
        model = make_model(params)
        y = map_state(old_model, old_sim.y, model)
        if not model.has_lateral:
            fixed = None
        elif lateral_changed or not old_model.has_lateral:
            fixed = params.lateral_fixed
        else:
            fixed = old_sim.fixed
        self.amplifier.limit = params.voltage_limit
        volt = Voltage.make(self.amplifier.output, params.voltage_limit)
        sim = Simulator(model, y0=y, t0=old_sim.t, keep_dense=False, lateral_fixed=fixed)
        if self.hold_end is not None:
            sim.apply(Hold(sim.t, max(self.hold_end - sim.t, 1e-9)), volt)
        self.sensors.reconfigure(SensorConfig.from_parameters(params))
        self.params, self.model, self.sim, self.volt = params, model, sim, volt
        return f"model rebuilt at t = {sim.t:.6f} s ({params.model})"

    def status(self) -> PlantStatus:
        return PlantStatus(t=self.t, n_ticks=self.n_ticks, model=self.params.model,
                           stick_upper=self._stick[0], stick_lower=self._stick[1],
                           lateral_fixed=bool(self.sim.fixed), held=self.hold_end is not None,
                           applied_voltage=self.volt.constant,
                           commanded_voltage=self.amplifier.command,
                           timed_out=self.amplifier.timed_out,
                           fault=self.fault.text if self.fault is not None else "")


def _unphysical(names: tuple[str, ...], Y: np.ndarray) -> tuple[int, str] | None:
    """(first row, what) of the states ``Y`` (rows, columns ``names``) that are not
    finite or beyond STATE_LIMITS; None when all are physical (one vector pass)."""
    if not Y.size:
        return None
    limits = _limits(names)
    if (np.abs(Y) <= limits).all():          # NaN compares false: not all
        return None
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(Y) | (np.abs(Y) > limits)
    if not bad.any():
        return None
    row = int(np.flatnonzero(bad.any(axis=1))[0])
    col = int(np.flatnonzero(bad[row])[0])
    value = float(Y[row, col])
    why = "not finite" if not math.isfinite(value) else f"beyond +-{limits[col]:g}"
    return row, f"{names[col]} = {value!r} ({why})"


@functools.lru_cache(maxsize=8)
def _limits(names: tuple[str, ...]) -> np.ndarray:
    """STATE_LIMITS in the order ``names`` (inf where none)."""
    return np.array([STATE_LIMITS.get(n, math.inf) for n in names])


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, bool)


__all__ = ["CommandCounts", "CommandRejected", "HOLD_MAX_S", "KICK_FACTOR", "MAX_STEPS_PER_TICK",
           "Notice", "PlantSamples", "PlantStatus", "RigPlant", "STATE_LIMITS",
           "TRUE_STATE_NAMES", "check_rate", "kick_limit", "map_state", "max_speed"]
