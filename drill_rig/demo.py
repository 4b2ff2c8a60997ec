"""The main job (``./scripts/demo``): the bifurcation experiment of figure 4.17 on the node suite.

In simulated time, for the torsional configuration and then the full one (``--configs``):
plant, filter and recorder run as separate processes in two namespaces; the up sweep runs
on ``/up`` and the down sweep on ``/down`` at the same time (each keeps its own history,
so the up sweep follows the stick-slip branch and the down sweep the equilibrium branch).
Each up step starts with a brief hold of the lower disc (figure 4.18: the perturbation
that finds the stick-slip attractor where it coexists with steady rotation); the down
sweep is not perturbed. Meanwhile a separate process computes the model's bifurcation
diagram (``drill_sim.bifurcation.diagram.compute_diagram``) for the overlay.

Output, in one folder (default ``out/demo-<date>-<time>/``):

* ``<config>.csv``: one row per step (drill_sim.experiment.sweep.CSV_COLUMNS);
* ``<config>_diagram.png``: the experimental points over the model's branches (fig. 4.17);
* ``<config>_experiment.png``: the points alone, with the period panel;
* ``bag/<config>/<ns>/``: the MCAP bags of each plant (all topics, experiment events);
* ``closed_loop.png``: the closed loop (:mod:`drill_rig.demo_loop`): the torsional rig
  from rest at the steady-rotation voltage of 5 rad/s (open loop: stick-slip) beside a
  controller node (``soft_torque``) lock-step with its plant (suppressed), 60 s each;
* ``summary.txt``: each step's class against the model's, the closed loop's verdicts,
  and the wall times.

The model's expected class of a step comes from the bifurcation points of the computed
diagram: stuck below u_Ep (4.7); on the up sweep stick-slip up to the discontinuous fold
E, steady rotation above; on the down sweep steady rotation down to Hopf C, stick-slip
below. The same plan is also run on the noise-free model
(``drill_sim.experiment.sweep.simulate_plan``); without a diagram (``--no-diagram``, or a
config not in ``--diagram-configs``) that simulated steady state is the model's class,
and the overlay shows the model's equilibria and those simulated stick-slip states.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from drill_sim.experiment.sweep import (
    SweepError,
    parse_perturbations,
    parse_voltages,
    plan_sweep,
    plot_experiment,
    simulate_plan,
    split_plan,
    write_results_csv,
)

#: voltages of the demo (V): stuck (0.1), stick-slip only (0.5-1.5), coexistence
#: (2-3.75: stick-slip going up, steady rotation going down), steady rotation (4-5)
#: configurations of the demo, in order: table 4.1 (model 4.1), then table 5.1 (5.1)
DEMO_CONFIGS = ("torsional", "full")
DEMO_VOLTAGES = (0.1, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 3.75, 4.0, 4.5, 5.0)
#: windows of the demo (s of simulated time): shorter than the thesis's 50 s / 100 s to
#: fit a few minutes, still 4-6 stick-slip periods per record (period 4.7-6.7 s from 1 V
#: up, 10.7 s at 0.5 V); with 25 s the 1 V step of the full model once held too few
#: whole periods after its transient and was classed an equilibrium
DEMO_SETTLE, DEMO_FIRST_SETTLE, DEMO_RECORD, DEMO_RECORD_LOW = 10.0, 30.0, 30.0, 50.0
#: the up sweep's perturbation (figure 4.18): stop the lower disc for 0.5 s per step
DEMO_PERTURBATION = "up=hold:0.5"
#: sample rate of the demo's plants (Hz): 50x the stick-slip frequency, Nyquist (50 Hz) above
#: the filter's 31.8 Hz cut-off, a tenth of the 1 kHz messages (the benchmarks measure 1 kHz)
DEMO_RATE = 100.0
#: the closed loop of the demo: the law, its set-point (rad/s: open loop at its voltage,
#: 2.9 V, sticks and slips on the torsional rig), plant time (s) and rate (Hz);
#: the last LOOP_WINDOW s are judged: three stick-slip periods of the open loop (4.76 s at
#: 2.9 V), so that its steady-state class is a limit cycle (over 10 s, fewer than two whole
#: periods, classify() could not tell it from an equilibrium)
LOOP_CONFIG, LOOP_LAW, LOOP_SETPOINT, LOOP_DURATION, LOOP_RATE = (
    "torsional", "soft_torque", 5.0, 60.0, 1000.0)
LOOP_WINDOW = 20.0
#: thesis values (section 4.3.1), used if the diagram cannot be computed
THESIS_C, THESIS_E = 1.6865, 3.835


def _diagram(config: str):
    """The model's bifurcation diagram over u in [0, 5] V (runs in a worker process)."""
    from drill_sim.bifurcation.diagram import compute_diagram
    from drill_sim.model.parameters import load_parameters

    return compute_diagram(load_parameters(config), "u", (0.0, 5.0))


