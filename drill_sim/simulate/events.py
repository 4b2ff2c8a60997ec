"""Event functions of the simulator, shaped like ``scipy.integrate.solve_ivp`` events.

An event is a function g(t, y) whose zero the simulator locates on the dense
output of the step in which g changes sign, to ``event_tol`` seconds; it has a
``terminal`` flag (the run ends there) and a ``direction`` (+1: only rising
crossings count, -1: only falling, 0: both). ``y`` is the state as a sequence
of floats in ``model.state_names`` order.

The simulator's own switching surfaces are events of the same type, built for
each phase of constant mode (docs/simulation.md):

* :class:`SpeedZero`: a slipping disc's speed reaches 0 (stick or reversal);
* :class:`StickLimit`: a stuck disc's holding torque leaves the stick interval
  of its friction law (slip onset);
* :class:`ScheduledEvent`: an event whose time is known in advance (a voltage
  schedule step, a perturbation, the end of a hold); the simulator advances to
  it exactly instead of searching for it.

A user event is any :class:`EventFunction`, or a plain function with optional
``terminal``, ``direction`` and ``name`` attributes as for ``solve_ivp``
(:func:`as_event`). Its crossings appear in the run's events under its name with
``detail`` +1 (rising) or -1 (falling).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from drill_sim.model.inputs import InputError

#: the kinds of a contact's mode switch (an event's ``kind`` is ``<switch>_<contact>``, e.g.
#: ``stick_lower``), indexed as :func:`switch_kind` returns them
SWITCHES = ("stick", "slip", "reverse")


def stick_or_slip(T: float, lo: float, hi: float, current: int) -> int:
    """The mode of a contact whose speed is exactly 0, from its holding torque T and
    the stick interval [lo, hi] of its friction law: 0 stick if T fits, else slip (+1/-1)
    towards the net torque; a contact just released (``current`` +1/-1) with T at its
    bound (to 1e-12 relative) keeps going. Plain arithmetic: the compiled kernel
    compiles this same function."""
    tol = 1e-12 * max(1.0, abs(hi), abs(lo))
    if current > 0 and T >= hi - tol:
        return 1
    if current < 0 and T <= lo + tol:
        return -1
    if lo <= T <= hi:
        return 0
    return 1 if T > hi else -1


def switch_kind(old: int, new: int) -> int:
    """Index in :data:`SWITCHES` of a contact's change of mode from ``old`` to ``new``
    (0 stuck, +1/-1 slipping): it sticks, starts slipping, or slips on (the other way,
    or the same way after its speed reached 0)."""
    return 0 if new == 0 else (1 if old == 0 else 2)


class EventFunction:
    """g(t, y) = 0 marks the event; subclass and define ``__call__``."""

    name = "event"
    terminal = False
    direction = 0.0
    #: how the simulator locates and handles it: "user", "speed", "stick" or "scheduled"
    kind = "user"

    def __call__(self, t: float, y) -> float:
        raise NotImplementedError  # pragma: no cover


class FunctionEvent(EventFunction):
    """A plain function g(t, y) as an event; unset options come from g's attributes."""

    def __init__(self, g: Callable, name: str | None = None, terminal: bool | None = None,
                 direction: float | None = None):
        if not callable(g):
            raise InputError(f"event {g!r} is not a function g(t, y)")
        self.g = g
        self.name = str(name if name is not None
                        else getattr(g, "name", getattr(g, "__name__", "event")))
        self.terminal = bool(getattr(g, "terminal", False) if terminal is None else terminal)
        self.direction = float(getattr(g, "direction", 0.0) if direction is None else direction)
        if not math.isfinite(self.direction):
            raise InputError(f"event {self.name!r}: direction {self.direction!r} is not a number")

    def __call__(self, t, y):
        return self.g(t, y)


def as_event(g) -> EventFunction:
    """``g`` itself if it is an :class:`EventFunction`, else ``FunctionEvent(g)``."""
    return g if isinstance(g, EventFunction) else FunctionEvent(g)


class SpeedZero(EventFunction):
    """The speed of a slipping contact reaches 0: g = s * omega, s its slip sign."""

    kind = "speed"
    terminal = True
    direction = -1.0

    def __init__(self, contact, sign: int):
        self.contact, self.sign, self.index = contact, sign, contact.speed
        self.name = f"speed_zero_{contact.name}"

    def __call__(self, t, y):
        return self.sign * y[self.index]


class StickLimit(EventFunction):
    """The holding torque T of a stuck contact leaves its stick interval [lo, hi]:
    g = min(hi - T, T - lo) falls through 0 at either bound."""

    kind = "stick"
    terminal = True
    direction = -1.0

    def __init__(self, contact, voltage):
        self.contact, self.voltage = contact, voltage
        self.lo, self.hi = contact.law.lo, contact.law.hi
        self.name = f"stick_limit_{contact.name}"

    def __call__(self, t, y):
        T = self.contact.holding(y, self.voltage.value(t))
        return min(self.hi - T, T - self.lo)


class ScheduledEvent(EventFunction):
    """An event at the known time ``t``: g = t' - t. ``action(sim, voltage)`` runs there;
    ``order`` ranks events at the same time (voltage steps 0, perturbations 1, hold ends 2)."""

    kind = "scheduled"
    direction = 1.0

    def __init__(self, t: float, order: int, action: Callable, name: str = "scheduled"):
        self.t, self.order, self.action, self.name = float(t), order, action, name

    def __call__(self, t, y):
        return t - self.t

    def fire(self, sim, voltage) -> None:
        self.action(sim, voltage)
