"""``drill-sim bifurcation``: compute a bifurcation diagram (and its variants and a
stability map), print a summary, write the JSON and the plot; with ``--controller NAME``
the same for the closed loop of a control law (:mod:`drill_sim.control.analysis`)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from drill_sim.cli.common import (
    CliError,
    add_config,
    add_controller_options,
    check_duration,
    load_config,
    make_law,
    parse_float,
    parse_whole,
)
from drill_sim.control.laws import controller_names
from drill_sim.model.parameters import parameters_from_mapping


def add_parser(sub) -> None:
    bif = sub.add_parser("bifurcation", help="bifurcation diagram: equilibrium and periodic "
                                             "branches, Hopf points, folds, ... (JSON + plot)")
    add_config(bif)
    bif.add_argument("--parameter", default="u",
                     help="continuation parameter: u (motor voltage, V) or a parameter name "
                          "as for --set (default u)")
    bif.add_argument("--range", nargs=2, required=True, metavar=("A", "B"),
                     help="parameter interval")
    bif.add_argument("--voltage", default=None,
                     help="fixed motor voltage, V, when --parameter is not u")
    bif.add_argument("--json", default=None, help="JSON file to write (branches, bifurcations)")
    bif.add_argument("--plot", default=None, help="PNG bifurcation diagram to write")
    bif.add_argument("--variant", action="append", metavar="NAME=VALUE[,NAME=VALUE]",
                     help="overlay the diagram of a parameter variant (repeatable; "
                          "figures 4.10-4.14, 5.13)")
    bif.add_argument("--map", nargs=3, default=None, metavar=("NAME", "A", "B"),
                     help="two-parameter stability map over NAME in [A, B] against the "
                          "--parameter range (figure 5.15)")
    bif.add_argument("--equilibria-only", action="store_true",
                     help="equilibrium branches, Hopf points and markers only (no shooting)")
    bif.add_argument("--workers", type=int, default=1,
                     help="processes computing the periodic branches' starts in parallel "
                          "(default 1; the diagram is the same for any number)")
    bif.add_argument("--strict", action="store_true",
                     help="fail (exit 2) if a periodic branch cannot be computed, instead "
                          "of a warning")
    bif.add_argument("--start-at", action="append", metavar="P",
                     help="also start a periodic branch from the orbit simulated from rest "
                          "at this parameter value (repeatable)")
    ctl = bif.add_argument_group(
        "closed loop", "with --controller NAME the loop of a control law and the plant: "
        "--parameter is setpoint or a gain of the law, --map NAME A B maps a second "
        "tunable against it")
    ctl.add_argument("--controller", metavar="NAME",
                     help="analyse the closed loop of this law: " + ", ".join(controller_names()))
    ctl.add_argument("--points", default="21",
                     help="grid values over --range (default 21)")
    ctl.add_argument("--map-points", default="9",
                     help="grid values over the --map range (default 9)")
    ctl.add_argument("--simulate", default="30", metavar="S",
                     help="seconds of plant time of the run from rest at each grid value "
                          "(stick-slip or not over its last 10 s; default 30, 0: "
                          "eigenvalues only)")
    add_controller_options(bif)
    bif.set_defaults(run=run)


def _grid_points(text: str, what: str) -> int:
    n = parse_whole(text, what, 2)
    if n > MAX_GRID_POINTS:
        raise CliError(f"{what} {text!r}: at most {MAX_GRID_POINTS} (each value is an "
                       "eigenvalue problem and, with --simulate, a run from rest)")
    return n


def run_controller(args: argparse.Namespace) -> int:
    """``bifurcation --controller``: the closed loop's equilibria along a tunable, their
    stability and Hopf points, the runs from rest, optionally the two-parameter map."""
    import numpy as np

    from drill_sim.control.analysis import loop_map, scan, simulate_scan
    from drill_sim.control.closed_loop import ASSESS_WINDOW
    from drill_sim.control.plot import plot_map, plot_scan

    for opt in ("variant", "start_at", "voltage"):
        if getattr(args, opt):
            raise CliError(f"--{opt.replace('_', '-')} cannot be used with --controller")
    params = load_config(args)
    law = make_law(args, params)
    tunables = list(law.values())
    parameter = args.parameter
    if parameter not in tunables:
        raise CliError(f"--parameter {parameter!r}: with --controller {law.name} it is one of "
                       f"{', '.join(tunables)}")
    if args.range is None or len(args.range) != 2:
        raise CliError("--range needs two numbers A B")
    a, b = (parse_float(v, "--range") for v in args.range)
    n = _grid_points(args.points, "--points")
    duration = parse_float(args.simulate, "--simulate")
    if duration != 0 and duration <= ASSESS_WINDOW:
        raise CliError(f"--simulate {args.simulate!r} s: must be 0 or longer than the "
                       f"{ASSESS_WINDOW:g} s window it is classed over")
    runs = n * (_grid_points(args.map_points, "--map-points") if args.map else 1)
    check_duration(runs * duration, f"--simulate {duration:g} s at each of the {runs} grid "
                                    "values, in all")
    for path, what in ((args.json, "--json"), (args.plot, "--plot")):
        if path and not Path(path).resolve().parent.is_dir():
            raise CliError(f"{what} {path!r}: folder does not exist")
    values = np.linspace(a, b, n)
    for v in (a, b):      # a value out of the tunable's range: one line naming it
        law.set(**{parameter: v})
    law.set(**{parameter: float(values[0])})
    keep = law.values()

    def progress(text):
        print(text, flush=True)

    if args.map:
        name = args.map[0]
        if name not in tunables or name == parameter:
            raise CliError(f"--map {name!r}: a tunable of {law.name} other than "
                           f"{parameter} ({', '.join(t for t in tunables if t != parameter)})")
        m_lo, m_hi = parse_float(args.map[1], "--map A"), parse_float(args.map[2], "--map B")
        for v in (m_lo, m_hi):
            law.set(**{name: v})
        law.set(**keep)
        y = np.linspace(m_lo, m_hi, _grid_points(args.map_points, "--map-points"))
        result = loop_map(params, law, parameter, values, name, y, duration or None,
                          progress=progress)
        counts = {c: int((result.classes == c).sum()) for c in set(result.classes.ravel())}
        print(f"{law.name}: map of {parameter} x {name}: equilibrium stable at "
              f"{int(result.stable.sum())} of {result.stable.size} points"
              + (f"; runs from rest: {counts}" if duration else ""))
        doc = result.to_dict()
        if args.plot:
            plot_map(result, args.plot)
    else:
        result = scan(params, law, parameter, values)
        if duration:
            result.runs = simulate_scan(params, law, parameter, values, duration,
                                        progress=progress)
        st = result.stable
        print(f"{law.name}: equilibrium along {parameter} {a:g}..{b:g}: stable at "
              f"{int(st.sum())} of {st.size} values; voltage {result.voltage.min():.4g}.."
              f"{result.voltage.max():.4g} V (limit {params.voltage_limit:g} V"
              + ("" if result.within_limit.all() else ", EXCEEDED at some values") + ")")
        for h in result.hopf:
            print(f"  Hopf at {parameter} = {h.value:.6g}: omega {h.omega:.4g} rad/s, "
                  f"u {h.voltage:.4g} V, frequency {h.frequency:.4g} rad/s")
        if duration:
            ok = sum(a_.suppressed for _, a_ in result.runs)
            print(f"  runs from rest ({duration:g} s): stick-slip suppressed at {ok} of "
                  f"{len(result.runs)} values")
        doc = result.to_dict()
        if args.plot:
            plot_scan(result, args.plot, params.voltage_limit)
    doc["gains"] = keep
    doc["config"] = str(args.config)
    if args.json:
        Path(args.json).write_text(json.dumps(doc, indent=1))
        print(f"wrote {args.json}")
    if args.plot:
        print(f"wrote {args.plot}")
    return 0


def _print_progress(job, r) -> None:
    """One line per finished periodic start (a ``PeriodicJob`` and its ``JobResult``) on
    stdout: a long diagram shows how far it got; stderr stays for the one-line errors."""
    what = ("skipped" if r.skipped else "failed" if r.error else "no start" if r.no_start
            else f"{len(r.result.branches)} segments, "
                 f"{sum(len(b.points) for b in r.result.branches)} points")
    text = job.text if job.kind == "hopf" else f"orbit simulated at {job.text}"
    print(f"periodic start from the {text}: {what}, {r.runs} flow runs, "
          f"{r.seconds:.1f} s wall, {r.cpu:.1f} s CPU", flush=True)


#: largest |u| a diagram may reach, V: far beyond the thesis's 12 V, short of where the
#: equilibrium speed (about proportional to u) and the friction's exponentials overflow
MAX_ANALYSIS_VOLTAGE = 1000.0
#: most grid values along one axis of a closed-loop scan or map
MAX_GRID_POINTS = 10_000


def _check_options(args: argparse.Namespace, names: tuple[str, ...], parse_variant):
    """The range (A, B), the fixed voltage or None, the variants' overrides and the --map
    (name, lo, hi) or None, from the options; ``names``: the continuable parameters,
    ``parse_variant``: :func:`drill_sim.bifurcation.diagram.parse_variant`."""
    if args.range is None or len(args.range) != 2:
        raise CliError("--range needs two numbers A B")
    a, b = (parse_float(v, "--range") for v in args.range)
    u = parse_float(args.voltage, "--voltage") if args.voltage is not None else None
    volts = [("--range", v) for v in (a, b)] if (args.parameter or "u") == "u" else []
    for what, v in volts + ([("--voltage", u)] if u is not None else []):
        if abs(v) > MAX_ANALYSIS_VOLTAGE:
            raise CliError(f"{what} {v:g} V: beyond +-{MAX_ANALYSIS_VOLTAGE:g} V, where the "
                           "model's equilibrium speeds overflow (the rig's amplifier gives "
                           "+-5 V; the thesis's diagrams end at 12 V)")
    for path, what in ((args.json, "--json"), (args.plot, "--plot")):
        if path and not Path(path).resolve().parent.is_dir():
            raise CliError(f"{what} {path!r}: folder does not exist")
    variants = [parse_variant(v) for v in args.variant or []]
    stability_range = None
    if args.map:
        name = args.map[0]
        if name not in names or name == "u":
            raise CliError(f"--map: unknown parameter {name!r} (valid: "
                           f"{', '.join(names[1:])})")
        stability_range = (name, parse_float(args.map[1], "--map A"),
                           parse_float(args.map[2], "--map B"))
        if (args.parameter or "u") != "u":
            raise CliError("--map needs --parameter u (the map is NAME against u)")
    return (a, b), u, variants, stability_range


def _print_summary(args, diagram, variant_diagrams, summary) -> None:
    for line in summary(diagram):
        print(line)
    for ov, d in variant_diagrams:
        print(f"variant {ov}:")
        for line in summary(d)[1:]:
            print(line)
    for msg in diagram.messages:
        if "not computed" in msg:
            print(f"drill-sim: warning: {msg}", file=sys.stderr)
    if diagram.messages:
        print(f"  {len(diagram.messages)} notes on how the branches ended"
              + (" (in the JSON's messages)" if args.json else ""))


def run(args: argparse.Namespace) -> int:
    if args.controller is not None:
        return run_controller(args)
    for opt in ("controllers", "setpoint", "gain", "control_period"):
        if getattr(args, opt):
            raise CliError(f"--{opt.replace('_', '-')} needs --controller")
    # imported here, not at the top: the analysis packages (and scipy.linalg under them)
    # add a few tenths of a second to every drill-sim start
    from drill_sim.bifurcation.diagram import compute_diagram, parse_variant, summary
    from drill_sim.bifurcation.plot import plot_diagram
    from drill_sim.bifurcation.stability_map import stability_map
    from drill_sim.equilibria.branches import continuable_parameters
    from drill_sim.periodic.branches import ShootingError

    params = load_config(args)
    p_range, u, variants, stability_range = _check_options(args, continuable_parameters(),
                                                           parse_variant)
    parameter = args.parameter or "u"
    periodic = not args.equilibria_only
    stability = None
    try:
        starts = tuple(parse_float(v, "--start-at") for v in args.start_at or [])
        if not (isinstance(args.workers, int) and args.workers >= 1):
            raise CliError(f"--workers {args.workers!r}: need a whole number >= 1")
        diagram = compute_diagram(params, parameter, p_range, u=u, periodic=periodic,
                                  strict=args.strict, starts=starts, workers=args.workers,
                                  progress=_print_progress)
        variant_diagrams = []
        for ov in variants:
            merged = params.as_dict()
            merged.update(ov)
            vp = parameters_from_mapping(merged, source=f"--variant {ov}")
            variant_diagrams.append((ov, compute_diagram(vp, parameter, p_range, u=u,
                                                         periodic=periodic,
                                                         strict=args.strict)))
        if stability_range is not None:
            name, m_lo, m_hi = stability_range
            stability = stability_map(params, name, (m_lo, m_hi), p_range)
    except ShootingError as exc:
        raise CliError(f"shooting failed: {exc}") from None
    _print_summary(args, diagram, variant_diagrams, summary)
    if args.json:
        doc = diagram.to_dict()
        doc["variants"] = [{"set": ov, "diagram": d.to_dict()} for ov, d in variant_diagrams]
        if stability is not None:
            doc["map"] = stability.to_dict()
        Path(args.json).write_text(json.dumps(doc, indent=1))
        print(f"wrote {args.json}")
    if args.plot:
        plot_diagram(diagram, args.plot,
                     variants=[(", ".join(f"{k}={v}" for k, v in ov.items()), d)
                               for ov, d in variant_diagrams] or None,
                     stability=stability)
        print(f"wrote {args.plot}")
    return 0
