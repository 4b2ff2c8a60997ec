"""``drill-sim``: command line of the simulation core.

    drill-sim simulate --config FILE [--set NAME=VALUE ...] (--voltage U | --schedule FILE.csv)
                       --duration S [--rate HZ] [--sensors] --output FILE.csv [--plot FILE.png]
                       [--hold T:DURATION] [--kick T:DOMEGA] [--release-lateral T]
                       [--fix-lateral T] [--init NAME=VALUE] [--integrator fast|reference]
    drill-sim equilibrium --config FILE [--set ...] --voltage U
    drill-sim demo [--output-dir DIR]
    drill-sim bifurcation --config FILE [--set ...] [--parameter u|NAME] --range A B
                          [--json OUT.json] [--plot OUT.png] [--variant NAME=VALUE ...]
                          [--map NAME A B] [--equilibria-only] [--strict] [--start-at P]
    drill-sim excitation --kind quasi-random|validation --duration S [--seed N]
                         [--amplitude V] --output FILE.csv
    drill-sim estimate (--csv FILE | --bag DIR) --config START.yaml (--free NAMES | --stage S)
                       [--fix NAMES] [--carry FITTED.yaml] [--validate RECORD]
                       [--rate HZ] [--r2-min R2] [--max-iter N] [--namespace NS]
                       --output FITTED.yaml [--json REPORT.json] [--plot FIT.png]

Bad input (a NaN voltage, a broken schedule, an unknown parameter, a
malformed YAML) ends with one line ``drill-sim: error: ...`` and exit code 2.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

from drill_sim.measure.sensors import VELOCITY_CUTOFF_RAD_S as _SENSOR_FILTER_RAD_S
from drill_sim.model.inputs import (
    FixLateral,
    Hold,
    InputError,
    Kick,
    ReleaseLateral,
    check_voltage,
    read_schedule,
)
from drill_sim.model.parameters import (
    ParameterError,
    RigParameters,
    load_parameters,
    parse_override,
)


class CliError(Exception):
    """A usage problem reported as one line."""


class _Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse takes only -5 and -.5 for values, so "--voltage -1e-3" or "--voltage -inf"
        # would fail as "expected one argument"; no option of ours looks like a number
        self._negative_number_matcher = re.compile(r"^-(?:\.?\d|inf|nan)", re.IGNORECASE)

    def error(self, message):  # one line, exit 2, like the other errors
        raise CliError(message)


def _float(text: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise CliError(f"{what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise CliError(f"{what} {text!r} is not a finite number")
    return value


def _pair(text: str, what: str) -> tuple[float, float]:
    parts = text.split(":")
    if len(parts) != 2:
        raise CliError(f"{what} {text!r}: expected T:VALUE")
    return _float(parts[0], f"{what} time"), _float(parts[1], what)


def _load(args) -> RigParameters:
    overrides = dict(parse_override(s) for s in args.set or [])
    return load_parameters(args.config, overrides)


def _add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True,
                   help="ROS 2 parameter YAML (config/torsional.yaml, config/full.yaml), "
                        "or the bare name torsional|full")
    p.add_argument("--set", action="append", metavar="NAME=VALUE",
                   help="override a parameter (repeatable), e.g. --set T_sl=0.25")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="drill-sim", description="Simulate the TU/e drill-string rig.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sim = sub.add_parser("simulate", help="simulate a run and write a CSV")
    _add_config(sim)
    src = sim.add_mutually_exclusive_group(required=True)
    src.add_argument("--voltage", help="constant motor voltage, V")
    src.add_argument("--schedule", help="piecewise-constant voltage, CSV with columns t,u")
    sim.add_argument("--duration", required=True, help="simulated time, s")
    sim.add_argument("--rate", default="100", help="output sample rate, Hz (default 100)")
    sim.add_argument("--sensors", action="store_true",
                     help="write what the rig's sensors read (quantised angles, noisy LVDTs, "
                          "filtered velocities) plus the true state as *_true columns")
    sim.add_argument("--output", required=True, help="CSV file to write")
    sim.add_argument("--plot", help="PNG time-series plot to write")
    sim.add_argument("--hold", action="append", metavar="T:DURATION",
                     help="hold the lower disc still from T for DURATION s (repeatable)")
    sim.add_argument("--kick", action="append", metavar="T:DOMEGA",
                     help="change omega_l by DOMEGA rad/s at T (repeatable)")
    sim.add_argument("--release-lateral", action="append", metavar="T",
                     help="release the x/y constraints at T (full model)")
    sim.add_argument("--fix-lateral", action="append", metavar="T",
                     help="fix the x/y constraints at T (full model)")
    sim.add_argument("--init", action="append", metavar="NAME=VALUE",
                     help="initial state entry, e.g. --init omega_l=5 (default: rest)")
    sim.add_argument("--integrator", choices=("fast", "reference"), default="fast",
                     help="fast: built-in Dormand-Prince stepper; reference: solve_ivp DOP853")
    sim.add_argument("--rtol", default=None, help="relative tolerance (default 1e-5 fast, "
                                                  "1e-10 reference)")
    sim.add_argument("--method", choices=("RK45", "DOP853"), default=None,
                     help="Runge-Kutta pair of the fast integrator (default: RK45 for the "
                          "torsional model, DOP853 for the full model)")

    eq = sub.add_parser("equilibrium", help="rotating equilibria at a voltage (4.5)/(5.3)")
    _add_config(eq)
    eq.add_argument("--voltage", required=True, help="V")

    demo = sub.add_parser("demo", help="simulate both configurations at a few voltages")
    demo.add_argument("--config", action="append",
                      help="configuration(s) to run (repeatable; default: torsional and full)")
    demo.add_argument("--set", action="append", metavar="NAME=VALUE",
                      help="override a parameter in every configuration (repeatable)")
    demo.add_argument("--output-dir", default=None, help="folder for CSVs and plots")
    demo.add_argument("--duration", default="100", help="simulated time per run, s")

    # --- bifurcation analysis (drill_sim.bifurcation.diagram) ---------------------------------
    bif = sub.add_parser("bifurcation", help="bifurcation diagram: equilibrium and periodic "
                                             "branches, Hopf points, folds, ... (JSON + plot)")
    _add_config(bif)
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

    # --- parameter estimation (drill_sim.identification) ---------------------------------
    exc = sub.add_parser("excitation", help="excitation voltage signal (figure 3.13), CSV t,u")
    exc.add_argument("--kind", choices=("quasi-random", "validation"), required=True)
    exc.add_argument("--duration", required=True, help="s")
    exc.add_argument("--seed", default="0", help="random seed (default 0)")
    exc.add_argument("--amplitude", default="5", help="largest |u|, V (default 5, the "
                                                      "amplifier range)")
    exc.add_argument("--output", required=True, help="CSV file to write (columns t,u)")

    est = sub.add_parser("estimate", help="fit parameters to a record (nonlinear least "
                                          "squares, section 3.3)")
    src = est.add_mutually_exclusive_group(required=True)
    src.add_argument("--csv", help="record as CSV (drill-sim simulate --sensors layout)")
    src.add_argument("--bag", help="record as a rosbag2 folder (MCAP) from drill-rig")
    _add_config(est)
    est.add_argument("--free", default=None, help="comma-separated parameters to fit")
    est.add_argument("--stage", choices=("upper", "lower", "friction", "lateral"), default=None,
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
    return parser


def _initial_state(model, items):
    import numpy as np

    y0 = model.rest_state()
    for item in items or []:
        if "=" not in item:
            raise CliError(f"--init {item!r}: expected NAME=VALUE")
        name, raw = item.split("=", 1)
        name = name.strip()
        if name not in model.state_names:
            raise CliError(f"--init {item!r}: unknown state {name!r} "
                           f"(states: {', '.join(model.state_names)})")
        y0[model.state_names.index(name)] = _float(raw, f"--init {name}")
    return np.asarray(y0)


def cmd_simulate(args) -> int:
    from drill_sim.io.tables import sensor_table, truth_table, write_csv
    from drill_sim.measure.sensors import SensorConfig
    from drill_sim.model.models import make_model
    from drill_sim.simulate.simulator import simulate

    params = _load(args)
    duration = _float(args.duration, "--duration")
    if duration <= 0:
        raise CliError(f"--duration {args.duration!r} must be > 0 s")
    rate = _float(args.rate, "--rate")
    if rate <= 0:
        raise CliError(f"--rate {args.rate!r} must be > 0 Hz")
    if args.sensors and rate <= _SENSOR_FILTER_RAD_S / math.pi:
        raise CliError(f"--rate {args.rate!r} Hz is too low for --sensors: the rig's "
                       f"{_SENSOR_FILTER_RAD_S:g} rad/s velocity filter needs a rate above "
                       f"{_SENSOR_FILTER_RAD_S / math.pi:.4g} Hz")
    if args.voltage is not None:
        voltage = _float(args.voltage, "--voltage")
    else:
        voltage = read_schedule(args.schedule)
    perturbations = []
    for text in args.hold or []:
        t, d = _pair(text, "--hold")
        perturbations.append(Hold(t, d))
    for text in args.kick or []:
        t, d = _pair(text, "--kick")
        perturbations.append(Kick(t, d))
    for text in args.release_lateral or []:
        perturbations.append(ReleaseLateral(_float(text, "--release-lateral")))
    for text in args.fix_lateral or []:
        perturbations.append(FixLateral(_float(text, "--fix-lateral")))
    for p in perturbations:
        if p.t > duration:
            raise CliError(f"perturbation at t = {p.t:g} s is after the end of the run "
                           f"({duration:g} s)")
    model = make_model(params)
    y0 = _initial_state(model, args.init)
    out = Path(args.output)
    if not out.parent.exists():
        raise CliError(f"--output {args.output!r}: folder {str(out.parent)!r} does not exist")
    if args.plot and not Path(args.plot).parent.exists():
        raise CliError(f"--plot {args.plot!r}: folder does not exist")
    if args.integrator == "reference":
        from drill_sim.simulate.reference import ReferenceSimulator
        rtol = _float(args.rtol, "--rtol") if args.rtol else 1e-10
        result = simulate(model, duration, voltage, y0=y0, perturbations=perturbations,
                          rtol=rtol, simulator_class=ReferenceSimulator)
    else:
        from drill_sim.simulate.simulator import DEFAULT_RTOL
        rtol = _float(args.rtol, "--rtol") if args.rtol else DEFAULT_RTOL
        result = simulate(model, duration, voltage, y0=y0, perturbations=perturbations,
                          rtol=rtol, method=args.method)
    if result.saturation is not None and result.saturation.count:
        print(f"drill-sim: warning: {result.saturation.message(params.voltage_limit)}",
              file=sys.stderr)
    tr = result.sample_rate(rate)
    if args.sensors:
        cols = sensor_table(tr, model.has_lateral, SensorConfig.from_parameters(params))
    else:
        cols = truth_table(tr, model.has_lateral, params.r_brake)
    write_csv(out, cols)
    if args.plot:
        from drill_sim.io.plotting import plot_time_series
        src = f"{args.voltage} V" if args.voltage is not None else Path(args.schedule).name
        plot_time_series(cols, args.plot, title=f"{params.model} model, {src}")
    print(f"wrote {out} ({tr.t.size} rows, {len(result.events)} events)"
          + (f" and {args.plot}" if args.plot else ""))
    return 0


def cmd_equilibrium(args) -> int:
    from drill_sim.equilibria.points import equilibria, equilibrium_set

    params = _load(args)
    u = check_voltage(_float(args.voltage, "--voltage"), "--voltage")
    limit = params.voltage_limit
    if abs(u) > limit:
        print(f"drill-sim: warning: --voltage {u:g} V saturated at +-{limit:g} V as the "
              "amplifier does", file=sys.stderr)
        u = max(-limit, min(limit, u))
    print(f"u_Ep = {params.u_Ep:.6f} V, u_En = {params.u_En:.6f} V (4.7), (4.11)")
    rest = equilibrium_set(params, u)
    if rest is not None:
        print(f"at rest: alpha in [{rest.alpha_min:.6f}, {rest.alpha_max:.6f}] rad (4.14)")
    for eq in equilibria(params, u):
        print(f"omega_eq = {eq.omega:.6f} rad/s, alpha_eq = {eq.alpha:.6f} rad, "
              f"x_eq = {eq.x:.6e} m, y_eq = {eq.y:.6e} m, r_eq = {eq.r:.6e} m")
    return 0


def cmd_demo(args) -> int:
    from drill_sim.cli.demo import run_demo

    overrides = dict(parse_override(s) for s in args.set or [])
    configs = [load_parameters(c, overrides) for c in (args.config or ["torsional", "full"])]
    duration = _float(args.duration, "--duration")
    if duration <= 0:
        raise CliError(f"--duration {args.duration!r} must be > 0 s")
    return run_demo(args.output_dir, duration, configs=configs)


def cmd_bifurcation(args) -> int:
    from drill_sim.bifurcation.diagram import run_cli

    return run_cli(args, _load(args))


def cmd_excitation(args) -> int:
    from drill_sim.identification.excitation import run_cli

    return run_cli(args)


def cmd_estimate(args) -> int:
    from drill_sim.identification.estimation import run_cli

    return run_cli(args, _load(args))


def main(argv=None) -> int:
    from drill_sim.simulate.simulator import SimulationError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        return {"simulate": cmd_simulate, "equilibrium": cmd_equilibrium,
                "demo": cmd_demo, "bifurcation": cmd_bifurcation,
                "excitation": cmd_excitation, "estimate": cmd_estimate}[args.command](args)
    except (CliError, ParameterError, InputError, SimulationError) as exc:
        print(f"drill-sim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"drill-sim: error: {exc.filename or ''}: {exc.strerror}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"drill-sim: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
