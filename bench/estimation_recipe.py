"""The staged identification of thesis section 3.3.2 and 4.1, run on the virtual rig.

    .venv/bin/python bench/estimation_recipe.py [--duration 60] [--output-dir DIR]
                                                 [--no-profile] [--csv-in-process]

For each stage the script makes the virtual rig's records as the rig's computer would
(`drill-sim simulate --sensors --rate 1000`: quantised encoder angles, noisy LVDTs) with
the quasi-random signal of figure 3.13(a) for the fit and the validation signal of
figure 3.13(b) for the check, both `drill-sim excitation` signals; then it fits the
stage, feeding each stage's result into the next:

1. upper    the upper disc disconnected (string torque 0): k_m, T_su, dT_su, b_u, db_u
            from theta_u (3.27); J_u known from the geometry (3.24).
2. lower    string connected, lower disc laterally fixed, brake off (bearing friction
            only, (3.29)): k_theta, J_A, T_sla, b_la from theta_l (3.32) and theta_u.
            Start values from the geometry (3.30): k_theta = G I_s / l_s = 0.0801 N m/rad,
            J_A = rho pi/32 d^4 l + l_m^2 dm = 0.0371 kg m^2 (table 3.4).
3. friction the brake applied (section 4.1): T_sl, T_cl, omega_sl, delta_sl, b_l of the
            Stribeck law (4.1) from theta_l (3.32).
4. lateral  lower disc released, full model (3.17): e, m_t, k_lat, b_lat from r (3.35),
            m_r weighed, J_C = J_A - e^2 m_r (3.23) with J_A from stage 2.

The true parameters are tables 4.1 (stages 1-3, config/torsional.yaml) and 5.1 (stage 4,
config/full.yaml) with J_C from table 4.1's J_A by (3.23), so that all four records come
from one rig (:func:`one_rig`). It prints recovered against true values with relative errors and
standard errors, R^2 (3.22) of the fit and of the validation, and each stage's wall time
with the time inside the simulations; with profiling on, the functions that dominate.
The CSV records, fitted YAML files and fit plots go to --output-dir if given (the CSV
records are written by a second process while the fits run).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import multiprocessing
import pstats
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from drill_sim.identification.estimation import (  # noqa: E402
    _prepare,
    _simulate_levels,
    fit,
    plot_fit,
    record_from_columns,
    validate,
)
from drill_sim.identification.excitation import quasi_random, validation, write_excitation  # noqa: E402
from drill_sim.identification.stages import (  # noqa: E402
    STAGE_RESULTS,
    carry_over,
    simulate_upper,
    stage_parameters,
)
from drill_sim.io.tables import sensor_table, write_csv  # noqa: E402
from drill_sim.measure.sensors import SensorConfig  # noqa: E402
from drill_sim.model.models import make_model  # noqa: E402
from drill_sim.model.parameters import load_parameters, to_yaml  # noqa: E402
from drill_sim.simulate.simulator import simulate  # noqa: E402

DISCONNECTED = 1e-9     # N m/rad: a string that transmits no torque (upper part alone)
RATE_HZ = 1000.0        # the rig's sample rate


def geometry_starts() -> dict:
    """Start values of k_theta and J_A from (3.30) and table 3.4."""
    E_s, nu_s, d_s, l_s = 2.0e11, 1.0 / 3.0, 0.002, 1.47
    rho_l, d_l, l_l, dm, l_m = 8500.0, 0.25, 0.01, 0.45, 0.1
    G_s = E_s / (2 * (1 + nu_s))
    k_theta = G_s * (math.pi / 32 * d_s ** 4) / l_s
    J_A = rho_l * math.pi / 32 * d_l ** 4 * l_l + l_m ** 2 * dm
    return {"k_theta": k_theta, "J_A": J_A}


def one_rig(table41, table51):
    """Table 5.1 as the same rig that stages 1-3 measure with table 4.1.

    The lateral stage takes J_A from the lower stage and keeps it by (3.23); table 5.1's
    rounded J_C = 0.0412 gives J_C + m_r e^2 = 0.041437 kg m^2, 0.09 % above table 4.1's
    J_A = 0.0414, and m_t is about 17 times as sensitive to J_A (it moved +1.5 % from that
    alone), so the lateral record is made with J_C = J_A - m_r e^2 (3.23) from table 4.1
    (0.041163, table 5.1's 0.0412 to its three digits). The parameters the stages carry
    over must agree in both tables.
    """
    carried = [n for names in STAGE_RESULTS.values() for n in names if n != "J_A"]
    differ = [n for n in carried if getattr(table41, n) != getattr(table51, n)]
    if differ:
        raise ValueError(f"tables 4.1 and 5.1 differ in the carried parameter(s) "
                         f"{', '.join(differ)}: they are not one rig")
    return table51.replace(J_C=table41.J_A - table51.m_r * table51.e ** 2)


def record(params, excitation, duration, path: Path | None, writer=None, writes=None):
    """The virtual rig's sensor record (drill-sim simulate --sensors --rate 1000); its CSV
    is written by ``writer`` (an executor; the future is appended to ``writes``) or here."""
    model = make_model(params)
    result = simulate(model, duration, excitation.schedule)
    cols = sensor_table(result.sample_rate(RATE_HZ), model.has_lateral,
                        SensorConfig.from_parameters(params))
    if path is not None:
        if writer is not None:
            writes.append(writer.submit(write_csv, path, cols))
        else:
            write_csv(path, cols)
    return record_from_columns(cols, str(path) if path else "virtual")


def baseline_ratio(result, rec) -> tuple[float, float]:
    """One simulation of the fitted stage: simulate() with the schedule (baseline) and
    the level-by-level drive the fit uses; seconds each (best of 3)."""
    problem = result.problem
    data = _prepare(rec, problem, 100.0)
    params = stage_parameters(problem.model, result.parameters)
    model = make_model(params)
    y0 = model.rest_state()

    def best(fn):
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times)

    span = data.t[-1] - data.t[0]
    if problem.model == "upper":   # the closed form against the simulator, string cut
        model = make_model(params.replace(k_theta=DISCONNECTED))
        base = best(lambda: _simulate_levels(model, data.schedule, data.t[0], data.t[-1],
                                             model.rest_state(), 1e-8).sample(data.t))
        fast = best(lambda: simulate_upper(params, data.schedule.t, data.schedule.u, data.t))
        return base, fast
    base = best(lambda: simulate(model, span, data.schedule, y0=y0, t0=data.t[0],
                                 rtol=1e-8).sample(data.t))
    fast = best(lambda: _simulate_levels(model, data.schedule, data.t[0], data.t[-1], y0,
                                         1e-8).sample(data.t))
    return base, fast


def top_functions(profile: cProfile.Profile, n: int = 6) -> list[str]:
    stream = io.StringIO()
    stats = pstats.Stats(profile, stream=stream)
    rows = []
    for (file, line, name), (_, _, tt, ct, _) in stats.stats.items():
        rows.append((tt, ct, f"{Path(file).name}:{line}({name})"))
    total = sum(r[0] for r in rows) or 1.0
    rows.sort(reverse=True)
    return [f"{100 * tt / total:5.1f} % self  {ct:7.2f} s cum  {where}"
            for tt, ct, where in rows[:n]]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="record length, s")
    ap.add_argument("--output-dir", default=None, help="folder for records, YAML, plots")
    ap.add_argument("--no-profile", action="store_true", help="skip the cProfile runs")
    ap.add_argument("--csv-in-process", action="store_true",
                    help="write the CSV records in this process (what the writer process saves)")
    args = ap.parse_args(argv)
    out = Path(args.output_dir) if args.output_dir else Path(tempfile.mkdtemp(prefix="est_"))
    out.mkdir(parents=True, exist_ok=True)
    dur = args.duration

    table41 = load_parameters(ROOT / "config" / "torsional.yaml")
    table51 = load_parameters(ROOT / "config" / "full.yaml")
    geo = geometry_starts()
    # the start of the whole procedure: steady-state / geometry / weighing values
    start_upper = table41.replace(k_m=4.0, T_su=0.42, dT_su=0.0, b_u=2.2, db_u=0.0)
    lower_start = {"k_theta": geo["k_theta"], "J_A": geo["J_A"], "T_sla": 0.02, "b_la": 0.008}
    friction_start = {"T_sl": 0.25, "T_cl": 0.06, "omega_sl": 1.2, "delta_sl": 1.6,
                      "b_l": 0.012}
    rig51 = one_rig(table41, table51)
    lateral_template = rig51.replace(e=0.0042, m_t=3.0, k_lat=2700.0, b_lat=20.0)

    stages = [
        ("upper", table41.replace(k_theta=DISCONNECTED), table41),
        ("lower", stage_parameters("bearing", table41), table41),
        ("friction", table41, table41),
        ("lateral", rig51, rig51),
    ]
    print(f"records: {dur:g} s at {RATE_HZ:g} Hz, quasi-random seed = stage number, "
          f"validation seed 100 + stage; encoders quantised, LVDT noise "
          f"{table41.lvdt_noise_std:g} m; files in {out}")
    fitted = None
    summary = []
    # The CSV records (eight tables of 60 s at 1 kHz, some 120 MB: two seconds of float
    # formatting) are written by a second process while this one fits: the fits use one
    # core. It forks from this single-threaded script.
    writer = (None if args.csv_in_process else
              ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork")))
    writes: list = []                 # the records' futures
    for k, (name, plant, true) in enumerate(stages, start=1):
        q = quasi_random(dur, seed=k)
        v = validation(dur, seed=100 + k)
        write_excitation(out / f"{name}_quasi_random.csv", q)
        write_excitation(out / f"{name}_validation.csv", v)
        t0 = time.perf_counter()
        rec = record(plant, q, dur, out / f"{name}_record.csv", writer, writes)
        rec_v = record(plant, v, dur, out / f"{name}_validation_record.csv", writer, writes)
        t_records = time.perf_counter() - t0
        if name == "upper":
            start = start_upper
        elif name == "lower":
            start = fitted.replace(**lower_start)
        elif name == "friction":
            start = fitted.replace(**friction_start)
        else:
            start = carry_over(fitted, lateral_template, "lateral")
        result = fit(rec, start, stage=name)
        validate(result, rec_v)
        (out / f"{name}_fitted.yaml").write_text(to_yaml(result.parameters))
        plot_fit(result, out / f"{name}_fit.png")
        fitted = result.parameters if name != "lateral" else fitted
        print(f"\nstage {k}: {name} ({result.problem.stage.reference}); signals "
              f"{', '.join(result.problem.signals)}; converged: {result.converged}"
              + (f" ({'; '.join(result.reasons)})" if result.reasons else ""))
        print(f"  {'parameter':10s} {'true':>12s} {'start':>12s} {'fitted':>12s} "
              f"{'rel. error':>11s} {'std error':>10s}")
        worst = 0.0
        for n in result.problem.free:
            tv = getattr(true, n)
            rel = result.values[n] / tv - 1
            worst = max(worst, abs(rel))
            print(f"  {n:10s} {tv:12.6g} {result.start_values[n]:12.6g} "
                  f"{result.values[n]:12.6g} {100 * rel:+10.3f}% {result.std_errors[n]:10.2g}")
        if name == "lateral":
            p = result.parameters
            print(f"  {'J_C (3.23)':10s} {true.J_C:12.6g} {start.J_C:12.6g} {p.J_C:12.6g} "
                  f"{100 * (p.J_C / true.J_C - 1):+10.3f}%")
        r2 = ", ".join(f"{s} {val:.6f}" for s, val in result.r2.items())
        r2v = ", ".join(f"{s} {val:.6f}" for s, val in result.validation_r2.items())
        print(f"  R^2 fit: {r2}; validation: {r2v}")
        tm = result.times
        per = tm["simulate_s"] / max(tm["simulations"], 1)
        print(f"  time: fit {result.elapsed_s:.2f} s wall ({result.nfev} iterations, "
              f"{tm['simulations']} simulations over growing horizons of up to {dur:g} s, "
              f"{per * 1e3:.1f} ms each on average; "
              f"{100 * tm['simulate_s'] / max(tm['fit_s'], 1e-12):.0f} % of the fit inside "
              f"the simulations); records {t_records:.2f} s")
        base, fast = baseline_ratio(result, rec)
        if name == "upper":
            print(f"  one simulation: the event-driven simulator (rtol 1e-8, string torque 0) "
                  f"{base * 1e3:.1f} ms, the closed form (3.10) {fast * 1e3:.2f} ms: "
                  f"ratio {base / fast:.0f}x")
        else:
            print(f"  one simulation: simulate() with the schedule {base * 1e3:.1f} ms, "
                  f"level by level (the fit's drive) {fast * 1e3:.1f} ms: "
                  f"ratio {base / fast:.2f}x")
        if not args.no_profile:
            prof = cProfile.Profile()
            prof.enable()
            fit(rec, start, stage=name)
            prof.disable()
            print("  profile of the fit (cProfile, top functions by self time):")
            for line in top_functions(prof):
                print("    " + line)
        summary.append((name, worst, min(result.r2.values()),
                        min(result.validation_r2.values()), result.elapsed_s,
                        result.converged))
    for done in writes:
        done.result()                 # (re-raises a failed write)
    if writer is not None:
        writer.shutdown()
    print("\nsummary: stage, largest |relative error|, min R^2 fit, min R^2 validation, "
          "fit wall time, converged")
    for name, worst, r2, r2v, el, conv in summary:
        print(f"  {name:9s} {100 * worst:7.3f} %  {r2:.6f}  {r2v:.6f}  {el:7.2f} s  {conv}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
