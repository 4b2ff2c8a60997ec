"""Accuracy: tolerance sweep of the reference itself, then the fast integrator against it.

    .venv/bin/python bench/accuracy_sweep.py [--duration 300] [--voltage 3.0]

1. The reference (solve_ivp DOP853 per phase, terminal events) at rtol 1e-8 ...
   1e-12, both configurations: the period and max omega_l of the last
   stick-slip cycle (drill_sim.measure.cycles.stick_slip_metrics) with 12 significant
   digits and their relative difference to the rtol-1e-12 run. If the
   differences shrink with rtol, the rtol-1e-10 reference is converged to
   about its difference from 1e-12.
2. The fast integrator at rtol 1e-4 ... 1e-8 against the reference at
   rtol 1e-10: relative differences, steps, RHS calls and the simulate time
   (perf_counter around simulate only).

In-process; 300 s is enough for the limit cycle to settle (the last cycle is
measured). Always exits 0: it is a report.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from simulate_run import code_version, run  # noqa: E402

CONFIGS = ("torsional", "full")
REF_RTOLS = (1e-8, 1e-9, 1e-10, 1e-11, 1e-12)
FAST_RTOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
TARGET = 1e-4


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def print_head(title: str, columns: str) -> None:
    """A table's title and header: the columns of :func:`shared_cells`, then ``columns``."""
    print(title)
    hdr = (f"{'config':<10} {'rtol':>6} {'period s':>18} {'omega_l_max rad/s':>18} "
           f"{'d period':>9} {'d w_l max':>9} {columns}")
    print(hdr)
    print("-" * len(hdr))


def shared_cells(config: str, rtol: float, r: dict, ref: dict) -> str:
    """config, rtol, the period and max omega_l of run r and their relative differences
    to run ref."""
    return (f"{config:<10} {rtol:6.0e} {r['period']:18.12g} {r['omega_l_max']:18.12g} "
            f"{rel(r['period'], ref['period']):9.2e} "
            f"{rel(r['omega_l_max'], ref['omega_l_max']):9.2e}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=300.0, help="simulated time, s")
    p.add_argument("--voltage", type=float, default=3.0, help="V")
    args = p.parse_args(argv)
    print(f"accuracy_sweep: {args.duration:g} s at {args.voltage:g} V, python "
          f"{sys.version.split()[0]}, {time.strftime('%Y-%m-%d %H:%M:%S')}")
    version = code_version()
    print(f"code: {version}")

    refs = {}
    print_head("\n1. reference (solve_ivp DOP853) tolerance sweep; d = relative difference "
               "to rtol 1e-12", f"{'cycles':>6} {'steps':>7} {'RHS':>8} {'simulate s':>10}")
    for config in CONFIGS:
        rows = {rt: run(config, "reference", args.voltage, args.duration, rt)
                for rt in REF_RTOLS}
        best = rows[min(REF_RTOLS)]
        for rt, r in rows.items():
            print(f"{shared_cells(config, rt, r, best)} {r['n_cycles']:6d} "
                  f"{r['n_steps']:7d} {r['n_rhs']:8d} {r['simulate_seconds']:10.3f}")
        refs[config] = rows[1e-10]

    print_head("\n2. fast integrator (the simulator's default pair: RK45 torsional, DOP853 "
               "full) against the reference at rtol 1e-10",
               f"{'steps':>7} {'rej':>5} {'RHS':>8} {'simulate s':>10}  <= {TARGET:g}")
    for config in CONFIGS:
        ref = refs[config]
        for rt in FAST_RTOLS:
            r = run(config, "fast", args.voltage, args.duration, rt)
            dp, dw = rel(r["period"], ref["period"]), rel(r["omega_l_max"], ref["omega_l_max"])
            print(f"{shared_cells(config, rt, r, ref)} {r['n_steps']:7d} {r['n_rejected']:5d} "
                  f"{r['n_rhs']:8d} {r['simulate_seconds']:10.3f}  "
                  f"{'PASS' if max(dp, dw) <= TARGET else 'FAIL'}")
    if code_version() != version:
        print("\nWARNING: drill_sim/ changed during the run; the figures mix code versions")
    return 0


if __name__ == "__main__":
    sys.exit(main())
