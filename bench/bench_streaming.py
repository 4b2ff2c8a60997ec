"""Streaming speed: the simulator advanced in fixed ticks, as a ROS plant would drive it.

    .venv/bin/python bench/bench_streaming.py [--duration 20] [--tick 0.001]

For each configuration, a `Simulator(model, keep_dense=False)` is advanced tick by
tick at 3 V, with a new voltage command every 10 ticks (3 V +- 0.1 V); prints the
real-time factor (simulated seconds per wall-clock second), the steps taken and the
phases kept in memory. A baseline in the same run: the same span simulated in one
`simulate()` call (no ticks), so the cost of cutting the run into ticks is visible.
"""

from __future__ import annotations

import argparse
import math
import time

from drill_sim import load_parameters, make_model, simulate
from drill_sim.model.inputs import Voltage
from drill_sim.simulate.simulator import Simulator


def run(config: str, duration: float, tick: float) -> None:
    params = load_parameters(config)
    model = make_model(params)
    sim = Simulator(model, keep_dense=False)
    n = int(round(duration / tick))
    volt = Voltage.make(3.0, params.voltage_limit)
    t0 = time.perf_counter()
    for k in range(1, n + 1):
        if k % 10 == 0:
            volt = Voltage.make(3.0 + 0.1 * math.sin(k * tick), params.voltage_limit)
        sim.advance(k * tick, volt)
    ticked = time.perf_counter() - t0
    t0 = time.perf_counter()
    whole = simulate(model, duration, 3.0)
    single = time.perf_counter() - t0
    print(f"{config:9s} ticks of {tick * 1e3:g} ms: real-time factor {duration / ticked:6.1f} "
          f"({ticked:.2f} s for {duration:g} s, {sim.n_steps} steps, {len(sim.segments)} "
          f"phases kept); one simulate() call: {duration / single:7.1f} "
          f"({single:.3f} s, {whole.simulator.n_steps} steps)")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=20.0, help="simulated time, s")
    p.add_argument("--tick", type=float, default=1e-3, help="tick, s (1 kHz plant: 0.001)")
    args = p.parse_args(argv)
    for config in ("torsional", "full"):
        run(config, args.duration, args.tick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
