"""``drill-rig``: one command for the ROS 2 node suite.

    drill-rig plant|filter|experiment|recorder|controller [ARGS...] [--ros-args ...]
    drill-rig up --config FILE [--bag DIR] [--sim-time]
    drill-rig experiment --config FILE (--voltages V1,V2,... | --range A B STEP) ...
    drill-rig analyze BAG ...
    drill-rig play BAG [--rate X]
    drill-rig bag recover BAG [--output DIR]

Each subcommand is the ``main(argv)`` of one module of drill_rig, imported only when it
is used (so ``drill-rig analyze`` does not load rclpy). ``ros2 run drill_rig plant`` runs
the same ``main`` through its own console script.
"""

from __future__ import annotations

import argparse
import importlib
import sys


class CommandParser(argparse.ArgumentParser):
    """argparse for a ``drill-rig <sub>`` command: a usage error is one line
    ``drill-rig: error: <sub>: ...`` and exit code 2, as every bad input here."""

    def error(self, message):
        print(f"drill-rig: error: {self.prog.split()[-1]}: {message}", file=sys.stderr)
        raise SystemExit(2)

#: subcommand -> (module, one-line help)
SUBCOMMANDS = {
    "plant": ("drill_rig.nodes.plant", "the simulated rig: voltage in, sensor topics out"),
    "filter": ("drill_rig.nodes.filter", "velocities from encoder angles, LVDT low-pass, r"),
    "experiment": ("drill_rig.nodes.experiment", "run a bifurcation experiment (voltage sweep)"),
    "recorder": ("drill_rig.nodes.recorder", "record the rig's topics into an MCAP bag"),
    "controller": ("drill_rig.nodes.controller", "a control law over topics: joint_states in, "
                   "joint_commands out"),
    "up": ("drill_rig.bringup", "start plant, filter (and recorder) as processes"),
    "analyze": ("drill_rig.analyze", "classification and plots from a bag"),
    "play": ("drill_rig.play", "republish a bag with /clock"),
    "bag": ("drill_rig.bag_cli", "bag tools: recover BAG (a clean copy of a damaged bag)"),
}


def _usage() -> str:
    lines = ["usage: drill-rig {" + ",".join(SUBCOMMANDS) + "} [ARGS...]", ""]
    lines += [f"  {name:<11} {help_}" for name, (_, help_) in SUBCOMMANDS.items()]
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        print(f"drill-rig: error: unknown subcommand {name!r}\n{_usage()}", file=sys.stderr)
        return 2
    from drill_rig.lifeline import die_with_parent

    die_with_parent()       # a child of up/experiment/demo ends with its parent
    module = importlib.import_module(SUBCOMMANDS[name][0])
    return module.main(rest)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
