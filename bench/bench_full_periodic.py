"""The full model's coupling-induced periodic branch p4 and its period doublings
(thesis section 5.2, figures 5.6 and 5.9-5.12; issue 3).

Locates the supercritical Hopf point F of the full configuration (table 5.1) near 8.72 V,
starts the periodic branch p4 there (``orbit_from_hopf``) and continues it upward in u
over ``--range`` (default 8.72-9.2 V) with ``continue_periodic``. Prints every branch
(origin, number of points, p-range, why it ended), every located bifurcation (period
doublings with the multiplier at -1 and the period), the multipliers at each located
period-doubling point, the number of flow runs and the wall time.

``--doublings N`` follows the period-doubled branches (``PeriodicSettings.double_period``)
up to N levels deep (the cascade p4 -> p5 -> p6 of figure 5.9); 0 (default) stops at the
first period doubling of each branch. Each doubled branch is followed up to its own
period doubling (``doubled_to_doubling``; ``--whole-doubled`` to the end of the range).
With two or more doublings the cascade's PD values, their intervals and the ratios of
successive intervals (Feigenbaum's delta is their limit, 4.6692...) are printed.

Run: ``nice -n 19 .venv/bin/python bench/bench_full_periodic.py [--doublings 1]``.
Always exits 0: it is a report, not a test.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_shooting import hopf_point, runs_counter

from drill_sim import load_parameters
from drill_sim.periodic.branches import PeriodicSettings, continue_periodic, orbit_from_hopf


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--range", nargs=2, type=float, default=(8.72, 9.2), metavar=("LO", "HI"),
                    help="u range in V (default 8.72 9.2)")
    ap.add_argument("--doublings", type=int, default=0,
                    help="levels of period-doubled branches to follow (default 0)")
    ap.add_argument("--max-points", type=int, default=150,
                    help="points per branch segment (default 150)")
    ap.add_argument("--easy", type=int, default=PeriodicSettings.easy,
                    help="corrector iterations after which the step grows (default "
                         f"{PeriodicSettings.easy}; the diagram uses 5)")
    ap.add_argument("--max-iter", type=int, default=PeriodicSettings.max_iter,
                    help="corrector iterations per attempt (default "
                         f"{PeriodicSettings.max_iter}; the diagram uses 8)")
    ap.add_argument("--rtol", type=float, default=PeriodicSettings.rtol,
                    help="integrator rtol of the shooting runs (default "
                         f"{PeriodicSettings.rtol:g})")
    ap.add_argument("--whole-doubled", action="store_true",
                    help="follow each doubled branch to the end of the range")
    args = ap.parse_args()
    params = load_parameters("full")
    t0 = time.perf_counter()
    u_F, eq, q, omega = hopf_point(params, 8.5, 8.75)
    print(f"Hopf point F: u = {u_F:.9f} V, omega = {omega:.6f} rad/s "
          f"(period {2 * np.pi / omega:.6f} s), {time.perf_counter() - t0:.2f} s")
    settings = PeriodicSettings(max_points=args.max_points,
                                double_period=args.doublings > 0,
                                max_doublings=max(args.doublings, 0),
                                doubled_to_doubling=not args.whole_doubled,
                                easy=args.easy, max_iter=args.max_iter,
                                rtol=args.rtol)
    count = runs_counter()
    t0 = time.perf_counter()
    res = continue_periodic(params, orbit_from_hopf(params, u_F, eq, q, omega, amplitude=0.01),
                            p_range=tuple(args.range), directions=(+1,), settings=settings)
    wall = time.perf_counter() - t0
    n_pts = sum(len(b.points) for b in res.branches)
    print(f"periodic branches from F over u in [{args.range[0]}, {args.range[1]}] V: "
          f"{len(res.branches)} branches, {n_pts} points, {count['n']} flow runs, "
          f"{wall:.1f} s wall ({wall / max(n_pts, 1):.2f} s per point)")
    for i, b in enumerate(res.branches):
        stable = sum(pt.stable for pt in b.points)
        print(f"  branch {i} ({b.origin}): {len(b.points)} points ({stable} stable), "
              f"u = {b.points[0].p:.6f} .. {b.points[-1].p:.6f} V, period "
              f"{b.points[0].period:.6f} .. {b.points[-1].period:.6f} s; end: {b.end}")
    for bf in res.bifurcations:
        extra = {k: round(float(v), 9) for k, v in bf.data.items()
                 if k in ("period", "multiplier")}
        print(f"  {bf.type:18s} u = {bf.p:.7f} V  (branch {bf.branch}) {extra}")
        if bf.type == "period_doubling" and bf.branch is not None:
            b = res.branches[bf.branch]
            # nearest in u among the points of about its period (the branch folds back)
            T = bf.data.get("period", np.nan)
            k = int(np.argmin([abs(pt.p - bf.p) + abs(pt.period - T) / T for pt in b.points]))
            mu = ", ".join(f"{m.real:+.5f}{m.imag:+.5f}j"
                           for m in sorted(b.points[k].multipliers, key=lambda m: m.real))
            print(f"      multipliers of the branch point nearest it (u = {b.points[k].p:.6f} "
                  f"V): [{mu}]")
    for m in res.messages:
        print(f"  {m}")
    cascade(res)


def cascade(res):
    """The first period doubling of each level (p4, then each doubled branch from the
    one before), their intervals and the ratios of successive intervals."""
    levels = []
    for i, b in enumerate(res.branches):
        pds = sorted((bf.p, bf.data.get("period", np.nan)) for bf in res.bifurcations
                     if bf.type == "period_doubling" and bf.branch == i)
        if pds and (i == 0 or b.origin == "period_doubling"):
            levels.append((pds[0][1], pds[0][0]))
    if len(levels) < 2:
        return
    print("cascade (first period doubling of each level):")
    for k, (T, p) in enumerate(levels):
        print(f"  period-{2 ** k} orbit doubles at u = {p:.7f} V (its period there "
              f"{T:.4f} s)")
    d = np.diff([p for _, p in levels])
    print("  intervals between successive doublings: "
          + ", ".join(f"{x:.7f} V" for x in d))
    if d.size >= 2:
        print("  ratios of successive intervals: "
              + ", ".join(f"{a / b:.3f}" for a, b in zip(d[:-1], d[1:], strict=True))
              + "  (Feigenbaum's delta: 4.669)")


if __name__ == "__main__":
    main()
