"""Off-line analysis of a recorded rig run (arrays in, arrays and results out; no ROS).

What ``drill-rig analyze`` does with a bag, as pure functions on the signals of
:class:`drill_sim.io.bags.RigRecord` (t in s, u in V, angles in rad, x0/y0 in m):

* :func:`segment_steps` cuts a record into constant-voltage steps (at every change of
  the applied voltage, or at the experiment's step events) and picks each step's
  record window: the last 50 s (100 s below 1 V, :func:`drill_sim.experiment.sweep.record_window`)
  as in section 4.3.1, but never more than the second half of the step, so the transient
  after the voltage change is left out.
* :func:`lower_speed` gives omega_l: the filtered speed if it was recorded, else the
  rig's own estimate from the encoder angle (:func:`drill_sim.measure.signals.velocity_from_angle`).
* :func:`classify_steps` reduces every window with :func:`.sweep.classify_step`
  (stuck / equilibrium / limit cycle, means of the maxima and minima, period, r).
* :func:`plot_psd` (figure 4.20) and :func:`plot_orbits` (figures 5.5 and 5.8: the
  lateral position of the lower disc in the fixed frame (x0, y0) and in the frame that
  co-rotates with the upper disc, (A.2) via :func:`drill_sim.measure.sensors.co_rotating`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drill_sim.experiment.sweep import StepResult, classify_step, record_window
from drill_sim.measure.sensors import LVDT_CUTOFF_HZ, co_rotating
from drill_sim.measure.signals import (
    power_spectral_density,
    velocity_from_angle,
    zero_phase_lowpass,
)

#: steps shorter than this (s) are switching transients, not steps of an experiment
MIN_STEP = 2.0
#: voltages closer than this (V) are the same step
VOLTAGE_TOL = 1e-9
#: cut-off of the off-line LVDT low-pass (Hz), as on the rig (section 3.1)


class RecordError(ValueError):
    """A record that cannot be analysed as asked (the message names the problem)."""


@dataclass(frozen=True)
class Step:
    """One constant-voltage step: [t_start, t_end] (s), classified over [t0, t1] (s)."""

    index: int
    voltage: float
    direction: str
    t_start: float
    t_end: float
    t0: float
    t1: float
    perturbation: str = ""


def _window(voltage: float, t_start: float, t_end: float, record: float | None
            ) -> tuple[float, float]:
    length = record_window(voltage, record)
    return max(t_end - length, 0.5 * (t_start + t_end)), t_end


def _directions(voltages: list[float]) -> list[str]:
    out = []
    for k, v in enumerate(voltages):
        if k > 0 and v != voltages[k - 1]:
            out.append("up" if v > voltages[k - 1] else "down")
        elif k + 1 < len(voltages):
            out.append("down" if voltages[k + 1] < v else "up")
        else:
            out.append(out[-1] if out else "up")
    return out


def segment_steps(t, u, min_step: float = MIN_STEP, record: float | None = None
                  ) -> list[Step]:
    """Constant-voltage steps of a record: runs of equal u (within VOLTAGE_TOL) lasting
    at least ``min_step`` s; direction "up"/"down" against the previous step.
    ``record``: length of the classification window (s; default 50 s, 100 s below 1 V),
    at most the second half of the step."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if t.ndim != 1 or t.shape != u.shape or t.size < 3:
        raise RecordError(f"need 1-D t and u of the same length >= 3, got {t.shape} and "
                          f"{u.shape}")
    if not np.all(np.isfinite(u)):
        k = int(np.flatnonzero(~np.isfinite(u))[0])
        raise RecordError(f"u[{k}] = {float(u[k])!r} at t = {float(t[k])!r} s: not finite")
    cuts = np.flatnonzero(np.abs(np.diff(u)) > VOLTAGE_TOL) + 1
    starts = np.r_[0, cuts]
    ends = np.r_[cuts, t.size] - 1
    runs = [(float(u[a]), float(t[a]), float(t[b])) for a, b in zip(starts, ends, strict=True)
            if t[b] - t[a] >= min_step]
    if not runs:
        raise RecordError(f"no constant-voltage step of at least {min_step:g} s in the record "
                          f"({t[-1] - t[0]:.3g} s, {cuts.size} voltage changes)")
    dirs = _directions([v for v, _, _ in runs])
    return [Step(k, v, d, a, b, *_window(v, a, b, record))
            for k, ((v, a, b), d) in enumerate(zip(runs, dirs, strict=True))]


