"""One process = one simulation: the unit that bench_simulate.py times end-to-end.

    .venv/bin/python bench/simulate_run.py --config torsional --integrator fast
    .venv/bin/python bench/simulate_run.py --config full --integrator reference --rtol 1e-10

Loads the parameters, simulates ``--duration`` s at a constant ``--voltage``
with the chosen integrator, computes the stick-slip metrics of the last cycle
and prints ONE JSON line (config, integrator, rtol, duration, period,
omega_l_max, n_steps, n_rejected, n_rhs, n_events, max_step, event_tol,
simulate_seconds).
``simulate_seconds`` is time.perf_counter around ``simulate(...)`` only.

Only what the chosen integrator needs is imported: the fast path never
imports ``drill_sim.simulate.reference`` (nor ``scipy.integrate``).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# default tolerances, as in drill_sim.cli (`drill-sim simulate --integrator ...`):
# the fast one is drill_sim.simulate.simulator.DEFAULT_RTOL (read at run time), the baseline 1e-10
DEFAULT_RTOL = {"fast": None, "reference": 1e-10}


def code_version() -> str:
    """git HEAD, whether drill_sim/ differs from it, and a hash of drill_sim/*.py: the
    code the figures belong to (drill_sim/ may be edited while a benchmark runs)."""
    digest = hashlib.sha256()
    for f in sorted((ROOT / "drill_sim").glob("*.py")):
        digest.update(f.name.encode() + b"\0" + f.read_bytes())
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                              capture_output=True).stdout.strip() or "?"
        dirty = subprocess.run(["git", "status", "--porcelain", "drill_sim"], cwd=ROOT,
                               text=True, capture_output=True).stdout.strip()
    except OSError:
        head, dirty = "?", ""
    state = " + uncommitted drill_sim/ changes" if dirty else ""
    return f"HEAD {head}{state}, drill_sim/*.py sha256 {digest.hexdigest()[:12]}"


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="torsional",
                   help="torsional | full (bare names resolve in drill_sim.load_parameters) "
                        "or a parameter YAML")
    p.add_argument("--integrator", choices=("fast", "reference"), default="fast")
    p.add_argument("--voltage", type=float, default=3.0, help="constant motor voltage, V")
    p.add_argument("--duration", type=float, default=1000.0, help="simulated time, s")
    p.add_argument("--rtol", type=float, default=None,
                   help="relative tolerance (default: simulator.DEFAULT_RTOL for "
                        "fast, 1e-10 for reference, as the CLI)")
    p.add_argument("--warmup", action="store_true",
                   help="simulate 1 s first (untimed: loads the compiled kernel)")
    return p.parse_args(argv)


def run(config: str, integrator: str, voltage: float, duration: float,
        rtol: float | None = None, warmup: bool = False) -> dict:
    """Simulate and return the figures of the JSON line (also used in-process)."""
    from drill_sim.measure.cycles import stick_slip_metrics
    from drill_sim.model.models import make_model
    from drill_sim.model.parameters import load_parameters
    from drill_sim.simulate.simulator import DEFAULT_RTOL as FAST_RTOL
    from drill_sim.simulate.simulator import simulate

    if rtol is None:
        rtol = DEFAULT_RTOL[integrator] or FAST_RTOL
    model = make_model(load_parameters(config))
    kwargs = {}
    if integrator == "reference":
        from drill_sim.simulate.reference import ReferenceSimulator
        kwargs["simulator_class"] = ReferenceSimulator
    warmup_seconds = None
    if warmup:   # load the compiled kernel (and its cache) before the timed run
        t0 = time.perf_counter()
        simulate(model, 1.0, voltage, rtol=rtol, **kwargs)
        warmup_seconds = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = simulate(model, duration, voltage, rtol=rtol, **kwargs)
    elapsed = time.perf_counter() - t0
    metrics = stick_slip_metrics(result)
    sim = result.simulator
    return {
        "config": config, "integrator": integrator, "rtol": rtol, "duration": duration,
        "voltage": voltage, "period": metrics.period, "omega_l_max": metrics.omega_l_max,
        "n_cycles": metrics.n_cycles, "n_steps": sim.n_steps, "n_rejected": sim.n_rejected,
        "n_rhs": sim.n_rhs, "n_events": len(result.events), "max_step": sim.max_step,
        "event_tol": sim.event_tol, "simulate_seconds": elapsed,
        "backend": sim.backend, "warmup_seconds": warmup_seconds,
    }


def main(argv=None) -> int:
    a = parse_args(argv)
    print(json.dumps(run(a.config, a.integrator, a.voltage, a.duration, a.rtol, a.warmup)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
