"""Classify a recorded steady state the way the thesis's experiments do.

Sections 4.3.1 and 5.3.1: a constant voltage is held until the transients have died
out, the last 50 s (100 s at low voltage) are recorded, and each recording is reduced
to a few numbers for the bifurcation diagrams:

* equilibrium (the lower disc turns at constant speed): the mean of omega_l;
* limit cycle (torsional vibration, e.g. stick-slip): the mean of the local maxima and
  the mean of the local minima of omega_l, and the period;
* stuck: the lower disc does not turn at all (both discs in the equilibrium set).

:func:`classify` does this for the lower-disc speed omega_l (rad/s) and optionally for
a second signal r (e.g. the lateral radius of the full model, m), which is summarised
with the same statistics. Pass only the steady-state part of a run: a recording that
still contains the start-up transient is summarised as if it were steady.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

CLASSES = ("stuck", "equilibrium", "limit_cycle")


@dataclass(frozen=True)
class SteadyState:
    """Summary of one steady-state recording.

    cls: "stuck", "equilibrium" or "limit_cycle".
    mean: time average of omega_l, rad/s (for a limit cycle over whole periods).
    max_mean, min_mean: mean of the significant local maxima / minima of omega_l,
        rad/s; both equal ``mean`` unless ``cls == "limit_cycle"``.
    period: oscillation period, s; nan unless ``cls == "limit_cycle"``.
    n_cycles: number of whole periods the period was measured over (0 if none).
    r_mean, r_max_mean, r_min_mean: the same statistics of the optional second
        signal r (nan if r was not given).
    """

    cls: str
    mean: float
    max_mean: float
    min_mean: float
    period: float = float("nan")
    n_cycles: int = 0
    r_mean: float = float("nan")
    r_max_mean: float = float("nan")
    r_min_mean: float = float("nan")


def local_extrema(x, prominence: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the local maxima and of the local minima of a sampled signal.

    Plateau-safe: a run of exactly equal samples (a stick phase, where omega_l is held
    at exactly 0) counts as ONE extremum, reported at the middle of the run, and only if
    the signal is lower (for a maximum) or higher (for a minimum) on both sides of the
    run; a flat step on a rising or falling flank is no extremum. The first and last
    samples are never extrema (the signal beyond the record is unknown).

    ``prominence``: if given, keep only extrema that stand out at least this much from
    the surrounding signal (scipy's peak prominence), which removes noise ripples.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"x must be one-dimensional, got shape {x.shape}")
    if prominence is not None and not prominence >= 0:
        raise ValueError(f"prominence = {prominence!r}: must be >= 0")
    maxima, _ = find_peaks(x, prominence=prominence)
    minima, _ = find_peaks(-x, prominence=prominence)
    return maxima, minima


def _time_mean(t: np.ndarray, x: np.ndarray, t0: float | None = None,
               t1: float | None = None) -> float:
    """Time average of x(t) (trapezoidal) over [t0, t1] (default: the whole record)."""
    if t0 is None or t1 is None or t1 <= t0:
        if t[-1] == t[0]:
            return float(np.mean(x))
        return float(np.trapezoid(x, t) / (t[-1] - t[0]))
    inside = (t > t0) & (t < t1)
    tw = np.concatenate(([t0], t[inside], [t1]))
    xw = np.concatenate(([np.interp(t0, t, x)], x[inside], [np.interp(t1, t, x)]))
    return float(np.trapezoid(xw, tw) / (t1 - t0))


def _upward_crossings(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Times at which x rises through its mid-range level, with hysteresis.

    The level is mid = (max + min) / 2. A rise counts only after the signal has been
    below mid - ptp/4 and then goes above mid + ptp/4 (a Schmitt trigger), so noise
    around the level or small ripples do not create extra crossings. The crossing time
    is interpolated linearly at the last passage through mid before the rise completes.
    For stick-slip this is a point on the steep acceleration flank at the end of each
    stick phase, which is sharp even where the maxima are rounded and the minima flat.
    """
    lo_x, hi_x = float(np.min(x)), float(np.max(x))
    mid = 0.5 * (lo_x + hi_x)
    band = 0.25 * (hi_x - lo_x)
    state = np.where(x > mid + band, 1, np.where(x < mid - band, -1, 0))
    idx = np.where(state != 0, np.arange(x.size), 0)
    held = state[np.maximum.accumulate(idx)]          # last non-zero state, held
    rises = np.flatnonzero((held[1:] == 1) & (held[:-1] == -1)) + 1
    crossings = np.flatnonzero((x[:-1] <= mid) & (x[1:] > mid))
    if rises.size == 0 or crossings.size == 0:
        return np.empty(0)
    j = crossings[np.searchsorted(crossings, rises, side="left") - 1]
    frac = (mid - x[j]) / (x[j + 1] - x[j])
    return t[j] + frac * (t[j + 1] - t[j])


