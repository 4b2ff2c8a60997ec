"""``drill-sim simulate``: one run of the rig model written as a CSV (and a plot); with
``--controller NAME`` a control law closed around the rig plant in-process (the same
loop and encoders as the ROS controller node in lock-step)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from drill_sim.cli.common import (
    CliError,
    add_config,
    add_controller_options,
    check_duration,
    check_folder,
    check_samples,
    load_config,
    make_law,
    parse_float,
    parse_pair,
    parse_positive,
)
from drill_sim.control.laws import controller_names
from drill_sim.io.plotting import plot_time_series
from drill_sim.io.tables import sensor_table, truth_table, write_csv
from drill_sim.measure.sensors import VELOCITY_CUTOFF_RAD_S as _SENSOR_FILTER_RAD_S
from drill_sim.measure.sensors import SensorConfig
from drill_sim.model.inputs import FixLateral, Hold, Kick, ReleaseLateral, read_schedule
from drill_sim.model.models import make_model
from drill_sim.simulate import backend
from drill_sim.simulate.simulator import DEFAULT_RTOL, PythonLoopSimulator, simulate

#: tick rate of the plant in a closed loop (the rig's sample rate), Hz
PLANT_RATE = 1000.0


def add_parser(sub) -> None:
    sim = sub.add_parser("simulate", help="simulate a run and write a CSV")
    add_config(sim)
    src = sim.add_mutually_exclusive_group(required=True)
    src.add_argument("--voltage", help="constant motor voltage, V")
    src.add_argument("--schedule", help="piecewise-constant voltage, CSV with columns t,u")
    src.add_argument("--controller", metavar="NAME",
                     help="close a control law around the rig plant instead (1 kHz ticks, "
                          "the rig's quantised encoders, as over ROS): "
                          + ", ".join(controller_names()))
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
    add_controller_options(sim)
    sim.set_defaults(run=run)


def initial_state(model, items) -> np.ndarray:
    """The rest state with the ``--init NAME=VALUE`` entries set."""
    y0 = model.rest_state()
    for item in items or []:
        if "=" not in item:
            raise CliError(f"--init {item!r}: expected NAME=VALUE")
        name, raw = item.split("=", 1)
        name = name.strip()
        if name not in model.state_names:
            raise CliError(f"--init {item!r}: unknown state {name!r} "
                           f"(states: {', '.join(model.state_names)})")
        y0[model.state_names.index(name)] = parse_float(raw, f"--init {name}")
    return np.asarray(y0)


def perturbations(args: argparse.Namespace, duration: float, params=None) -> list:
    """Hold, Kick, ReleaseLateral and FixLateral from the options, none after the run;
    with ``params``, kicks and holds within the plant's bounds (drill_sim.rig.plant:
    kick_limit, HOLD_MAX_S), else CliError naming the option and value."""
    from drill_sim.rig.plant import HOLD_MAX_S, KICK_FACTOR, kick_limit

    out = [Hold(*parse_pair(text, "--hold")) for text in args.hold or []]
    out += [Kick(*parse_pair(text, "--kick")) for text in args.kick or []]
    if params is not None:
        limit = kick_limit(params)
        for text, p in zip((args.hold or []) + (args.kick or []), out, strict=True):
            if isinstance(p, Kick) and abs(p.delta_omega) > limit:
                raise CliError(f"--kick {text!r}: beyond +-{limit:.4g} rad/s ({KICK_FACTOR:g} "
                               "times the largest speed the motor can drive this rig to)")
            if isinstance(p, Hold) and p.duration > HOLD_MAX_S:
                raise CliError(f"--hold {text!r}: longer than {HOLD_MAX_S:g} s")
    out += [ReleaseLateral(parse_float(text, "--release-lateral"))
            for text in args.release_lateral or []]
    out += [FixLateral(parse_float(text, "--fix-lateral")) for text in args.fix_lateral or []]
    for p in out:
        if p.t > duration:
            raise CliError(f"perturbation at t = {p.t:g} s is after the end of the run "
                           f"({duration:g} s)")
    return out


def _sample_rate(args: argparse.Namespace) -> float:
    rate = parse_positive(args.rate, "--rate", "Hz")
    if args.sensors and rate <= _SENSOR_FILTER_RAD_S / math.pi:
        raise CliError(f"--rate {args.rate!r} Hz is too low for --sensors: the rig's "
                       f"{_SENSOR_FILTER_RAD_S:g} rad/s velocity filter needs a rate above "
                       f"{_SENSOR_FILTER_RAD_S / math.pi:.4g} Hz")
    return rate


def run_controller(args: argparse.Namespace, params, duration: float, rate: float) -> int:
    """``simulate --controller``: the law closed around :class:`RigPlant` in-process."""
    for opt in ("hold", "kick", "release_lateral", "fix_lateral", "init"):
        if getattr(args, opt):
            raise CliError(f"--{opt.replace('_', '-')} cannot be used with --controller "
                           "(the closed loop starts from rest)")
    if args.integrator != "fast" or args.rtol or args.method:
        raise CliError("--integrator/--rtol/--method cannot be used with --controller "
                       "(the plant's own simulator runs)")
    from drill_sim.control.closed_loop import ASSESS_WINDOW, run_closed_loop
    law = make_law(args, params)
    from drill_sim.rig.plant import RigPlant
    plant = RigPlant(params, rate=PLANT_RATE)
    step = max(1, int(round(PLANT_RATE / rate)))
    if abs(PLANT_RATE / step - rate) > 1e-9 * rate:
        raise CliError(f"--rate {args.rate!r} Hz: with --controller it must divide the "
                       f"plant's {PLANT_RATE:g} Hz")
    check_folder(args.output, "--output")
    if args.plot:
        check_folder(args.plot, "--plot")
    run = run_closed_loop(plant, law, duration, true_state=True)
    cols = run.table(step)
    write_csv(Path(args.output), cols)
    setpoint = law.values().get("setpoint", 0.0)
    if args.plot:
        plot_time_series(cols, args.plot, title=f"{params.model} model, {law.name} to "
                                                f"{setpoint:g} rad/s")
    gains = ", ".join(f"{k}={v:g}" for k, v in law.values().items())
    print(f"{law.name} ({gains}), every {run.every} tick(s)")
    if duration > ASSESS_WINDOW:
        print(run.assess().summary())
    print(f"wrote {args.output} ({cols['t'].size} rows, {run.command_t.size} commands)"
          + (f" and {args.plot}" if args.plot else ""))
    return 0
def params_columns(params, sensors: bool) -> tuple[str, ...]:
    """The CSV's columns, roughly (for the cost estimate): t, u, the state, and with
    ``sensors`` the readings and the true state beside them."""
    states = make_model(params).state_names
    readings = ("theta_u", "theta_l", "omega_u", "omega_l", "x0", "y0", "brake_force")
    return ("t", "u", *states, "stick_upper", "stick_lower") + (readings if sensors else ())


def run(args: argparse.Namespace) -> int:
    params = load_config(args)
    duration = check_duration(parse_positive(args.duration, "--duration", "s"))
    rate = _sample_rate(args)
    # a column per state and its derivative-like companions (truth) or readings (sensors)
    check_samples(rate, duration, len(params_columns(params, args.sensors)))
    if args.controller is not None:
        return run_controller(args, params, duration, rate)
    for opt in ("controllers", "setpoint", "gain", "control_period"):
        if getattr(args, opt):
            raise CliError(f"--{opt.replace('_', '-')} needs --controller")
    if args.voltage is not None:
        voltage = parse_float(args.voltage, "--voltage")
    else:
        voltage = read_schedule(args.schedule)
    kicks = perturbations(args, duration, params)
    model = make_model(params)
    y0 = initial_state(model, args.init)
    out = Path(args.output)
    check_folder(args.output, "--output")
    if args.plot:
        check_folder(args.plot, "--plot")
    if args.integrator == "reference":
        # scipy.integrate: loaded only for this integrator
        from drill_sim.simulate.reference import ReferenceSimulator
        rtol = parse_float(args.rtol, "--rtol") if args.rtol else 1e-10
        result = simulate(model, duration, voltage, y0=y0, perturbations=kicks,
                          rtol=rtol, simulator_class=ReferenceSimulator)
    else:
        rtol = parse_float(args.rtol, "--rtol") if args.rtol else DEFAULT_RTOL
        # the process's one run: on the Python loop if that is quicker than numba's load
        quicker = backend.python_is_quicker(params.model, duration)
        result = simulate(model, duration, voltage, y0=y0, perturbations=kicks,
                          rtol=rtol, method=args.method,
                          simulator_class=PythonLoopSimulator if quicker else None)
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
        src = f"{args.voltage} V" if args.voltage is not None else Path(args.schedule).name
        plot_time_series(cols, args.plot, title=f"{params.model} model, {src}")
    print(f"wrote {out} ({tr.t.size} rows, {len(result.events)} events)"
          + (f" and {args.plot}" if args.plot else ""))
    return 0
