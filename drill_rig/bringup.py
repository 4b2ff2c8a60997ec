"""``drill-rig up``: start plant, filter (and recorder) as separate processes over DDS.

    drill-rig up --config torsional|full|FILE [--bag DIR] [--sim-time]
                 [--real-time-factor X] [--namespace NS] [--rate HZ]
                 [--ros-args ...plant options...]

The recorder (with ``--bag``) starts first and the plant last, so the bag holds the run
from its first sample; each child is waited for (its start-up line) before the next
starts. SIGINT/SIGTERM (Ctrl-C) stops them in reverse order: plant, filter, then the
recorder, which closes its bag. The exit code is 0 when every child stopped cleanly,
1 if one died on its own or exited with an error (its last output is printed), 2 for bad
arguments. ``--ros-args ...`` is passed to the plant (e.g. ``-p T_sl:=0.3``).
Children's output is shown prefixed with their names.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

from drill_rig.cli import CommandParser
from drill_rig.params import parse_node_args
from drill_rig.processes import ProcessError, ProcessGroup, subscriber_gate
from drill_rig.runner import error_exit
from drill_sim.model.parameters import ParameterError, load_parameters

READY_TIMEOUT_S = 60.0     # a loaded 2-core machine may take this long to start rclpy
POLL_S = 0.2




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
    return p


def _error(text: str) -> int:
    return error_exit(f"up: {text}")


def main(argv=None) -> int:
    args, plant_ros_args = parse_node_args(parser(), argv)
    try:
        load_parameters(args.config)
    except ParameterError as exc:
        return _error(str(exc))
    if args.rate is not None and not (args.rate > 0 and args.rate < float("inf")):
        return _error(f"--rate {args.rate!r}: must be a positive number of Hz")
    if args.real_time_factor is not None and not (0 <= args.real_time_factor < float("inf")):
        return _error(f"--real-time-factor {args.real_time_factor!r}: must be >= 0")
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
    sim_ros = ["-p", "use_sim_time:=true"] if args.sim_time else []

    plant_args = ["--config", args.config]
    if args.sim_time:
        plant_args.append("--sim-time")
    if args.real_time_factor is not None:
        plant_args += ["--real-time-factor", repr(args.real_time_factor)]
    if args.rate is not None:
        plant_args += ["--rate", repr(args.rate)]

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
                if namespace:
                    rec_args += ["--namespace", namespace]
                if args.sim_time:
                    rec_args.append("--sim-time")
                group.start("recorder", rec_args).wait_ready(READY_TIMEOUT_S)
            if not args.no_filter:
                group.start("filter", namespace=ns, ros_args=sim_ros).wait_ready(
                    READY_TIMEOUT_S)
            plant_ros = plant_ros_args[1:] if plant_ros_args else []
            gate = subscriber_gate(bool(args.bag), not args.no_filter)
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
