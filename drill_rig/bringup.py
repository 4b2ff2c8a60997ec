"""``drill-rig up``: start plant, filter (recorder, controller) as separate processes.

    drill-rig up --config torsional|full|FILE [--bag DIR] [--sim-time]
                 [--real-time-factor X] [--namespace NS] [--rate HZ]
                 [--controller NAME] [--lockstep] [--control-period S]
                 [--params-file FILE ...] [--plant-param NAME:=VALUE ...]
                 [--filter-param ...] [--controller-param ...] [--recorder-param ...]
                 [--ros-args ...plant options...]

The recorder (with ``--bag``) starts first, then the filter, the controller (with
``--controller``) and the plant last, so the bag holds the run from its first sample;
each child is waited for (its status) before the next starts. SIGINT/SIGTERM (Ctrl-C)
stops them in reverse order: plant, controller, filter, then the recorder, which
closes its bag. The exit code is 0 when every child stopped cleanly, 1 if one died on
its own or exited with an error (its last output is printed), 2 for bad arguments.

Closed loop: ``--controller NAME`` runs the ``controller`` node with the law NAME (gains
from ``config/controllers.yaml``, where the shipped file exists, then the options
below); ``--control-period S`` is its period; ``--lockstep`` runs the plant in
simulated time, lock-step with the controllers (it waits for the answer to every
N-th sample, N = control period * rate; ``lockstep_period`` = the control period):
ours, or without ``--controller`` yours (docs/examples/speed_controller.py).

Parameters of each node, as ``ros2 launch`` gives them: ``--params-file FILE``
(repeatable) goes to every node started; a ROS 2 parameter file has one section per
node name (``plant:``, ``filter:``, ``controller:``, ``recorder:``; ``/**:`` for all),
so each node takes its own. ``--plant-param NAME:=VALUE`` (repeatable; and
``--filter-param``, ``--controller-param``, ``--recorder-param``) sets one parameter of
one node (``-p NAME:=VALUE`` of that node). ``--ros-args ...`` at the end goes to the
plant, as before. Children's output is shown prefixed with their names.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

from drill_rig.cli import CommandParser
from drill_rig.params import parse_node_args
from drill_rig.processes import ProcessError, ProcessGroup, rig_remaps, subscriber_gate
from drill_rig.runner import error_exit
from drill_sim.model.parameters import ParameterError, load_parameters

READY_TIMEOUT_S = 60.0     # a loaded 2-core machine may take this long to start rclpy
POLL_S = 0.2
#: the nodes ``drill-rig up`` starts, in start order; each takes --NODE-param
NODES = ("recorder", "filter", "controller", "plant")
#: the shipped gains of the control laws (config/controllers.yaml, ROS 2 parameter layout)
CONTROLLERS_YAML = Path(__file__).resolve().parent.parent / "config" / "controllers.yaml"


def node_parameters(args, node: str) -> list[str]:
    """The ``--ros-args`` items ``drill-rig up``'s options give one node: every
    ``--params-file``, then its ``--NODE-param NAME:=VALUE`` as ``-p NAME:=VALUE``."""
    out: list[str] = []
    for path in args.params_file or ():
        out += ["--params-file", str(path)]
    for item in getattr(args, f"{node}_param") or ():
        out += ["-p", item]
    return out


def _check_assignment(option: str, item: str) -> str | None:
    name, sep, value = item.partition(":=")
    if not sep or not name.strip() or not value.strip():
        return f"{option} {item!r}: expected NAME:=VALUE (a ROS parameter assignment)"
    return None

def parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="drill-rig up", description="Start plant, filter (and with --bag the "
                "recorder) as separate processes; Ctrl-C stops them all.")
    p.add_argument("--config", required=True, help="rig config: torsional, full or a YAML")
    p.add_argument("--bag", help="record into this new bag folder (drill-rig recorder)")
    p.add_argument("--sim-time", action="store_true", help="simulated time: the plant "
                   "publishes /clock, filter and recorder use it")
    p.add_argument("--real-time-factor", type=float, help="sim-time pace (0 = as fast as "
                   "the subscribers keep up)")
    p.add_argument("--namespace", default="", help="namespace of the rig, e.g. rig2")
    p.add_argument("--rate", type=float, help="sample rate of the plant, Hz (default 1000)")
    p.add_argument("--no-filter", action="store_true", help="do not start the filter")
    c = p.add_argument_group("closed loop")
    c.add_argument("--controller", metavar="NAME", help="also start the controller node with "
                   "this control law (drill_sim.control.laws: "
                   + ", ".join(_controller_names()) + ")")
    c.add_argument("--control-period", type=float, metavar="S", help="the controller's "
                   "period, s (default 0.001: every sample)")
    c.add_argument("--lockstep", action="store_true", help="simulated time, lock-step: the "
                   "plant waits for the controllers' answer to every N-th sample (ours with "
                   "--controller, or your own)")
    n = p.add_argument_group("parameters of each node (ROS 2 style)")
    n.add_argument("--params-file", action="append", metavar="FILE", help="ROS 2 parameter "
                   "file for every node started (sections by node name: plant:, filter:, "
                   "controller:, recorder:, or /**:); repeatable")
    for node in NODES:
        n.add_argument(f"--{node}-param", action="append", metavar="NAME:=VALUE",
                       help=f"one parameter of the {node} node; repeatable")
    return p


def _controller_names() -> tuple[str, ...]:
    from drill_sim.control.laws import controller_names

    return controller_names()


def controller_args(args) -> list[str]:
    """The controller node's own options from ``drill-rig up``'s."""
    out = ["--controller", args.controller]
    if args.control_period is not None:
        out += ["--period", repr(args.control_period)]
    if args.rate is not None:
        out += ["--rate", repr(args.rate)]
    return out


def controller_ros_args(args) -> list[str]:
    """The controller's ``--ros-args``: the shipped gains (config/controllers.yaml), then
    what the command line gives it."""
    shipped = ["--params-file", str(CONTROLLERS_YAML)] if CONTROLLERS_YAML.is_file() else []
    return shipped + node_parameters(args, "controller")


def _error(text: str) -> int:
    return error_exit(f"up: {text}")


def plant_parameter_names() -> tuple[str, ...]:
    """The plant node's own parameters (rate, sim_time, ...), which a dump of it holds."""
    from drill_rig.nodes.plant import PLANT_PARAMETERS

    return tuple(row.name for row in PLANT_PARAMETERS)


