"""Single against multiple shooting (drill_sim.periodic: shooting, multiple_shooting).

For each case, measured in this run: the condition number of the Newton matrix at fixed
parameter (``newton_condition``), the achieved residual, Newton iterations, wall time,
period and multipliers, for single shooting (the baseline) and multiple shooting with N
segments:

* a strongly unstable smooth cycle (test/known_models.RepellingCycle, radial multiplier
  exp(2 pi mu / omega) = 1.0e6), from a guess 0.1 % off, and single shooting's Jacobian
  at the exact orbit; then the same cycle with multipliers 1e2 to 1e8 (N = segments_for);
* the stable Hopf normal form (the analytic limit cycle);
* the torsional rig's stick-slip orbit p2 at 3 V (stick-onset and period sections);
* the torsional rig's unstable orbit p3 (from Hopf C) at 2.95 V, near its largest
  multiplier, started from the continued branch point at 2.9 V;
* the full model's stick-slip orbit at 3 V.

Run: ``.venv/bin/python bench/bench_multiple_shooting.py [--skip-rig]``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for sub in ("test", "bench"):
    if str(ROOT / sub) not in sys.path:
        sys.path.insert(0, str(ROOT / sub))

from bench_shooting import hopf_point  # noqa: E402
from known_models import HopfNormalForm, RepellingCycle  # noqa: E402

from drill_sim import load_parameters, make_model, simulate  # noqa: E402
from drill_sim.periodic.branches import (  # noqa: E402
    PeriodicSettings,
    continue_periodic,
    orbit_from_hopf,
)
from drill_sim.periodic.multiple_shooting import (  # noqa: E402
    find_periodic_orbit_multiple,
    newton_condition,
    segments_for,
)
from drill_sim.periodic.shooting import (  # noqa: E402
    Flow,
    PeriodProblem,
    ShootingError,
    find_periodic_orbit,
)


def mults(mu) -> str:
    mu = np.asarray(mu)[np.argsort(-np.abs(mu))]
    return "[" + ", ".join(f"{m.real:.7g}" + (f"{m.imag:+.1e}j" if abs(m.imag) > 1e-12
                                                else "") for m in mu) + "]"


def solve(label, f, *a, **k):
    """One solve: prints cond, residual, iterations, time; returns the orbit or None."""
    t0 = time.perf_counter()
    try:
        orbit = f(*a, **k)
    except ShootingError as exc:
        dt = time.perf_counter() - t0
        print(f"  {label:24s} FAILED after {dt:6.2f} s: {str(exc)[:150]}")
        return None
    dt = time.perf_counter() - t0
    print(f"  {label:24s} cond {newton_condition(orbit.jacobian):9.3g}  residual "
          f"{orbit.residual:8.2e}  {orbit.iterations:2d} it  {dt:6.2f} s  period "
          f"{orbit.period:.10f} s  multipliers {mults(orbit.multipliers)}")
    return orbit


def ring(r, n, offset):
    """n states on the circle of radius r (known models' state layout)."""
    a = 2 * math.pi * np.arange(n) / n
    return np.column_stack([0 * a, r * np.cos(a), 0 * a, offset + r * np.sin(a)])


def repelling():
    model = RepellingCycle(2.2, 1.0)
    T = 2 * math.pi
    print(f"unstable cycle: radius 1, period {T:.10f} s, multipliers [{model.multiplier():.7g},"
          " 1]; guess radius 1.001, period 6.0 s")
    guess = ring(1.001, 1, model.offset)[0]
    solve("single", find_periodic_orbit, model, 0.0, guess, 6.0, section="period")
    for n in (4, 8, 16):
        o = solve(f"multiple N={n}", find_periodic_orbit_multiple, model, 0.0,
                  ring(1.001, n, model.offset), 6.0, segments=n, section="period")
        if o is not None:
            r = math.hypot(o.state[1], o.state[3] - model.offset)
            print(f"  {'':24s} radius error {r - 1:.2e}, period error {o.period - T:.2e}, "
                  f"multiplier error {abs(o.nontrivial[0]) / model.multiplier() - 1:.2e} "
                  "(relative)")
    # single shooting's own matrix at the exact orbit: the finite-difference columns
    flow = Flow(model, 0.0)
    prob = PeriodProblem(lambda p: flow, guess).setup(model)
    X = prob.unknowns(ring(1.0, 1, model.offset)[0], T, 0.0)
    F, info = prob.evaluate(X)
    J = prob.jacobian(X, F, info)
    mu = prob.multipliers(J)[0]
    print(f"  {'single at exact orbit':24s} cond {newton_condition(J):9.3g}  residual "
          f"{np.linalg.norm(F):8.2e}  multipliers {mults(mu)}")


def growth_sweep():
    """The same cycle with growing instability: single shooting against multiple shooting
    with segments_for(G) segments, from a guess 0.1 % off."""
    print("unstable cycle, multiplier G from 1e2 to 1e8: single vs multiple (N = "
          "segments_for(G)); relative error of the multiplier, |period error|")
    for G in (1e2, 1e4, 1e6, 1e8):
        model = RepellingCycle(math.log(G) / (2 * math.pi), 1.0)
        n = segments_for(G)
        row = []
        for label, f, guess, kw in (
                ("single", find_periodic_orbit, ring(1.001, 1, model.offset)[0], {}),
                (f"N={n}", find_periodic_orbit_multiple, ring(1.001, n, model.offset),
                 {"segments": n})):
            t0 = time.perf_counter()
            try:
                o = f(model, 0.0, guess, 6.0, section="period", **kw)
            except ShootingError:
                row.append(f"{label:6s} FAILED ({time.perf_counter() - t0:.2f} s)"
                           + " " * 44)
                continue
            err = abs(np.max(np.abs(o.multipliers)) / G - 1)
            row.append(f"{label:6s} cond {newton_condition(o.jacobian):8.3g} res "
                       f"{o.residual:7.1e} mult err {err:7.1e} dT "
                       f"{abs(o.period - 2 * math.pi):7.1e}")
        print(f"  G = {G:7.0e}: " + " | ".join(row))


def hopf():
    mu, omega = 0.3, 2.0
    model = HopfNormalForm(mu, omega)
    print(f"Hopf normal form: radius {math.sqrt(mu):.10f}, period {2 * math.pi / omega:.10f}"
          f" s, multipliers [1, {math.exp(-4 * math.pi * mu / omega):.10f}]; guess radius 0.8")
    guess = ring(0.8, 1, model.offset)[0]
    solve("single", find_periodic_orbit, model, 0.0, guess, 3.0, section="period")
    solve("multiple N=4", find_periodic_orbit_multiple, model, 0.0, guess, 3.0, segments=4,
          section="period")


def stick_slip(config: str, title: str, period: float, n: int):
    """The 3 V stick-slip orbit of ``config``: single shooting, then N segments on both
    sections; the guess is 60 s simulated from rest."""
    model = make_model(load_parameters(config))
    y = simulate(model, 60.0, 3.0, rtol=1e-8).simulator.y
    print(f"{title} at 3 V (stick-slip), guess: 60 s simulated from rest")
    solve("single (stick onset)", find_periodic_orbit, model, 3.0, y, period)
    for section in ("stick_onset", "period"):
        solve(f"multiple N={n} {section}", find_periodic_orbit_multiple, model, 3.0, y,
              period, segments=n, section=section)


def rig_p3():
    params = load_parameters("torsional")
    model = make_model(params)
    u_C, eq, q, omega = hopf_point(params, 1.6, 1.75)
    t0 = time.perf_counter()
    res = continue_periodic(params, orbit_from_hopf(params, u_C, eq, q, omega),
                            p_range=(0.0, 2.9), directions=(1,),
                            settings=PeriodicSettings(max_segments=1))
    pt = res.branches[0].points[-1]
    print(f"torsional p3 (unstable, from Hopf C = {u_C:.6f} V): branch point at "
          f"{pt.p:.4f} V ({time.perf_counter() - t0:.1f} s to continue there), "
          "solved at 2.95 V")
    solve("single (period)", find_periodic_orbit, model, 2.95, pt.state, pt.period,
          section="period")
    for n in (2, 4, 8):
        solve(f"multiple N={n} period", find_periodic_orbit_multiple, model, 2.95, pt.state,
              pt.period, segments=n, section="period")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-rig", action="store_true", help="only the smooth test systems")
    args = ap.parse_args()
    repelling()
    growth_sweep()
    hopf()
    if not args.skip_rig:
        stick_slip("torsional", "torsional p2", 4.75, 4)
        rig_p3()
        stick_slip("full", "full model (5.1) orbit", 4.78, 3)


if __name__ == "__main__":
    main()