def _extrema_means(x: np.ndarray, fallback: float) -> tuple[float, float]:
    """Means of the maxima and minima with prominence >= half the peak-to-peak."""
    ptp = float(np.ptp(x))
    if ptp == 0.0:
        return fallback, fallback
    maxima, minima = local_extrema(x, prominence=0.5 * ptp)
    max_mean = float(np.mean(x[maxima])) if maxima.size else fallback
    min_mean = float(np.mean(x[minima])) if minima.size else fallback
    return max_mean, min_mean


def _check_inputs(t, omega_l, r) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    t = np.asarray(t, dtype=float)
    omega_l = np.asarray(omega_l, dtype=float)
    arrays = {"t": t, "omega_l": omega_l}
    if r is not None:
        r = np.asarray(r, dtype=float)
        arrays["r"] = r
    for name, a in arrays.items():
        if a.ndim != 1:
            raise ValueError(f"{name} must be one-dimensional, got shape {a.shape}")
        if a.size != t.size:
            raise ValueError(f"{name} has {a.size} samples, t has {t.size}")
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            k = int(bad[0])
            raise ValueError(f"{name} must be finite: {name}[{k}] = {a[k]!r}")
    if t.size < 3:
        raise ValueError(f"need at least 3 samples to classify, got {t.size}")
    bad = np.flatnonzero(~(np.diff(t) > 0))
    if bad.size:
        k = int(bad[0]) + 1
        raise ValueError(f"t must be strictly increasing: t[{k}] = {t[k]!r} after "
                         f"t[{k - 1}] = {t[k - 1]!r}")
    return t, omega_l, r


#: an oscillation whose peak-to-peak over the last third of the record is below this
#: fraction of that over the first third is a transient dying out, not a limit cycle
DECAY_RATIO = 0.5


def _decaying(omega_l: np.ndarray, ratio: float) -> bool:
    """True if the oscillation dies out over the record: ptp(last third) < ratio *
    ptp(first third). A limit cycle keeps its amplitude (stick-slip: 0 to its maximum
    in every period); a spiral into a stable equilibrium (complex eigenvalues with
    negative real part, e.g. just above fold E) loses a fixed fraction per period."""
    third = omega_l.size // 3
    if third < 2:
        return False
    return bool(np.ptp(omega_l[-third:]) < ratio * np.ptp(omega_l[:third]))


