"""Speed benchmark: fast integrator vs the scipy solve_ivp baseline, as whole processes.

    .venv/bin/python bench/bench_simulate.py [--repeat 5] [--duration 1000] [--voltage 3.0]

For each configuration (torsional, full) the baseline (``--integrator
reference``: solve_ivp DOP853 per phase with terminal events, rtol 1e-10) and
the fast integrator (built-in lean Runge-Kutta stepper: the simulator's default
pair, RK45 torsional / DOP853 full, at the CLI's default rtol)
are run as separate processes of bench/simulate_run.py, alternating, R times
each. Each run is timed end-to-end with time.perf_counter around
subprocess.run: interpreter start, imports, parameter loading, the simulation
and the cycle metrics. An "empty" process (``python -c "import
drill_sim.simulate.simulator"``) shows the fixed start-up cost both pay.

Printed: median (min-max) whole-process seconds, the ratio baseline/fast of
the medians, the relative differences of the limit-cycle period and max
omega_l between fast and baseline, PASS/FAIL against the targets (ratio >= 5,
agreement <= 1e-4), step and RHS counts, and "where the time goes": the fast
simulation of each configuration once in-process under cProfile.

Always exits 0: it is a report, not a test.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import pstats
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
RUN = HERE / "simulate_run.py"
CONFIGS = ("torsional", "full")
TARGET_RATIO = 5.0
TARGET_AGREEMENT = 1e-4
BASELINE_RTOL = 1e-10

if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import simulate_run  # noqa: E402  (bench/simulate_run.py)


def child_env() -> dict:
    env = dict(os.environ)
    env["MPLBACKEND"] = "Agg"
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    return env


def timed(cmd: list[str], env: dict) -> tuple[float, str]:
    """Whole-process wall time of cmd and its stdout."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    return elapsed, proc.stdout


def run_cmd(config: str, integrator: str, args, rtol: float | None) -> list[str]:
    cmd = [sys.executable, str(RUN), "--config", config, "--integrator", integrator,
           "--voltage", repr(args.voltage), "--duration", repr(args.duration)]
    if rtol is not None:
        cmd += ["--rtol", repr(rtol)]
    return cmd


def load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


def spread(xs: list[float]) -> str:
    return f"{statistics.median(xs):7.3f} ({min(xs):.3f}-{max(xs):.3f})"


# ------------------------------------------------------------------ profile grouping
GROUPS = ("RK stages", "right-hand side", "event location", "bookkeeping")


def _anchor(func) -> str | None:
    """Fixed group of a profiled function, or None: inherit from its callers."""
    path, _, name = func
    path = path.replace("\\", "/")
    if path.endswith("drill_sim/simulate/rk.py"):
        if name == "step":
            return "RK stages"
        if name in ("evaluate", "dense_coefficients", "interpolate"):
            return "event location"   # dense output, used to locate events
        if name in ("initial_step", "accepted_factor", "rejected_factor"):
            return "bookkeeping"      # step-size control
        return None
    if path.endswith("drill_sim/model/models.py") and name == "rhs":
        return "right-hand side"
    if path.endswith("drill_sim/simulate/simulator.py"):
        if name == "fun":             # the counting closure of _phase_function around rhs
            return "right-hand side"
        if name in ("_find_event", "_root", "<lambda>", "slope", "gT", "state"):
            return "event location"
        if name in ("upper_holding", "lower_holding"):
            return None               # event checks and mode decisions both use them
        if name.startswith("<"):
            return None
        return "bookkeeping"
    if path.endswith("drill_sim/simulate/roots.py") and name == "brent_root":
        return "event location"
    if "scipy/optimize" in path and name == "brentq":
        return "event location"
    return None


def group_shares(stats: pstats.Stats) -> dict:
    """Seconds of tottime per group. A function without an anchor (numpy, builtins,
    list comprehensions, model helpers) is split over its callers' groups in
    proportion to the tottime each caller accounts for."""
    raw = stats.stats
    memo: dict = {}

    def share(func, stack=()):
        if func in memo:
            return memo[func]
        g = _anchor(func)
        if g is not None:
            out = {g: 1.0}
        elif func in stack:
            out = {"bookkeeping": 1.0}
        else:
            callers = raw[func][4] if func in raw else {}
            weights = {c: v[2] for c, v in callers.items()}
            total = sum(weights.values())
            if total <= 0:
                weights = {c: v[1] for c, v in callers.items()}
                total = sum(weights.values())
            out = {}
            if total <= 0:
                out = {"bookkeeping": 1.0}
            else:
                for c, w in weights.items():
                    for gg, f in share(c, stack + (func,)).items():
                        out[gg] = out.get(gg, 0.0) + f * w / total
        memo[func] = out
        return out

    seconds = dict.fromkeys(GROUPS, 0.0)
    for func, (_, _, tt, _, _) in raw.items():
        for g, f in share(func).items():
            seconds[g] += tt * f
    return seconds