def model_thresholds(params, diagram=None) -> dict:
    """u_Ep (4.7), Hopf C (largest Hopf point) and fold E (largest discontinuous fold)
    from the diagram, the thesis's values where the diagram has none."""
    c = e = None
    source = "thesis (section 4.3.1)"
    if diagram is not None:
        hopf = [b.p for b in diagram.of_type("hopf")]
        folds = [b.p for b in diagram.of_type("discontinuous_fold")]
        if hopf and folds:
            c, e, source = max(hopf), max(folds), "computed diagram"
    if c is None:
        c, e = THESIS_C, THESIS_E
    return {"u_Ep": float(params.u_Ep), "C": float(c), "E": float(e), "source": source}


def expected_class(u: float, direction: str, th: dict) -> str | None:
    """The model's class of a step (None in the narrow band u_Ep..0.19 V around the small
    Hopf B/fold D pair, where the answer depends on details)."""
    if u < th["u_Ep"]:
        return "stuck"
    if u < 0.19:
        return None
    if direction == "up":
        return "limit_cycle" if u < th["E"] else "equilibrium"
    return "equilibrium" if u > th["C"] else "limit_cycle"


def _parser() -> argparse.ArgumentParser:
    class P(argparse.ArgumentParser):
        def error(self, message):
            raise SweepError(message)

    p = P(prog="drill-rig demo", description="The bifurcation experiment of figure 4.17 on "
          "the node suite in simulated time, with the model's branches overlaid.")
    p.add_argument("--output", help="output folder (default out/demo-<date>-<time>)")
    p.add_argument("--configs", default=",".join(DEMO_CONFIGS),
                   help="comma-separated configurations, run one after the other (default "
                   f"{','.join(DEMO_CONFIGS)}; torsional alone takes about half the time)")
    p.add_argument("--voltages", default=",".join(f"{v:g}" for v in DEMO_VOLTAGES))
    p.add_argument("--settle", type=float, default=DEMO_SETTLE)
    p.add_argument("--first-settle", type=float, default=DEMO_FIRST_SETTLE)
    p.add_argument("--record", type=float, default=DEMO_RECORD)
    p.add_argument("--record-low", type=float, default=DEMO_RECORD_LOW)
    p.add_argument("--perturb", default=DEMO_PERTURBATION)
    p.add_argument("--rate", type=float, default=DEMO_RATE, help="plant sample rate, Hz")
    p.add_argument("--no-diagram", action="store_true",
                   help="skip the model's diagram (overlay the equilibria and the simulated "
                   "stick-slip states instead)")
    p.add_argument("--diagram-configs", default=",".join(DEMO_CONFIGS),
                   help="configs whose diagram is computed (default all; the others get "
                   "the fallback overlay)")
    p.add_argument("--no-bag", action="store_true", help="do not record bags")
    loop = p.add_argument_group("closed loop (drill_rig.demo_loop)")
    loop.add_argument("--no-closed-loop", action="store_true", help="skip the closed loop")
    loop.add_argument("--loop-law", default=LOOP_LAW, help=f"control law (default {LOOP_LAW})")
    loop.add_argument("--loop-setpoint", type=float, default=LOOP_SETPOINT,
                      help="lower-disc speed set-point, rad/s")
    loop.add_argument("--loop-duration", type=float, default=LOOP_DURATION,
                      help="s of plant time of each loop")
    loop.add_argument("--loop-rate", type=float, default=LOOP_RATE, help="plant rate, Hz "
                      "(the controller answers every sample)")
    return p


def _fallback_branches(params, model_rows, th):
    """Overlay without a computed diagram: the equilibrium branch from drill_sim.equilibria.points
    (stable above Hopf C of ``th``) and the model's simulated stick-slip steady states of
    the same plan (simulate_plan, up sweep) as a periodic branch."""
    import numpy as np

    from drill_sim.continuation.results import Branch, BranchPoint
    from drill_sim.equilibria.points import equilibria

    pts = []
    for u in np.linspace(0.16, 5.0, 120):
        for eq in equilibria(params, float(u)):
            pts.append(BranchPoint(float(u), eq.state(params), bool(u > th["C"]),
                                   eq.omega, eq.omega, eq.r, eq.r))
    cycles = sorted((r for r in model_rows if r.cls == "limit_cycle" and r.direction == "up"),
                    key=lambda r: r.voltage)
    per = [BranchPoint(r.voltage, np.zeros(0), True, r.omega_l_max_mean, r.omega_l_min_mean,
                       period=r.period) for r in cycles]
    return [Branch("equilibrium", "u", pts, label="e", origin="analytic"),
            Branch("periodic", "u", per, label="p", origin="simulation")]


