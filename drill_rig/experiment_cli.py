"""``drill-rig experiment``: start plants, filters (and recorders), run the sweep, write results.

    drill-rig experiment --config torsional --range 0 5 0.25 --sim-time --output exp.csv
    drill-rig experiment --config torsional --controller soft_torque --setpoints 2,5,8 \
        --sim-time --output closed.csv                     # closed loop: set-point sweep
    drill-rig experiment --ros-args -p voltages:=[1.0] -p namespaces:=[/rig1]  # node mode

:func:`main` starts the plants, filters (and recorders) as child processes
(:func:`start_plants`), runs :class:`drill_rig.nodes.experiment.ExperimentNode` in this
process (:func:`run_sweep`), writes the CSV and the plot and stops the children by PID.
``--attach NS1,NS2`` drives plants that are already running (on this or another machine
of the same ROS domain) and starts nothing. ``--schedule FILE.csv`` plays a ``t,u``
voltage schedule into motor_voltage instead of a sweep (identification records). With
``--ros-args`` (as ``ros2 run drill_rig experiment`` does) the node drives running
plants with its parameters from the command line and writes the CSV to ``output``.

``--controller NAME`` closes the loop: a ``controller`` node (drill_rig.nodes.controller)
runs the law NAME beside each plant (in simulated time lock-step with it), and the sweep
steps its speed set-point (``speed_setpoint``, rad/s: ``--setpoints`` or ``--range``)
instead of the voltage; each step is classed as the open-loop sweep classes it, and an
equilibrium is stick-slip suppressed, a limit cycle or a stuck disc is not.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

from drill_rig.runner import error_exit
from drill_sim.experiment.controller import PARAMETERS, check_config, make_plans, swept
from drill_sim.experiment.sweep import (
    FIRST_SETTLE,
    SETTLE,
    StepResult,
    SweepError,
    default_namespaces,
    parse_directions,
    parse_voltages,
    plot_experiment,
    voltage_range,
    write_results_csv,
)
from drill_sim.model.inputs import InputError

PROG = "drill-rig experiment"
STATUS_POLL_S = 0.05   # wall s per spin while waiting for a status


def _defaults() -> dict:
    return {k: v for k, (v, _) in PARAMETERS.items()}


def _run(parameters: dict, ros_args: list[str], alive=None, progress=None):
    """(exit code of drill_rig.runner.run_node, the ExperimentNode or None if it did not
    start: then run_node has printed why)."""
    from rclpy.parameter import Parameter

    from drill_rig.nodes.experiment import ExperimentNode
    from drill_rig.runner import run_node

    nodes: list = []

    def make():
        overrides = [Parameter(k, value=v) for k, v in parameters.items()]
        nodes.append(ExperimentNode(alive=alive, progress=progress,
                                    parameter_overrides=overrides))
        return nodes[0]

    code = run_node(make, "experiment", ros_args, executor="events")
    return code, (nodes[0] if nodes else None)


def run_sweep(parameters: dict, alive: Callable[[], str | None] | None = None,
              progress=None) -> tuple[list[StepResult], str | None]:
    """Run an ExperimentNode with ``parameters`` in this process until it finishes or
    fails; returns (results, error). KeyboardInterrupt on SIGINT/SIGTERM before the end;
    SweepError/InputError for bad parameters. ``alive()``: an optional check of the child
    processes, an error text when one died; ``progress(node)``: called every watchdog
    round. The ROS domain is the environment's."""
    code, node = _run(parameters, [], alive, progress)
    if node is None:
        raise SweepError(f"the experiment node did not start (exit code {code})")
    if not node.finished:
        raise KeyboardInterrupt
    return node.results, node.error


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (project rule)
        raise SweepError(message)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog=PROG, description="Run a bifurcation experiment (sections 4.3.1, 5.3.1) "
                "on simulated plants: starts plant(s), filter(s), optionally recorder(s), "
                "sweeps the voltage, writes a CSV and the experimental diagram.")
    p.add_argument("--config", help="rig configuration: torsional, full or a YAML path")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--voltages", help="V1,V2,... (V)")
    g.add_argument("--setpoints", help="W1,W2,... speed set-points (rad/s), with --controller")
    g.add_argument("--range", nargs=3, metavar=("A", "B", "STEP"), help="A to B by STEP (V; "
                   "rad/s with --controller)")
    g.add_argument("--schedule", help="t,u CSV played into motor_voltage (identification)")
    p.add_argument("--directions", default="up,down", help="up,down | up | down")
    p.add_argument("--settle", type=float, default=SETTLE, help="settle window per step, s")
    p.add_argument("--first-settle", type=float, default=FIRST_SETTLE,
                   help="settle window of the first step of each run, s")
    p.add_argument("--record", type=float, default=None,
                   help="record window per step, s (default: 50 s, 100 s below 1 V)")
    p.add_argument("--record-low", type=float, default=None,
                   help="record window below 1 V, s (default: 100 s, or --record if given)")
    p.add_argument("--perturb", default="none", help="hold:SECONDS | kick:RAD_PER_S at every "
                   "step, or per direction: up=hold:0.5[,down=kick:4]")
    p.add_argument("--plants", type=int, default=None,
                   help="number of plants to split the sweep over (default: one per direction)")
    p.add_argument("--attach", help="NS1,NS2: drive running plants, start nothing")
    p.add_argument("--sim-time", action="store_true", help="plants run in simulated time")
    p.add_argument("--rate", type=float, default=None, help="plant sample rate, Hz")
    p.add_argument("--bag", help="record a bag per plant into this folder")
    p.add_argument("--output", help="results CSV (required for a sweep); each step's row "
                   "is written when the step ends")
    p.add_argument("--resume", action="store_true", help="keep the rows already in "
                   "--output (a run that crashed or was stopped) and run only the steps "
                   "missing, each plant led onto its branch by unrecorded lead-in steps")
    p.add_argument("--plot", help="experimental bifurcation diagram (PNG)")
    p.add_argument("--stall-timeout", type=float, default=15.0,
                   help="error if a plant stops publishing this long, s")
    c = p.add_argument_group("closed loop")
    c.add_argument("--controller", metavar="NAME", help="run this control law (a controller "
                   "node beside each plant) and sweep its speed set-point")
    c.add_argument("--control-period", type=float, metavar="S", help="the controller's "
                   "period, s (default 0.001)")
    c.add_argument("--controller-param", action="append", metavar="NAME:=VALUE",
                   help="a parameter of the controller nodes (e.g. soft_torque.kp:=2); "
                   "repeatable")
    return p


