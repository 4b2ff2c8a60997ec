"""``drill-sim bifurcation``: compute a bifurcation diagram (and its variants and a
stability map), print a summary, write the JSON and the plot."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from drill_sim.cli.common import CliError, add_config, load_config, parse_float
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
    bif.set_defaults(run=run)


def _print_progress(job, r) -> None:
    """One line per finished periodic start (a ``PeriodicJob`` and its ``JobResult``) on
    stdout: a long diagram shows how far it got; stderr stays for the one-line errors."""
    what = ("skipped" if r.skipped else "failed" if r.error else "no start" if r.no_start
            else f"{len(r.result.branches)} segments, "
                 f"{sum(len(b.points) for b in r.result.branches)} points")
    text = job.text if job.kind == "hopf" else f"orbit simulated at {job.text}"
    print(f"periodic start from the {text}: {what}, {r.runs} flow runs, "
          f"{r.seconds:.1f} s wall, {r.cpu:.1f} s CPU", flush=True)


def _check_options(args: argparse.Namespace, names: tuple[str, ...], parse_variant):
    """The range (A, B), the fixed voltage or None, the variants' overrides and the --map
    (name, lo, hi) or None, from the options; ``names``: the continuable parameters,
    ``parse_variant``: :func:`drill_sim.bifurcation.diagram.parse_variant`."""
    if args.range is None or len(args.range) != 2:
        raise CliError("--range needs two numbers A B")
    a, b = (parse_float(v, "--range") for v in args.range)
    u = parse_float(args.voltage, "--voltage") if args.voltage is not None else None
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
    # imported here, not at the top: scipy.optimize adds most of a second to every
    # drill-sim start, and only this command and equilibrium need it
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