def run_config(config: str, args, out: Path, diagram_future, log) -> dict:
    """One configuration: the experiment on two plants, CSV, plots, comparison."""
    from drill_rig.experiment_cli import dead_check, run_sweep, start_plants
    from drill_sim.experiment.controller import PARAMETERS, check_config
    from drill_sim.model.models import make_model
    from drill_sim.model.parameters import load_parameters

    params_rig = load_parameters(config)
    node_params = {k: v for k, (v, _) in PARAMETERS.items()}
    node_params.update(voltages=parse_voltages(args.voltages), directions=["up", "down"],
                       settle=args.settle, first_settle=args.first_settle,
                       record=args.record, record_low=args.record_low,
                       perturbation=args.perturb, namespaces=["/up", "/down"],
                       voltage_limit=float(params_rig.voltage_limit),
                       command_subscribers=1 if args.no_bag else 2)
    checked = check_config(node_params)
    plan = plan_sweep(checked["voltages"], checked["directions"], settle=args.settle,
                      record=args.record, record_low=args.record_low,
                      first_settle=args.first_settle, perturbation=checked["perturbation"])
    plans = split_plan(plan, 2, ["/up", "/down"])
    log(f"{config}: {len(plan.steps)} steps, {max(p.duration for p in plans):.0f} s of "
        f"simulated time per plant, {args.rate:g} Hz")
    bag = None if args.no_bag else out / "bag" / config
    t0 = time.monotonic()
    group = start_plants(config, ["/up", "/down"], sim_time=True,
                         bag=str(bag) if bag else None, rate=args.rate)
    try:
        t_started = time.monotonic()
        rows, error = run_sweep(node_params, alive=dead_check(group))
    finally:
        group.stop_all()
    wall = time.monotonic() - t0
    if error:
        raise SweepError(f"{config}: {error}")
    csv_path = out / f"{config}.csv"
    write_results_csv(csv_path, rows)
    model_rows = [r for p in plans for r in simulate_plan(make_model(params_rig), p,
                                                          rate=args.rate)]
    model_cls = {(r.direction, r.voltage): r.cls for r in model_rows}
    diagram = None
    if diagram_future is not None:
        try:
            diagram = diagram_future.result(timeout=600)
        except Exception as exc:  # noqa: BLE001 - the overlay falls back, and says so
            log(f"{config}: the model's diagram failed ({exc}); overlaying the equilibria "
                f"and the simulated stick-slip states instead")
    th = model_thresholds(params_rig, diagram)
    title = f"{config}: experiment (points), model (lines), figure 4.17"
    plot_path = out / f"{config}_diagram.png"
    if diagram is not None:
        plot_experiment(rows, plot_path, diagram=diagram)
    else:
        plot_experiment(rows, plot_path, branches=_fallback_branches(params_rig, model_rows, th),
                        title=title + "\n(model: equilibria, simulated stick-slip)")
    plot_experiment(rows, out / f"{config}_experiment.png",
                    title=f"{config} configuration: experimental bifurcation diagram")
    checks = []
    for r in rows:
        sim = model_cls.get((r.direction, r.voltage))
        # with a diagram: the class its bifurcation points give; without one, the
        # model's own steady state under the same protocol (simulate_plan)
        exp = expected_class(r.voltage, r.direction, th) if diagram is not None else sim
        checks.append((r, exp, sim))
    return {"config": config, "rows": rows, "checks": checks, "thresholds": th,
            "wall": wall, "run_wall": time.monotonic() - t_started, "csv": csv_path,
            "plot": plot_path, "bag": bag, "diagram": diagram is not None,
            "sim_time": max(p.duration for p in plans)}