def parse_args(argv) -> tuple[argparse.Namespace, dict]:
    """Parse and validate; returns (args, node parameters). SweepError on bad input."""
    args = build_parser().parse_args(argv)
    closed = args.controller is not None
    if closed:
        from drill_sim.control.laws import controller_names

        if args.controller not in controller_names():
            raise SweepError(f"--controller {args.controller!r}: unknown control law (known: "
                             f"{', '.join(controller_names())})")
        if args.voltages is not None or args.schedule is not None:
            raise SweepError("--controller sweeps the speed set-point: give --setpoints or "
                             "--range (rad/s), not --voltages or --schedule")
        if args.attach is not None:
            raise SweepError("--controller starts a controller beside each plant: it "
                             "excludes --attach")
        if args.control_period is not None and not (0 < args.control_period < math.inf):
            raise SweepError(f"--control-period {args.control_period!r}: must be a positive "
                             "number of seconds")
        for item in args.controller_param or ():
            if ":=" not in item:
                raise SweepError(f"--controller-param {item!r}: expected NAME:=VALUE")
    elif args.setpoints is not None or args.control_period is not None \
            or args.controller_param:
        raise SweepError("--setpoints, --control-period and --controller-param need "
                         "--controller NAME")
    if args.setpoints is not None:
        args.voltages = args.setpoints
    if args.voltages is None and args.range is None and args.schedule is None:
        raise SweepError("one of --voltages, --range or --schedule is required")
    if args.config is None and args.attach is None:
        raise SweepError("--config is required (unless --attach drives running plants)")
    if args.schedule is not None and args.perturb not in ("none", ""):
        raise SweepError("--perturb has no meaning with --schedule")
    if args.voltages is not None:
        voltages = parse_voltages(args.voltages)
    elif args.range is not None:
        voltages = voltage_range(*args.range)
    else:
        voltages = [0.0]
    directions = parse_directions(args.directions)
    if args.attach is not None:
        if args.plants is not None:
            raise SweepError("--plants and --attach exclude each other")
        namespaces = [n.strip() for n in args.attach.split(",")]
    else:
        n = args.plants if args.plants is not None else (1 if args.schedule else len(directions))
        if n < 1 or n > 16:
            raise SweepError(f"--plants {n}: must be between 1 and 16")
        namespaces = default_namespaces(n)
    for name in ("settle", "first_settle", "record", "record_low", "stall_timeout", "rate"):
        v = getattr(args, name)
        if v is not None and (not math.isfinite(v) or v < 0 or (name == "rate" and v == 0)):
            raise SweepError(f"--{name.replace('_', '-')} {v!r}: must be a finite number >= 0")
    if args.schedule is None and args.output is None:
        raise SweepError("--output FILE.csv is required for a sweep")
    if args.schedule is not None and args.bag is None and args.attach is None:
        raise SweepError("--schedule needs --bag DIR (the record is the product)")
    if args.output is not None and Path(args.output).suffix.lower() != ".csv":
        raise SweepError(f"--output {args.output!r}: expected a .csv file name")
    _check_outputs(args)
    params = {"voltages": voltages, "directions": list(directions), "settle": args.settle,
              "first_settle": args.first_settle, "record": args.record or 0.0,
              "record_low": args.record_low or 0.0,
              "perturbation": args.perturb, "namespaces": namespaces,
              "schedule": args.schedule or "", "stall_timeout": args.stall_timeout,
              "command_subscribers": 2 if args.bag is not None and args.attach is None else 1,
              "quantity": "setpoint" if closed else "voltage"}
    return args, params


