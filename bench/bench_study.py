"""Throughput of ``drill-sim study`` on Dask: points per second, parallel efficiency from
1 to 2 workers, the scheduler's overhead per point, and the time of a figure-5.15 map at
the thesis's resolution extrapolated from measured per-point times.

    nice -n 19 .venv/bin/python bench/bench_study.py [--points 16] [--simulated 200] [--trivial 200]
        [--map-sample 8] [--thesis-grid 51x101]

1. **Efficiency.** A grid of ``--points`` steady-state points of the torsional model
   (``--simulated`` s, default 200, simulated from rest at voltages 0.5-4.5 V,
   classified): run on an embedded LocalCluster of 1 worker, then of 2 (the cluster is
   started and its workers prepared before the clock runs: that start-up is reported
   apart). Efficiency = T(1) / (2 T(2)); target >= 80 %.
2. **Scheduler overhead.** ``--trivial`` points whose task takes milliseconds (the
   marker u_Ep at a voltage): (wall x workers - sum of the points' own seconds) / points
   is what Dask and the Parquet writes cost per point.
3. **Figure 5.15.** ``--map-sample`` points of config/studies/fig5_15_region_map.yaml's
   task (full model, 60 s settle + 30 s classified) spread over its plane, timed one by
   one in this process; their mean time, times the thesis-resolution grid
   (``--thesis-grid``, Delta m values x voltages; the thesis does not state its grid,
   51 x 101 = 0.1 kg x 0.05 V steps is our reading of the figure) gives the estimate on 2
   cores and on a 64-core cluster at the measured efficiency.

Prints ``uptime`` before and after: the machine is shared, and the other users' load
lowers the efficiency. Always exits 0: it is a report, not a test.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from drill_sim.study import store  # noqa: E402
from drill_sim.study.points import study_points  # noqa: E402
from drill_sim.study.runner import _local_cluster, run_study  # noqa: E402
from drill_sim.study.spec import load_spec, parse_spec  # noqa: E402
from drill_sim.study.tasks import prepare_worker, run_point  # noqa: E402


def uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def steady_spec(n: int, simulated: float) -> str:
    return f"""
name: bench_steady
config: torsional
grid:
  - parameter: u
    range: [0.5, 4.5, {n}]
task: {{kind: steady_state, settle: {simulated / 2}, record: {simulated / 2}}}
"""


def trivial_spec(n: int) -> str:
    return f"""
name: bench_trivial
config: torsional
grid:
  - parameter: u
    range: [0.2, 4.0, {n}]
task: {{kind: quantity, quantities: [u_Ep]}}
"""


def timed_run(text: str, workers: int) -> tuple[float, float, float, Path]:
    """(cluster start-up s, study wall s, sum of the points' seconds, folder)."""
    from distributed import Client

    out = Path(tempfile.mkdtemp(prefix="bench_study_")) / "out"
    t0 = time.perf_counter()
    cluster = _local_cluster(workers)
    client = Client(cluster)
    client.wait_for_workers(workers)
    # the task's imports and the compiled kernel in each worker before the clock (what
    # run_study does first on its workers): start-up, not the points' time
    client.run(prepare_worker, parse_spec(text).task)
    start = time.perf_counter() - t0
    try:
        t1 = time.perf_counter()
        run_study(parse_spec(text), out, client=client)
        wall = time.perf_counter() - t1
    finally:
        client.close()
        cluster.close()
    own = sum(store.timings(out).values())
    return start, wall, own, out


def map_estimate(sample: int, grid: tuple[int, int], efficiency: float,
                 overhead: float) -> None:
    """Time ``sample`` points of the 5.15 spec here (wall and CPU seconds) and scale
    them to the thesis grid; ``overhead``: the scheduler's worker seconds per point."""
    spec = load_spec(ROOT / "config" / "studies" / "fig5_15_region_map.yaml")
    points = study_points(spec)
    step = max(1, len(points) // sample)
    chosen = points[::step][:sample]
    base = spec.base.as_dict()
    walls, cpus = [], []
    run_point(spec.task, base, chosen[0])        # imports, not timed
    for p in chosen:
        t, c = time.perf_counter(), time.process_time()
        rec = run_point(spec.task, base, p)
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        print(f"    point {p.id:4d} (added_mass {p.values['added_mass']:.1f} kg, "
              f"u {p.values['u']:.2f} V): {walls[-1]:.3f} s wall, {cpus[-1]:.3f} s CPU, "
              f"{rec.get('class')}")
    n = grid[0] * grid[1]
    print(f"  mean per point: {statistics.mean(walls):.3f} s wall, "
          f"{statistics.mean(cpus):.3f} s CPU (what an unloaded core takes)")
    for what, t in (("CPU", statistics.mean(cpus)), ("wall", statistics.mean(walls))):
        for cores in (2, 64):
            seconds = n * (t + overhead) / (cores * efficiency)
            print(f"  thesis grid {grid[0]} x {grid[1]} = {n} points, {cores:2d} cores, "
                  f"from the {what:4s} time + {1e3 * overhead:.0f} ms overhead per point at "
                  f"{100 * efficiency:.0f} % efficiency: {seconds:.0f} s "
                  f"({seconds / 60:.1f} min)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=16)
    ap.add_argument("--simulated", type=float, default=200.0,
                    help="s simulated per steady-state point (half settle, half recorded)")
    ap.add_argument("--trivial", type=int, default=200)
    ap.add_argument("--map-sample", type=int, default=8)
    ap.add_argument("--thesis-grid", default="51x101")
    args = ap.parse_args()
    grid = tuple(int(v) for v in args.thesis_grid.split("x"))
    print(f"before: {uptime()}")
    print(f"1. efficiency: {args.points} steady-state points (torsional, {args.simulated:g} s "
          "simulated each)")
    res = {}
    for w in (1, 2):
        start, wall, own, out = timed_run(steady_spec(args.points, args.simulated), w)
        res[w] = (wall, out, own / (w * wall))
        print(f"  {w} worker(s): {wall:.2f} s wall, {args.points / wall:.2f} points/s, "
              f"points' own time {own:.2f} s, workers busy {100 * own / (w * wall):.0f} % "
              f"of the wall time (cluster start-up {start:.1f} s, not counted)")
    t1, t2 = res[1][0], res[2][0]
    eff = t1 / (2 * t2)
    busy = res[2][2] / res[1][2]
    same = store.load(res[1][1]).equals(store.load(res[2][1]))
    print(f"  speed-up {t1 / t2:.2f}, efficiency {100 * eff:.0f} % (target >= 80 %); "
          f"tables identical: {same}")
    print(f"  busy fraction 2 workers / 1 worker: {100 * busy:.0f} % (what Dask loses; "
          "the wall-time efficiency also carries the other users' load, which changes "
          "between the two runs)")
    print(f"2. scheduler overhead: {args.trivial} trivial points on 2 workers")
    start, wall, own, _ = timed_run(trivial_spec(args.trivial), 2)
    overhead = max(0.0, (2 * wall - own) / args.trivial)
    print(f"  {wall:.2f} s wall, {args.trivial / wall:.1f} points/s, points' own time "
          f"{own:.3f} s: overhead {1e3 * overhead:.1f} ms per point (worker time lost to "
          "the scheduler, the transfers and the client's Parquet writes)")
    print(f"3. figure 5.15 at the thesis's resolution, from {args.map_sample} measured "
          "points of config/studies/fig5_15_region_map.yaml")
    map_estimate(args.map_sample, grid, eff, overhead)
    print(f"after: {uptime()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
