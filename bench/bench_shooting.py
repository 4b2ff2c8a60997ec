"""Cost of the periodic-orbit machinery (drill_sim.periodic.shooting / periodic_branches).

Prints, for the torsional configuration (table 4.1):

* one period of the 3 V stick-slip orbit simulated at the default tolerance (baseline)
  and at the shooting tolerance, and one shooting solve on the stick-onset section
  (ratios against the baseline);
* one branch: p2 from the 3 V orbit down to the discontinuous fold D;
* the whole torsional diagram's periodic part from Hopf point C (p3 -> E -> p2 -> D ->
  p1 -> B), with the located points D and E, the multipliers of p2 at 3 V, the largest
  multiplier met (why single shooting suffices) and the number of flow runs;
* with ``--full``: the same 3 V solve for the full model (5.1) and the periodic branch
  born at the coupling-induced Hopf point above 8.6 V with its period doublings.

With ``--jacobians`` (instead of the above): the shooting Jacobians from the
variational equations (one run per Newton step, the default) against finite differences
(n + 1 more runs), in the same run: the 3 V solve of both models (median of 3) and the
branch p2 from 3 V down to D, with flow runs, seconds, the ratio and how far the
results differ; the load average is printed beside the figures.

Run: ``.venv/bin/python bench/bench_shooting.py [--full] [--jacobians]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import brentq

from drill_sim import load_parameters, make_model, simulate
from drill_sim.equilibria.points import equilibria
from drill_sim.equilibria.stability import critical_pair_real_part, jacobian, pad_theta
from drill_sim.periodic.branches import (
    PeriodicSettings,
    continue_periodic,
    orbit_from_hopf,
    orbit_from_simulation,
)
from drill_sim.periodic.shooting import Flow, find_periodic_orbit


def hopf_point(params, a, b):
    """Hopf point of the slowest rotating equilibrium in (a, b) V: (u, state, q, omega)."""
    model = make_model(params)

    def crit(u):
        y = equilibria(params, u)[0].state(params)
        J = jacobian(model, y[None], u)[0]
        return y, J

    u = brentq(lambda u: float(critical_pair_real_part(np.linalg.eigvals(crit(u)[1]))[0]),
               a, b, xtol=1e-12)
    y, J = crit(u)
    w, V = np.linalg.eig(J)
    k = int(np.argmax(np.where(np.abs(w.imag) > 1e-9, w.real, -np.inf)))
    return u, y, pad_theta(model, V[:, k]), abs(w[k].imag)


def timed(f, *a, **k):
    t0 = time.perf_counter()
    out = f(*a, **k)
    return out, time.perf_counter() - t0


def runs_counter():
    """Count flow runs (each one simulator run of about one period)."""
    count = {"n": 0}
    orig_run, orig_sec = Flow.run, Flow.to_section

    def run(self, *a, **k):
        count["n"] += 1
        return orig_run(self, *a, **k)

    def sec(self, *a, **k):
        count["n"] += 1
        return orig_sec(self, *a, **k)

    Flow.run, Flow.to_section = run, sec
    return count


def largest(res):
    return max((float(np.max(np.abs(pt.multipliers))) for b in res.branches
                for pt in b.points), default=float("nan"))


def torsional():
    params = load_parameters("torsional")
    model = make_model(params)
    y = simulate(model, 60.0, 3.0, rtol=1e-8).simulator.y
    _, t_base = timed(simulate, model, 4.7467, 3.0, y0=y)
    _, t_tight = timed(Flow(model, 3.0).run, y, 4.7467)
    orbit, t_solve = timed(find_periodic_orbit, model, 3.0, y, 4.75)
    print("torsional model (4.1)")
    print(f"  one period simulated, default rtol:      {t_base * 1e3:8.1f} ms (baseline)")
    print(f"  one period, shooting rtol 1e-10:          {t_tight * 1e3:8.1f} ms "
          f"({t_tight / t_base:.2f} x baseline)")
    print(f"  one shooting solve at 3 V (stick onset): {t_solve * 1e3:8.1f} ms "
          f"({t_solve / t_base:.1f} x baseline), {orbit.iterations} Newton iterations")
    mu = ", ".join(f"{m.real:+.3e}{m.imag:+.1e}j" for m in orbit.multipliers)
    print(f"  p2 at 3 V: period {orbit.period:.9f} s, max omega_l "
          f"{orbit.profile.omega_l_max:.7f} rad/s, stick {orbit.profile.stick_duration:.6f} s,"
          f" multipliers [{mu}]")
    count = runs_counter()
    start = orbit_from_simulation(params, 3.0)
    res, t_branch = timed(continue_periodic, params, start, p_range=(0.0, 5.0),
                          directions=(-1,), settings=PeriodicSettings(max_segments=1))
    b = res.branches[0]
    print(f"  one branch (p2 from 3 V down to D): {len(b.points)} points, "
          f"{count['n']} runs, {t_branch:.2f} s ({t_branch / t_base:.0f} x baseline), "
          f"ends at u = {b.points[-1].p:.6f} V: {b.end[:60]}")
    count["n"] = 0
    u_C, eq, q, omega = hopf_point(params, 1.6, 1.75)
    res, t_all = timed(continue_periodic, params, orbit_from_hopf(params, u_C, eq, q, omega),
                       p_range=(0.0, 5.0))
    n_pts = sum(len(b.points) for b in res.branches)
    print(f"  periodic part of the diagram from Hopf C = {u_C:.6f} V: {len(res.branches)} "
          f"branches, {n_pts} points, {count['n']} runs, {t_all:.2f} s "
          f"({t_all / t_base:.0f} x baseline)")
    for bf in res.bifurcations:
        print(f"    {bf.type:18s} u = {bf.p:.6f} V  (branch {bf.branch})")
    for m in res.messages:
        print(f"    {m}")
    print(f"  largest multiplier on these branches: {largest(res):.3g} "
          "(single shooting loses log10 of it in digits; no multiple shooting needed)")


def full():
    params = load_parameters("full")
    model = make_model(params)
    y = simulate(model, 60.0, 3.0, rtol=1e-8).simulator.y
    _, t_base = timed(simulate, model, 4.7758, 3.0, y0=y)
    orbit, t_solve = timed(find_periodic_orbit, model, 3.0, y, 4.78)
    print("full model (5.1)")
    print(f"  one period simulated, default rtol:      {t_base * 1e3:8.1f} ms (baseline)")
    print(f"  one shooting solve at 3 V (stick onset): {t_solve * 1e3:8.1f} ms "
          f"({t_solve / t_base:.1f} x baseline); period {orbit.period:.9f} s, max omega_l "
          f"{orbit.profile.omega_l_max:.7f} rad/s")
    u_F, eq, q, omega = hopf_point(params, 8.5, 8.75)
    count = runs_counter()
    res, t_br = timed(continue_periodic, params,
                      orbit_from_hopf(params, u_F, eq, q, omega, amplitude=0.01),
                      p_range=(8.0, 8.85), settings=PeriodicSettings(max_points=150))
    print(f"  branch from the coupling-induced Hopf point F = {u_F:.6f} V: "
          f"{len(res.branches)} branches, {count['n']} runs, {t_br:.1f} s")
    for bf in res.bifurcations:
        print(f"    {bf.type:18s} u = {bf.p:.6f} V  (branch {bf.branch}) "
              f"{ {k: v for k, v in bf.data.items() if k in ('period', 'multiplier')} }")
    for m in res.messages:
        print(f"    {m}")


def jacobians():
    """Variational against finite-difference shooting Jacobians (module doc)."""
    import os

    print(f"shooting Jacobians: variational vs finite differences "
          f"(load average {os.getloadavg()[0]:.1f})")
    for name, T in (("torsional", 4.75), ("full", 4.78)):
        params = load_parameters(name)
        model = make_model(params)
        y = simulate(model, 60.0, 3.0, rtol=1e-8).simulator.y
        got = {}
        for method in ("variational", "fd"):
            times = []
            for _ in range(3):
                n0 = Flow.total_runs()
                orbit, t = timed(find_periodic_orbit, model, 3.0, y, T, jacobian=method)
                times.append(t)
            got[method] = (orbit, float(np.median(times)), Flow.total_runs() - n0)
        (ov, tv, nv), (of, tf, nf) = got["variational"], got["fd"]
        dmu = np.max(np.abs(np.sort(np.abs(ov.nontrivial)) - np.sort(np.abs(of.nontrivial))))
        print(f"  {name}: 3 V solve, {ov.iterations} Newton iterations: variational "
              f"{tv * 1e3:.1f} ms ({nv} runs), fd {tf * 1e3:.1f} ms ({nf} runs): "
              f"{tf / tv:.2f} x; period differs by {abs(ov.period - of.period):.1e} s, "
              f"multipliers by {dmu:.1e}")
    params = load_parameters("torsional")
    start = orbit_from_simulation(params, 3.0)
    got = {}
    for method in ("variational", "fd"):
        n0 = Flow.total_runs()
        res, t = timed(continue_periodic, params, start, p_range=(0.0, 5.0), directions=(-1,),
                       settings=PeriodicSettings(max_segments=1, jacobian=method))
        got[method] = (res.branches[0], t, Flow.total_runs() - n0)
    (bv, tv, nv), (bf, tf, nf) = got["variational"], got["fd"]
    print(f"  torsional p2 from 3 V down to D: variational {len(bv.points)} points, {nv} runs, "
          f"{tv:.2f} s; fd {len(bf.points)} points, {nf} runs, {tf:.2f} s: {tf / tv:.2f} x; "
          f"ends at {bv.points[-1].p:.7f} V / {bf.points[-1].p:.7f} V")
    print(f"  (load average {os.getloadavg()[0]:.1f} at the end)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="also the full model (slow)")
    ap.add_argument("--jacobians", action="store_true",
                    help="only compare variational and finite-difference Jacobians")
    args = ap.parse_args()
    if args.jacobians:
        jacobians()
        return
    torsional()
    if args.full:
        full()


if __name__ == "__main__":
    main()