def _check_outputs(args) -> None:
    """Every path the run writes, tried before anything starts (drill_sim.io.paths)."""
    from drill_sim.io.paths import OutputPathError, check_output_dir, check_output_file

    try:
        if args.resume:
            if args.output is None or not Path(args.output).is_file():
                raise SweepError(f"--resume: --output {args.output!r} does not exist "
                                 "(nothing to resume)")
        if args.output is not None:
            check_output_file(args.output, "--output")
        if args.plot is not None:
            check_output_file(args.plot, "--plot")
        if args.bag is not None:
            bag = Path(args.bag)
            if bag.exists() and bag.is_dir() and any(bag.iterdir()):
                raise SweepError(f"--bag {args.bag!r}: folder exists and is not empty"
                                 + (" (a resumed run records into a new --bag)"
                                    if args.resume else ""))
            check_output_dir(bag, "--bag", new=not bag.exists())
    except OutputPathError as exc:
        raise SweepError(str(exc)) from None


def resumed_rows(path, plans) -> list[StepResult]:
    """The rows of an earlier run's CSV, each checked against the step of the same index
    in this sweep's ``plans`` (same voltage and direction); SweepError naming the row."""
    from drill_sim.experiment.sweep import read_results_csv

    steps = {s.index: s for plan in plans for s in plan.steps if not s.lead_in}
    rows = read_results_csv(path)
    for line, r in enumerate(rows, start=2):
        s = steps.get(r.step)
        if s is None or s.direction != r.direction or abs(s.voltage - r.voltage) > 1e-9:
            raise SweepError(f"--resume: {path}: line {line} (step {r.step}, u = "
                             f"{r.voltage:g} V {r.direction}) is not a step of this sweep; "
                             "resume with the options of the run that wrote it")
    return rows


