"""Period and extremes of a simulated stick-slip limit cycle, from the event log.

For an orbit with a stick phase the stick onsets of the lower disc are a
Poincare section (docs/periodic-orbits.md): the period is the time between the last
two, located by the simulator to its event tolerance, and the extremes of
omega_l over that last period are refined on the dense output.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drill_sim.simulate.roots import golden_min
from drill_sim.simulate.simulator import SimulationResult


@dataclass(frozen=True)
class CycleMetrics:
    """Last full cycle of a run: period (s), max/min omega_l (rad/s), stick time (s)."""

    period: float
    omega_l_max: float
    omega_l_min: float
    stick_duration: float
    t_start: float
    n_cycles: int


def _omega_l(result: SimulationResult, t) -> np.ndarray:
    """omega_l at times t from the dense output (no derived quantities)."""
    return result.simulator.sample(t)[0][:, result.model.OMEGA_L]


def _refine_max(result: SimulationResult, t_grid: np.ndarray, w: np.ndarray, sign: float):
    i = int(np.argmax(sign * w))
    lo, hi = t_grid[max(i - 1, 0)], t_grid[min(i + 1, t_grid.size - 1)]

    def f(t):
        return -sign * _omega_l(result, [t])[0]

    _, fmin = golden_min(f, lo, hi, xtol=1e-10 * max(1.0, abs(hi)))
    return float(max(sign * w[i], -fmin) * sign)


def stick_slip_metrics(result: SimulationResult, samples: int = 20001) -> CycleMetrics:
    """Metrics of the last complete cycle between two stick onsets of the lower disc.

    Raises ValueError if the run has fewer than two stick onsets (no stick-slip).
    """
    onsets = result.event_times("stick_lower")
    if onsets.size < 2:
        raise ValueError(f"need two stick onsets of the lower disc, the run has {onsets.size}: "
                         "no stick-slip limit cycle (yet)")
    t0, t1 = float(onsets[-2]), float(onsets[-1])
    ts = np.linspace(t0, t1, samples)
    w = _omega_l(result, ts)
    releases = result.event_times("slip_lower")
    rel = releases[(releases > t0) & (releases < t1)]
    stick = float(rel[0] - t0) if rel.size else float("nan")
    return CycleMetrics(period=t1 - t0, omega_l_max=_refine_max(result, ts, w, 1.0),
                        omega_l_min=_refine_max(result, ts, w, -1.0), stick_duration=stick,
                        t_start=t0, n_cycles=int(onsets.size - 1))
