"""``drill-sim estimate``: fit parameters to a record (section 3.3) and write them as a
parameter YAML only if the fit converged."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from drill_sim.cli.common import (
    CliError,
    add_config,
    check_folder,
    load_config,
    parse_float,
    parse_positive,
)
from drill_sim.identification.estimation import (
    DEFAULT_FIT_RATE_HZ,
    DEFAULT_MAX_ITERATIONS,
    FitResult,
    Record,
    fit,
    make_problem,
    plot_fit,
    read_record_bag,
    read_record_csv,
    validate,
)
from drill_sim.identification.stages import STAGES, carry_over
from drill_sim.model.parameters import load_parameters, to_yaml


def add_parser(sub) -> None:
    est = sub.add_parser("estimate", help="fit parameters to a record (nonlinear least "
                                          "squares, section 3.3)")
    src = est.add_mutually_exclusive_group(required=True)
    src.add_argument("--csv", help="record as CSV (drill-sim simulate --sensors layout)")
    src.add_argument("--bag", help="record as a rosbag2 folder (MCAP) from drill-rig")
    add_config(est)
    est.add_argument("--free", default=None, help="comma-separated parameters to fit")
    est.add_argument("--stage", choices=tuple(STAGES), default=None,
                     help="fit one stage of section 3.3.2 / 4.1: upper (disc alone, theta_u), "
                          "lower (string + bearings, brake off, theta_l), friction (brake "
                          "law, theta_l), lateral (full model, r)")
    est.add_argument("--fix", default=None,
                     help="comma-separated parameters to keep out of the stage's free set")
    est.add_argument("--carry", default=None, metavar="FITTED.yaml",
                     help="take what the stages before --stage estimated from this fitted "
                          "file (J_C from its J_A by (3.23) for the lateral stage)")
    est.add_argument("--validate", default=None, metavar="RECORD",
                     help="second record (CSV or bag folder) to report the validation R^2 on")
    est.add_argument("--namespace", default="", help="ROS namespace of the bag's topics")
    est.add_argument("--rate", default=None,
                     help="rate the residuals are compared at, Hz (default 100)")
    est.add_argument("--r2-min", default=None,
                     help="R^2 below which the fit counts as not converged (default 0.999 "
                          "for theta_u, theta_l, 0.95 for r)")
    est.add_argument("--max-iter", default=None,
                     help="largest number of least-squares evaluations per fitting horizon "
                          "(default 60)")
    est.add_argument("--output", required=True, help="fitted parameter YAML to write")
    est.add_argument("--json", default=None, help="JSON report to write")
    est.add_argument("--plot", default=None, help="PNG fit plot to write")
    est.set_defaults(run=run)


def load_record(path: str, is_bag: bool, namespace: str) -> Record:
    """A record from a bag folder or a CSV file."""
    if is_bag:
        return read_record_bag(path, namespace)
    return read_record_csv(path)


def _r2_min(text: str | None) -> float | None:
    if not text:
        return None
    value = parse_float(text, "--r2-min")
    if not 0 < value <= 1:
        raise CliError(f"--r2-min {text!r} must lie in (0, 1]")
    return value


def _print_result(result: FitResult) -> None:
    for n in result.problem.free:
        print(f"{n} = {result.values[n]:.6g} +- {result.std_errors[n]:.2g} "
              f"(start {result.start_values[n]:.6g})")
    print("R^2 " + ", ".join(f"{s} = {v:.6f}" for s, v in result.r2.items())
          + (" ; validation " + ", ".join(f"{s} = {v:.6f}" for s, v in
                                          result.validation_r2.items())
             if result.validation_r2 else "")
          + f" ; {result.nfev} iterations, {result.elapsed_s:.1f} s")


def run(args: argparse.Namespace) -> int:
    """Fit, write the YAML (only if converged), the JSON report and the plot."""
    params = load_config(args)
    for opt in ("output", "json", "plot"):
        check_folder(getattr(args, opt), f"--{opt}")
    fit_rate = parse_positive(args.rate or str(DEFAULT_FIT_RATE_HZ), "--rate")
    r2_min = _r2_min(args.r2_min)
    max_iter = int(parse_positive(args.max_iter or str(DEFAULT_MAX_ITERATIONS), "--max-iter"))
    namespace = args.namespace or ""
    if args.carry:
        if not args.stage:
            raise CliError("--carry needs --stage: it takes what the stages before it "
                           "estimated")
        params = carry_over(load_parameters(args.carry), params, args.stage)
    problem = make_problem(params, args.stage, args.free, args.fix)
    record = load_record(args.bag or args.csv, bool(args.bag), namespace)
    result = fit(record, params, fit_rate=fit_rate, r2_min=r2_min,
                 max_iterations=max_iter, problem=problem)
    if args.validate:
        validate(result, load_record(args.validate, Path(args.validate).is_dir(), namespace),
                 fit_rate)
    if args.json:
        Path(args.json).write_text(json.dumps(result.report(), indent=2) + "\n")
    if args.plot:
        plot_fit(result, args.plot)
    _print_result(result)
    if not result.converged:
        print("drill-sim: error: the fit did not converge: " + "; ".join(result.reasons)
              + f"; {args.output} not written", file=sys.stderr)
        return 2
    Path(args.output).write_text(to_yaml(result.parameters))
    print(f"wrote {args.output}" + (f", {args.json}" if args.json else "")
          + (f", {args.plot}" if args.plot else ""))
    return 0