def _load_config(args):
    from drill_rig.bringup import plant_parameter_names
    from drill_sim.model.parameters import ParameterError, load_parameters

    try:
        return args.config, load_parameters(args.config, ignore=plant_parameter_names())
    except (ParameterError, OSError) as exc:
        raise SweepError(f"--config {args.config!r}: {exc}") from None


def run_ros_node(ros_args: list[str]) -> int:
    """Node mode: ``experiment --ros-args -p voltages:=[...] -p namespaces:=[/rig1] ...``
    drives plants that are already running (as ``ros2 run drill_rig experiment`` would);
    parameters from the command line, CSV to the ``output`` parameter."""
    try:
        code, node = _run({}, ros_args)
    except (SweepError, InputError, TypeError) as exc:
        return error_exit(str(exc))
    if node is None:
        return code
    if not node.finished:
        return 130
    results, error, out = node.results, node.error, node.p["output"]
    if results and out:
        write_results_csv(out, results)
    if error:
        print(f"drill-rig: error: {error}", file=sys.stderr)
        return 1
    print(f"{PROG}: {len(results)} steps" + (f" -> {out}" if out and results else ""))
    return 0


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        build_parser().print_help()
        return 0
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        if argv[:i]:
            return error_exit(f"{argv[:i]}: give either the command-line options or --ros-args "
                         f"parameters (node mode), not both")
        return run_ros_node(argv[i:])
    try:
        args, params = parse_args(argv)
        rig = None
        if args.config is not None:
            config_path, rig = _load_config(args)
            params["voltage_limit"] = float(rig.voltage_limit)
        full = {**_defaults(), **params}
        plans = make_plans(full, check_config(full))
        done = []
        if args.resume:
            done = resumed_rows(args.output, plans)
            params["skip_steps"] = ",".join(str(r.step) for r in done)
            full = {**_defaults(), **params}
            plans = make_plans(full, check_config(full))
            print(f"{PROG}: resuming: {len(done)} steps in {args.output} kept, "
                  f"{sum(len(p.recorded) for p in plans)} to run", flush=True)
    except (SweepError, InputError, ValueError) as exc:
        return error_exit(str(exc))
    if args.resume and not plans:
        print(f"{PROG}: every step of the sweep is in {args.output}; nothing to run")
        return 0
    return run_experiment(args, params, plans, config_path if rig else None, rig, done)


READY_TIMEOUT_S = 60.0   # a loaded 2-core machine may take this long to start rclpy


def controller_node_args(controller: str, period: float | None = None,
                         rate: float | None = None, params=()) -> tuple[list[str], list[str]]:
    """(options, --ros-args items) of a controller node running the law ``controller``:
    the shipped gains (config/controllers.yaml) and then ``params`` (NAME:=VALUE)."""
    from drill_rig.bringup import CONTROLLERS_YAML

    args = ["--controller", controller]
    if period is not None:
        args += ["--period", repr(float(period))]
    if rate is not None:
        args += ["--rate", repr(float(rate))]
    ros = ["--params-file", str(CONTROLLERS_YAML)] if CONTROLLERS_YAML.is_file() else []
    for item in params:
        ros += ["-p", item]
    return args, ros


