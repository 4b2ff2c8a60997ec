"""A control law closed around the rig plant in-process: the reference closed loop.

The loop is exactly what a lock-step controller over ROS does (the contract of issue 11)::

    for each control step:
        s = plant.advance(N)                                     # ticks k-N+1 .. k
        u = law.step(s.t[-1], s.theta_u[-1], s.theta_l[-1])      # answers sample k
        plant.command(s.t[-1], u)                                # acts from tick k+1 on

with N = ``every`` ticks per control period (default ``round(law.period * plant.rate)``),
0 V before the first answer (the plant's own start). So the samples of a ROS lock-step run
of the same law equal these bit for bit.

:func:`run_closed_loop` returns a :class:`ClosedLoopRun` (the samples concatenated, the
commands with their times) and :meth:`ClosedLoopRun.assess` says whether stick-slip was
suppressed over a final window: the lower disc never sticks there and omega_l stays
within a band around the set-point (:class:`Assessment`, the criterion of docs/control.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drill_sim.control.laws import ControlLaw
from drill_sim.experiment.records import lower_speed
from drill_sim.measure.steady_state import SteadyState, classify
from drill_sim.model.inputs import InputError
from drill_sim.rig.plant import RigPlant

#: default window at the end of a run for :meth:`ClosedLoopRun.assess`, s
ASSESS_WINDOW = 10.0
#: default band of omega_l around the set-point, as a fraction of the set-point
ASSESS_BAND = 0.02


@dataclass(frozen=True)
class Assessment:
    """Stick-slip suppressed or not, over the window [t0, t1] (s) of a run.

    stick_count: stick phases of the lower disc that begin in the window (a phase that
    lasts into it from before counts too); stuck_fraction: fraction of the window's
    ticks at which the lower disc sticks; omega_min, omega_max, omega_mean: range and
    mean of omega_l in the window (rad/s; the true speed when the run kept the true
    state, else the rig's estimate from the lower encoder); setpoint (rad/s) and band
    (fraction); within_band: omega_min and omega_max inside setpoint*(1 -+ band);
    steady: the steady-state class of omega_l in the window
    (:func:`drill_sim.measure.steady_state.classify`); suppressed: no stick phase and
    within the band.
    """

    t0: float
    t1: float
    stick_count: int
    stuck_fraction: float
    omega_min: float
    omega_max: float
    omega_mean: float
    setpoint: float
    band: float
    within_band: bool
    steady: SteadyState
    suppressed: bool

    def summary(self) -> str:
        return (f"{'suppressed' if self.suppressed else 'NOT suppressed'} over "
                f"{self.t0:g}..{self.t1:g} s: omega_l {self.omega_min:.4f}..{self.omega_max:.4f}"
                f" rad/s (mean {self.omega_mean:.4f}, set-point {self.setpoint:g} +- "
                f"{100 * self.band:g} %), {self.stick_count} stick phase(s), class "
                f"{self.steady.cls}")


@dataclass
class ClosedLoopRun:
    """The samples of a closed-loop run, one entry per tick (t > 0), SI units.

    t, theta_u, theta_l (quantised encoder angles), voltage (applied at each tick),
    stick_upper, stick_lower: as :class:`~drill_sim.rig.plant.PlantSamples`;
    omega_u, omega_l: the true speeds (None unless ``true_state``); true_state: the
    (n, 8) exact state (None unless asked); command_t, command_u: the law's answers, the
    plant time of the sample each answers (s) and the voltage (V, after the law's own
    saturation); every: ticks per control step; law: the law's name; values: its
    tunables at the end of the run.
    """

    t: np.ndarray
    theta_u: np.ndarray
    theta_l: np.ndarray
    voltage: np.ndarray
    stick_upper: np.ndarray
    stick_lower: np.ndarray
    command_t: np.ndarray
    command_u: np.ndarray
    every: int
    law: str
    values: dict
    true_state: np.ndarray | None = None

    @property
    def omega_u(self) -> np.ndarray | None:
        return None if self.true_state is None else self.true_state[:, 4]

    @property
    def omega_l(self) -> np.ndarray | None:
        return None if self.true_state is None else self.true_state[:, 5]

    def lower_speed(self) -> np.ndarray:
        """omega_l at every tick: the true speed if kept, else the encoder estimate."""
        if self.true_state is not None:
            return self.true_state[:, 5]
        return lower_speed(self.t, self.theta_l)

    def table(self, step: int = 1) -> dict[str, np.ndarray]:
        """Columns for a CSV (``drill-sim simulate --controller``), every ``step``-th
        tick: t, u (applied), theta_u, theta_l (the encoder readings the law saw),
        omega_u, omega_l, alpha (true, if kept), stick_upper, stick_lower."""
        sl = slice(step - 1, None, step)
        cols = {"t": self.t[sl], "u": self.voltage[sl], "theta_u": self.theta_u[sl],
                "theta_l": self.theta_l[sl]}
        if self.true_state is not None:
            ts = self.true_state[sl]
            cols.update(omega_u=ts[:, 4], omega_l=ts[:, 5], alpha=ts[:, 1] - ts[:, 0])
        cols.update(stick_upper=self.stick_upper[sl].astype(int),
                    stick_lower=self.stick_lower[sl].astype(int))
        return cols

    def assess(self, window: float = ASSESS_WINDOW, band: float = ASSESS_BAND,
               setpoint: float | None = None) -> Assessment:
        """Stick-slip suppressed over the last ``window`` seconds? (:class:`Assessment`;
        ``setpoint`` defaults to the law's ``setpoint`` tunable)."""
        if setpoint is None:
            setpoint = self.values.get("setpoint", math.nan)
        t1 = float(self.t[-1])
        t0 = max(float(self.t[0]), t1 - window)
        m = self.t >= t0
        w = self.lower_speed()[m]
        stick = self.stick_lower[m]
        onsets = int(np.count_nonzero(stick[1:] & ~stick[:-1]) + bool(stick[0]))
        lo, hi = float(w.min()), float(w.max())
        inside = bool(setpoint * (1 - band) <= lo and hi <= setpoint * (1 + band))
        steady = classify(self.t[m], w)
        return Assessment(t0=t0, t1=t1, stick_count=onsets,
                          stuck_fraction=float(np.mean(stick)), omega_min=lo, omega_max=hi,
                          omega_mean=float(np.mean(w)), setpoint=float(setpoint),
                          band=band, within_band=inside, steady=steady,
                          suppressed=inside and onsets == 0)


def control_every(law: ControlLaw, rate: float) -> int:
    """Ticks per control step: round(law.period * rate), at least 1."""
    return max(1, int(round(law.period * rate)))


def run_closed_loop(plant: RigPlant, law: ControlLaw, duration: float | None = None, *,
                    n_ticks: int | None = None, every: int | None = None,
                    true_state: bool = False) -> ClosedLoopRun:
    """Close ``law`` around ``plant`` for ``duration`` s of plant time (or ``n_ticks``
    ticks), answering every ``every``-th sample (default from the law's period); see
    the module docstring. The plant and the law are used as they are (call their
    ``reset`` for a run from rest); a final partial step runs without an answer."""
    if (duration is None) == (n_ticks is None):
        raise InputError("run_closed_loop: give either duration (s) or n_ticks")
    if duration is not None:
        duration = float(duration)
        if not (math.isfinite(duration) and duration > 0):
            raise InputError(f"duration = {duration!r} s: must be a positive number")
        n_ticks = int(round(duration * plant.rate))
    if isinstance(n_ticks, bool) or not isinstance(n_ticks, (int, np.integer)) or n_ticks < 1:
        raise InputError(f"n_ticks = {n_ticks!r}: must be an integer >= 1")
    if every is None:
        every = control_every(law, plant.rate)
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise InputError(f"every = {every!r}: must be an integer >= 1 (ticks per step)")
    n_steps, rest = divmod(int(n_ticks), int(every))
    chunks = []
    cmd_t = np.empty(n_steps)
    cmd_u = np.empty(n_steps)
    step, command, advance = law.step, plant.command, plant.advance
    for i in range(n_steps):
        s = advance(every, true_state)
        tk = float(s.t[-1])
        u = step(tk, float(s.theta_u[-1]), float(s.theta_l[-1]))
        command(tk, u)
        cmd_t[i] = tk
        cmd_u[i] = u
        chunks.append(s)
    if rest:
        chunks.append(advance(rest, true_state))

    def cat(name):
        return np.concatenate([getattr(c, name) for c in chunks])

    return ClosedLoopRun(t=cat("t"), theta_u=cat("theta_u"), theta_l=cat("theta_l"),
                         voltage=cat("voltage"), stick_upper=cat("stick_upper"),
                         stick_lower=cat("stick_lower"), command_t=cmd_t, command_u=cmd_u,
                         every=int(every), law=law.name, values=law.values(),
                         true_state=cat("true_state") if true_state else None)


__all__ = ["ASSESS_BAND", "ASSESS_WINDOW", "Assessment", "ClosedLoopRun", "control_every",
           "run_closed_loop"]
