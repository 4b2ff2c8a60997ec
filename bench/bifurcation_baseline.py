"""Brute-force bifurcation diagram by simulation: the baseline of bench_bifurcation.py.

    python bench/bifurcation_baseline.py --config torsional --range 0 5 --step 0.1 --settle 150

At each voltage of the grid, simulate from rest for ``--settle`` s and classify the end:
the stick-slip cycle (period, max/min omega_l from the stick onsets,
drill_sim.measure.cycles.stick_slip_metrics) or the final speed (equilibrium or stuck). Prints
how many voltages ended in each class and where stick-slip was seen.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from drill_sim import load_parameters, make_model, simulate
from drill_sim.measure.cycles import stick_slip_metrics


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", required=True)
    ap.add_argument("--range", nargs=2, type=float, required=True)
    ap.add_argument("--step", type=float, default=0.1)
    ap.add_argument("--settle", type=float, default=150.0)
    args = ap.parse_args(argv)
    params = load_parameters(args.config, {"voltage_limit": 1e3})
    model = make_model(params)
    a, b = args.range
    grid = np.arange(a, b + 0.5 * args.step, args.step)
    classes = {"stuck": 0, "equilibrium": 0, "stick_slip": 0}
    stick_slip = []
    for u in grid:
        result = simulate(model, args.settle, float(u))
        try:
            m = stick_slip_metrics(result)
        except ValueError:
            m = None
        # a cycle only if it still runs at the end (not a transient before settling)
        if m is not None and m.t_start + 3.0 * m.period > args.settle:
            classes["stick_slip"] += 1
            stick_slip.append(u)
        elif abs(result.simulator.y[model.OMEGA_L]) < 1e-9:
            classes["stuck"] += 1
        else:
            classes["equilibrium"] += 1
    print(f"{grid.size} voltages, {args.settle:g} s each from rest: " +
          ", ".join(f"{k} {v}" for k, v in classes.items()))
    if stick_slip:
        print(f"stick-slip from rest between {min(stick_slip):.3g} and {max(stick_slip):.3g} V")
    return 0


if __name__ == "__main__":
    sys.exit(main())
