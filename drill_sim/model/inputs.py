"""Inputs of a simulation: the motor voltage and the experiments' perturbations.

Voltage: a constant, a piecewise-constant schedule (CSV ``t,u``) or a function
of time. The amplifier limits the voltage to [-voltage_limit, voltage_limit]
(section 3.1); :func:`saturate` clips as it does and reports that it did.

Perturbations (sections 4.3.1, 5.3.1): hold the lower disc still for a while
(figure 4.18), kick its speed, release or fix the x/y constraints (5.22).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


class InputError(ValueError):
    """An unusable voltage or perturbation; the message names the bad value."""


def check_voltage(u: float, what: str = "voltage") -> float:
    u = float(u)
    if not math.isfinite(u):
        raise InputError(f"{what} {u!r} V is not a finite number")
    return u


@dataclass(frozen=True)
class Saturation:
    """What the amplifier clipped: how many values and the first one, V."""

    count: int = 0
    first_value: float = float("nan")
    first_time: float = float("nan")

    def message(self, limit: float) -> str:
        return (f"voltage saturated at +-{limit:g} V as the amplifier does: {self.count} "
                f"value(s) beyond the limit, first {self.first_value:g} V at t = "
                f"{self.first_time:g} s")


@dataclass(frozen=True)
class VoltageSchedule:
    """Piecewise-constant voltage: u = u[i] for t[i] <= t < t[i+1]; the last value holds."""

    t: np.ndarray
    u: np.ndarray

    def __post_init__(self):
        t = np.asarray(self.t, dtype=float)
        u = np.asarray(self.u, dtype=float)
        if t.ndim != 1 or t.shape != u.shape or t.size == 0:
            raise InputError("voltage schedule needs equal-length, non-empty t and u columns")
        bad = np.flatnonzero(~np.isfinite(t) | ~np.isfinite(u))
        if bad.size:
            i = int(bad[0])
            raise InputError(f"voltage schedule row {i + 1}: t = {float(t[i])!r}, "
                             f"u = {float(u[i])!r} is not a finite number")
        back = np.flatnonzero(np.diff(t) <= 0)
        if back.size:
            i = int(back[0]) + 1
            raise InputError(f"voltage schedule time is not increasing at row {i + 1}: "
                             f"t = {float(t[i])!r} after {float(t[i - 1])!r}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "u", u)

    def __call__(self, t):
        idx = np.searchsorted(self.t, t, side="right") - 1
        return self.u[np.clip(idx, 0, self.u.size - 1)]

    def breakpoints(self, t0: float, t1: float) -> np.ndarray:
        return self.t[(self.t > t0) & (self.t < t1)]

    def saturated(self, limit: float) -> tuple[VoltageSchedule, Saturation]:
        over = np.abs(self.u) > limit
        if not over.any():
            return self, Saturation()
        i = int(np.flatnonzero(over)[0])
        info = Saturation(int(over.sum()), float(self.u[i]), float(self.t[i]))
        return VoltageSchedule(self.t, np.clip(self.u, -limit, limit)), info

    def check_covers(self, t0: float) -> None:
        if self.t[0] > t0:
            raise InputError(f"voltage schedule starts at t = {float(self.t[0])!r} s, after the "
                             f"start t = {t0!r} s: the voltage before it is undefined (a gap)")


def read_schedule(path: str | Path) -> VoltageSchedule:
    """Read a ``t,u`` CSV (header row required; s and V).

    Missing cells, extra columns, non-numbers and non-increasing time are
    errors naming the row.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:  # a spreadsheet's BOM
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise InputError(f"schedule {str(path)!r}: cannot read ({exc.strerror})") from None
    if not rows:
        raise InputError(f"schedule {str(path)!r} is empty")
    header = [h.strip() for h in rows[0]]
    if header != ["t", "u"]:
        raise InputError(f"schedule {str(path)!r}: header must be 't,u', got {','.join(header)!r}")
    ts, us = [], []
    prev_line = 0
    for n, row in enumerate(rows[1:], start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != 2 or not row[0].strip() or not row[1].strip():
            raise InputError(f"schedule {str(path)!r} line {n}: expected 't,u', got {row!r}")
        try:
            t, u = float(row[0]), float(row[1])
        except ValueError:
            raise InputError(f"schedule {str(path)!r} line {n}: not a number in {row!r}") from None
        if not (math.isfinite(t) and math.isfinite(u)):
            raise InputError(f"schedule {str(path)!r} line {n}: {row!r} is not a finite number")
        if ts and t <= ts[-1]:
            raise InputError(f"schedule {str(path)!r} line {n}: time t = {t!r} s is not after "
                             f"t = {ts[-1]!r} s on line {prev_line} (time must increase)")
        ts.append(t)
        us.append(u)
        prev_line = n
    if not ts:
        raise InputError(f"schedule {str(path)!r} has no data rows")
    try:
        return VoltageSchedule(np.array(ts), np.array(us))
    except InputError as exc:
        raise InputError(f"schedule {str(path)!r}: {exc}") from None


def write_schedule(path: str | Path, t, u) -> None:
    with Path(path).open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["t", "u"])
        for a, b in zip(t, u, strict=True):
            w.writerow([repr(float(a)), repr(float(b))])


