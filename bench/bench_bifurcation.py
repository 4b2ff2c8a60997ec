"""Speed of the bifurcation diagram, as whole processes of ``drill-sim bifurcation``.

    .venv/bin/python bench/bench_bifurcation.py [--skip-full] [--grid-step 0.1] [--keep DIR]

1. **Torsional, 0-5 V** (target < 60 s): ``python -m drill_sim bifurcation --config
   torsional --range 0 5 --json ...`` with all branches (equilibria, Hopf points, the
   periodic branches p1, p2, p3, the discontinuous folds D, E).
2. **Full, 0-12 V** (target < 15 min): the same with ``--config full --range 0 12``.
3. **Baseline, in the same run**: the brute-force diagram an experimenter would compute
   by simulation: at every ``--grid-step`` volts simulate from rest until the transients
   die out (``--settle`` s) and classify the steady state (stick-slip cycle metrics or
   the equilibrium), also as one whole process (``bench/bifurcation_baseline.py``). It
   sees only the attractors reached from rest, at grid resolution; the diagram sees every
   branch, stable or not, with its bifurcation points located to 1e-6 V. The ratio
   baseline / diagram of the wall times is printed.

Wall time (time.perf_counter around subprocess.run) and the children's CPU time
(resource.getrusage) are both printed: on a loaded machine the wall time can be several
times the CPU time. Always exits 0: it is a report, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
TARGETS = {"torsional": 60.0, "full": 15 * 60.0}
RANGES = {"torsional": (0.0, 5.0), "full": (0.0, 12.0)}


def child_env() -> dict:
    env = dict(os.environ)
    env["MPLBACKEND"] = "Agg"
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def timed(cmd: list[str], timeout: float | None = None
          ) -> tuple[float, float, subprocess.CompletedProcess]:
    """Wall and CPU seconds of a child process, and its result (return code -9 and the
    reason in stderr if it ran past ``timeout`` seconds and was stopped)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, env=child_env(), capture_output=True, text=True, cwd=ROOT,
                              timeout=timeout)
    except subprocess.TimeoutExpired as exc:
        proc = subprocess.CompletedProcess(cmd, -9, exc.stdout or "",
                                           f"stopped after {timeout:.0f} s wall (not finished)")
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc


def diagram_run(config: str, out_dir: Path, timeout: float | None = None) -> dict:
    a, b = RANGES[config]
    js = out_dir / f"{config}.json"
    cmd = [sys.executable, "-m", "drill_sim", "bifurcation", "--config", config, "--range",
           str(a), str(b), "--json", str(js), "--plot", str(out_dir / f"{config}.png")]
    wall, cpu, proc = timed(cmd, timeout)
    found = {"wall": wall, "cpu": cpu, "rc": proc.returncode, "stdout": proc.stdout,
             "stderr": proc.stderr}
    if proc.returncode == 0:
        doc = json.loads(js.read_text())
        found["branches"] = [(br["kind"], br["label"], len(br["points"])) for br in
                             doc["branches"]]
        found["bifurcations"] = [(bf["label"], bf["type"], bf.get("subtype"), bf["u"])
                                 for bf in doc["bifurcations"]]
    return found


def baseline_run(config: str, step: float, settle: float) -> dict:
    a, b = RANGES[config]
    cmd = [sys.executable, str(HERE / "bifurcation_baseline.py"), "--config", config,
           "--range", str(a), str(b), "--step", str(step), "--settle", str(settle)]
    wall, cpu, proc = timed(cmd)
    return {"wall": wall, "cpu": cpu, "rc": proc.returncode, "stdout": proc.stdout,
            "stderr": proc.stderr}


def report(config: str, d: dict, base: dict) -> None:
    a, b = RANGES[config]
    print(f"== {config} model, u in [{a:g}, {b:g}] V ==")
    if d["rc"] != 0:
        print(f"  diagram FAILED (exit {d['rc']}) after {d['wall']:.1f} s wall, "
              f"{d['cpu']:.1f} s CPU: {d['stderr'].strip()[-400:]}")
    else:
        print(f"  diagram: {d['wall']:.1f} s wall, {d['cpu']:.1f} s CPU "
              f"(target < {TARGETS[config]:.0f} s wall: "
              f"{'PASS' if d['wall'] < TARGETS[config] else 'FAIL'})")
        for kind, label, n in d["branches"]:
            print(f"    branch {label:>4} {kind:<11} {n:5d} points")
        for label, kind, sub, u in sorted(d["bifurcations"], key=lambda x: x[3]):
            print(f"    {label or '-':>5} {kind}{' ' + sub if sub else ''} at u = {u:.7g} V")
    if base["rc"] != 0:
        print(f"  baseline FAILED: {base['stderr'].strip()[-400:]}")
    else:
        print(f"  baseline (simulate to steady state on a grid): {base['wall']:.1f} s wall, "
              f"{base['cpu']:.1f} s CPU")
        for line in base["stdout"].strip().splitlines():
            print(f"    {line}")
        if d["rc"] == 0:
            print(f"  ratio baseline / diagram (wall): {base['wall'] / d['wall']:.2f}; "
                  f"(CPU): {base['cpu'] / max(d['cpu'], 1e-9):.2f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-full", action="store_true", help="torsional model only")
    ap.add_argument("--timeout", type=float, default=None,
                    help="stop a diagram run after this many wall seconds (default: 3x its "
                         "target)")
    ap.add_argument("--keep", default=None,
                    help="folder to keep the diagrams' JSON and PNG in (default: discarded)")
    ap.add_argument("--grid-step", type=float, default=0.1,
                    help="voltage step of the brute-force baseline, V (default 0.1)")
    ap.add_argument("--settle", type=float, default=150.0,
                    help="simulated time per baseline voltage, s (default 150)")
    args = ap.parse_args(argv)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} "
          "cores (other processes share the machine: compare CPU times too)")
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(args.keep) if args.keep else Path(tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        for config in ("torsional",) + (() if args.skip_full else ("full",)):
            d = diagram_run(config, out_dir, args.timeout or 3 * TARGETS[config])
            base = baseline_run(config, args.grid_step, args.settle)
            report(config, d, base)
    return 0


if __name__ == "__main__":
    sys.exit(main())
