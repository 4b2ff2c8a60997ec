"""Excitation voltages for parameter estimation (thesis section 3.3.2, figure 3.13).

* :func:`quasi_random` -- the estimation signal of figure 3.13(a): random levels,
  uniform in [-amplitude, amplitude], each held for a random time in
  [hold_min, hold_max]. The shortest hold limits the band (the spectrum of a held
  random level falls off above about 1/hold_min), the random holds avoid the spectral
  zeros of a fixed clock, and both signs plus levels near 0 make the discs stick,
  reverse and slip at low and high speed: the friction curves are seen everywhere.
* :func:`validation` -- a second, different signal like figure 3.13(b) for checking a
  fitted model: a slow multisine (three sines with random phases, periods about 25,
  9 and 4 s) scaled to the amplitude and held in short steps.

Both are piecewise constant (``drill_sim.model.inputs.VoltageSchedule``: the value holds
until the next row), deterministic for a seed, within [-amplitude, amplitude] (default
5 V, the amplifier range of section 3.1), and their switching times lie on a grid
(10 ms, 50 ms), so a record sampled at 1 kHz (or any rate dividing the grid) sees
every change exactly at a sample.

:func:`excitation_order` is the measure of persistent excitation [Ljung, 1999] the
estimator uses to refuse non-exciting data (a constant voltage, a single step).

Units: s, V.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drill_sim.model.inputs import InputError, VoltageSchedule, write_schedule

KINDS = ("quasi-random", "validation")
QUASI_RANDOM_GRID_S = 0.01     # switching-time grid of the quasi-random signal
VALIDATION_STEP_S = 0.05       # hold time of the validation signal's steps
PE_LAG_S = 0.25                # lag of the persistence-of-excitation measure
PE_ORDER = 10                  # order it is evaluated up to
PE_RTOL = 1e-3                 # eigenvalue threshold, relative to the largest


@dataclass(frozen=True)
class Excitation:
    """A piecewise-constant excitation: u = u[i] for t[i] <= t < t[i+1], s and V."""

    kind: str
    t: np.ndarray
    u: np.ndarray
    duration: float
    seed: int

    @property
    def schedule(self) -> VoltageSchedule:
        return VoltageSchedule(self.t, self.u)


def _check(duration: float, amplitude: float, seed: int) -> tuple[float, float, int]:
    duration = float(duration)
    amplitude = float(amplitude)
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"excitation duration {duration!r} s must be a positive number")
    if not (math.isfinite(amplitude) and amplitude > 0):
        raise InputError(f"excitation amplitude {amplitude!r} V must be a positive number")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"excitation seed {seed!r} must be an integer >= 0")
    return duration, amplitude, int(seed)


def quasi_random(duration: float, seed: int = 0, amplitude: float = 5.0,
                 hold_min: float = 0.5, hold_max: float = 3.0,
                 grid: float = QUASI_RANDOM_GRID_S) -> Excitation:
    """Quasi-random estimation signal like figure 3.13(a) (section 3.3.2).

    Levels uniform in [-amplitude, amplitude] V, each held for a time uniform in
    [hold_min, hold_max] s rounded to ``grid`` s; the first level starts at t = 0.
    The same seed gives the same signal.
    """
    duration, amplitude, seed = _check(duration, amplitude, seed)
    if not (0 < grid <= hold_min <= hold_max):
        raise InputError(f"quasi-random holds need 0 < grid {grid!r} <= hold_min {hold_min!r} "
                         f"<= hold_max {hold_max!r} s")
    rng = np.random.default_rng(seed)
    n_max = int(math.ceil(duration / hold_min)) + 1
    holds = np.maximum(np.round(rng.uniform(hold_min, hold_max, n_max) / grid), 1) * grid
    starts = np.concatenate(([0.0], np.cumsum(holds)[:-1]))
    # on the grid exactly: k / (1 / grid) is the float nearest k * grid (e.g. 5.52, not
    # 552 * 0.01 = 5.5200000000000005), the same float as a sample time k / rate
    starts = np.round(starts / grid) / (1.0 / grid)
    keep = starts < duration
    t = starts[keep]
    u = rng.uniform(-amplitude, amplitude, n_max)[keep]
    return Excitation("quasi-random", t, u, duration, seed)


def validation(duration: float, seed: int = 0, amplitude: float = 5.0,
               step: float = VALIDATION_STEP_S) -> Excitation:
    """Validation signal like figure 3.13(b): a slow multisine held in ``step`` s steps.

    u(t) = A * sum_i sin(2 pi t / P_i + phi_i) / peak, three sines of periods P_i
    around 25, 9 and 4 s (each scaled by a seeded factor in [0.8, 1.25]) with seeded
    phases, normalised so that the largest |u| over the signal is ``amplitude`` V.
    """
    duration, amplitude, seed = _check(duration, amplitude, seed)
    if not (step > 0 and math.isfinite(step)):
        raise InputError(f"validation step {step!r} s must be a positive number")
    rng = np.random.default_rng(seed)
    periods = np.array([25.0, 9.0, 4.0]) * rng.uniform(0.8, 1.25, 3)
    phases = rng.uniform(0.0, 2.0 * np.pi, 3)
    weights = np.array([1.0, 0.8, 0.6])
    n = max(int(math.ceil(duration / step - 1e-9)), 1)
    t = np.arange(n) / (1.0 / step)   # k / 20 = the sample time k * 50 / 1000 exactly
    tm = t + 0.5 * step  # value of each step: the multisine at its middle
    raw = (weights * np.sin(2.0 * np.pi * tm[:, None] / periods + phases)).sum(axis=1)
    peak = np.max(np.abs(raw))
    u = amplitude * raw / peak if peak > 0 else np.zeros_like(raw)
    return Excitation("validation", t, u, duration, seed)


def make_excitation(kind: str, duration: float, seed: int = 0,
                    amplitude: float = 5.0) -> Excitation:
    """The signal ``kind`` (quasi-random | validation) of figure 3.13."""
    if kind == "quasi-random":
        return quasi_random(duration, seed, amplitude)
    if kind == "validation":
        return validation(duration, seed, amplitude)
    raise InputError(f"unknown excitation kind {kind!r} (choose {', '.join(KINDS)})")


def write_excitation(path: str | Path, exc: Excitation) -> None:
    """CSV ``t,u`` as ``drill-sim simulate --schedule`` and the plant node read it."""
    write_schedule(path, exc.t, exc.u)


# ----------------------------------------------------------- persistent excitation
def excitation_spectrum(t, u, lag: float = PE_LAG_S, order: int = PE_ORDER) -> np.ndarray:
    """Eigenvalues (descending, V^2) of the order x order autocorrelation matrix of u.

    ``u`` is read as piecewise constant between the samples ``t`` (a schedule or a
    record's voltage column) and sampled every ``lag`` s over [t[0], t[-1]]; the
    matrix R_ij = mean_k u[k - i] u[k - j] is the sample covariance of the regressor
    (u[k], u[k-1], ..., u[k-order+1]). A signal is persistently exciting of order n if
    the n x n matrix is positive definite [Ljung, 1999] (section 3.3.1).
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if t.ndim != 1 or t.shape != u.shape:
        raise ValueError(f"t and u must be 1-D of one length, got {t.shape} and {u.shape}")
    if not (lag > 0 and int(order) == order and order >= 1):
        raise ValueError(f"lag {lag!r} s must be > 0 and order {order!r} an integer >= 1")
    order = int(order)
    if t.size == 0:
        return np.zeros(order)
    grid = np.arange(t[0], t[-1] + 0.5 * lag, lag)
    idx = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 1)
    v = u[idx]
    rows = v.size - order + 1
    if rows < 1:
        return np.zeros(order)
    phi = np.lib.stride_tricks.sliding_window_view(v, order)
    R = phi.T @ phi / rows
    return np.sort(np.linalg.eigvalsh(R))[::-1]


def excitation_order(t, u, lag: float = PE_LAG_S, order: int = PE_ORDER,
                     rtol: float = PE_RTOL) -> int:
    """Order of persistent excitation of u, up to ``order`` (section 3.3.1).

    The number of eigenvalues of :func:`excitation_spectrum` above ``rtol`` times the
    largest: 0 for u = 0, 1 for a constant voltage, about 2 per sine of a multisine,
    ``order`` for the quasi-random signal of figure 3.13(a).
    """
    ev = excitation_spectrum(t, u, lag, order)
    if ev[0] <= 0:
        return 0
    return int(np.count_nonzero(ev > rtol * ev[0]))


__all__ = ["Excitation", "quasi_random", "validation", "make_excitation", "write_excitation",
           "excitation_spectrum", "excitation_order", "KINDS"]