def profile_fast(config: str, args, top: int) -> None:
    from drill_sim.measure.cycles import stick_slip_metrics
    from drill_sim.model.models import make_model
    from drill_sim.model.parameters import load_parameters
    from drill_sim.simulate.simulator import simulate

    model = make_model(load_parameters(config))
    rtol = fast_rtol(args)
    t0 = time.perf_counter()
    first = simulate(model, args.duration, args.voltage, rtol=rtol)
    plain = time.perf_counter() - t0
    t0 = time.perf_counter()
    stick_slip_metrics(first)
    t_metrics = time.perf_counter() - t0
    prof = cProfile.Profile()
    prof.enable()
    result = simulate(model, args.duration, args.voltage, rtol=rtol)
    prof.disable()
    stats = pstats.Stats(prof, stream=io.StringIO())
    total = sum(v[2] for v in stats.stats.values())
    sim = result.simulator
    print(f"\n[{config}] fast, rtol {rtol:g}: simulate {plain:.3f} s unprofiled, "
          f"{total:.3f} s under cProfile; {sim.n_steps} steps, {sim.n_rejected} rejected, "
          f"{sim.n_rhs} RHS calls, {len(result.events)} events")
    print(f"  after simulate (unprofiled): stick_slip_metrics {t_metrics:.3f} s "
          f"(dense output of the last cycle); method {sim.method.name}")
    rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:top]
    print(f"  {'tottime s':>9} {'share':>6} {'calls':>9}  function")
    for (path, line, name), (_, nc, tt, _, _) in rows:
        short = path
        for marker in ("drill_sim/", "scipy/", "numpy/"):
            if marker in path:
                short = path[path.index(marker):]
                break
        where = f"{short}:{line}({name})" if line else name
        print(f"  {tt:9.3f} {tt / total:6.1%} {nc:9d}  {where}")
    groups = group_shares(stats)
    print("  grouped: " + ", ".join(f"{g} {s / total:.0%}" for g, s in groups.items()))


def fast_rtol(args) -> float:
    from drill_sim.simulate.simulator import DEFAULT_RTOL

    return args.fast_rtol or DEFAULT_RTOL


