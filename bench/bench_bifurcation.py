"""Speed of the bifurcation diagram, as whole processes of ``drill-sim bifurcation``.

    nice -n 19 .venv/bin/python bench/bench_bifurcation.py [--skip-full] [--workers 2]
        [--compare-serial] [--grid-step 0.1] [--keep DIR]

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

4. **Serial against parallel**: the diagrams run with ``--workers N`` (default 2: the
   periodic starts, i.e. Hopf points and simulated orbits, in a process pool); the
   torsional one is also run with one worker in the same run (``--compare-serial``: the
   full one too), and the two JSON files are checked to hold the same diagram.

Printed per diagram: wall time (time.perf_counter around subprocess.run), the children's
CPU time (resource.getrusage; on a loaded machine the wall time can be several times the
CPU time), the load average before and after, every branch, every bifurcation with its u,
the depth to which period-doubling cascades were followed, and each periodic start's wall
and CPU time, flow runs and points. Always exits 0: it is a report, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import signal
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
    # own process group: a diagram's pool workers are stopped with it on a timeout
    child = subprocess.Popen(cmd, env=child_env(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, cwd=ROOT,
                             start_new_session=True)
    try:
        out, err = child.communicate(timeout=timeout)
        proc = subprocess.CompletedProcess(cmd, child.returncode, out, err)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        out, err = child.communicate()
        proc = subprocess.CompletedProcess(
            cmd, -9, out or "", f"{err or ''}stopped after {timeout:.0f} s wall (not finished)")
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, proc


def diagram_run(config: str, out_dir: Path, timeout: float | None = None,
                workers: int = 1) -> dict:
    a, b = RANGES[config]
    js = out_dir / f"{config}-w{workers}.json"
    cmd = [sys.executable, "-m", "drill_sim", "bifurcation", "--config", config, "--range",
           str(a), str(b), "--workers", str(workers), "--json", str(js), "--plot",
           str(out_dir / f"{config}-w{workers}.png")]
    load0 = os.getloadavg()[0]
    wall, cpu, proc = timed(cmd, timeout)
    found = {"wall": wall, "cpu": cpu, "rc": proc.returncode, "stdout": proc.stdout,
             "stderr": proc.stderr, "workers": workers, "load": (load0, os.getloadavg()[0])}
    if proc.returncode == 0:
        doc = json.loads(js.read_text())
        found["doc"] = doc
        found["branches"] = [(br["kind"], br["label"], len(br["points"]), br.get("origin"))
                             for br in doc["branches"]]
        found["bifurcations"] = [(bf["label"], bf["type"], bf.get("subtype"), bf["u"])
                                 for bf in doc["bifurcations"]]
        found["jobs"] = doc["settings"].get("jobs", [])
        found["depth"] = doc["settings"].get("max_doublings")
    return found


def same_diagram(d1: dict, d2: dict) -> bool:
    """Whether two runs' JSON hold the same branches, bifurcations and messages."""
    return all(d1["doc"][k] == d2["doc"][k] for k in ("branches", "bifurcations", "messages"))


def baseline_run(config: str, step: float, settle: float) -> dict:
    a, b = RANGES[config]
    cmd = [sys.executable, str(HERE / "bifurcation_baseline.py"), "--config", config,
           "--range", str(a), str(b), "--step", str(step), "--settle", str(settle)]
    wall, cpu, proc = timed(cmd)
    return {"wall": wall, "cpu": cpu, "rc": proc.returncode, "stdout": proc.stdout,
            "stderr": proc.stderr}


def report(config: str, d: dict, base: dict, serial: dict | None = None) -> None:
    a, b = RANGES[config]
    print(f"== {config} model, u in [{a:g}, {b:g}] V ==")
    if d["rc"] != 0:
        print(f"  diagram ({d['workers']} workers) FAILED (exit {d['rc']}) after "
              f"{d['wall']:.1f} s wall, {d['cpu']:.1f} s CPU, load average "
              f"{d['load'][0]:.1f} before / {d['load'][1]:.1f} after; what it reached:")
        for line in (d["stdout"].strip().splitlines()[-20:]
                     + d["stderr"].strip().splitlines()[-5:]):
            print(f"    {line}")
    else:
        print(f"  diagram ({d['workers']} workers): {d['wall']:.1f} s wall, {d['cpu']:.1f} s "
              f"CPU, load average {d['load'][0]:.1f} before / {d['load'][1]:.1f} after "
              f"(target < {TARGETS[config]:.0f} s wall: "
              f"{'PASS' if d['wall'] < TARGETS[config] else 'FAIL'})")
        for kind, label, n, origin in d["branches"]:
            print(f"    branch {label:>4} {kind:<11} {n:5d} points"
                  + (f"  (from {origin})" if kind == "periodic" else ""))
        for label, kind, sub, u in sorted(d["bifurcations"], key=lambda x: x[3]):
            print(f"    {label or '-':>5} {kind}{' ' + sub if sub else ''} at u = {u:.7g} V")
        print(f"    period-doubling cascades followed {d['depth']} levels deep (to period "
              f"{2 ** (d['depth'] or 0)})")
        print("    periodic starts (each a job of the pool):")
        for j in d["jobs"]:
            print(f"      {j['start']}: {j['outcome']}, {j['branches']} branches, "
                  f"{j['points']} points, {j['runs']} flow runs, {j['seconds']:.1f} s wall, "
                  f"{j['cpu']:.1f} s CPU")
    if serial is not None:
        if serial["rc"] != 0:
            print(f"  serial diagram (1 worker) FAILED (exit {serial['rc']}) after "
                  f"{serial['wall']:.1f} s wall: {serial['stderr'].strip()[-300:]}")
        else:
            print(f"  serial diagram (1 worker): {serial['wall']:.1f} s wall, "
                  f"{serial['cpu']:.1f} s CPU, load {serial['load'][0]:.1f} / "
                  f"{serial['load'][1]:.1f}")
            if d["rc"] == 0:
                print(f"  ratio serial / {d['workers']} workers (wall): "
                      f"{serial['wall'] / d['wall']:.2f}; same diagram: "
                      f"{'yes' if same_diagram(serial, d) else 'NO'}")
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
    ap.add_argument("--workers", type=int, default=2,
                    help="processes for the periodic starts (default 2)")
    ap.add_argument("--compare-serial", action="store_true",
                    help="run the full diagram with one worker too (the torsional one always)")
    args = ap.parse_args(argv)
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} "
          "cores (other processes share the machine: compare CPU times too)")
    with tempfile.TemporaryDirectory() as tmp:
        out_dir = Path(args.keep) if args.keep else Path(tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        for config in ("torsional",) + (() if args.skip_full else ("full",)):
            timeout = args.timeout or 3 * TARGETS[config]
            d = diagram_run(config, out_dir, timeout, args.workers)
            serial = None
            if args.workers > 1 and (config == "torsional" or args.compare_serial):
                serial = diagram_run(config, out_dir, timeout, 1)
            base = baseline_run(config, args.grid_step, args.settle)
            report(config, d, base, serial)
    return 0


if __name__ == "__main__":
    sys.exit(main())