def steps_from_events(events: list[dict], t_end: float) -> list[Step]:
    """Steps from the experiment's step events (drill_rig.nodes.experiment): a step starts at
    its ``step_start`` event, is recorded from ``record_start`` and ends at ``step_end``
    (or at ``t_end``, the end of the record, if that event is missing). Lead-in steps
    and steps without a record_start are skipped."""
    by_step: dict[int, dict] = {}
    for ev in events:
        if "step" not in ev or ev.get("event") not in ("step_start", "record_start",
                                                        "step_end"):
            continue
        by_step.setdefault(int(ev["step"]), {})[ev["event"]] = ev
    steps = []
    for index in sorted(by_step):
        evs = by_step[index]
        if "record_start" not in evs:
            continue
        first = evs.get("step_start", evs["record_start"])
        t1 = float(evs["step_end"]["t"]) if "step_end" in evs else float(t_end)
        steps.append(Step(index, float(first["voltage"]), str(first.get("direction", "up")),
                          float(first["t"]), t1, float(evs["record_start"]["t"]), t1,
                          str(first.get("perturbation", "") or "")))
    return steps


def gaps(t, factor: float = 2.5) -> tuple[int, float]:
    """(number, longest in s) of gaps in sample times t: intervals above ``factor``
    median intervals (samples lost somewhere between the plant and the bag)."""
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size == 0:
        return 0, 0.0
    big = dt[dt > factor * np.median(dt)]
    return int(big.size), float(big.max()) if big.size else 0.0


def _uniform(t: np.ndarray) -> tuple[np.ndarray, float]:
    dt = float(np.median(np.diff(t)))
    if not dt > 0:
        raise RecordError(f"t is not increasing (median interval {dt!r} s)")
    n = int(round((t[-1] - t[0]) / dt)) + 1
    return t[0] + dt * np.arange(n), 1.0 / dt


def _recorded_else(recorded, estimate: Callable[[np.ndarray], np.ndarray],
                   t) -> np.ndarray:
    """The recorded signal where it is given (not NaN), elsewhere ``estimate(t)`` from
    the raw signals; the estimate is computed only when a recorded sample is missing."""
    if recorded is not None:
        recorded = np.asarray(recorded, dtype=float)
        if not np.isnan(recorded).any():
            return recorded
    est = estimate(np.asarray(t, dtype=float))
    return est if recorded is None else np.where(np.isnan(recorded), est, recorded)


def lower_speed(t, theta_l, omega_l=None) -> np.ndarray:
    """omega_l (rad/s) at t: the recorded filtered speed where it is given (not NaN),
    elsewhere the rig's estimate from the encoder angle (differentiation + 200 rad/s
    low-pass, section 3.1), computed on a uniform grid of the median sample interval and
    put back on t."""
    def estimate(t):
        grid, _ = _uniform(t)
        return np.interp(t, grid, velocity_from_angle(grid, np.interp(grid, t, np.asarray(
            theta_l, dtype=float))))

    return _recorded_else(omega_l, estimate, t)


def lateral_radius(t, x0, y0, r=None) -> np.ndarray:
    """r (m) at t: the recorded filtered radius where given (not NaN), elsewhere
    sqrt(x0^2 + y0^2) of the LVDT signals low-passed at 5 Hz without phase lag
    (section 3.1; gaps in the LVDT stream are bridged linearly)."""
    def estimate(t):
        grid, fs = _uniform(t)

        def on_grid(a):
            a = np.asarray(a, dtype=float)
            ok = ~np.isnan(a)
            if not ok.any():
                raise RecordError("no LVDT sample in the record")
            return np.interp(grid, t[ok], a[ok])

        xf, yf = (zero_phase_lowpass(on_grid(a), fs, LVDT_CUTOFF_HZ) for a in (x0, y0))
        return np.interp(t, grid, np.hypot(xf, yf))

    return _recorded_else(r, estimate, t)


def classify_steps(t, omega_l, steps: list[Step], r=None, namespace: str = "",
                   **thresholds) -> list[StepResult]:
    """Classify each step's window [t0, t1] with :func:`.sweep.classify_step`."""
    t = np.asarray(t, dtype=float)
    omega_l = np.asarray(omega_l, dtype=float)
    rows = []
    for s in steps:
        m = (t >= s.t0) & (t <= s.t1)
        if np.count_nonzero(m) < 3:
            raise RecordError(f"step {s.index} (u = {s.voltage:g} V): fewer than 3 samples "
                              f"in its window {s.t0:.3f} .. {s.t1:.3f} s")
        rows.append(classify_step(s.voltage, s.direction, t[m], omega_l[m],
                                  None if r is None else np.asarray(r, dtype=float)[m],
                                  namespace=namespace, step=s.index,
                                  perturbation=s.perturbation, **thresholds))
    return rows