# ------------------------------------------------------------------ main
def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=5, help="runs per integrator and config")
    p.add_argument("--duration", type=float, default=1000.0, help="simulated time, s")
    p.add_argument("--voltage", type=float, default=3.0, help="V")
    p.add_argument("--fast-rtol", type=float, default=None,
                   help="rtol of the fast integrator (default: the CLI default, "
                        "drill_sim.simulate.simulator.DEFAULT_RTOL)")
    p.add_argument("--top", type=int, default=12, help="functions shown per profile")
    p.add_argument("--no-profile", action="store_true", help="skip the cProfile part")
    args = p.parse_args(argv)
    env = child_env()

    print(f"bench_simulate: {args.duration:g} s at {args.voltage:g} V, {args.repeat} "
          f"whole-process runs per integrator and config, alternating")
    print(f"python {sys.version.split()[0]} ({sys.executable}), nproc {os.cpu_count()}, "
          f"{time.strftime('%Y-%m-%d %H:%M:%S')}, load average {load()}")
    version = simulate_run.code_version()
    print(f"code: {version}")
    print(f"baseline: reference (solve_ivp DOP853, event-driven), rtol {BASELINE_RTOL:g}; "
          f"fast: drill_sim.simulate.simulator lean stepper, rtol {fast_rtol(args):g}")

    empty_cmd = [sys.executable, "-c", "import drill_sim.simulate.simulator"]
    empty_ref_cmd = [sys.executable, "-c", "import drill_sim.simulate.reference"]
    timed(empty_cmd, env)   # warm the file cache before anything is measured
    timed(empty_ref_cmd, env)
    empty, empty_ref = [], []
    res = {}
    for config in CONFIGS:
        times = {"reference": [], "fast": []}
        lines = {}
        for _ in range(args.repeat):
            empty.append(timed(empty_cmd, env)[0])
            empty_ref.append(timed(empty_ref_cmd, env)[0])
            for integrator, rtol in (("reference", BASELINE_RTOL), ("fast", args.fast_rtol)):
                dt, out = timed(run_cmd(config, integrator, args, rtol), env)
                times[integrator].append(dt)
                lines.setdefault(integrator, []).append(json.loads(out.strip().splitlines()[-1]))
        res[config] = (times, lines)

    print(f"\nempty process (python -c 'import drill_sim.simulate.simulator'): {spread(empty)} s "
          f"median (min-max) over {len(empty)}")
    print(f"empty process (python -c 'import drill_sim.simulate.reference'): {spread(empty_ref)} s "
          "(+ scipy.integrate, which only the baseline imports)")
    print("\nwhole-process wall time, s: median (min-max)")
    hdr = (f"{'config':<10} {'baseline':>22} {'fast':>22} {'ratio':>6} {'d period':>9} "
           f"{'d w_l max':>9}  verdict")
    print(hdr)
    print("-" * len(hdr))
    for config, (times, lines) in res.items():
        ref, fast = lines["reference"][0], lines["fast"][0]
        ratio = statistics.median(times["reference"]) / statistics.median(times["fast"])
        dp = rel(fast["period"], ref["period"])
        dw = rel(fast["omega_l_max"], ref["omega_l_max"])
        ok_ratio = ratio >= TARGET_RATIO
        ok_acc = max(dp, dw) <= TARGET_AGREEMENT
        verdict = (f"speed {'PASS' if ok_ratio else 'FAIL'} (>= {TARGET_RATIO:g}x), "
                   f"agreement {'PASS' if ok_acc else 'FAIL'} (<= {TARGET_AGREEMENT:g})")
        print(f"{config:<10} {spread(times['reference']):>22} {spread(times['fast']):>22} "
              f"{ratio:5.2f}x {dp:9.2e} {dw:9.2e}  {verdict}")

    print("\nper run (from the JSON lines; simulate s = perf_counter around simulate only)")
    print(f"{'config':<10} {'integrator':<10} {'rtol':>6} {'period s':>16} {'omega_l_max':>16} "
          f"{'steps':>7} {'rej':>5} {'RHS':>8} {'events':>6} {'simulate s':>10} "
          f"{'rest s':>7} {'max_step':>8}")
    med_empty = statistics.median(empty)
    for config, (times, lines) in res.items():
        for integrator in ("reference", "fast"):
            d = lines[integrator][0]
            sims = [x["simulate_seconds"] for x in lines[integrator]]
            same = all((x["period"], x["n_steps"]) == (d["period"], d["n_steps"])
                       for x in lines[integrator])
            rest = statistics.median(times[integrator]) - statistics.median(sims) - med_empty
            print(f"{config:<10} {integrator:<10} {d['rtol']:6.0e} {d['period']:16.12f} "
                  f"{d['omega_l_max']:16.12f} {d['n_steps']:7d} {d['n_rejected']:5d} "
                  f"{d['n_rhs']:8d} {d['n_events']:6d} {statistics.median(sims):10.3f} "
                  f"{rest:7.3f} {d['max_step']:8g}"
                  + ("" if same else "  (runs differ: code changed during the run?)"))
        sim_ratio = (statistics.median(x["simulate_seconds"] for x in lines["reference"])
                     / statistics.median(x["simulate_seconds"] for x in lines["fast"]))
        print(f"{'':<10} simulate-only ratio baseline/fast {sim_ratio:.2f}x")
    print("rest s = median whole process - median simulate - median empty process "
          "(extra imports, parameters, cycle metrics, exit)")

    mid = simulate_run.code_version()
    if mid != version:
        print(f"\nWARNING: drill_sim/ changed during the timed runs (now {mid}); the table "
              "mixes code versions, run again")
    if not args.no_profile:
        print("\nwhere the time goes: fast integrator in-process under cProfile "
              "(tottime; cProfile adds per-call overhead, so shares of call-heavy code "
              "are inflated)")
        print("groups: RK stages = rk.step; right-hand side = models.py rhs + the counting "
              "closure in simulator._phase_function; event location = _find_event, _root, "
              "brentq, dense output; bookkeeping = the rest (numpy/builtins split over "
              "their callers)")
        for config in CONFIGS:
            profile_fast(config, args, args.top)
    print(f"\nload average at the end {load()} (other processes on this machine skew the "
          "timings; compare medians of several runs)")
    after = simulate_run.code_version()
    if after != mid:
        print(f"\nWARNING: drill_sim/ changed during the profiling (now {after}); "
              "the profiles are of another code version than the table")
    return 0


if __name__ == "__main__":
    sys.exit(main())
