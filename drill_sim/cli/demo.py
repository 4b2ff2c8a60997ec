"""``drill-sim demo``: both configurations at a few voltages, CSVs and plots.

Voltages chosen to show each regime of figure 4.9 / 5.6 from rest: stuck
below u_Ep (4.7), stick-slip, and steady rotation above fold E.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from drill_sim.cli.common import (
    add_set,
    check_duration,
    check_samples,
    overrides,
    parse_positive,
)
from drill_sim.io.plotting import plot_time_series
from drill_sim.io.tables import truth_table, write_csv
from drill_sim.model.models import make_model
from drill_sim.model.parameters import RigParameters, load_parameters
from drill_sim.simulate.simulator import simulate

DEMO_VOLTAGES = (0.1, 1.0, 3.0, 5.0)   # V: stuck, stick-slip, stick-slip (coexisting), steady


def add_parser(sub) -> None:
    demo = sub.add_parser("demo", help="simulate both configurations at a few voltages")
    demo.add_argument("--config", action="append",
                      help="configuration(s) to run (repeatable; default: torsional and full)")
    add_set(demo, "override a parameter in every configuration (repeatable)")
    demo.add_argument("--output-dir", default=None, help="folder for CSVs and plots")
    demo.add_argument("--duration", default="100", help="simulated time per run, s")
    demo.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    sets = overrides(args)
    configs = [load_parameters(c, sets) for c in (args.config or ["torsional", "full"])]
    duration = parse_positive(args.duration, "--duration", "s")
    runs = len(configs) * len(DEMO_VOLTAGES)
    check_duration(duration * runs, f"--duration {duration:g} s for each of the {runs} runs,"
                                    " in all")
    check_samples(DEMO_RATE, duration, 12, rate_opt="the demo's sample rate")
    return run_demo(args.output_dir, duration, configs=configs)


#: samples per second in the demo's CSVs and plots, Hz
DEMO_RATE = 100.0


def run_demo(output_dir: str | None, duration: float = 100.0, rate: float = DEMO_RATE,
             configs: list[RigParameters] | None = None) -> int:
    """Simulate each configuration at DEMO_VOLTAGES from rest; write CSV + PNG per run
    and summary.csv (the steady state of the second half of each run)."""
    # here, not at the top: scipy.signal costs every other drill-sim command a second
    from drill_sim.measure.steady_state import classify

    out = Path(output_dir) if output_dir else Path("out") / time.strftime("demo-%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    if configs is None:
        configs = [load_parameters("torsional"), load_parameters("full")]
    for params in configs:
        config = params.model
        model = make_model(params)
        for u in DEMO_VOLTAGES:
            t0 = time.perf_counter()
            result = simulate(model, duration, u)
            tr = result.sample_rate(rate)
            cols = truth_table(tr, model.has_lateral, params.r_brake)
            stem = f"{config}_{u:.1f}V"
            write_csv(out / f"{stem}.csv", cols)
            plot_time_series(cols, out / f"{stem}.png", title=f"{config} model, u = {u:g} V")
            tail = tr.t >= duration / 2
            ss = classify(tr.t[tail], tr["omega_l"][tail],
                          cols["r"][tail] if "r" in cols else None)
            rows.append((config, u, ss, time.perf_counter() - t0))
            print(f"{config:9s} u = {u:3.1f} V: {ss.cls:12s} mean omega_l = {ss.mean:7.3f} rad/s"
                  + (f", period {ss.period:6.3f} s" if np.isfinite(ss.period) else "")
                  + f"  -> {stem}.csv, {stem}.png")
    with (out / "summary.csv").open("w") as fh:
        fh.write("config,voltage,class,omega_l_mean,omega_l_max_mean,omega_l_min_mean,period\n")
        for config, u, ss, _ in rows:
            fh.write(f"{config},{u},{ss.cls},{ss.mean:.6g},{ss.max_mean:.6g},"
                     f"{ss.min_mean:.6g},{ss.period:.6g}\n")
    print(f"demo output (CSV columns t, u, theta_u, theta_l, omega_u, omega_l, alpha, ...; "
          f"PNG time series; summary.csv) is in {out.resolve()}")
    return 0
