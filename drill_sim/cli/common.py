"""What every ``drill-sim`` command shares: the one-line usage error, the parser class,
number parsing that names the option, and the ``--config``/``--set`` pair."""

from __future__ import annotations

import argparse
import math
import re

from drill_sim.io.paths import OutputPathError, check_output_file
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


def parse_whole(text: str, what: str, minimum: int = 0) -> int:
    """``text`` as an integer >= ``minimum``; CliError naming the option ``what``."""
    try:
        n = int(text)
    except (TypeError, ValueError):
        raise CliError(f"{what} {text!r}: need a whole number >= {minimum}") from None
    if n < minimum:
        raise CliError(f"{what} {text!r}: need a whole number >= {minimum}")
    return n


def parse_pair(text: str, what: str) -> tuple[float, float]:
    """``T:VALUE`` as two floats (the perturbation options of ``simulate``)."""
    parts = text.split(":")
    if len(parts) != 2:
        raise CliError(f"{what} {text!r}: expected T:VALUE")
    return parse_float(parts[0], f"{what} time"), parse_float(parts[1], what)


def check_folder(path: str | None, what: str) -> None:
    """CliError (naming ``what``, the path and why) unless the output file ``path`` can be
    written: tried before the work starts (:func:`drill_sim.io.paths.check_output_file`)."""
    if path:
        try:
            check_output_file(path, what)
        except OutputPathError as exc:
            raise CliError(str(exc)) from None


#: most samples one command writes (rows x columns in memory, then as CSV)
MAX_SAMPLES = 10_000_000
CSV_BYTES_PER_VALUE = 19     # a float as %.12g text and its comma


def check_samples(rate: float, duration: float, columns: int, rate_opt: str = "--rate",
                  duration_opt: str = "--duration") -> int:
    """The number of samples of ``duration`` s at ``rate`` Hz; CliError with the cost
    ("... is 5e+09 samples, about 370 GB; refused") beyond MAX_SAMPLES."""
    n = rate * duration
    if not n <= MAX_SAMPLES:
        csv, memory = human_bytes(n * columns * CSV_BYTES_PER_VALUE), human_bytes(n * columns * 8)
        raise CliError(f"{rate_opt} {rate:g} over {duration_opt} {duration:g} s is {n:.3g} "
                       f"samples, about {csv} of CSV and {memory} "
                       f"of memory; refused (at most {MAX_SAMPLES:.0e} samples: lower "
                       f"{rate_opt} or {duration_opt})")
    return int(n)


#: longest simulated run, s of plant time: the simulator runs some 1000 plant seconds
#: per CPU second on the torsional model (stick-slip at 3 V, bench/bench_simulate.py), so
#: this is about a quarter of an hour of computation
MAX_DURATION_S = 1e6
PLANT_S_PER_CPU_S = 1000.0


def check_duration(duration: float, what: str = "--duration") -> float:
    """``duration`` (s) if at most MAX_DURATION_S; CliError with the cost otherwise."""
    if not duration <= MAX_DURATION_S:
        cpu = duration / PLANT_S_PER_CPU_S
        raise CliError(f"{what} {duration:g} s would take about {_seconds(cpu)} of "
                       f"computation (some {PLANT_S_PER_CPU_S:g} plant seconds per CPU "
                       f"second); refused (at most {MAX_DURATION_S:g} s)")
    return duration


def _seconds(s: float) -> str:
    for unit, size in (("years", 3.15e7), ("days", 86400.0), ("hours", 3600.0)):
        if s >= size:
            return f"{s / size:.3g} {unit}"
    return f"{s:.3g} s"


def human_bytes(n: float) -> str:
    """``n`` bytes as '3.8 PB' (decimal units)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if n < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} PB"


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