@dataclass(frozen=True)
class Voltage:
    """The voltage of one run, already saturated: constant, schedule or function.

    ``value(t)`` is the voltage at scalar t; ``breakpoints`` are the times
    where a schedule jumps (the simulator restarts there).
    """

    kind: str
    constant: float = 0.0
    schedule: VoltageSchedule | None = None
    function: Callable[[float], float] | None = None
    limit: float = 5.0
    saturation: Saturation = field(default_factory=Saturation)

    @staticmethod
    def make(voltage, limit: float) -> Voltage:
        if isinstance(voltage, Voltage):
            return voltage
        if isinstance(voltage, VoltageSchedule):
            sched, info = voltage.saturated(limit)
            return Voltage("schedule", schedule=sched, limit=limit, saturation=info)
        if callable(voltage):
            return Voltage("function", function=voltage, limit=limit)
        u = check_voltage(voltage)
        info = Saturation(1, u, 0.0) if abs(u) > limit else Saturation()
        return Voltage("constant", constant=max(-limit, min(limit, u)), limit=limit,
                       saturation=info)

    def value(self, t: float) -> float:
        if self.kind == "constant":
            return self.constant
        if self.kind == "schedule":
            return float(self.schedule(t))
        u = check_voltage(self.function(t), f"voltage function at t = {t!r} s returned")
        return max(-self.limit, min(self.limit, u))

    def values(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        if self.kind == "constant":
            return np.full(t.shape, self.constant)
        if self.kind == "schedule":
            return self.schedule(t)
        return np.array([self.value(x) for x in t.ravel()]).reshape(t.shape)

    def breakpoints(self, t0: float, t1: float) -> np.ndarray:
        if self.kind == "schedule":
            return self.schedule.breakpoints(t0, t1)
        return np.empty(0)


# ---------------------------------------------------------------- perturbations
class Perturbation:
    """An experiment's perturbation: at its time ``t`` it changes the simulator's state.

    The simulator (``Simulator.apply``) calls :meth:`perturb` at ``t`` and then lets
    the discs re-decide stick or slip; a perturbation that lasts gives its
    :meth:`end_time`, where :meth:`finish` runs. ``perturb`` works through the
    simulator's public state: ``sim.model``, ``sim.y`` (the state, settable),
    ``sim.fixed`` (x/y constraints locked), ``sim.held`` (lower disc held still),
    ``sim.record(kind, detail)`` (an entry in the run's events). A new
    perturbation is one subclass (a frozen dataclass with a ``t`` field).
    """

    t: float
    #: needs the full model (acts on the lateral constraints)
    needs_lateral = False

    def check(self) -> None:
        """Raise InputError naming a bad value of the perturbation's own fields."""

    def perturb(self, sim) -> None:
        raise NotImplementedError  # pragma: no cover

    def end_time(self) -> float | None:
        """Time at which :meth:`finish` runs, or None for an instantaneous perturbation."""
        return None

    def finish(self, sim, voltage) -> None:
        """End of a lasting perturbation (at :meth:`end_time`)."""


@dataclass(frozen=True)
class Hold(Perturbation):
    """Hold the lower disc still from ``t`` for ``duration`` seconds (figure 4.18c)."""

    t: float
    duration: float

    def check(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise InputError(f"hold duration {self.duration!r} s must be a positive number")

    def perturb(self, sim) -> None:
        sim.y = sim.model.velocity_jump_lower(sim.y, 0.0, sim.fixed)
        sim.held = True
        sim.record("hold_start", self.duration)

    def end_time(self) -> float:
        return self.t + self.duration

    def finish(self, sim, voltage) -> None:
        sim.release_hold(voltage)


@dataclass(frozen=True)
class Kick(Perturbation):
    """Change the lower-disc speed by ``delta_omega`` rad/s at ``t`` (a push)."""

    t: float
    delta_omega: float

    def check(self) -> None:
        if not math.isfinite(self.delta_omega):
            raise InputError(f"kick {self.delta_omega!r} rad/s is not a finite number")

    def perturb(self, sim) -> None:
        m = sim.model
        sim.y = m.velocity_jump_lower(sim.y, sim.y[m.OMEGA_L] + self.delta_omega, sim.fixed)
        sim.record("kick", self.delta_omega)


@dataclass(frozen=True)
class ReleaseLateral(Perturbation):
    """Release the x/y constraints at ``t`` (figure 5.22, t1)."""

    t: float
    needs_lateral = True

    def perturb(self, sim) -> None:
        sim.fixed = False
        sim.record("release_lateral")


@dataclass(frozen=True)
class FixLateral(Perturbation):
    """Fix the x/y constraints at ``t`` (figure 5.22, t3): the disc is re-centred."""

    t: float
    needs_lateral = True

    def perturb(self, sim) -> None:
        if not sim.fixed:
            sim.y = sim.model.fix_lateral(sim.y)
        sim.fixed = True
        sim.record("fix_lateral")


def check_perturbation(p, t0: float, has_lateral: bool) -> None:
    """Raise InputError if ``p`` is not a perturbation, is before ``t0`` or does not fit
    the model (a lateral perturbation on the torsional model)."""
    if not isinstance(p, Perturbation):
        raise InputError(f"unknown perturbation {p!r}")
    if not math.isfinite(p.t) or p.t < t0:
        raise InputError(f"perturbation {p!r}: time must be finite and >= {t0!r} s")
    p.check()
    if p.needs_lateral and not has_lateral:
        raise InputError(f"{type(p).__name__} needs the full model (model: full); the "
                         "torsional model has no lateral motion")
