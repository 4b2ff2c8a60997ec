"""Event-driven simulation of the rig's Filippov system with exact stick phases.

The flow is split into *phases* of constant mode (which disc sticks, whether
the x/y constraints are locked). Within a phase the vector field is smooth
and is integrated by a lean embedded Runge-Kutta pair of :mod:`drill_sim.simulate.rk`
(DOP853 or Dormand-Prince 5(4), an option of the simulator); a stuck disc's speed is
held at exactly 0 and its friction torque is the holding torque of the
constrained dynamics. The torsional model's lower-stick phases are linear and
are solved in closed form (:mod:`drill_sim.simulate.stick_phase`). A phase ends at an event, located
on the step's dense output to ``event_tol`` seconds (docs/simulation.md):

* slip -> stick: the speed reaches 0 and the holding torque lies in the stick
  interval; slip -> slip of the other sign if it does not;
* stick -> slip: the holding torque leaves the stick interval (the phase ends
  just past the crossing, so the new slip phase starts with the net torque
  pointing the right way and cannot re-stick spuriously);
* time events: schedule breakpoints, perturbations (hold, kick, release or fix
  the lateral constraints), the end of the run;
* user events: functions g(t, y) with ``terminal`` and ``direction`` as for
  ``solve_ivp`` (:mod:`drill_sim.simulate.events`), located the same way.

The two frictional contacts (upper and lower disc) are :class:`Contact` records
looped over; the switching surfaces of each phase are event objects of
:mod:`drill_sim.simulate.events`.

Velocity events are also found when the speed dips through 0 and back within
one step (turning-point check on the interpolant), so short reversals and
grazing contacts are not stepped over. Runs are deterministic: same inputs,
same floating-point results.

:func:`simulate` runs a whole experiment; :class:`Simulator` advances step by
step for callers that get their voltage as they go (the ROS plant).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from drill_sim.model.friction import brake_torque
from drill_sim.model.inputs import InputError, Perturbation, Voltage, check_perturbation
from drill_sim.model.models import FullModel, RigModel, TorsionalModel
from drill_sim.simulate import rk
from drill_sim.simulate.events import (
    SWITCHES,
    EventFunction,
    ScheduledEvent,
    SpeedZero,
    StickLimit,
    as_event,
    stick_or_slip,
    switch_kind,
)
from drill_sim.simulate.roots import brent_root
from drill_sim.simulate.stick_phase import TorsionalStickPhase

# Default relative tolerance: the stick-slip period and peak speed at 3 V then agree
# with a rtol-1e-10 reference to a few 1e-6 (bench/accuracy_sweep.py), far inside 1e-4.
DEFAULT_RTOL = 1e-5

#: how far past the requested time a streaming simulator solves a closed-form stick phase
#: (s): the next ticks then evaluate that solution instead of solving the phase again
STICK_LOOKAHEAD = 10.0

#: Runge-Kutta pair per model name, else DOP853: RK45 for the 4-state torsional model,
#: whose cheap right-hand side favours few stage combinations; DOP853 for the 8-state
#: full model, whose lateral oscillation favours large high-order steps.
DEFAULT_METHODS = {"torsional": "RK45"}


def default_method(model) -> str:
    """The simulator's default Runge-Kutta pair for ``model`` (see DEFAULT_METHODS)."""
    return DEFAULT_METHODS.get(getattr(model, "name", None), "DOP853")


_UNSET = object()


class SimulationError(RuntimeError):
    """The simulation cannot go on (e.g. endless switching at one instant)."""


class Event(NamedTuple):
    """A discrete event of a run (a record; the functions that locate events are in
    :mod:`drill_sim.simulate.events`): ``kind`` is e.g. ``stick_lower``, ``slip_lower``
    (``detail`` = direction +1/-1), ``reverse_lower``, ``stick_upper``, ``hold_start``,
    ``kick``, ``release_lateral``, ``voltage_step``, or a user event's name (``detail``
    +1 rising, -1 falling crossing). A named tuple: a long run records thousands."""

    t: float
    kind: str
    detail: float = 0.0


@dataclass(eq=False)
class Contact:
    """A frictional contact: a disc on its friction law.

    ``speed`` is the state index of its speed, ``law`` its friction law (``lo``,
    ``hi``: the stick interval, N m), ``holding(y, u)`` the friction torque that keeps
    it at rest (N m), ``holdable`` whether a perturbation can hold it still (Hold),
    ``sign`` its mode: +1/-1 slipping with that sign, 0 stuck. ``name`` names its
    events (``stick_<name>``, ``slip_<name>``, ``reverse_<name>``).
    """

    name: str
    speed: int
    law: object
    holding: Callable
    holdable: bool = False
    sign: int = 0


@dataclass(frozen=True)
class Mode:
    """s_u, s_l: +1/-1 slipping with that sign, 0 stuck; fixed: x/y constraints locked;
    held: the lower disc is held still by a perturbation."""

    s_u: int
    s_l: int
    fixed: bool
    held: bool = False


_MODES: dict = {}     # one Mode object per (s_u, s_l, fixed, held)


def _mode(*key) -> Mode:
    """The one Mode object of (s_u, s_l, fixed, held)."""
    mode = _MODES.get(key)
    if mode is None:
        mode = _MODES[key] = Mode(*key)
    return mode


