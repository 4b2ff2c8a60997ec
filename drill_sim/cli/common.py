"""What every ``drill-sim`` command shares: the one-line usage error, the parser class,
number parsing that names the option, and the ``--config``/``--set`` pair."""

from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

from drill_sim.model.parameters import RigParameters, load_parameters, parse_override


class CliError(Exception):
    """A usage problem reported as one line."""


class Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # argparse takes only -5 and -.5 for values, so "--voltage -1e-3" or "--voltage -inf"
        # would fail as "expected one argument"; no option of ours looks like a number
        self._negative_number_matcher = re.compile(r"^-(?:\.?\d|inf|nan)", re.IGNORECASE)

    def error(self, message):  # one line, exit 2, like the other errors
        raise CliError(message)


def parse_float(text: str, what: str) -> float:
    """``text`` as a finite float; CliError naming the option ``what`` otherwise."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise CliError(f"{what} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise CliError(f"{what} {text!r} is not a finite number")
    return value


def parse_positive(text: str, what: str, unit: str = "") -> float:
    """``text`` as a finite float > 0 (``unit`` is named in the message)."""
    value = parse_float(text, what)
    if value <= 0:
        raise CliError(f"{what} {text!r} must be > 0{' ' + unit if unit else ''}")
    return value


def parse_pair(text: str, what: str) -> tuple[float, float]:
    """``T:VALUE`` as two floats (the perturbation options of ``simulate``)."""
    parts = text.split(":")
    if len(parts) != 2:
        raise CliError(f"{what} {text!r}: expected T:VALUE")
    return parse_float(parts[0], f"{what} time"), parse_float(parts[1], what)


def check_folder(path: str | None, what: str) -> None:
    """CliError if the folder that is to hold the output file ``path`` does not exist."""
    if path and not Path(path).parent.exists():
        raise CliError(f"{what} {path!r}: folder {str(Path(path).parent)!r} does not exist")


def add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", required=True,
                   help="ROS 2 parameter YAML (config/torsional.yaml, config/full.yaml), "
                        "or the bare name torsional|full")
    add_set(p, "override a parameter (repeatable), e.g. --set T_sl=0.25")


def add_set(p: argparse.ArgumentParser, text: str) -> None:
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help=text)


def overrides(args) -> dict:
    """The ``--set NAME=VALUE`` options as a mapping."""
    return dict(parse_override(s) for s in args.set or [])


def load_config(args) -> RigParameters:
    """The parameters of ``--config`` with the ``--set`` overrides."""
    return load_parameters(args.config, overrides(args))


def add_controller_options(p) -> None:
    """The options that choose and tune a control law (simulate, bifurcation)."""
    g = p.add_argument_group("closed loop (with --controller)")
    g.add_argument("--controllers", metavar="FILE",
                   help="controllers' parameter file (default: the shipped "
                        "config/controllers.yaml)")
    g.add_argument("--setpoint", help="speed set-point, rad/s (default: the file's)")
    g.add_argument("--gain", action="append", metavar="NAME=VALUE",
                   help="set a tunable of the law, e.g. --gain kp=1.2 (repeatable)")
    g.add_argument("--control-period", metavar="S",
                   help="control period, s (default: the file's period; the law answers "
                        "every round(period * 1000)-th sample)")


def make_law(args: argparse.Namespace, params):
    """The law of ``--controller`` from ``--controllers`` with ``--setpoint``/``--gain``."""
    from drill_sim.control.config import load_controller_config
    from drill_sim.model.inputs import InputError
    try:
        config = load_controller_config(args.controllers)
        gains = {}
        for text in args.gain or []:
            if "=" not in text:
                raise CliError(f"--gain {text!r}: expected NAME=VALUE")
            name, raw = text.split("=", 1)
            gains[name.strip()] = parse_float(raw, f"--gain {name.strip()}")
        if args.setpoint is not None:
            gains["setpoint"] = parse_float(args.setpoint, "--setpoint")
        period = (parse_positive(args.control_period, "--control-period", "s")
                  if args.control_period is not None else None)
        return config.make(args.controller, period=period, limit=params.voltage_limit,
                           **gains)
    except InputError as exc:
        raise CliError(str(exc)) from None
