"""The compiled kernel against the scipy baseline and the Python step loop, in one run.

    .venv/bin/python bench/bench_kernel.py [--repeat 3] [--voltage 3.0] [--compile]
                                           [--only simulate|long|process|plant|profile|compile]

Prints, with the load average at the start and the end:

1. **Simulation only**, 1000 s at ``--voltage`` for both models, in one process after a
   1-s run that loads the kernel: the baseline (``ReferenceSimulator``: scipy
   ``solve_ivp`` DOP853, rtol 1e-10, what ``--integrator reference`` runs), the Python step
   loop (``Simulator.use_kernel = False``) and the compiled kernel, interleaved ``--repeat``
   times; the minima, the ratios baseline/kernel and Python/kernel, and the agreement of
   period and omega_l_max with the baseline.
2. **10,000 s of the full model** on the kernel (simulate only).
3. **Whole process** of ``drill-sim simulate --config torsional --duration 1000 --voltage 3
   --output ...`` (CSV at 100 Hz) with the kernel's cache warm: ``DRILL_SIM_KERNEL=auto``
   (the default: this short run stays on the Python loop), ``on`` and ``off``.
4. **The plant**: CPU seconds per simulated second of ``RigPlant.advance`` at 1 kHz,
   kernel and Python loop (``--checkout DIR``: also the plant of another checkout, e.g.
   ``git worktree add /tmp/before 09999a8``, the last commit before the kernel).
5. **Where the time goes** in a kernel run: cProfile of the remaining Python
   (cProfile slows call-heavy Python, so compare rows, not totals).

``--compile`` also measures the first-run compile time: ``python -m
drill_sim.simulate.warm`` into an empty ``NUMBA_CACHE_DIR`` (about a minute of
CPU; the machine's load shows in it).

Exits 0 whatever the figures; the machine is shared, so compare ratios of the same run.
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
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def env(kernel: str, **extra) -> dict:
    e = dict(os.environ, DRILL_SIM_KERNEL=kernel, PYTHONPATH=str(ROOT), **extra)
    e.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    # Python's default: byte-code cached (a machine that sets this recompiles every module
    # of every process, some 0.1-0.3 s a whole process)
    e.pop("PYTHONDONTWRITEBYTECODE", None)
    return e


def simulate_run(config: str, integrator: str, kernel: str, duration: float,
                 voltage: float) -> dict:
    out = subprocess.run([PY, str(ROOT / "bench" / "simulate_run.py"), "--config", config,
                          "--integrator", integrator, "--duration", str(duration),
                          "--voltage", str(voltage), "--warmup"],
                         env=env(kernel), capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def section_simulate(repeat: int, voltage: float) -> None:
    """In one process, interleaved (a load burst then hits all alike): the baseline, the
    Python step loop (Simulator.use_kernel = False), the kernel phase by phase with the
    events handled in Python (Simulator.compiled_events = False) and the kernel with its
    event loop (the default); min over repeats."""
    os.environ["DRILL_SIM_KERNEL"] = "on"
    from drill_sim.measure.cycles import stick_slip_metrics
    from drill_sim.model.models import make_model
    from drill_sim.model.parameters import load_parameters
    from drill_sim.simulate.reference import ReferenceSimulator
    from drill_sim.simulate.simulator import Simulator, simulate

    class PythonLoop(Simulator):
        use_kernel = False

    class PhaseByPhase(Simulator):
        compiled_events = False

    cases = (("baseline", {"rtol": 1e-10, "simulator_class": ReferenceSimulator}),
             ("python", {"simulator_class": PythonLoop}),
             ("phases", {"simulator_class": PhaseByPhase}), ("kernel", {}))
    print(f"1. simulation only, 1000 s at {voltage} V: simulate() seconds, min (median) of "
          f"{repeat} interleaved runs in one process (load {load()}); 'kernel, phases': the "
          "kernel phase by phase, the events in Python")
    print(f"{'config':10s} {'baseline':>17s} {'python loop':>17s} {'kernel, phases':>17s} "
          f"{'kernel':>17s} {'base/kern':>9s} {'py/kern':>8s} {'ph/kern':>8s} "
          f"{'d period':>9s} {'d w_l max':>9s}")
    for config in ("torsional", "full"):
        model = make_model(load_parameters(config))
        simulate(model, 1.0, voltage)                       # load the kernel
        times = {name: [] for name, _ in cases}
        results = {}
        for _ in range(repeat):
            for name, kw in cases:
                t0 = time.perf_counter()
                results[name] = simulate(model, 1000.0, voltage, **kw)
                times[name].append(time.perf_counter() - t0)
        best = {k: min(v) for k, v in times.items()}
        m = {k: stick_slip_metrics(r) for k, r in results.items()}
        dp = abs(m["kernel"].period - m["baseline"].period) / m["baseline"].period
        dw = abs(m["kernel"].omega_l_max - m["baseline"].omega_l_max) / m["baseline"].omega_l_max

        def fmt(v):
            return f"{min(v):.4f} ({statistics.median(v):.4f})"

        print(f"{config:10s} {fmt(times['baseline']):>17s} {fmt(times['python']):>17s} "
              f"{fmt(times['phases']):>17s} {fmt(times['kernel']):>17s} "
              f"{best['baseline'] / best['kernel']:8.1f}x "
              f"{best['python'] / best['kernel']:7.1f}x {best['phases'] / best['kernel']:7.1f}x "
              f"{dp:9.2e} {dw:9.2e}")
        k, b = results["kernel"].simulator, results["baseline"].simulator
        print(f"{'':10s} steps: baseline {b.n_steps}, kernel {k.n_steps} ({k.n_rejected} "
              f"rejected, {len(results['kernel'].events)} events), backend {k.backend!r}")


def section_long(voltage: float) -> None:
    r = simulate_run("full", "fast", "on", 10000.0, voltage)
    print(f"\n2. full model, 10,000 s at {voltage} V on the kernel: simulate() "
          f"{r['simulate_seconds']:.3f} s, {r['n_steps']} steps, {r['n_events']} events "
          f"(load {load()})")


def section_process(repeat: int) -> None:
    print(f"\n3. whole process: drill-sim simulate --config torsional --duration 1000 "
          f"--voltage 3 --output CSV (wall s, median (min-max) of {repeat}; load {load()})")
    with tempfile.TemporaryDirectory() as tmp:
        for kernel in ("auto", "on", "off"):
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                subprocess.run([PY, "-c", CLI, "simulate", "--config", "torsional",
                                "--duration", "1000", "--voltage", "3", "--output",
                                f"{tmp}/out.csv"],
                               env=env(kernel), check=True, capture_output=True)
                times.append(time.perf_counter() - t0)
            print(f"   DRILL_SIM_KERNEL={kernel:4s}: {statistics.median(times):.3f} "
                  f"({min(times):.3f}-{max(times):.3f}) s")


# what the drill-sim console script runs (this checkout's, not an installed one's)
CLI = "import sys; from drill_sim.cli import main; sys.exit(main())"

PLANT = """
import time
from drill_sim.model.parameters import load_parameters
from drill_sim.rig.plant import RigPlant
for cfg in ("torsional", "full"):
    p = RigPlant(load_parameters(cfg), rate=1000.0, command_timeout=0.0)
    p.command(0.0, 3.0)
    p.advance(1000)
    t = time.process_time()
    p.advance(10000)
    cpu = (time.process_time() - t) / 10
    print(cfg, cpu, getattr(p.sim, "backend", "python (before the kernel)"))