def main(argv=None) -> int:
    args, plant_ros_args = parse_node_args(parser(), argv)
    try:
        # a `ros2 param dump` of a plant is a config too: its node parameters are skipped
        load_parameters(args.config, ignore=plant_parameter_names())
    except ParameterError as exc:
        return _error(str(exc))
    if args.rate is not None and not (args.rate > 0 and args.rate < float("inf")):
        return _error(f"--rate {args.rate!r}: must be a positive number of Hz")
    if args.real_time_factor is not None and not (0 <= args.real_time_factor < float("inf")):
        return _error(f"--real-time-factor {args.real_time_factor!r}: must be >= 0")
    for node in NODES:
        for item in getattr(args, f"{node}_param") or ():
            bad = _check_assignment(f"--{node}-param", item)
            if bad:
                return _error(bad)
    for path in args.params_file or ():
        if not Path(path).is_file():
            return _error(f"--params-file {path!r}: no such file")
    if args.controller is not None and args.controller not in _controller_names():
        return _error(f"--controller {args.controller!r}: unknown control law (known: "
                      f"{', '.join(_controller_names())})")
    if args.controller is None and args.controller_param:
        return _error("--controller-param needs --controller NAME")
    if args.control_period is not None and not (args.controller or args.lockstep):
        return _error("--control-period needs --controller NAME or --lockstep")
    if args.control_period is not None and not (0 < args.control_period < float("inf")):
        return _error(f"--control-period {args.control_period!r}: must be a positive "
                      "number of seconds")
    if args.lockstep:
        args.sim_time = True
    if args.bag:
        try:
            from drill_sim.io.bags import BagError, check_output_folder
        except ImportError:
            return _error("--bag: the recorder (drill_rig.nodes.recorder) is not available")
        try:
            check_output_folder(args.bag)
        except BagError as exc:
            return _error(f"--bag: {exc}")
    namespace = args.namespace.strip("/")
    ns = f"/{namespace}" if namespace else None
    # a rig in a namespace has its own /clock and /diagnostics (two rigs side by side)
    remaps = rig_remaps(namespace)
    sim_ros = (["-p", "use_sim_time:=true"] if args.sim_time else []) + remaps

    plant_args = ["--config", args.config]
    if args.sim_time:
        plant_args.append("--sim-time")
    if args.real_time_factor is not None:
        plant_args += ["--real-time-factor", repr(args.real_time_factor)]
    if args.rate is not None:
        plant_args += ["--rate", repr(args.rate)]
    plant_own = node_parameters(args, "plant")
    if args.lockstep:
        plant_own = ["-p", "lockstep:=true", *plant_own]
        if args.control_period is not None:
            plant_own = ["-p", f"lockstep_period:={args.control_period!r}", *plant_own]

    stop: list[int] = []

    def on_signal(signum, frame):
        stop.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    group = ProcessGroup(echo=sys.stderr)
    failed: list[str] = []
    try:
        try:
            if args.bag:
                rec_args = ["--output", args.bag]
                if args.sim_time:
                    rec_args.append("--sim-time")
                group.start("recorder", rec_args, namespace=ns,
                            ros_args=remaps + node_parameters(args, "recorder")).wait_ready(
                    READY_TIMEOUT_S)
            if not args.no_filter:
                group.start("filter", namespace=ns,
                            ros_args=sim_ros + node_parameters(args, "filter")).wait_ready(
                    READY_TIMEOUT_S)
            if args.controller is not None:
                group.start("controller", controller_args(args), namespace=ns,
                            ros_args=sim_ros + controller_ros_args(args)).wait_ready(
                    READY_TIMEOUT_S)
            plant_ros = remaps + plant_own + (plant_ros_args[1:] if plant_ros_args else [])
            gate = subscriber_gate(bool(args.bag), not args.no_filter,
                                   controller=args.controller is not None)
            if gate:      # in real time too: the bag starts at the first sample
                plant_ros = ["-p", f"wait_for_subscribers:={gate}", *plant_ros]
            group.start("plant", plant_args, namespace=ns, ros_args=plant_ros).wait_ready(
                READY_TIMEOUT_S)
        except ProcessError as exc:
            print(f"drill-rig: error: up: {exc}", file=sys.stderr)
            failed.append("start-up")
        if not failed:
            names = ", ".join(f"{p.name} (pid {p.pid})" for p in group.processes)
            print(f"drill-rig up: running {names}; Ctrl-C stops them", file=sys.stderr,
                  flush=True)
        while not failed and not stop:
            dead = group.dead()
            if dead:
                for p in dead:
                    print(f"drill-rig: error: up: {p.name} (pid {p.pid}) exited on its own "
                          f"with code {p.returncode}", file=sys.stderr)
                    failed.append(p.name)
                break
            time.sleep(POLL_S)
    finally:
        codes = group.stop_all()
        for s, handler in previous.items():
            signal.signal(s, handler)
    bad = {name: code for name, code in codes.items() if code != 0}
    if bad and not failed:
        print(f"drill-rig: error: up: children exited with errors: {bad}", file=sys.stderr)
    print(f"drill-rig up: stopped ({', '.join(f'{k} {v}' for k, v in codes.items())})",
          file=sys.stderr)
    return 1 if failed or bad else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