def start_plants(config: str, namespaces, sim_time: bool, bag: str | None = None,
                 rate: float | None = None, echo=None, domain_id: int | None = None,
                 plant_ros_args=(), experiment: bool = True, true_state: bool = False,
                 controller: str | None = None, control_period: float | None = None,
                 controller_params=()):
    """Start recorder (with ``bag``: one bag per plant, ``bag/<ns>``), filter and plant
    in each namespace as child processes (drill_rig.processes), waiting for each to be
    ready. With several plants each plant's ``/clock`` and ``/diagnostics`` are remapped
    to ``<ns>/clock`` and ``<ns>/diagnostics`` (for its plant, filter and recorder:
    drill_rig.processes.rig_remaps), so the plants' clocks and diagnostics do not mix.
    In simulated time each plant starts its clock once its filter, recorder and (with
    ``experiment``, for run_sweep in this process) the experiment are matched; with a bag
    the plant starts only once the recorder is matched to the filter's outputs.
    ``true_state``: the plants also publish joint_states_true (publish_true_state).
    ``controller``: a controller node with this law beside each plant (started before
    it; ``control_period`` s, ``controller_params`` NAME:=VALUE), in simulated time in
    lock-step with it (the plant waits for every answer).
    Returns the ProcessGroup (the caller stops it); on a start-up failure everything
    started so far is stopped and ProcessError raised."""
    from drill_rig.processes import ProcessGroup, rig_remaps, subscriber_gate

    group = ProcessGroup(echo=echo, domain_id=domain_id)
    if bag is not None:
        Path(bag).mkdir(parents=True, exist_ok=True)
    try:
        for ns in namespaces:
            clock = rig_remaps(ns) if len(namespaces) > 1 else []   # own clock, diagnostics
            sim_ros = (["-p", "use_sim_time:=true"] if sim_time else []) + clock
            if bag is not None:
                rec = ["--output", str(Path(bag) / ns.strip("/"))]
                group.start("recorder", rec + (["--sim-time"] if sim_time else []),
                            namespace=ns, ros_args=clock).wait_ready(READY_TIMEOUT_S)
            filt = group.start("filter", namespace=ns, ros_args=sim_ros)
            filt.wait_ready(READY_TIMEOUT_S)
            if bag is not None:
                # the plant's clock waits for its own subscribers, not for the recorder
                # on the filter's outputs: a late DDS match there lost the first second
                # of joint_states_filtered/lateral_filtered for the bag
                filt.wait_status("ready", READY_TIMEOUT_S)
            loop = []
            if controller is not None:
                c_args, c_ros = controller_node_args(controller, control_period, rate,
                                                     controller_params)
                group.start("controller", c_args, namespace=ns,
                            ros_args=sim_ros + c_ros).wait_ready(READY_TIMEOUT_S)
                if sim_time:
                    loop = ["-p", "lockstep:=true"]
                    if control_period is not None:
                        loop += ["-p", f"lockstep_period:={float(control_period)!r}"]
            plant = ["--config", str(config)] + (["--sim-time"] if sim_time else [])
            if rate is not None:
                plant += ["--rate", repr(float(rate))]
            # real time too (no pace topics there): a bag starts at the plant's first sample
            gate = subscriber_gate(bag is not None, experiment=experiment and sim_time,
                                   controller=controller is not None)
            gate = ["-p", f"wait_for_subscribers:={gate}"]
            truth = ["-p", "publish_true_state:=true"] if true_state else []
            group.start("plant", plant, namespace=ns,
                        ros_args=clock + gate + truth + loop + list(plant_ros_args)
                        ).wait_ready(READY_TIMEOUT_S)
    except BaseException:
        group.stop_all()
        raise
    return group


def make_executor(context=None):
    """EventsExecutor where rclpy has it (sustains ~10k msg/s), else the single-threaded
    one."""
    try:
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    except ImportError:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)


def dead_check(group):
    def dead():
        gone = group.dead()
        if gone:
            p = gone[0]
            return (f"{p.name} (pid {p.pid}) exited with code {p.returncode} during the "
                    f"experiment; its last output: {p.output(last=3).strip()!r}")
        return None
    return dead