"""


def section_plant(checkout: str | None) -> None:
    """``checkout``: also time the RigPlant of that checkout (e.g. a ``git worktree`` of a
    commit before the kernel), on its own Python loop."""
    print(f"\n4. plant: CPU s per simulated s, RigPlant.advance at 1 kHz, 3 V (load {load()})")
    runs = [("on", str(ROOT)), ("off", str(ROOT))] + ([("off", checkout)] if checkout else [])
    for kernel, source in runs:
        # cwd too: "-c" puts the working folder first on sys.path
        out = subprocess.run([PY, "-c", PLANT], env=dict(env(kernel), PYTHONPATH=source),
                             cwd=source, capture_output=True, text=True,
                             check=True).stdout.split("\n")
        for line in filter(None, out):
            cfg, cpu, backend = line.split(" ", 2)
            where = "" if source == str(ROOT) else f", {source}"
            print(f"   {cfg:10s} {float(cpu) * 1e3:6.2f} ms  ({backend}{where})")


def section_profile(voltage: float) -> None:
    os.environ["DRILL_SIM_KERNEL"] = "on"
    from drill_sim.model.models import make_model
    from drill_sim.model.parameters import load_parameters
    from drill_sim.simulate.simulator import simulate

    print(f"\n5. where the time goes, kernel, 1000 s at {voltage} V (cProfile, 8 rows)")
    for config in ("torsional", "full"):
        model = make_model(load_parameters(config))
        simulate(model, 1.0, voltage)
        t0 = time.perf_counter()
        simulate(model, 1000.0, voltage)
        plain = time.perf_counter() - t0
        prof = cProfile.Profile()
        prof.enable()
        simulate(model, 1000.0, voltage)
        prof.disable()
        s = io.StringIO()
        pstats.Stats(prof, stream=s).sort_stats("tottime").print_stats(8)
        rows = [line for line in s.getvalue().splitlines() if line.strip()]
        start = next(i for i, line in enumerate(rows) if "tottime" in line)
        print(f"[{config}] simulate {plain:.3f} s unprofiled")
        for line in rows[start:start + 9]:
            print("   " + line.replace(str(ROOT) + "/", ""))


def section_compile() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = subprocess.run([PY, "-m", "drill_sim.simulate.warm"],
                             env=env("on", NUMBA_CACHE_DIR=tmp), capture_output=True, text=True,
                             check=True)
        wall = time.perf_counter() - t0
        print(f"\n6. first-run compile into an empty cache: {wall:.1f} s wall, "
              f"{out.stdout.strip()} (load {load()})")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--voltage", type=float, default=3.0)
    p.add_argument("--compile", action="store_true", help="also time a compile from scratch")
    p.add_argument("--checkout", help="plant section: also time the plant of this checkout "
                   "(a git worktree of an older commit) on its Python loop")
    p.add_argument("--only", choices=("simulate", "long", "process", "plant", "profile",
                                      "compile"),
                   help="run one section (each stays well under a minute)")
    a = p.parse_args()
    subprocess.run([PY, "-m", "drill_sim.simulate.warm"], env=env("on"),
                   check=True, capture_output=True)
    print(f"Python {sys.version.split()[0]}, nproc {os.cpu_count()}, "
          f"{time.strftime('%Y-%m-%d %H:%M:%S')}, load {load()}\n")
    sections = {"simulate": lambda: section_simulate(a.repeat, a.voltage),
                "long": lambda: section_long(a.voltage),
                "process": lambda: section_process(a.repeat),
                "plant": lambda: section_plant(a.checkout),
                "profile": lambda: section_profile(a.voltage), "compile": section_compile}
    for name, run in sections.items():
        if a.only == name or (a.only is None and (name != "compile" or a.compile)):
            run()
    print(f"\nload at the end {load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
