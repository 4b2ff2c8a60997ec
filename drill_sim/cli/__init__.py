"""``drill-sim``: command line of the simulation core.

    drill-sim simulate --config FILE [--set NAME=VALUE ...]
                       (--voltage U | --schedule FILE.csv | --controller NAME)
                       --duration S [--rate HZ] [--sensors] --output FILE.csv [--plot FILE.png]
                       [--hold T:DURATION] [--kick T:DOMEGA] [--release-lateral T]
                       [--fix-lateral T] [--init NAME=VALUE] [--integrator fast|reference]
                       [--controllers FILE] [--setpoint W] [--gain NAME=VALUE ...]
                       [--control-period S]
    drill-sim equilibrium --config FILE [--set ...] --voltage U
    drill-sim demo [--output-dir DIR]
    drill-sim bifurcation --config FILE [--set ...] [--parameter u|NAME] --range A B
                          [--json OUT.json] [--plot OUT.png] [--variant NAME=VALUE ...]
                          [--map NAME A B] [--equilibria-only] [--strict] [--start-at P]
    drill-sim bifurcation --config FILE --controller NAME --parameter setpoint|TUNABLE
                          --range A B [--points N] [--map TUNABLE A B] [--map-points N]
                          [--simulate S] [--gain NAME=VALUE ...] [--json ...] [--plot ...]
    drill-sim excitation --kind quasi-random|validation --duration S [--seed N]
                         [--amplitude V] --output FILE.csv
    drill-sim estimate (--csv FILE | --bag DIR) --config START.yaml (--free NAMES | --stage S)
                       [--fix NAMES] [--carry FITTED.yaml] [--validate RECORD]
                       [--rate HZ] [--r2-min R2] [--max-iter N] [--namespace NS]
                       --output FITTED.yaml [--json REPORT.json] [--plot FIT.png]
    drill-sim study SPEC.yaml --output DIR [--resume] [--workers N | --scheduler URL]
                    [--plot] [--quiet]
    drill-sim study-plot DIR [--output FILE.png]

Bad input (a NaN voltage, a broken schedule, an unknown parameter, a
malformed YAML) ends with one line ``drill-sim: error: ...`` and exit code 2.

One module per command (``simulate``, ``equilibrium``, ``demo``, ``bifurcation``,
``excitation``, ``estimate``, ``study`` with ``study-plot``), each with
``add_parser(sub)``, which sets ``run`` as the command's function;
:mod:`drill_sim.cli.common` holds what they share. The library modules raise their own
errors (ParameterError, InputError, EstimationError, ...); here they become the one line.
"""

from __future__ import annotations

import argparse
import sys

from drill_sim.cli import bifurcation, demo, equilibrium, estimate, excitation, simulate, study
from drill_sim.cli.common import CliError, Parser
from drill_sim.simulate.simulator import SimulationError

#: the commands in the order ``drill-sim --help`` lists them
COMMANDS = (simulate, equilibrium, demo, bifurcation, excitation, estimate, study)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="drill-sim", description="Simulate the TU/e drill-string rig.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv=None) -> int:
    args = None
    try:
        args = build_parser().parse_args(argv)
        return args.run(args)
    except (CliError, SimulationError) as exc:
        print(f"drill-sim: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        out = getattr(args, "output", None)
        where = exc.filename or (f"--output {out}" if out else "output")
        print(f"drill-sim: error: {where}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    except (ArithmeticError, MemoryError) as exc:
        # OverflowError, FloatingPointError, ZeroDivisionError; an allocation refused
        print(f"drill-sim: error: {getattr(args, 'command', 'drill-sim')}: numerical failure "
              f"({type(exc).__name__}: {exc or 'out of memory'})", file=sys.stderr)
        return 2
    except ValueError as exc:   # ParameterError, InputError, EstimationError, DiagramError, ...
        print(f"drill-sim: error: {exc}", file=sys.stderr)
        return 2


__all__ = ["COMMANDS", "CliError", "build_parser", "main"]

if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