def classify(t, omega_l, r=None, stuck_speed: float = 1e-3, rel_amplitude: float = 0.05,
             abs_amplitude: float = 0.05, decay_ratio: float = DECAY_RATIO) -> SteadyState:
    """Classify a steady-state recording of the lower-disc speed (sections 4.3.1, 5.3.1).

    Parameters
    ----------
    t : time samples, s, strictly increasing (need not be uniform).
    omega_l : lower-disc angular speed at those times, rad/s.
    r : optional second signal (e.g. lateral radius of the disc centre, m), same length.
    stuck_speed : rad/s. If |omega_l| stays below this for the whole record the disc is
        ``"stuck"`` (e.g. a voltage below u_Ep (4.7), or both discs held by friction).
    rel_amplitude, abs_amplitude : the oscillation threshold. omega_l is oscillating if
        its peak-to-peak exceeds max(abs_amplitude [rad/s], rel_amplitude * |mean|).
        Smaller fluctuations (sensor noise, position-dependent friction ripple) are
        treated as an equilibrium.
    decay_ratio : an oscillation whose peak-to-peak over the last third of the record is
        below ``decay_ratio`` times that over the first third is dying out (a transient
        spiralling into a stable equilibrium, which a settle window too short for a
        weakly damped focus leaves in the record): ``"equilibrium"``. 0 turns this off.

    Returns
    -------
    SteadyState with

    * ``"limit_cycle"`` if omega_l oscillates by more than the threshold AND at least two
      whole periods are in the record. The period is the mean spacing of successive
      upward passages through the mid-range level (max + min)/2, detected with
      hysteresis; for stick-slip these are the steep starts of the slip phases, which
      are robust although the maxima are sharp and the minima are long flat zeros.
      ``max_mean``/``min_mean`` are the means of the local maxima/minima that are
      significant (prominence at least half the peak-to-peak), so noise ripples are not
      counted; a stick phase (a flat run at 0) counts as one minimum. ``mean`` is the
      time average over the whole periods between the first and last passage. An
      oscillation that dies out over the record (``decay_ratio``) is no limit cycle.
    * ``"equilibrium"`` otherwise: ``mean`` is the time average of omega_l over the
      record and max_mean = min_mean = mean; period nan, n_cycles 0. A record with a
      large but non-periodic excursion (fewer than two periods) also lands here.
    * ``"stuck"`` as above, with the same fields as an equilibrium.

    For r, ``r_mean`` is its time average over the same window; for a limit cycle
    ``r_max_mean``/``r_min_mean`` are the means of r's own significant maxima/minima,
    otherwise both equal r_mean.
    """
    t, omega_l, r = _check_inputs(t, omega_l, r)
    if not 0.0 <= decay_ratio <= 1.0:
        raise ValueError(f"decay_ratio = {decay_ratio!r}: must be in [0, 1]")
    for name, value, strict in (("stuck_speed", stuck_speed, True),
                                ("rel_amplitude", rel_amplitude, False),
                                ("abs_amplitude", abs_amplitude, False),
                                ("decay_ratio", decay_ratio, False)):
        if not np.isfinite(value) or value < 0 or (strict and value == 0):
            raise ValueError(f"{name} = {value!r}: must be finite and "
                             f"{'> 0' if strict else '>= 0'}")

    def summary(cls: str, t0=None, t1=None, period=float("nan"), n_cycles=0) -> SteadyState:
        mean = _time_mean(t, omega_l, t0, t1)
        if cls == "limit_cycle":
            max_mean, min_mean = _extrema_means(omega_l, mean)
        else:
            max_mean = min_mean = mean
        r_mean = r_max = r_min = float("nan")
        if r is not None:
            r_mean = _time_mean(t, r, t0, t1)
            if cls == "limit_cycle":
                r_max, r_min = _extrema_means(r, r_mean)
            else:
                r_max = r_min = r_mean
        return SteadyState(cls=cls, mean=mean, max_mean=max_mean, min_mean=min_mean,
                           period=period, n_cycles=n_cycles, r_mean=r_mean,
                           r_max_mean=r_max, r_min_mean=r_min)

    if np.all(np.abs(omega_l) < stuck_speed):
        return summary("stuck")
    mean = _time_mean(t, omega_l)
    threshold = max(abs_amplitude, rel_amplitude * abs(mean))
    if np.ptp(omega_l) > threshold and not _decaying(omega_l, decay_ratio):
        tc = _upward_crossings(t, omega_l)
        n_cycles = tc.size - 1
        if n_cycles >= 2:
            period = float((tc[-1] - tc[0]) / n_cycles)
            return summary("limit_cycle", tc[0], tc[-1], period, int(n_cycles))
    return summary("equilibrium")


__all__ = ["SteadyState", "CLASSES", "local_extrema", "classify"]