def run_experiment(args, params: dict, plans, config_path, rig, done=()) -> int:
    """Start the children (unless --attach), run the node writing each step's row when it
    ends (``done``: rows of an earlier run kept), then the whole CSV and the plot."""
    from drill_rig.processes import ProcessError
    from drill_sim.experiment.sweep import ResultsCsv

    group = None
    results, error = [], None
    stopped: list[int] = []
    table = None
    quantity = swept(params.get("quantity", "voltage"))
    if args.output is not None and not params["schedule"]:
        try:
            table = ResultsCsv(args.output, done, quantity=quantity.name)
        except OSError as exc:
            from drill_sim.io.paths import describe_os_error
            return error_exit(describe_os_error(exc, "--output", args.output))

    def on_signal(signum, _frame):
        # only note it: raising inside an rclpy callback would surface as a RuntimeError
        stopped.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    t_wall = time.monotonic()
    try:
        if args.attach is None:
            group = start_plants(config_path, [p.namespace for p in plans], args.sim_time,
                                 bag=args.bag, rate=args.rate, echo=sys.stderr,
                                 controller=args.controller,
                                 control_period=args.control_period,
                                 controller_params=args.controller_param or ())
            if stopped:
                raise KeyboardInterrupt
        if params["schedule"]:
            print(f"{PROG}: playing {params['schedule']} into "
                  f"{', '.join(p.namespace for p in plans)}", flush=True)
        else:
            print(f"{PROG}: {len(plans)} plant(s) {', '.join(p.namespace for p in plans)}; "
                  f"longest run {max(p.duration for p in plans):.0f} s of plant time",
                  flush=True)
        results, error = run_sweep(params, alive=dead_check(group) if group is not None
                                   else None,
                                   progress=(lambda node: table.add(node.results))
                                   if table is not None else None)
    except KeyboardInterrupt:
        kept = f"; {len(table.rows)} finished steps are in {args.output} (--resume " \
            "continues)" if table is not None and table.rows else ""
        print(f"{PROG}: interrupted; stopping the plants{kept}", file=sys.stderr)
        return 130
    except (SweepError, ProcessError, InputError) as exc:
        return error_exit(str(exc))
    finally:
        if group is not None:
            group.stop_all()
        for s, h in old.items():
            signal.signal(s, h)
    wall = time.monotonic() - t_wall
    if table is not None:
        table.add(results)
        results = table.finish()
    if results:
        if table is None:
            write_results_csv(args.output, results, quantity=quantity.name)
        if args.plot:
            if quantity.amplifier:
                title, xlabel = "experimental bifurcation diagram (figure 4.17)", "u [V]"
            else:
                title = f"closed loop ({args.controller}): set-point sweep"
                xlabel = "speed set-point [rad/s]"
            plot_experiment(results, args.plot, title=f"{rig.model if rig else ''} {title}",
                            xlabel=xlabel)
    if error:
        print(f"drill-rig: error: {error}", file=sys.stderr)
        if results:
            print(f"{PROG}: {len(results)} finished steps written to {args.output}",
                  file=sys.stderr)
        return 1
    if params["schedule"]:
        print(f"{PROG}: schedule {params['schedule']} played in {wall:.0f} s wall"
              + (f"; the record (applied_voltage, sensors, true state) is in {args.bag}"
                 if args.bag else ""))
        return 0
    name = "u" if quantity.amplifier else "setpoint"
    for r in results:
        suppressed = quantity.suppressed(r.cls)
        verdict = "" if suppressed is None else \
            ("  suppressed" if suppressed else "  NOT suppressed")
        print(f"  {r.namespace:6s} {r.direction:4s} {name} = {r.voltage:5.2f} {quantity.unit}  "
              f"{r.cls:12s} omega_l mean {r.omega_l_mean:7.3f}  max {r.omega_l_max_mean:7.3f}  "
              f"min {r.omega_l_min_mean:7.3f} rad/s" +
              (f"  T = {r.period:5.2f} s" if r.cls == "limit_cycle" else "") + verdict)
    print(f"{PROG}: {len(results)} steps in {wall:.0f} s wall -> {args.output}"
          + (f", {args.plot}" if args.plot else "") + (f", bag {args.bag}" if args.bag else ""))
    return 0


__all__ = ["run_sweep", "start_plants", "run_experiment", "main",
           "build_parser", "parse_args"]
