"""One periodic orbit as the shooting methods return it: its profile (extremes, stick
time, sub-period) and the :class:`PeriodicOrbit` record, with the checks every solver
makes after Newton converged (a minimal period, an orbit rather than an equilibrium;
thesis section 2.2.2). Shared by single and multiple shooting."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drill_sim.periodic.flow import Flow, ShootingError


@dataclass
class OrbitProfile:
    """Extremes of one period of an orbit, sampled on the dense output."""

    omega_l_max: float
    omega_l_min: float
    r_max: float
    r_min: float
    stick: bool
    stick_duration: float       #: s, total lower-disc stick time in one period
    amplitude: float            #: (max - min) of omega_l, rad/s
    sub_period: int             #: k > 1 if the orbit already closes after T / k
    #: scaled distance (reduced coordinates) between the state at T / 2 and y0, relative
    #: to the orbit's size; NaN without ``idx``. ~0: a period-T/2 orbit run twice
    half_gap: float = math.nan
    #: that distance as a vector (scaled state at T / 2 minus y0, over the orbit's size):
    #: its sign flips where a branch goes through a period-doubling junction
    #: (:mod:`drill_sim.periodic.retrace`); None without ``idx``
    half_shift: np.ndarray | None = field(default=None, repr=False)
    #: largest scaled distance between the states at t and t + T / 2 over the orbit,
    #: relative to its size: ~0 only for an orbit close to one of period T / 2 run twice
    half_distance: float = math.nan


def orbit_profile(flow: Flow, y0, T: float, samples: int = 2001,
                  idx: np.ndarray | None = None, run=None) -> OrbitProfile:
    """Run one period T from y0 with dense output and measure it; ``sub_period`` > 1
    when the orbit returns to y0 (reduced coordinates ``idx``) already at T / k.
    ``run``: a flow run that may be that very run (a corrector's last evaluation); it is
    measured instead of a new one if it is: dense, from y0, over the fixed time T."""
    if not _is_run(run, y0, T):
        run = flow.run(y0, T, dense=True)
    t = np.linspace(0.0, run.T, samples)
    Y, _ = run.simulator.sample(t)
    m = flow.model
    w = Y[:, m.OMEGA_L]
    if m.has_lateral:
        r = np.hypot(Y[:, m.X], Y[:, m.Y])
    else:
        r = np.zeros_like(w)
    stick_t = 0.0
    start = None
    for te, kind in run.events:
        if kind == "stick_lower":
            start = te
        elif kind == "slip_lower" and start is not None:
            stick_t += te - start
            start = None
    if start is not None:
        stick_t += run.T - start
    if run.events and run.events[0][1] == "slip_lower" and y0[m.OMEGA_L] == 0.0:
        stick_t += run.events[0][0]
    sub = 1
    half_gap = half_distance = math.nan
    half_shift = None
    if idx is not None:
        sc = m.state_scale()[idx]
        D = (Y[:, idx] - np.asarray(y0)[idx]) / sc
        d = np.linalg.norm(D, axis=1)
        size = float(np.max(d)) or 1.0
        if samples % 2:
            half = samples // 2
            half_gap = float(d[half]) / size       # t[samples // 2] = T / 2
            half_shift = D[half] / size
            shift = (Y[half:, idx] - Y[:half + 1, idx]) / sc
            half_distance = float(np.max(np.linalg.norm(shift, axis=1))) / size
        for k in range(6, 1, -1):
            i = int(round(samples / k))
            if i < samples - 1 and d[i - 3:i + 4].min() < 1e-4 * size:
                sub = k
                break
    stuck = bool(np.any(w == 0.0)) or stick_t > 0 or "stick_lower" in run.signature
    return OrbitProfile(float(w.max()), float(w.min()), float(r.max()), float(r.min()),
                        stuck, stick_t, float(w.max() - w.min()), sub, half_gap, half_shift,
                        half_distance)


def _is_run(run, y0, T: float) -> bool:
    """Whether ``run`` is ``Flow.run(y0, T, dense=True)`` (not a run to a section)."""
    if run is None or not hasattr(run, "simulator"):
        return False
    sim = run.simulator
    return (sim.keep_dense and sim.stopped is None and not sim.stop_events and run.T == T
            and np.array_equal(run.y0, y0))


@dataclass
class PeriodicOrbit:
    """A converged periodic orbit at parameter value ``p``.

    ``state``: full state at the orbit's start (stick onset, or the shooting point);
    ``multipliers``: Floquet multipliers in the reduced state (theta_u left out), the
    trivial 1 included; ``nontrivial``: without it; ``stable``: all nontrivial inside the
    unit circle."""

    p: float
    state: np.ndarray
    period: float
    section: str                #: "stick_onset" | "period"
    multipliers: np.ndarray
    nontrivial: np.ndarray
    stable: bool
    profile: OrbitProfile
    signature: tuple
    iterations: int
    residual: float
    consistent: bool = True     #: the finite-difference runs kept the event sequence
    jacobian: np.ndarray | None = field(default=None, repr=False)


def check_converged(orbit: PeriodicOrbit, section: str, where: str, check_minimal: bool,
                    method: str) -> PeriodicOrbit:
    """The checks after Newton converged (single or multiple shooting): a minimal period
    (section 2.2.2) and, on the period section, an orbit rather than an equilibrium;
    ShootingError naming ``method`` and ``where`` otherwise."""
    if check_minimal and orbit.profile.sub_period > 1:
        raise ShootingError(f"{method} at {where} converged to an orbit of period "
                            f"{orbit.period:.6g} s that already closes after T/"
                            f"{orbit.profile.sub_period}: not a minimal period")
    if section == "period" and orbit.profile.amplitude < 1e-6:
        raise ShootingError(f"{method} at {where} converged to an equilibrium "
                            f"(omega_l amplitude {orbit.profile.amplitude:.3g} rad/s), "
                            "not a periodic orbit")
    return orbit
