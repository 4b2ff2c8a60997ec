"""One-line errors at the ROS boundary without starting ROS: --params-file problems, the
experiment's output paths checked before anything starts, the parent-death lifeline."""

from __future__ import annotations

import os

import pytest

from drill_rig.experiment_cli import main as experiment_main
from drill_rig.lifeline import PARENT_ENV, die_with_parent
from drill_rig.runner import check_params_files


def test_a_bad_params_file_is_one_line_naming_it(tmp_path):
    assert check_params_files([]) is None
    good = tmp_path / "good.yaml"
    good.write_text("/**:\n  ros__parameters:\n    T_sl: 0.3\n")
    assert check_params_files(["--ros-args", "--params-file", str(good)]) is None
    cases = {"nope.yaml": "No such file or directory", "dir": "is a directory",
             "bin.yaml": "not UTF-8 text (byte 0xff at 0)",
             "broken.yaml": "malformed YAML at line 2", "flat.yaml": "ros__parameters"}
    (tmp_path / "dir").mkdir()
    (tmp_path / "bin.yaml").write_bytes(b"\xff\xfe")
    (tmp_path / "broken.yaml").write_text("a: [1, 2\n")
    (tmp_path / "flat.yaml").write_text("T_sl: 0.3\n")
    for name, why in cases.items():
        problem = check_params_files(["--ros-args", "--params-file", str(tmp_path / name)])
        assert problem.startswith(f"--params-file {str(tmp_path / name)!r}: ") and why in problem
    assert "expected a file name" in check_params_files(["--ros-args", "--params-file"])


@pytest.mark.parametrize("args, why", [
    (["--output", "/proc/x.csv"], "--output '/proc/x.csv': '/proc/x.csv' is in a kernel"),
    (["--output", "/dev/full/x.csv"], "--output '/dev/full/x.csv'"),
    (["--output", "OUT", "--plot", "/nonexistent/p.png"], "--plot '/nonexistent/p.png': "
                                                          "parent folder"),
    (["--output", "OUT", "--bag", "/proc/bag"], "--bag '/proc/bag'"),
    (["--output", "OUT", "--resume"], "--resume: --output"),
])
def test_the_experiment_checks_every_output_before_it_starts(tmp_path, capsys, args, why):
    args = [str(tmp_path / "e.csv") if a == "OUT" else a for a in args]
    code = experiment_main(["--config", "torsional", "--voltages", "3", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and why in err[0], err


def test_the_lifeline_needs_a_parent_named_and_watches_it():
    assert die_with_parent({}) is None
    assert die_with_parent({PARENT_ENV: "not a pid"}) is None
    assert die_with_parent({PARENT_ENV: str(os.getppid())}) == os.getppid()