def step_psd(t, omega_l, step: Step) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD of omega_l over a step's window (figure 4.20): (f in Hz, S in
    (rad/s)^2/Hz), on a uniform grid of the median sample interval."""
    t = np.asarray(t, dtype=float)
    m = (t >= step.t0) & (t <= step.t1)
    if np.count_nonzero(m) < 16:
        raise RecordError(f"step {step.index}: too few samples for a spectrum")
    grid, fs = _uniform(t[m])
    return power_spectral_density(np.interp(grid, t[m], np.asarray(omega_l)[m]), fs)


def step_orbit(t, x0, y0, theta_u, step: Step, lowpass: bool = True
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The lateral orbit over a step's window: (x0, y0) in the fixed frame and (x, y) in
    the co-rotating frame (A.2), m. ``lowpass``: the LVDT signals are first filtered at
    5 Hz without phase lag, as in section 3.1 (only if the window is long enough)."""
    t = np.asarray(t, dtype=float)
    m = (t >= step.t0) & (t <= step.t1)
    xf, yf, th = (np.asarray(a, dtype=float)[m] for a in (x0, y0, theta_u))
    if lowpass and xf.size > 50:
        _, fs = _uniform(t[m])
        if fs > 2 * LVDT_CUTOFF_HZ:
            xf, yf = zero_phase_lowpass(xf, fs, LVDT_CUTOFF_HZ), \
                zero_phase_lowpass(yf, fs, LVDT_CUTOFF_HZ)
    x, y = co_rotating(xf, yf, th)
    return xf, yf, x, y


def _label(row: StepResult) -> str:
    return f"{row.voltage:g} V {row.direction} ({row.cls.replace('_', ' ')})"


def plot_psd(t, omega_l, steps: list[Step], rows: list[StepResult], path, title: str = ""
             ) -> None:
    """Figure 4.20: PSD of omega_l in the steady state of each step (log scale)."""
    from drill_sim.io.plotting import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.5))
    for s, row in zip(steps, rows, strict=True):
        f, S = step_psd(t, omega_l, s)
        keep = f > 0
        ax.semilogy(f[keep], S[keep], lw=1.0, label=_label(row))
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(r"PSD of $\omega_l$ ((rad/s)$^2$/Hz)")
    ax.set_xlim(0, 10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "power spectral density of omega_l (fig. 4.20)")
    fig.tight_layout()
    fig.savefig(Path(path), dpi=120)
    plt.close(fig)


def plot_orbits(t, x0, y0, theta_u, steps: list[Step], rows: list[StepResult], path,
                title: str = "") -> None:
    """Figures 5.5 / 5.8: the lateral orbit of each step in the fixed frame (x0, y0) and
    in the co-rotating frame (x, y), mm."""
    from drill_sim.io.plotting import _pyplot

    plt = _pyplot()
    fig, (axf, axc) = plt.subplots(1, 2, figsize=(10, 5))
    for s, row in zip(steps, rows, strict=True):
        xf, yf, x, y = step_orbit(t, x0, y0, theta_u, s)
        line, = axf.plot(1e3 * xf, 1e3 * yf, lw=0.8, label=_label(row))
        axc.plot(1e3 * x, 1e3 * y, lw=0.8, color=line.get_color())
    for ax, name in ((axf, "fixed frame: $x_0$, $y_0$"), (axc, "co-rotating frame: x, y")):
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("mm")
        ax.set_ylabel("mm")
        ax.set_title(name)
        ax.grid(True, alpha=0.3)
    axf.legend(fontsize=8)
    fig.suptitle(title or "lateral orbit of the lower disc (figs. 5.5, 5.8)")
    fig.tight_layout()
    fig.savefig(Path(path), dpi=120)
    plt.close(fig)


__all__ = ["Step", "RecordError", "gaps", "segment_steps", "steps_from_events", "lower_speed",
           "lateral_radius", "classify_steps", "step_psd", "step_orbit", "plot_psd", "plot_orbits"]
