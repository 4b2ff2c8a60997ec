"""The parsing every drill-sim command shares: numbers named by their option, negative
numbers taken as values, usage errors as one CliError."""

import re

import pytest

from drill_sim.cli import COMMANDS, build_parser
from drill_sim.cli.common import (
    CliError,
    Parser,
    check_folder,
    parse_float,
    parse_pair,
    parse_positive,
)


@pytest.mark.parametrize("text, message", [
    ("abc", "--rate 'abc' is not a number"),
    ("nan", "--rate 'nan' is not a finite number"),
    ("-inf", "--rate '-inf' is not a finite number"),
    (None, "--rate None is not a number"),
])
def test_parse_float_names_the_option_and_the_value(text, message):
    with pytest.raises(CliError, match=f"^{message}$"):
        parse_float(text, "--rate")


def test_parse_positive_and_parse_pair():
    assert parse_positive("2.5", "--duration", "s") == 2.5
    with pytest.raises(CliError, match=r"^--duration '0' must be > 0 s$"):
        parse_positive("0", "--duration", "s")
    with pytest.raises(CliError, match=r"^--max-iter '-1' must be > 0$"):
        parse_positive("-1", "--max-iter")
    assert parse_pair("1.5:-2", "--kick") == (1.5, -2.0)
    with pytest.raises(CliError, match=r"--kick '1:2:3': expected T:VALUE"):
        parse_pair("1:2:3", "--kick")
    with pytest.raises(CliError, match=r"--kick time 'x' is not a number"):
        parse_pair("x:2", "--kick")


def test_check_folder_names_the_missing_folder(tmp_path):
    check_folder(str(tmp_path / "out.csv"), "--output")
    check_folder(None, "--output")
    with pytest.raises(CliError, match=r"--json '.*no/x.json': parent folder '.*no' does not "
                                       "exist"):
        check_folder(str(tmp_path / "no" / "x.json"), "--json")
    assert not (tmp_path / "out.csv").exists()       # the probe leaves nothing behind
    for path, why in (("/dev/full", "--output '/dev/full': No space left on device"),
                      ("/proc/x.csv", "kernel pseudo file system"),
                      (str(tmp_path), "is a folder, expected a file name")):
        with pytest.raises(CliError, match=re.escape(why)):
            check_folder(path, "--output")


def test_the_parser_takes_negative_numbers_as_values_and_raises_usage_errors():
    p = Parser(prog="t")
    p.add_argument("--voltage")
    assert p.parse_args(["--voltage", "-1e-3"]).voltage == "-1e-3"
    assert p.parse_args(["--voltage", "-inf"]).voltage == "-inf"
    with pytest.raises(CliError, match="unrecognized arguments: --bogus"):
        p.parse_args(["--bogus"])


#: the shortest valid command line of each command, in the order of --help
MINIMAL = {
    "simulate": ["simulate", "--config", "torsional", "--voltage", "1", "--duration", "1",
                 "--output", "x.csv"],
    "equilibrium": ["equilibrium", "--config", "torsional", "--voltage", "1"],
    "demo": ["demo"],
    "bifurcation": ["bifurcation", "--config", "torsional", "--range", "0", "1"],
    "excitation": ["excitation", "--kind", "validation", "--duration", "1", "--output", "x.csv"],
    "estimate": ["estimate", "--csv", "r.csv", "--config", "torsional", "--output", "f.yaml"],
    "study": ["study", "spec.yaml", "--output", "out"],
}


def test_every_command_module_registers_its_command_and_run():
    parser = build_parser()
    assert [c.__name__.rsplit(".", 1)[1] for c in COMMANDS] == list(MINIMAL)
    for command, (name, argv) in zip(COMMANDS, MINIMAL.items()):
        args = parser.parse_args(argv)
        assert args.command == name and args.run is command.run