def _summary(results: list[dict], out: Path, wall: float, loop: dict | None = None) -> str:
    lines = [f"drill-rig demo: bifurcation experiment in simulated time ({wall:.0f} s wall)",
             ""]
    for res in results:
        th = res["thresholds"]
        matched = res["checks"]
        n_match = sum(1 for r, exp, _ in matched if exp is None or r.cls == exp)
        lines += [f"== {res['config']}: {len(res['rows'])} steps, {res['sim_time']:.0f} s "
                  f"simulated per plant in {res['wall']:.0f} s wall (start-up included)",
                  (f"   model thresholds (computed diagram): u_Ep = {th['u_Ep']:.4f} V, "
                   f"Hopf C = {th['C']:.4f} V, fold E = {th['E']:.4f} V"
                   if res["diagram"] else "   no diagram computed: the model's class is "
                   "its simulated steady state under the same sweep (sim(plan))"),
                  f"   {'dir':4s} {'u [V]':>6s}  {'class':12s} {'model':12s} "
                  f"{'sim(plan)':12s} {'mean':>7s} {'max':>7s} {'min':>7s} {'T [s]':>6s}"]
        for r, exp, m in matched:
            flag = "" if exp is None or r.cls == exp else "  <-- differs"
            lines.append(f"   {r.direction:4s} {r.voltage:6.2f}  {r.cls:12s} "
                         f"{exp or '-':12s} {m or '-':12s} {r.omega_l_mean:7.3f} "
                         f"{r.omega_l_max_mean:7.3f} {r.omega_l_min_mean:7.3f} "
                         + (f"{r.period:6.2f}" if math.isfinite(r.period) else f"{'-':>6s}")
                         + flag)
        lines += [f"   classes matching the model: {n_match} of {len(matched)}",
                  f"   CSV:   {res['csv']}",
                  f"   plot:  {res['plot']}" + ("" if res["diagram"] else
                                                 " (no diagram: model equilibria and "
                                                 "simulated stick-slip)"),
                  f"   plot:  {out / (res['config'] + '_experiment.png')}"]
        if res["bag"]:
            lines.append(f"   bags:  {res['bag']}/up, {res['bag']}/down")
        lines.append("")
    if loop is not None:
        from drill_rig.demo_loop import summary_lines

        lines += summary_lines(loop, LOOP_WINDOW)
        lines += [f"   plot:  {out / 'closed_loop.png'}", ""]
    lines.append(f"everything is in {out.resolve()}")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    t_start = time.monotonic()
    try:
        args = _parser().parse_args(argv)
        configs = [c.strip() for c in args.configs.split(",") if c.strip()]
        if not configs:
            raise SweepError(f"--configs {args.configs!r}: no configuration given")
        parse_voltages(args.voltages)
        parse_perturbations(args.perturb)
        if not (math.isfinite(args.rate) and args.rate > 0):
            raise SweepError(f"--rate {args.rate!r}: must be a positive number of Hz")
        from drill_sim.control.laws import controller_names

        if args.loop_law not in controller_names():
            raise SweepError(f"--loop-law {args.loop_law!r}: unknown control law (known: "
                             f"{', '.join(controller_names())})")
        for name in ("loop_setpoint", "loop_duration", "loop_rate"):
            v = getattr(args, name)
            if not (math.isfinite(v) and v > 0):
                raise SweepError(f"--{name.replace('_', '-')} {v!r}: must be a positive "
                                 "number")
        if args.loop_duration <= LOOP_WINDOW:
            raise SweepError(f"--loop-duration {args.loop_duration!r}: must be longer than "
                             f"the {LOOP_WINDOW:g} s judged at its end")
    except SweepError as exc:
        print(f"drill-rig: error: demo: {exc}", file=sys.stderr)
        return 2
    out = Path(args.output) if args.output else \
        Path("out") / time.strftime("demo-%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)

    def log(text):
        print(f"demo: {text}", flush=True)

    pool = None
    futures = {}
    if not args.no_diagram:
        # the diagrams (a few seconds each on the compiled kernel) are computed while the
        # plants run
        pool = ProcessPoolExecutor(max_workers=1,
                                   mp_context=multiprocessing.get_context("spawn"))
        wanted = args.diagram_configs.split(",")
        futures = {c: pool.submit(_diagram, c) for c in configs if c in wanted}
    results = []
    loop = None
    try:
        for config in configs:
            results.append(run_config(config, args, out, futures.get(config), log))
        if not args.no_closed_loop:
            from drill_rig.demo_loop import plot_loops, run_loop_demo

            loop = run_loop_demo(LOOP_CONFIG, args.loop_law, args.loop_setpoint,
                                 args.loop_duration, args.loop_rate, log)
            plot_loops(loop, out / "closed_loop.png", LOOP_WINDOW)
    except Exception as exc:  # noqa: BLE001 - one line for the user, the bags stay
        print(f"drill-rig: error: demo: {exc}", file=sys.stderr)
        return 1
    finally:
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)
    text = _summary(results, out, time.monotonic() - t_start, loop)
    (out / "summary.txt").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