#: model -> {settings: the kernel's arrays that depend only on them} (Simulator._setup_kernel)
_KERNEL_SETUPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class _Steps:
    """Accepted steps of the run, kept for dense output.

    One row per step: start t0 and size h, start state y0, dense-output coefficients Q
    (y(t0 + s h) = y0 + Q @ [s, ..., s^d]) and segment index, held in chunks of rows
    (64 rows, then twice as many per chunk up to 4096: nothing is copied as a run grows;
    :meth:`arrays` joins the chunks when the run is sampled). The compiled kernel writes
    its steps straight into the current chunk (:meth:`room`, then :meth:`commit`). Steps
    of the Python step loop come as records (t0, h, y0, K, segment, fun, y1) whose
    coefficients are computed when the steps are first sampled (DOP853 needs three more
    right-hand sides for that). A closed-form phase is a row whose solution
    (``add_row(..., closed_form)``, its ``states(t)``) is evaluated instead; a phase at
    rest is a row with Q = 0.
    """

    FIRST_CHUNK, LAST_CHUNK = 64, 4096

    def __init__(self, method: rk.Method, n: int):
        self.method, self.n = method, n
        self.d = 4 if method is rk.DP5 else 7
        self.count = 0                 # rows written
        self._chunks: list = []        # [t0 and h (2, m), y0, Q, seg, rows used]
        self._pending: list = []       # Python-loop records not yet in the rows
        self._analytic: dict = {}      # row -> closed-form phase
        self._cache = None
        #: the compiled kernel, set by a simulator that integrates on it: evaluates the
        #: dense output of runs without closed-form phases (numpy otherwise)
        self.kernel = None

    @property
    def records(self) -> int:
        """Number of steps kept (0: nothing kept)."""
        return self.count + len(self._pending)

    def room(self, rows: int = 1) -> list:
        """The chunk the next rows go to, with room for at least ``rows`` more: [th, y0,
        Q, seg, rows used] (the pending records are written first)."""
        self._flush()
        return self._room(rows)

    def _room(self, rows: int) -> list:
        ch = self._chunks[-1] if self._chunks else None
        if ch is None or ch[3].size - ch[4] < rows:
            last = ch[3].size if ch is not None else self.FIRST_CHUNK // 2
            size = max(rows, min(self.LAST_CHUNK, 2 * last))
            ch = [np.empty((2, size)), np.empty((size, self.n)),
                  np.empty((size, self.n, self.d)), np.empty(size, np.int64), 0]
            self._chunks.append(ch)
        return ch

    def commit(self, end: int, seg: int) -> None:
        """The current chunk's rows up to ``end`` were written (by the kernel) for
        segment ``seg``."""
        ch = self._chunks[-1]
        ch[3][ch[4]:end] = seg
        self.commit_rows(end)

    def commit_rows(self, end: int, closed_form=()) -> None:
        """The current chunk's rows up to ``end`` were written by the kernel with their
        segment indices; ``closed_form``: (row of the chunk, closed-form phase) of the
        closed-form phases among them."""
        ch = self._chunks[-1]
        first = self.count - ch[4]             # the index of the chunk's row 0
        for row, ph in closed_form:
            self._analytic[first + row] = ph
        self.count += end - ch[4]
        ch[4] = end
        self._cache = None

    def add(self, t0, h, y0, K, seg, fun, y1):
        """A step of the Python step loop (its dense output is computed when sampled)."""
        self._pending.append((t0, h, y0, K, seg, fun, y1))

    def add_row(self, t0: float, h: float, y0, seg: int, closed_form=None) -> None:
        """One row after the pending records: a phase at rest (Q = 0) or a closed-form
        phase (``closed_form``)."""
        self._flush()
        self._write(t0, h, y0, seg, closed_form, None)

    def _write(self, t0, h, y0, seg, closed_form, Q) -> None:
        ch = self._room(1)
        i = ch[4]
        ch[0][0, i], ch[0][1, i] = t0, h
        ch[1][i] = y0
        ch[2][i] = 0.0 if Q is None else Q
        ch[3][i] = seg
        if closed_form is not None:
            self._analytic[self.count] = closed_form
        ch[4] = i + 1
        self.count += 1
        self._cache = None

    def _flush(self):
        if not self._pending:
            return
        recs, self._pending = self._pending, []
        for t0, h, y0, K, seg, fun, y1 in recs:
            Q = None if K is None else self.method.dense(fun, t0, y0, h, K, y1)
            self._write(t0, h, y0, seg, fun if K is None else None, Q)

    def arrays(self):
        """(t0, h, y0, Q, seg) of every step kept."""
        self._flush()
        if self._cache is None:
            used = [ch for ch in self._chunks if ch[4]]
            if len(used) > 1:      # join them into one full chunk
                m = self.count
                whole = [np.concatenate([ch[0][:, :ch[4]] for ch in used], axis=1)] + [
                    np.concatenate([ch[j][:ch[4]] for ch in used]) for j in (1, 2, 3)] + [m]
                self._chunks = [whole]
                used = [whole]
            if used:
                th, y0, Q, seg, m = used[0]
                self._cache = (th[0, :m], th[1, :m], y0[:m], Q[:m], seg[:m])
            else:
                self._cache = (np.empty(0), np.empty(0), np.empty((0, self.n)),
                               np.empty((0, self.n, self.d)), np.empty(0, np.int64))
        return self._cache

    def starts(self) -> np.ndarray:
        return self.arrays()[0]

    def closed_form(self) -> set[int]:
        """Indices of the steps that are closed-form phases (no Runge-Kutta stages)."""
        self._flush()
        return set(self._analytic)

    def evaluate(self, k: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """States at times t inside steps k (arrays), and their segment indices."""
        t0, h, y0, Q, seg = self.arrays()
        Y = np.empty((t.size, y0.shape[1]))
        analytic = (np.isin(k, np.fromiter(self._analytic, int, len(self._analytic)))
                    if self._analytic else np.zeros(k.size, bool))
        if analytic.any():
            where = np.flatnonzero(analytic)
            order = where[np.argsort(k[where], kind="stable")]
            ks = k[order]
            cuts = np.flatnonzero(np.diff(ks)) + 1
            for part in np.split(order, cuts):
                Y[part] = self._analytic[int(k[part[0]])].states(t[part])
        poly = ~analytic
        if self.kernel is not None and poly.all():
            self.kernel.dense_states(t0, h, y0, Q, k, t, Y)
        elif poly.any():
            kp, tp = k[poly], t[poly]
            if self.kernel is not None:
                Yp = np.empty((tp.size, y0.shape[1]))
                self.kernel.dense_states(t0, h, y0, Q, kp, tp, Yp)
            else:
                powers = ((tp - t0[kp]) / h[kp])[:, None] ** np.arange(1, Q.shape[2] + 1)
                Yp = y0[kp] + np.einsum("knj,kj->kn", Q[kp], powers)
            Y[poly] = Yp
        return Y, seg[k]

    def span(self) -> tuple[float, float]:
        t0, h = self.arrays()[:2]
        return t0[0], t0[-1] + h[-1]


class _LazyStickPhase:
    """A closed-form stick phase kept for dense output: its TorsionalStickPhase is built
    when the run is first sampled inside it (most phases of a long run never are)."""

    __slots__ = ("args", "_phase")

    def __init__(self, *args):
        self.args, self._phase = args, None

    def states(self, t: np.ndarray) -> np.ndarray:
        if self._phase is None:
            self._phase = TorsionalStickPhase(*self.args)
        return self._phase.states(t)


class _Ahead:
    """A step taken past the requested time by a streaming simulator (see _phase), or a
    closed-form stick phase solved past it (``analytic``: its TorsionalStickPhase)."""

    analytic = None

    def __init__(self, t0, h, y0, K, y1, f1, fun, voltage, mode, event, h_next, err_old,
                 method, Q=None):
        self.t0, self.h, self.y0, self.K, self.y1, self.f1 = t0, h, y0, K, y1, f1
        self.t1 = t0 + h
        self.fun, self.voltage, self.mode, self.event = fun, voltage, mode, event
        self.h_next, self.err_old, self.method, self._Q = h_next, err_old, method, Q

    @classmethod
    def closed_form(cls, ph, span: float, voltage, mode, event) -> _Ahead:
        a = cls(ph.t0, span, None, None, None, None, None, voltage, mode, event, None, None,
                None)
        a.analytic = ph
        return a

    def state(self, t: float) -> np.ndarray:
        if self.analytic is not None:
            return np.array(self.analytic.state(t - self.t0))
        if self._Q is None:  # a step of the Python loop
            self._Q = self.method.dense(self.fun, self.t0, self.y0, self.h, self.K, self.y1)
        return rk.evaluate(self.y0, self._Q, (t - self.t0) / self.h)


class Segment(NamedTuple):
    """A phase of constant mode over [t0, t1] under one voltage (a named tuple: one is
    made at every phase)."""

    t0: float
    t1: float
    mode: Mode
    voltage: Voltage


class Simulator:
    """Advance the rig from its current state, phase by phase.

    Parameters follow ``scipy.integrate.solve_ivp``: ``rtol`` and ``atol``
    (absolute, per state or scalar; default ``rtol * model.state_scale()``),
    ``max_step`` (s), ``method`` ("RK45" or "DOP853"; default
    :func:`default_method`: RK45 for the torsional model, DOP853 otherwise).
    ``event_tol`` is the accuracy of event times (s). ``events``: user events
    (:mod:`drill_sim.simulate.events`), recorded in ``events`` under their names;
    a terminal one ends :meth:`advance` as ``stop_events`` do. With user events every
    phase is stepped numerically (no closed-form stick phase, no jump over a phase at
    rest), so that they are checked on every step; the built-in events then agree
    with a run without them to the integration tolerance.
    """

    #: integrate on the compiled kernel where it can (drill_sim.simulate.backend decides
    #: whether it is available); False: always the Python step loop
    use_kernel = True
    #: free rows of dense output the kernel gets at least before a phase (a new chunk when
    #: fewer are left; more chunks when it fills them)
    kernel_buffer = 32
    #: let the kernel also handle the stick/slip events between phases where it can
    #: (kernel.run_events); False: it integrates phase by phase (kernel.run_phase)
    compiled_events = True
    #: events and segments the kernel's event loop reports per call at most (4 or more:
    #: one event's handling reports up to two)
    kernel_events = 64

    def __init__(self, model: RigModel, y0=None, t0: float = 0.0, rtol: float = DEFAULT_RTOL,
                 atol=None, max_step: float = 1.0, event_tol: float = 1e-12,
                 lateral_fixed: bool | None = None, keep_dense: bool = True,
                 method: str | None = None, events=()):
        self.model = model
        self.n = model.n
        y = model.rest_state() if y0 is None else np.array(y0, dtype=float)
        if y.shape != (self.n,) or not np.isfinite(y).all():
            raise InputError(f"initial state must be {self.n} finite numbers "
                             f"{model.state_names}, got {y0!r}")
        if not (rtol > 0 and max_step > 0):
            raise InputError(f"rtol {rtol!r} and max_step {max_step!r} must be > 0")
        self.rtol = float(rtol)
        self.atol = (rtol * model.state_scale() if atol is None
                     else np.broadcast_to(np.asarray(atol, dtype=float), (self.n,)).copy())
        self.atol_list = self.atol.tolist()
        self.max_step = float(max_step)
        self.event_tol = float(event_tol)
        #: SimulationError once n_steps passes this (a caller's budget against a step
        #: size that collapses without underflowing; RigPlant sets it per tick)
        self.step_limit = math.inf
        self.t = float(t0)
        self.y = y
        if lateral_fixed is None:
            lateral_fixed = (not model.has_lateral) or model.params.lateral_fixed
        if model.has_lateral and lateral_fixed:
            y[list(model.LATERAL)] = 0.0
        self.fixed = bool(lateral_fixed)
        self.held = False

        def upper_holding(y, u):
            return model.upper_holding_torque(y[model.ALPHA], u)

        def lower_holding(y, u):
            # depends on the upper disc's mode and the lateral constraints (5.1)
            return model.lower_holding_torque(y, u, upper.sign, self.fixed)

        upper = Contact("upper", model.OMEGA_U, model.upper, upper_holding)
        lower = Contact("lower", model.OMEGA_L, model.lower, lower_holding, holdable=True)
        self.contacts = (upper, lower)
        for c in self.contacts:
            c.sign = self._sign(y[c.speed])
        self.user_events: tuple[EventFunction, ...] = tuple(as_event(g) for g in events)
        method = method or default_method(model)
        if method not in rk.METHODS:
            raise InputError(f"unknown integration method {method!r} "
                             f"(choose {', '.join(rk.METHODS)})")
        self.method = rk.METHODS[method]
        self.keep_dense = keep_dense
        self.steps = _Steps(self.method, self.n)
        self.segments: list[Segment] = []
        self.events: list[Event] = []
        self.n_steps = 0
        self.n_rejected = 0
        self.n_rhs = 0
        self._h = None
        self._fresh = True
        self._ahead: _Ahead | None = None
        self._hold_end: dict = {}
        self._hold_end_t: float | None = None
        self._err_old = 1e-4
        #: event kinds that end advance() early as a terminal event does (e.g.
        #: {"stick_lower"}: a Poincare section at the stick onset); advance() then
        #: returns the event record, see ``stopped``
        self.stop_events: frozenset = frozenset()
        self.stopped: Event | None = None
        self._kernel = _UNSET            # the compiled kernel, decided at the first phase
        self._kernel_note = None
        self._event_objects: dict = {}

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _sign(v: float) -> int:
        return 1 if v > 0 else (-1 if v < 0 else 0)

    @property
    def s_u(self) -> int:
        """Mode of the upper disc: +1/-1 slipping with that sign, 0 stuck."""
        return self.contacts[0].sign

    @property
    def s_l(self) -> int:
        """Mode of the lower disc: +1/-1 slipping with that sign, 0 stuck."""
        return self.contacts[1].sign

    @property
    def mode(self) -> Mode:
        # one object per mode: compared by identity in the step loop
        return _mode(self.contacts[0].sign, self.contacts[1].sign, self.fixed, self.held)

    def record(self, kind: str, detail=0.0) -> Event:
        """Add an entry to the run's events at the current time (used by perturbations)."""
        ev = Event(self.t, kind, detail)
        self.events.append(ev)
        return ev

    def _decide(self, c: Contact, y, u, current: int) -> int:
        """Mode of a contact whose speed is exactly 0: stick if the holding torque
        fits the stick interval, else slip towards the net torque."""
        return stick_or_slip(c.holding(y, u), c.law.lo, c.law.hi, current)

    def _switch(self, t: float, c: Contact, old: int, new: int) -> None:
        """Record contact c's change of mode from ``old`` to ``new`` at t."""
        self.events.append(Event(t, f"{SWITCHES[switch_kind(old, new)]}_{c.name}",
                                 float(new)))

    def _resolve(self, u, forced: tuple[Contact, int] | None = None):
        """Make every contact at rest consistent with its holding torque; ``forced``:
        (contact, sign) whose mode was just decided by an event."""
        y = self.y
        for c in self.contacts:
            if forced is not None and c is forced[0]:
                c.sign = forced[1]
                continue
            if c.holdable and self.held:
                c.sign = 0
                continue
            if y[c.speed] != 0.0:
                c.sign = self._sign(y[c.speed])
                continue
            old = c.sign
            new = self._decide(c, y, u, old)
            if new != old:
                self._switch(self.t, c, old, new)
            c.sign = new

    def _phase_function(self, voltage: Voltage):
        m = self.model
        s_u, s_l, fixed = self.s_u, self.s_l, self.fixed
        rhs = m.rhs
        counter = self

        if voltage.kind == "constant":
            u = voltage.constant

            def fun(t, y):
                counter.n_rhs += 1
                return rhs(y, u, s_u, s_l, fixed)
        else:
            value = voltage.value

            def fun(t, y):
                counter.n_rhs += 1
                return rhs(y, value(t), s_u, s_l, fixed)
        return fun

    # ------------------------------------------------------------------ events
    def _speed_zero(self, c: Contact) -> SpeedZero:
        """The SpeedZero event of contact c in its current slip direction (one object per
        contact and direction: the kernel's phases end at one every few steps)."""
        key = (c.name, c.sign)
        ev = self._event_objects.get(key)
        if ev is None:
            ev = self._event_objects[key] = SpeedZero(c, c.sign)
        return ev

    def _stick_limit(self, c: Contact, voltage: Voltage) -> StickLimit:
        """The StickLimit event of contact c under ``voltage`` (one object per contact for
        the voltage in use)."""
        key = (c.name, None)
        ev = self._event_objects.get(key)
        if ev is None or ev.voltage is not voltage:
            ev = self._event_objects[key] = StickLimit(c, voltage)
        return ev

    def _event_checks(self, voltage: Voltage) -> list[EventFunction]:
        """Events of the current mode: a slipping contact's speed reaching 0
        (SpeedZero), a stuck contact's holding torque leaving its stick interval
        (StickLimit; not for a contact held by a perturbation), then the user events."""
        checks: list[EventFunction] = []
        for c in self.contacts:
            if c.sign != 0:
                checks.append(self._speed_zero(c))
            elif not (c.holdable and self.held):
                checks.append(self._stick_limit(c, voltage))
        checks.extend(self.user_events)
        return checks

    def _find_event(self, t0, y0, f0, h, y1, f1, K, voltage: Voltage, checks, fun):
        """Earliest event inside the accepted step [t0, t0 + h] as (t, event, detail, Q),
        or None; Q: the step's interpolation coefficients if they were computed.

        Speed events: sign change of s*omega at the step ends, or a dip through
        0 between a falling and a rising end (turning point of the interpolant).
        Holding-torque events: the bound is tested at both ends and the middle;
        ``detail`` is +1 (upper bound) or -1 (lower bound). User events: a sign change
        of g at the step ends in the event's direction; ``detail`` +1 rising, -1 falling.
        The three kinds are tested inline rather than by a method per event class:
        this runs for every step of a phase with a stuck disc, and a call per event
        and step costs speed.
        """
        t1 = t0 + h
        best = None
        Q = None
        rows = None

        def dense():
            nonlocal rows
            Qd = self.method.dense(fun, t0, y0, h, K, y1)
            rows = Qd.tolist()
            return Qd

        def component(t, i):
            """Dense output of one state entry, Horner in pure Python."""
            x = (t - t0) / h
            acc = 0.0
            for c in reversed(rows[i]):
                acc = (acc + c) * x
            return y0[i] + acc

        def state(t):
            return [component(t, i) for i in range(len(y0))]

        for ev in checks:
            kind = ev.kind
            if kind == "speed":
                idx, s = ev.index, ev.sign
                g0, g1 = s * y0[idx], s * y1[idx]
                if g0 > 0 and g1 <= 0:
                    if Q is None:
                        Q = dense()
                    tr = self._root(lambda t, i=idx, s=s: s * component(t, i), t0, t1, g1 == 0)
                elif (g0 > 0 and g1 > 0 and s * f0[idx] < 0 and s * f1[idx] > 0
                      and min(g0, g1) < 2.0 * h * max(-s * f0[idx], s * f1[idx])):
                    # a turning point inside the step, close enough to zero to dip through
                    if Q is None:
                        Q = dense()
                    d = Q.shape[1]
                    dQ = Q[idx] * np.arange(1, d + 1)
                    expo = np.arange(d)

                    def slope(t, dQ=dQ, expo=expo):
                        return float(dQ @ (((t - t0) / h) ** expo))

                    try:
                        tm = brent_root(slope, t0, t1, xtol=self.event_tol)
                    except ValueError:
                        continue
                    if s * component(tm, idx) > 0:
                        continue
                    tr = self._root(lambda t, i=idx, s=s: s * component(t, i), t0, tm, False)
                else:
                    continue
                cand = (tr, ev, 0)
            elif kind == "stick":
                c, lo, hi = ev.contact, ev.lo, ev.hi
                # the start of this step is the end of the previous one in this phase
                T0 = self._hold_end.get(c) if self._hold_end_t == t0 else None
                if T0 is None:
                    T0 = c.holding(y0, voltage.value(t0))
                T1 = c.holding(y1, voltage.value(t1))
                self._hold_end[c] = T1
                ym = rk.hermite(y0, f0, y1, f1, h, 0.5)
                Tm = c.holding(ym, voltage.value(t0 + 0.5 * h))
                cand = None
                for bound, sign in ((hi, 1), (lo, -1)):
                    g = [sign * (bound - v) for v in (T0, Tm, T1)]
                    if g[1] < 0 and g[0] >= 0:
                        a, b = t0, t0 + 0.5 * h
                    elif g[2] < 0 and g[1] >= 0:
                        a, b = t0 + 0.5 * h, t1
                    else:
                        continue
                    if Q is None:
                        Q = dense()

                    def gT(t, bound=bound, sign=sign, c=c):
                        return sign * (bound - c.holding(state(t), voltage.value(t)))

                    tr = self._root(gT, a, b, False)
                    if cand is None or tr < cand[0]:
                        cand = (tr, ev, sign)
                if cand is None:
                    continue
            else:
                g0, g1 = ev(t0, y0), ev(t1, y1)
                if g0 > 0 >= g1 and ev.direction <= 0:
                    s = 1.0
                elif g0 < 0 <= g1 and ev.direction >= 0:
                    s = -1.0
                else:
                    continue
                if Q is None:
                    Q = dense()
                tr = self._root(lambda t, ev=ev, s=s: s * ev(t, state(t)), t0, t1, g1 == 0)
                cand = (tr, ev, -s)
            if best is None or cand[0] < best[0]:
                best = cand
        self._hold_end_t = t1
        if best is not None:
            best = best + (Q,)
        return best

    def _root(self, g, a, b, at_end: bool):
        """First time in (a, b] where g <= 0 (g(a) > 0), located to event_tol and
        returned on the far side of the crossing (g(t) <= 0 at the returned t)."""
        if at_end:
            return b
        ga = g(a)
        if ga <= 0:
            return a
        gb = g(b)
        if gb > 0:  # pragma: no cover - callers guarantee a sign change
            return b
        r = brent_root(g, a, b, xtol=self.event_tol, fa=ga, fb=gb)
        step = self.event_tol
        while g(r) > 0 and r < b:
            r = min(b, r + step)
            step *= 2.0
        return r

    # ------------------------------------------------------------------ phases
    def _store(self, t0, h, y0, K, fun, y1):
        if self.keep_dense:
            self.steps.add(t0, h, y0, K, len(self.segments) - 1, fun, y1)

    def _open_segment(self, voltage: Voltage):
        """Start a phase record, or continue the last one if nothing changed since."""
        last = self.segments[-1] if self.segments else None
        if (last is not None and last.t1 == self.t and last.mode is self.mode
                and last.voltage is voltage):
            return
        if not self.keep_dense and self.segments:
            # streaming (e.g. the ROS plant): no dense output refers to old phases
            del self.segments[:-1]
        self.segments.append(Segment(self.t, self.t, self.mode, voltage))
        self._fresh = True

    def _close_segment(self):
        if self.segments:
            s = self.segments[-1]
            self.segments[-1] = Segment(s.t0, self.t, s.mode, s.voltage)


    def _phase(self, t_end: float, voltage: Voltage):
        """Integrate in the current mode until t_end or the first event.
        Returns the event as (t, event function, detail) or None.

        The step loop is one function on purpose: it runs for every step of a run,
        and splitting it into calls per step costs speed.

        Streaming (``keep_dense=False``): the last step may reach past t_end; it is
        kept as a look-ahead, so the next call with the same voltage and mode only
        interpolates, or continues from its end, instead of cutting a step per tick.
        """
        self._open_segment(voltage)
        ahead, self._ahead = self._ahead, None
        if ahead is not None and (self._fresh or ahead.voltage is not voltage
                                  or ahead.mode is not self.mode):
            ahead = None
        if ahead is not None:
            if ahead.event is not None and ahead.event[0] <= t_end:
                self.t, self.y = ahead.event[0], ahead.state(ahead.event[0])
                self._close_segment()
                return ahead.event
            if ahead.t1 >= t_end:
                self.t, self.y = t_end, ahead.state(t_end)
                self._ahead = ahead
                self._close_segment()
                return None
            if ahead.analytic is not None:
                ahead = None              # a closed-form phase searched to its end: solve again
        if ahead is None and (self.model.closed_form_stick and voltage.kind == "constant"
                              and self.s_l == 0 and self.s_u != 0 and not self.held
                              and not self.user_events):
            try:
                return self._closed_form_stick(t_end, voltage)
            except ArithmeticError:
                pass                      # repeated eigenvalue: integrate numerically
        kern = self._kernel_for(voltage)
        if kern is not None:
            return self._phase_kernel(kern, t_end, voltage, ahead)
        if ahead is not None:             # continue from the end of the step taken ahead
            fun = ahead.fun or self._phase_function(voltage)
            t, y, f = ahead.t1, list(ahead.y1), list(ahead.f1)
            self._h, self._err_old = ahead.h_next, ahead.err_old
        else:
            fun = self._phase_function(voltage)
            t, y = self.t, self.y.tolist()
            f = list(fun(t, y))
        if voltage.kind == "constant" and not any(f) and not self.user_events:
            # at rest in this mode with a constant input: nothing changes until t_end
            # (the holding torques are constant too, so no event can occur)
            self._store(t, t_end - t, y, (f,) * self.method.n_k, fun, y)
            self.t = t_end
            self._close_segment()
            return None
        rtol, atol, max_step = self.rtol, self.atol_list, self.max_step
        method = self.method
        if self._fresh or not self._h:
            # a new phase: the dynamics may have changed abruptly (release, reversal)
            h0 = rk.initial_step(fun, t, y, f, rtol, atol, max_step, method.error_order)
            h = min(self._h, h0) if self._h else h0
            self._fresh = False
        else:
            h = self._h
        checks = self._event_checks(voltage)
        self._hold_end, self._hold_end_t = {}, None   # holding torques at the last step end
        speed = [(ev.index, ev.sign) for ev in checks if ev.kind == "speed"]
        always = any(ev.kind != "speed" for ev in checks)
        err_old = self._err_old
        step = method.step
        lookahead = not self.keep_dense
        step_limit = self.step_limit
        while True:
            remaining = t_end - t
            if remaining <= 0:
                break
            h, last = rk.clip_step(h, remaining, max_step, lookahead)
            if not last and not h >= 1e-14 * max(1.0, abs(t)):
                # a step that cannot move t (or no number: a state too large to step)
                raise self._underflow(t)
            y_new, f_new, err, K = step(fun, t, y, f, h, rtol, atol)
            if not err <= 1.0:
                self.n_rejected += 1
                h *= method.rejected_factor(err)
                if not h >= 1e-14 * max(1.0, abs(t)):
                    raise self._underflow(t)
                continue
            self.n_steps += 1
            if self.n_steps > step_limit:
                raise SimulationError(f"step budget exhausted at t = {t!r} s in mode "
                                      f"{self.mode}: step size {h:.3g} s")
            # cheap screen first: a speed event needs a sign change or a turning point
            look = always
            for idx, sg in speed:
                if sg * y_new[idx] <= 0 or (sg * f[idx] < 0 and sg * f_new[idx] > 0):
                    look = True
            ev = (self._find_event(t, y, f, h, y_new, f_new, K, voltage, checks, fun)
                  if look else None)
            if lookahead and t + h > t_end and (ev is None or ev[0] > t_end):
                # the step reaches past t_end: keep it, stop at t_end on its interpolant
                h_next = h * method.accepted_factor(err, err_old)
                self._ahead = _Ahead(t, h, y, K, y_new, f_new, fun, voltage, self.mode,
                                     None if ev is None else ev[:-1], h_next,
                                     max(err, 1e-4), method, ev[-1] if ev else None)
                self._h, self._err_old = h_next, max(err, 1e-4)
                self.t, self.y = t_end, self._ahead.state(t_end)
                self._close_segment()
                return None
            if ev is not None:
                t_ev, Q = ev[0], ev[-1]
                if t_ev > t:
                    self._store(t, h, y, K, fun, y_new)
                    if Q is None:
                        Q = method.dense(fun, t, y, h, K, y_new)
                    y_ev = rk.evaluate(y, Q, (t_ev - t) / h)
                else:
                    y_ev = np.array(y)
                self._h, self._err_old = h, err_old
                self.t, self.y = t_ev, np.array(y_ev, dtype=float)
                self._close_segment()
                return ev[:-1]
            self._store(t, h, y, K, fun, y_new)
            t = t_end if last else t + h
            y, f = y_new, f_new
            h *= method.accepted_factor(err, err_old)
            err_old = max(err, 1e-4)
        self._h, self._err_old = h, err_old
        self.t, self.y = t, np.array(y, dtype=float)
        self._close_segment()
        return None

    def _underflow(self, t: float) -> SimulationError:
        """The error of a step size that fell below 1e-14 t at t, in the phase that started
        at (self.t, self.y)."""
        return SimulationError(f"step size underflow at t = {t!r} s in mode {self.mode} "
                               f"(the phase from t = {self.t!r} s, state {self.y.tolist()})")

    def _endless(self) -> SimulationError:
        """The error of more than 50 events at one instant (the state after the last)."""
        return SimulationError(f"endless switching at t = {self.t!r} s "
                               f"(mode {self.mode}, state {self.y.tolist()})")

    # ------------------------------------------------------------------ compiled kernel
    @property
    def backend(self) -> str:
        """``kernel`` if the phases are integrated by the compiled kernel
        (:mod:`drill_sim.simulate.kernel`), else ``python (<why>)``; decided at the first
        phase (None before)."""
        if self._kernel is _UNSET:
            return None
        return "kernel" if self._kernel is not None else f"python ({self._kernel_note})"

    def compiled_field(self):
        """(kernel module, model id, P, law id, L): the compiled right-hand side this run's
        phases were integrated with (``kernel.rhs``), or None on the Python step loop."""
        if self._kernel is _UNSET or self._kernel is None:
            return None
        kern, kb = self._kernel, self._kb
        return kern, int(kb["ip"][kern.I_MID]), kb["P"], int(kb["ip"][kern.I_LID]), kb["L"]

    def _kernel_for(self, voltage: Voltage):
        """The kernel module if this phase can run on it, else None."""
        if self._kernel is _UNSET:
            self._setup_kernel()
        if self._kernel is None or voltage.kind == "function" or self.user_events:
            return None
        return self._kernel

    def _setup_kernel(self):
        from drill_sim.simulate import backend

        m, law = self.model, getattr(self.model, "lower", None)
        self._kernel, self._kernel_note = None, None
        if not self.use_kernel:
            self._kernel_note = "use_kernel is False"
            return
        if type(m).rhs not in (TorsionalModel.rhs, FullModel.rhs):
            self._kernel_note = f"model {type(m).__name__} has no compiled form"
            return
        if getattr(law, "kernel_id", None) is None:
            self._kernel_note = (f"lower friction law {law.name!r} has no compiled form "
                                 "(FrictionLaw.kernel_id)")
            return
        kern = backend.kernel()
        if kern is None:
            self._kernel_note = backend.reason()
            return
        self.steps.kernel = kern
        n = self.n
        d = 4 if self.method is rk.DP5 else 7
        # the arrays that depend only on the model and the settings, made once per model
        # (shooting and continuation make thousands of short-lived simulators)
        per_model = _KERNEL_SETUPS.setdefault(m, {})
        key = (self.method.name, self.rtol, self.max_step, self.event_tol, self.keep_dense,
               self.atol.tobytes())
        fixed_part = per_model.get(key)
        if fixed_part is None:
            ip, fp = np.zeros(kern.N_INT, np.int64), np.zeros(kern.N_FLOAT)
            ip[kern.I_METH] = kern.DP5 if self.method is rk.DP5 else kern.DOP853
            ip[kern.I_MID] = 0 if type(m).rhs is TorsionalModel.rhs else 1
            ip[kern.I_LID] = int(law.kernel_id)
            ip[kern.I_SPD:kern.I_SPD + 2] = [c.speed for c in self.contacts]
            ip[kern.I_LOOKAHEAD], ip[kern.I_STORE] = (not self.keep_dense), self.keep_dense
            fp[kern.F_RTOL], fp[kern.F_MAX_STEP] = self.rtol, self.max_step
            fp[kern.F_EVENT_TOL] = self.event_tol
            fp[kern.F_LO:kern.F_LO + 2] = [c.law.lo for c in self.contacts]
            fp[kern.F_HI:kern.F_HI + 2] = [c.law.hi for c in self.contacts]
            fixed_part = per_model[key] = {
                "ip": ip, "fp": fp, "P": m.equation_parameters,
                "L": np.ascontiguousarray(law.kernel_parameters(), float),
                "atol": np.ascontiguousarray(self.atol, float),
                "bth": np.empty((2, 0)), "by0": np.empty((0, n)), "bQ": np.empty((0, n, d)),
                "ns": 6 if self.method is rk.DP5 else 12,
            }
        self._kb = dict(fixed_part, ip=fixed_part["ip"].copy(), fp=fixed_part["fp"].copy(),
                        W=np.zeros((kern.N_WORK, n)), K=np.zeros((kern.N_STAGE_ROWS, n)),
                        Q=np.zeros((n, d)), volt=(None, None, None))
        self._kernel = kern

    def _voltage_arrays(self, voltage: Voltage):
        """(ts, us) of the piecewise-constant voltage as the kernel takes it."""
        key, ts, us = self._kb["volt"]
        if key is not voltage:
            if voltage.kind == "constant":
                ts, us = np.array([-math.inf]), np.array([float(voltage.constant)])
            else:
                ts = np.ascontiguousarray(voltage.schedule.t, float)
                us = np.ascontiguousarray(voltage.schedule.u, float)
            self._kb["volt"] = (voltage, ts, us)
        return ts, us

    def _phase_kernel(self, kern, t_end: float, voltage: Voltage, ahead):
        """_phase on the compiled kernel (same steps, events and step-size control)."""
        kb = self._kb
        ip, fp, W, K = kb["ip"], kb["fp"], kb["W"], kb["K"]
        upper, lower = self.contacts
        ip[kern.I_SU], ip[kern.I_SL], ip[kern.I_FIXED] = upper.sign, lower.sign, self.fixed
        ip[kern.I_SGN], ip[kern.I_SGN + 1] = upper.sign, lower.sign
        for i, c in enumerate(self.contacts):
            ip[kern.I_CHK + i] = (kern.SPEED if c.sign != 0 else
                                  (kern.NO_CHECK if c.holdable and self.held else kern.STICK))
        ts, us = self._voltage_arrays(voltage)
        if ahead is not None:
            W[kern.W_Y], W[kern.W_F] = ahead.y1, ahead.f1
            fp[kern.F_T], fp[kern.F_H_PREV], fp[kern.F_ERR_OLD] = (ahead.t1, ahead.h_next,
                                                                   ahead.err_old)
            ip[kern.I_HAVE_F], ip[kern.I_FRESH] = 1, 0
        else:
            W[kern.W_Y] = self.y
            fp[kern.F_T], fp[kern.F_H_PREV], fp[kern.F_ERR_OLD] = (self.t, self._h or 0.0,
                                                                   self._err_old)
            ip[kern.I_HAVE_F], ip[kern.I_FRESH] = 0, self._fresh
        fp[kern.F_T_END] = t_end
        ip[kern.I_CAN_REST] = voltage.kind == "constant"
        store = self.keep_dense
        seg = len(self.segments) - 1
        steps = self.steps
        P, L, atol, Q = kb["P"], kb["L"], kb["atol"], kb["Q"]
        bth, by0, bQ = kb["bth"], kb["by0"], kb["bQ"]      # (empty) when not storing
        while True:
            if store:     # the kernel writes its steps into the run's rows
                bth, by0, bQ, _, ip[kern.I_STORE_FROM] = steps.room(max(1, self.kernel_buffer))
            status = kern.run_phase(ip, fp, P, L, ts, us, atol, W, K, Q, bth, by0, bQ)
            out = ip.tolist()
            self.n_steps += out[kern.I_STEPS]
            self.n_rejected += out[kern.I_REJECTED]
            self.n_rhs += out[kern.I_RHS]
            if self.n_steps > self.step_limit:
                raise SimulationError(f"step budget exhausted at t = {float(fp[kern.F_T])!r} "
                                      f"s in mode {self.mode}")
            if store:
                steps.commit(out[kern.I_STORED], seg)
            if status != kern.FULL:
                break
            fp[kern.F_T], fp[kern.F_H_PREV] = fp[kern.F_T_OUT], fp[kern.F_H]
            fp[kern.F_ERR_OLD] = fp[kern.F_ERR_OLD_OUT]
            ip[kern.I_HAVE_F], ip[kern.I_FRESH], ip[kern.I_CAN_REST] = 1, 0, 0
        if status == kern.REST:
            # at rest in this mode with a constant input: nothing changes until t_end
            # (the holding torques are constant too, so no event can occur)
            if store:
                t = float(fp[kern.F_T])
                steps.add_row(t, t_end - t, W[kern.W_Y], seg)
            self.t = t_end
            self._close_segment()
            return None
        self._fresh = False
        fo = fp.tolist()
        t_k, h = fo[kern.F_T_OUT], fo[kern.F_H]
        if status == kern.UNDERFLOW:
            raise self._underflow(t_k)
        event = None
        ev_c, t_ev = out[kern.I_EV_C], fo[kern.F_T_EV]
        if ev_c >= 0 and t_ev != math.inf:
            c = self.contacts[ev_c]
            ev = (self._speed_zero(c) if out[kern.I_EV_KIND] == kern.SPEED else
                  self._stick_limit(c, voltage))
            event = (t_ev, ev, out[kern.I_EV_DETAIL])
        err_old = fo[kern.F_ERR_OLD_OUT]
        if status == kern.AHEAD:
            h_next = fo[kern.F_H_NEXT]
            self._ahead = _Ahead(t_k, h, W[kern.W_Y].copy(), None, W[kern.W_NEW].copy(),
                                 K[kb["ns"]].copy(), None, voltage, self.mode, event, h_next,
                                 err_old, self.method, Q.copy())
            self._h, self._err_old = h_next, err_old
            self.t, self.y = t_end, W[kern.W_OUT].copy()
            self._close_segment()
            return None
        self._h, self._err_old = h, err_old
        if status == kern.EVENT:
            self.t, self.y = t_ev, W[kern.W_OUT].copy()
            self._close_segment()
            return event
        self.t, self.y = t_k, W[kern.W_Y].copy()
        self._close_segment()
        return None

    def _events_on_kernel(self, voltage: Voltage) -> bool:
        """Whether advance() runs its events on the kernel too: phases on the kernel, the
        dense output kept, no hold, no step budget, and a class that keeps the phase and
        event handling of this one (a subclass replacing _phase, e.g. the reference
        simulator, is not bypassed)."""
        cls = type(self)
        return (self.compiled_events and self.keep_dense and not self.held
                and self.step_limit == math.inf and cls._phase is Simulator._phase
                and cls._handle is Simulator._handle and self._kernel_for(voltage) is not None)

    def _advance_kernel(self, t_end: float, voltage: Voltage) -> Event | None:
        """advance() with its phases and their events on the compiled kernel
        (kernel.run_events: the same phases, events and mode decisions as the loop of
        _phase and _handle); the kernel's reports become the run's events, segments and
        dense-output rows here."""
        kern, kb, m = self._kernel, self._kb, self.model
        ip, fp, W, K = kb["ip"], kb["fp"], kb["W"], kb["K"]
        out = kb.get("reports")
        if out is None:
            e = max(4, int(self.kernel_events))
            out = kb["reports"] = (np.empty((e, 2)), np.empty(e, np.int64), np.empty((e, 2)),
                                   np.empty((e, 2), np.int64), np.empty((e, 2), np.int64))
        ev_f, ev_i, seg_f, seg_i, cf_i = out
        # the kernel's event codes: 3 * contact + switch_kind
        kinds = [f"{kind}_{c.name}" for c in self.contacts for kind in SWITCHES]
        upper, lower = self.contacts
        ip[kern.I_SU], ip[kern.I_SL], ip[kern.I_FIXED] = upper.sign, lower.sign, self.fixed
        constant = voltage.kind == "constant"
        ip[kern.I_CLOSED] = self.model.closed_form_stick and constant
        ip[kern.I_CONSTANT] = constant
        ip[kern.I_STOP_MASK] = sum(1 << i for i, k in enumerate(kinds) if k in self.stop_events)
        ip[kern.I_SAME], ip[kern.I_RESUME], ip[kern.I_FRESH] = 0, 0, self._fresh
        W[kern.W_Y] = self.y
        fp[kern.F_T], fp[kern.F_H_PREV], fp[kern.F_ERR_OLD] = (self.t, self._h or 0.0,
                                                               self._err_old)
        fp[kern.F_T_END] = t_end
        ts, us = self._voltage_arrays(voltage)
        u = voltage.constant if constant else None
        P, L, atol, Q = kb["P"], kb["L"], kb["atol"], kb["Q"]
        steps, segments, fixed = self.steps, self.segments, self.fixed
        while True:
            t = float(fp[kern.F_T])
            last = segments[-1] if segments else None
            cont = bool(ip[kern.I_RESUME]) or (
                last is not None and last.t1 == t and last.voltage is voltage
                and last.mode is _mode(int(ip[kern.I_SU]), int(ip[kern.I_SL]), fixed, False))
            ip[kern.I_SEG_CONT], ip[kern.I_SEG_BASE] = cont, len(segments) - 1
            th, y0s, Qs, segs, ip[kern.I_STORE_FROM] = steps.room(max(1, self.kernel_buffer))
            status = kern.run_events(ip, fp, P, L, ts, us, atol, W, K, Q, th, y0s, Qs, segs,
                                     ev_f, ev_i, seg_f, seg_i, cf_i)
            o = ip.tolist()
            self.n_steps += o[kern.I_STEPS]
            self.n_rejected += o[kern.I_REJECTED]
            self.n_rhs += o[kern.I_RHS]
            first_event = len(self.events)
            self.events.extend(Event(te, kinds[code], detail) for (te, detail), code in zip(
                ev_f[:o[kern.I_N_EV]].tolist(), ev_i[:o[kern.I_N_EV]].tolist()))
            for j, ((t0, t1), (su, sl)) in enumerate(zip(seg_f[:o[kern.I_N_SEG]].tolist(),
                                                         seg_i[:o[kern.I_N_SEG]].tolist())):
                if j == 0 and cont:
                    segments[-1] = Segment(last.t0, t1, last.mode, voltage)
                else:
                    segments.append(Segment(t0, t1, _mode(su, sl, fixed, False), voltage))
            steps.commit_rows(o[kern.I_STORED], [
                (row, _LazyStickPhase(m, float(th[0, row]), y0s[row].tolist(), u, su))
                for row, su in cf_i[:o[kern.I_N_CF]].tolist()])
            if status not in (kern.FULL, kern.OUT_FULL):
                break
        upper.sign, lower.sign = o[kern.I_SU], o[kern.I_SL]
        self.t, self.y = float(fp[kern.F_T]), W[kern.W_Y].copy()
        self._h, self._err_old = float(fp[kern.F_H_PREV]), float(fp[kern.F_ERR_OLD])
        self._fresh = bool(o[kern.I_FRESH])
        if status == kern.UNDERFLOW:
            raise self._underflow(float(fp[kern.F_T_OUT]))
        if status == kern.ENDLESS:
            raise self._endless()
        if status == kern.STOPPED:
            self.stopped = self.events[first_event + o[kern.I_STOP_EV]]
            return self.stopped
        return None

    def _closed_form_stick(self, t_end: float, voltage: Voltage):
        """Lower-stick phase of the torsional model solved exactly (stick_phase.py)."""
        m = self.model
        span = t_end - self.t
        kern = self._kernel_for(voltage)
        if kern is not None:      # the same search, compiled
            # streaming: search past t_end and keep the solution for the next ticks
            search = span if self.keep_dense else max(span, STICK_LOOKAHEAD)
            y = self.y
            status, tau, which, detail, alpha, omega_u = kern.stick_phase_event(
                m.equation_parameters, float(voltage.constant), self.s_u, y[1], y[2], search,
                m.lower.lo, m.lower.hi, self.event_tol)
            if status < 0:
                raise ArithmeticError("repeated eigenvalue: no closed form used")
            event = None
            if status == 1:
                upper, lower = self.contacts
                event = (self.t + tau, self._speed_zero(upper) if which == 0 else
                         self._stick_limit(lower, voltage), detail)
            found = [] if event is None else [(tau, 0) + event[1:]]
            if self.keep_dense:
                # the solution itself is built only if the run is sampled there; the end
                # state is the kernel's
                y0 = y.tolist()
                return self._end_stick(
                    _LazyStickPhase(m, self.t, y0, voltage.constant, self.s_u), t_end, found,
                    [y0[0] - (alpha - y0[1]), alpha, omega_u, 0.0])
            ph = TorsionalStickPhase(m, self.t, y, voltage.constant, self.s_u)
            if event is None or tau > span:
                self._ahead = _Ahead.closed_form(ph, search, voltage, self.mode, event)
                self._fresh = False
                self.n_steps += 1
                self.t, self.y = t_end, np.array(ph.state(span))
                self._close_segment()
                return None
            return self._end_stick(ph, t_end, found)
        ph = TorsionalStickPhase(m, self.t, self.y, voltage.constant, self.s_u)
        k, lo, hi = m.params.k_theta, m.lower.lo, m.lower.hi
        (l1, l2), (a1, a2) = ph.lam, ph.amp
        s_u, tol = self.s_u, self.event_tol
        upper, lower = self.contacts
        split_alpha = ph.extremum(a1, a2)
        # (tau, rank, event, detail); the rank breaks ties: lower-bound release, upper-bound
        # release, then the upper disc stopping
        found = []
        tau = ph.first_crossing(lambda x: s_u * ph.omega_u(x), span,
                                ph.extremum(-l1 * a1, -l2 * a2), tol)
        if tau is not None:
            found.append((tau, 2, self._speed_zero(upper), 0))
        for g, sign in ((lambda x: hi + k * ph.alpha(x), 1), (lambda x: -k * ph.alpha(x) - lo, -1)):
            tau = ph.first_crossing(g, span, split_alpha, tol)
            if tau is not None:
                found.append((tau, (1 + sign) // 2, self._stick_limit(lower, voltage), sign))
        return self._end_stick(ph, t_end, found)

    def _end_stick(self, ph, t_end: float, found, y_end=None):
        """End a closed-form stick phase at its first event (found: (tau, rank, event,
        detail) candidates) or at t_end; ``y_end``: the state there if known (else
        ``ph.state``)."""
        self.n_steps += 1
        t0, y0 = self.t, self.y.tolist()
        tau, ev, detail = t_end - t0, None, 0
        if found:
            tau, _, ev, detail = min(found, key=lambda f: f[:2])
        if self.keep_dense:
            self.steps.add_row(t0, tau, y0, len(self.segments) - 1, ph)
        self.t = t0 + tau if found else t_end
        self.y = np.array(ph.state(tau) if y_end is None else y_end)
        self._close_segment()
        return (self.t, ev, detail) if found else None

    def _handle(self, hit, voltage: Voltage) -> Event | None:
        """Act on an event found by _phase; returns its record if it ends the run."""
        t_ev, ev, detail = hit
        self._ahead = None
        if ev.kind == "user":
            rec = self.record(ev.name, detail)
            return rec if ev.terminal else None
        self._fresh = True
        c = ev.contact
        u = voltage.value(t_ev)
        self.y[c.speed] = 0.0                     # the speed reached 0: exactly
        # a slipping contact's speed reached 0: stick or slip on; a stuck one's holding
        # torque left its interval: slip that way
        new = self._decide(c, self.y, u, 0) if ev.kind == "speed" else detail
        self._switch(t_ev, c, c.sign, new)
        self._resolve(u, forced=(c, new))
        return None

    def advance(self, t_end: float, voltage: Voltage) -> Event | None:
        """Integrate from the current time to ``t_end`` under ``voltage``.

        Stops early at the first event whose kind is in ``stop_events``, or at a
        terminal user event (the state is then the state right after that event), and
        returns its record; else returns None."""
        if not t_end >= self.t:
            raise InputError(f"cannot advance to t = {t_end!r} s from t = {self.t!r} s")
        self.stopped = None
        self._resolve(voltage.value(self.t))
        if self._events_on_kernel(voltage):
            return self._advance_kernel(t_end, voltage)
        same_instant = 0
        while self.t < t_end:
            t_before = self.t
            try:
                hit = self._phase(t_end, voltage)
            except OverflowError as exc:       # Python's float arithmetic on a huge state
                raise SimulationError(f"arithmetic overflow at t = {self.t!r} s in mode "
                                      f"{self.mode} (state {self.y.tolist()}): {exc}") from exc
            if hit is None:
                break
            n_events = len(self.events)
            stop = self._handle(hit, voltage)
            if stop is None and self.stop_events:
                stop = next((e for e in self.events[n_events:] if e.kind in self.stop_events),
                            None)
            if stop is not None:
                self.stopped = stop
                return stop
            same_instant = same_instant + 1 if self.t - t_before <= 1e-9 else 0
            if same_instant > 50:
                raise self._endless()

    def advance_ticks(self, times: np.ndarray, voltage: Voltage,
                      steps_per_tick: float = math.inf) -> tuple[np.ndarray, list]:
        """``advance(t, voltage)`` for each t of the increasing ``times`` (a streaming
        caller's ticks): the state after each, (len(times), n), and the modes as runs
        [(index of the first tick, Mode), ...].

        Same results as the loop of advance calls; the ticks that fall inside a step
        already taken past them (``keep_dense=False``) are interpolated together, which
        is most ticks of a 1 kHz plant. ``steps_per_tick``: the step budget of each tick
        (:attr:`step_limit` from the steps taken so far). An exception raised on the way
        carries what was done before it: ``ticks_done`` (the ticks completed) and
        ``partial`` (their states and runs)."""
        times = np.asarray(times, dtype=float)
        Y = np.empty((times.size, self.n))
        runs: list = []
        i = 0
        try:
            while i < times.size:
                j = self._ahead_ticks(times, i, voltage, Y) if not (
                    self.stop_events or self.user_events) else i
                if j == i:
                    self.step_limit = self.n_steps + steps_per_tick
                    self.advance(float(times[i]), voltage)
                    Y[i] = self.y
                    j = i + 1
                mode = self.mode
                if not runs or runs[-1][1] != mode:
                    runs.append((i, mode))
                i = j
        except Exception as exc:
            exc.ticks_done, exc.partial = i, (Y[:i], runs)
            raise
        return Y, runs

    def _ahead_ticks(self, times, i: int, voltage: Voltage, Y) -> int:
        """Serve ticks i, i+1, ... from the step taken ahead while advance() would do just
        that (same mode, no event before the tick, _resolve changing nothing in between);
        returns the index of the first tick not served."""
        ahead = self._ahead
        if ahead is None or self._fresh or ahead.voltage is not voltage:
            return i
        if not times[i] >= self.t:
            raise InputError(f"cannot advance to t = {float(times[i])!r} s from "
                             f"t = {self.t!r} s")
        self._resolve(voltage.value(self.t))
        last = self.segments[-1] if self.segments else None
        if (ahead.mode is not self.mode or last is None or last.t1 != self.t
                or last.mode is not ahead.mode or last.voltage is not voltage):
            return i
        limit = ahead.t1 if ahead.event is None else min(ahead.t1, np.nextafter(
            ahead.event[0], -math.inf))
        j = i + int(np.searchsorted(times[i:], limit, side="right"))
        if j == i:
            return i
        if ahead.analytic is not None:
            block = ahead.analytic.states(times[i:j])
        else:
            if ahead._Q is None:
                ahead.state(ahead.t1)
            x = (times[i:j] - ahead.t0) / ahead.h
            Q = ahead._Q
            block = (np.asarray(ahead.y0, float)
                     + (x[:, None] ** np.arange(1, Q.shape[1] + 1)) @ Q.T)
        # the state of each tick but the last is what the next tick's _resolve sees: stop
        # where it would change a mode (a speed at 0 or of the other sign, a holding torque
        # outside its stick interval)
        ok = np.ones(j - i, bool)
        u = voltage.value(self.t) if voltage.kind == "constant" else voltage.values(times[i:j])
        for c in self.contacts:
            if c.holdable and self.held:
                continue
            w = block[:, c.speed]
            if c.sign != 0:
                ok &= np.sign(w) == c.sign
            else:
                if c is self.contacts[0]:
                    T = self.model.upper_holding_torque(block[:, self.model.ALPHA], u)
                else:
                    T = self.model.lower_holding_torque(list(block.T), u, self.contacts[0].sign,
                                                        self.fixed, xp=np)
                ok &= (w == 0.0) & (c.law.lo <= T) & (T <= c.law.hi)
        bad = np.flatnonzero(~ok[:-1])
        if bad.size:
            j = i + int(bad[0]) + 1
        Y[i:j] = block[:j - i]
        self.stopped = None
        self.t, self.y = float(times[j - 1]), block[j - i - 1].copy()
        self._close_segment()
        return j

    def apply(self, perturbation: Perturbation, voltage: Voltage) -> None:
        """Apply a perturbation at the current time: it changes the state
        (``perturbation.perturb(self)``), then the step control restarts and the
        contacts re-decide stick or slip."""
        check_perturbation(perturbation, -math.inf, self.model.has_lateral)
        u = voltage.value(self.t)
        perturbation.perturb(self)
        self._h = None
        self._fresh = True
        self._resolve(u)

    def voltage_step(self, voltage: Voltage) -> None:
        """The voltage jumps at the current time: restart the step control and let
        stuck discs release if their holding torque left the interval."""
        self.record("voltage_step", voltage.value(self.t))
        self._fresh = True
        self._resolve(voltage.value(self.t))

    def release_hold(self, voltage: Voltage) -> None:
        self._fresh = True
        self.held = False
        self.record("hold_end")
        self._resolve(voltage.value(self.t))

    # ------------------------------------------------------------------ output
    def sample(self, t) -> tuple[np.ndarray, np.ndarray]:
        """States at times ``t`` (array, within the integrated span) and the
        index of the segment (phase) each sample belongs to."""
        t = np.ascontiguousarray(np.atleast_1d(np.asarray(t, dtype=float)))
        if not self.steps.records:
            raise InputError("nothing has been integrated yet")
        start, end = self.steps.span()
        if t.size and (t.min() < start - 1e-12 or t.max() > end + 1e-9):
            raise InputError(f"sample times must lie in [{start!r}, {end!r}] s")
        t0s = self.steps.starts()
        k = np.clip(np.searchsorted(t0s, t, side="right") - 1, 0, t0s.size - 1)
        return self.steps.evaluate(k, t)


# ---------------------------------------------------------------------- results
@dataclass
class SimulationResult:
    """A finished run: dense output, phases and events.

    ``sample(t)`` gives a :class:`Trajectory` at any times inside the run.
    """

    model: RigModel
    simulator: Simulator
    t0: float
    t1: float
    saturation: object = None

    @property
    def events(self) -> list[Event]:
        return self.simulator.events

    @property
    def segments(self) -> list[Segment]:
        return self.simulator.segments

    def event_times(self, kind: str) -> np.ndarray:
        return np.array([e.t for e in self.events if e.kind == kind])

    def sample(self, t) -> Trajectory:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        Y, seg = self.simulator.sample(t)
        return Trajectory.build(self.model, t, Y, seg, self.simulator.segments)

    def sample_rate(self, rate_hz: float) -> Trajectory:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise InputError(f"sample rate {rate_hz!r} Hz must be a positive number")
        n = int(math.floor((self.t1 - self.t0) * rate_hz + 1e-9)) + 1
        return self.sample(self.t0 + np.arange(n) / rate_hz)


@dataclass
class Trajectory:
    """Sampled run, SI units. Angles rad, speeds rad/s, lateral m, torques N m."""

    t: np.ndarray
    states: np.ndarray          # (N, n) in model.state_names order
    state_names: tuple
    u: np.ndarray               # V, after saturation
    T_fu: np.ndarray            # upper friction torque
    T_fl: np.ndarray            # lower friction torque (holding torque in stick)
    T_flb: np.ndarray           # brake part of T_fl (3.19)
    stick_upper: np.ndarray     # bool
    stick_lower: np.ndarray     # bool
    lateral_fixed: np.ndarray   # bool

    def __getitem__(self, name: str) -> np.ndarray:
        return self.states[:, self.state_names.index(name)]

    @property
    def theta_l(self) -> np.ndarray:
        return self["theta_u"] + self["alpha"]

    @staticmethod
    def build(model: RigModel, t, Y, seg_idx, segments) -> Trajectory:
        N = t.size
        if N == 1:
            return Trajectory._build_one(model, t, Y, segments[int(seg_idx[0])])
        u = np.empty(N)
        T_fu = np.empty(N)
        T_fl = np.empty(N)
        stick_u = np.zeros(N, bool)
        stick_l = np.zeros(N, bool)
        fixed = np.zeros(N, bool)
        # one pass per (mode, voltage) rather than per segment: a long run has hundreds of
        # segments but a handful of modes
        present = np.unique(seg_idx)
        groups: dict = {}
        group_of = np.zeros(int(present.max()) + 1 if present.size else 1, int)
        for k in present.tolist():
            seg = segments[k]
            group_of[k] = groups.setdefault((seg.mode, id(seg.voltage)),
                                            (len(groups), seg.mode, seg.voltage))[0]
        g = group_of[seg_idx]
        for gi, mode, voltage in groups.values():
            sel = np.flatnonzero(g == gi)
            uk = voltage.values(t[sel])
            Ys = Y[sel]
            cols = [Ys[:, j] for j in range(Y.shape[1])]
            acc = model.accelerations(cols, uk, mode.s_u, mode.s_l, mode.fixed, xp=np)
            u[sel] = uk
            T_fu[sel] = acc.T_fu
            T_fl[sel] = acc.T_fl
            stick_u[sel] = mode.s_u == 0
            stick_l[sel] = mode.s_l == 0
            fixed[sel] = mode.fixed
        w_l = Y[:, model.OMEGA_L]
        T_flb = brake_torque(T_fl, np.where(stick_l, 0.0, w_l), model.lower, model.bearing)
        return Trajectory(t, Y, model.state_names, u, T_fu, T_fl, T_flb, stick_u, stick_l,
                          fixed)

    @staticmethod
    def _build_one(model: RigModel, t, Y, seg: Segment) -> Trajectory:
        """build() for one sample, in scalar arithmetic (a streaming plant's tick: the
        array passes cost some ten times more for one row)."""
        mode, row = seg.mode, Y[0].tolist()
        u = seg.voltage.value(float(t[0]))
        acc = model.accelerations(row, u, mode.s_u, mode.s_l, mode.fixed)
        w_l = 0.0 if mode.s_l == 0 else row[model.OMEGA_L]
        T_flb = brake_torque(float(acc.T_fl), w_l, model.lower, model.bearing)
        return Trajectory(t, Y, model.state_names, np.array([u]), np.array([float(acc.T_fu)]),
                          np.array([float(acc.T_fl)]), np.array([T_flb]),
                          np.array([mode.s_u == 0]), np.array([mode.s_l == 0]),
                          np.array([bool(mode.fixed)]))


class PythonLoopSimulator(Simulator):
    """The Python step loop only, never the compiled kernel: the same steps and events
    (tests check both); quicker than loading the kernel for one short run in a fresh
    process (:func:`drill_sim.simulate.backend.python_is_quicker`)."""

    use_kernel = False


def _voltage_step(sim: Simulator, voltage: Voltage) -> None:
    sim.voltage_step(voltage)


def timeline(voltage: Voltage, perturbations, t0: float, t_end: float) -> list[ScheduledEvent]:
    """The scheduled events of a run in firing order: voltage schedule steps,
    perturbations and the ends of lasting ones, by time, then in that order."""
    events = [ScheduledEvent(b, 0, _voltage_step, "voltage_step")
              for b in voltage.breakpoints(t0, t_end)]
    for p in perturbations:
        events.append(ScheduledEvent(p.t, 1, lambda sim, v, p=p: sim.apply(p, v),
                                     type(p).__name__))
        end = p.end_time()
        if end is not None:
            events.append(ScheduledEvent(end, 2, lambda sim, v, p=p: p.finish(sim, v),
                                         f"{type(p).__name__}_end"))
    events.sort(key=lambda e: (e.t, e.order))
    return events


def simulate(model: RigModel, duration: float, voltage=0.0, y0=None, perturbations=(),
             rtol: float = DEFAULT_RTOL, atol=None, max_step: float = 1.0,
             lateral_fixed: bool | None = None, t0: float = 0.0,
             simulator_class=None, method: str | None = None, events=()) -> SimulationResult:
    """Simulate the rig for ``duration`` seconds.

    ``voltage``: a number (V), a :class:`~drill_sim.model.inputs.VoltageSchedule` or a
    function of t; saturated at ``params.voltage_limit`` (see
    ``result.saturation``). ``perturbations``: :class:`~drill_sim.model.inputs.Hold`,
    ``Kick``, ``ReleaseLateral``, ``FixLateral`` (any
    :class:`~drill_sim.model.inputs.Perturbation`). ``y0`` defaults to rest.
    ``method``: the Runge-Kutta pair (default :func:`default_method`). ``events``: user
    events g(t, y) (:mod:`drill_sim.simulate.events`); a terminal one ends the run
    there (``result.t1``).
    """
    duration = float(duration)
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"duration {duration!r} s must be a positive number")
    volt = Voltage.make(voltage, model.params.voltage_limit)
    if volt.kind == "schedule":
        volt.schedule.check_covers(t0)
    t_end = t0 + duration
    for p in perturbations:
        check_perturbation(p, t0, model.has_lateral)
    kwargs = {"method": method} if method else {}
    if events:
        kwargs["events"] = events
    sim = (simulator_class or Simulator)(model, y0=y0, t0=t0, rtol=rtol, atol=atol,
                                         max_step=max_step, lateral_fixed=lateral_fixed,
                                         **kwargs)
    for ev in timeline(volt, perturbations, t0, t_end):
        if ev.t > t_end:
            break
        if sim.advance(ev.t, volt) is not None:
            return SimulationResult(model, sim, t0, sim.t, volt.saturation)
        ev.fire(sim, volt)
    sim.advance(t_end, volt)
    return SimulationResult(model, sim, t0, t_end if sim.stopped is None else sim.t,
                            volt.saturation)
