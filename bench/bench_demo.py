"""Wall time of the main job: ``./scripts/demo`` (or the demo module) as a whole process.

    .venv/bin/python bench/bench_demo.py [--script] [-- DEMO ARGS...]

Runs ``python -m drill_rig.demo --output TMP`` (with ``--script``: ``./scripts/demo``,
which also runs scripts/setup) as a child process and prints its wall time, the
simulated time per plant and the ratio of the two (the demo's real-time factor), and,
as the baseline measured in the same run, the time the pure simulation core needs for
the same sweep plan (``drill_sim.experiment.sweep.simulate_plan``, both directions, no ROS).
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def baseline(demo_args) -> tuple[float, float]:
    """(seconds for simulate_plan of the demo's plan, simulated seconds per plant)."""
    from drill_rig import demo
    from drill_sim import load_parameters, make_model
    from drill_sim.experiment.sweep import (
        parse_perturbations,
        parse_voltages,
        plan_sweep,
        simulate_plan,
        split_plan,
    )

    a = demo._parser().parse_args(demo_args)
    plan = plan_sweep(parse_voltages(a.voltages), ("up", "down"), settle=a.settle,
                      record=a.record, record_low=a.record_low, first_settle=a.first_settle,
                      perturbation=parse_perturbations(a.perturb))
    plans = split_plan(plan, 2)
    t0 = time.perf_counter()
    configs = [c for c in a.configs.split(",") if c]
    for config in configs:
        model = make_model(load_parameters(config))
        for p in plans:
            simulate_plan(model, p, rate=a.rate)
    return time.perf_counter() - t0, len(configs) * max(p.duration for p in plans)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    demo_args = argv[argv.index("--") + 1:] if "--" in argv else []
    own = argv[:argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--script", action="store_true", help="time ./scripts/demo itself")
    args = ap.parse_args(own)
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "MPLBACKEND": "Agg"}
    with tempfile.TemporaryDirectory(prefix="bench_demo_") as tmp:
        out = Path(tmp) / "demo"
        cmd = ([str(ROOT / "scripts" / "demo")] if args.script
               else [sys.executable, "-m", "drill_rig.demo"]) + ["--output", str(out)] + \
            demo_args
        t0 = time.monotonic()
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.monotonic() - t0
        if proc.returncode != 0:
            print(proc.stdout[-2000:], proc.stderr[-2000:])
            print(f"demo failed with code {proc.returncode} after {wall:.0f} s")
            return 1
        summary = (out / "summary.txt").read_text()
    base, sim = baseline(demo_args)
    matches = re.findall(r"classes matching the model: (\d+) of (\d+)", summary)
    print(f"{'./scripts/demo' if args.script else 'python -m drill_rig.demo'}: {wall:.0f} s wall "
          f"(load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")
    print(f"  simulated per plant, over the configurations run one after the other: "
          f"{sim:.0f} s -> {sim / wall:.2f}x real time for the whole process (start-up, two "
          f"plants in parallel, diagram, plots included)")
    print(f"  baseline, the same plan on drill_sim alone (no ROS): {base:.1f} s "
          f"-> the node suite takes {wall / base:.0f}x as long")
    for got, total in matches:
        print(f"  classes matching the model: {got} of {total}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
