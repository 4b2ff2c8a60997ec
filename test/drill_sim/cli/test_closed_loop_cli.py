"""Claims about the closed-loop forms of ``drill-sim simulate --controller`` and
``drill-sim bifurcation --controller``: they run the law of config/controllers.yaml with
the options' set-point and gains, write the CSV/JSON/plot, and bad options are one line."""

import json

import numpy as np
import pytest

from drill_sim.cli import main
from drill_sim.control.closed_loop import run_closed_loop
from drill_sim.control.config import load_controller_config
from drill_sim.io.tables import read_csv
from drill_sim.model.parameters import config_dir, load_parameters
from drill_sim.rig.plant import RigPlant

TORSIONAL = str(config_dir() / "torsional.yaml")


@pytest.fixture(autouse=True)
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")


def run_error(capsys, argv) -> str:
    rc = main(argv)
    _, err = capsys.readouterr()
    assert rc == 2 and "Traceback" not in err and err.count("\n") == 1, err
    return err.strip()


def test_simulate_controller_writes_the_in_process_loop(capsys):
    """3 s of soft_torque at 1 kHz, written at 100 Hz: the rows are every 10th tick of
    run_closed_loop with the file's tuning and --gain/--setpoint applied."""
    argv = ["simulate", "--config", TORSIONAL, "--controller", "soft_torque", "--duration", "3",
            "--rate", "100", "--setpoint", "4", "--gain", "kp=1.5", "--output", "cl.csv",
            "--plot", "cl.png"]
    assert main(argv) == 0
    out, _ = capsys.readouterr()
    assert "soft_torque (setpoint=4, ramp=0, kp=1.5" in out and "3000 commands" in out
    cols = read_csv("cl.csv")
    params = load_parameters(TORSIONAL)
    law = load_controller_config().make("soft_torque", setpoint=4.0, kp=1.5)
    ref = run_closed_loop(RigPlant(params), law, 3.0, true_state=True).table(10)
    assert cols["t"].size == 300
    for name in ("t", "u", "theta_u", "theta_l", "omega_l", "stick_lower"):
        np.testing.assert_allclose(cols[name], ref[name], rtol=1e-10, atol=1e-10)  # CSV digits


@pytest.mark.parametrize("extra, needle", [
    (["--controller", "pid"], "unknown controller 'pid'"),
    (["--controller", "pi_speed", "--gain", "kq=1"], "unknown tunable 'kq'"),
    (["--controller", "pi_speed", "--gain", "kp=nan"], "--gain kp 'nan'"),
    (["--controller", "pi_speed", "--gain", "kp"], "expected NAME=VALUE"),
    (["--controller", "pi_speed", "--control-period", "0"], "--control-period '0'"),
    (["--controller", "pi_speed", "--kick", "1:2"], "--kick cannot be used with --controller"),
    (["--voltage", "3", "--gain", "kp=1"], "--gain needs --controller"),
    (["--controller", "pi_speed", "--rate", "300"], "must divide"),
])
def test_simulate_controller_bad_options_are_one_line(capsys, extra, needle):
    argv = ["simulate", "--config", TORSIONAL, "--duration", "1", "--output", "x.csv", *extra]
    assert needle in run_error(capsys, argv)


def test_bifurcation_controller_scans_the_set_point_and_writes_json_and_plot(capsys):
    argv = ["bifurcation", "--config", TORSIONAL, "--controller", "soft_torque",
            "--parameter", "setpoint", "--range", "1", "5", "--points", "9",
            "--simulate", "0", "--json", "b.json", "--plot", "b.png"]
    assert main(argv) == 0
    out, _ = capsys.readouterr()
    assert "Hopf at setpoint = 2.22" in out
    doc = json.loads(open("b.json").read())
    assert doc["parameter"] == "setpoint" and len(doc["values"]) == 9
    assert doc["stable"][-1] and not doc["stable"][0]
    assert open("b.png", "rb").read(4) == b"\x89PNG"


def test_bifurcation_controller_map(capsys):
    argv = ["bifurcation", "--config", TORSIONAL, "--controller", "pi_speed", "--parameter",
            "setpoint", "--range", "1", "6", "--points", "6", "--map", "kp", "-0.6", "0",
            "--map-points", "4", "--simulate", "0", "--json", "m.json", "--plot", "m.png"]
    assert main(argv) == 0
    doc = json.loads(open("m.json").read())
    assert np.array(doc["stable"]).shape == (4, 6)
    assert open("m.png", "rb").read(4) == b"\x89PNG"


@pytest.mark.parametrize("extra, needle", [
    (["--parameter", "u"], "--parameter 'u': with --controller pi_speed"),
    (["--parameter", "kp", "--range", "-2000", "0"], "pi_speed.kp = -2000.0"),
    (["--parameter", "setpoint", "--simulate", "5"], "--simulate '5'"),
    (["--parameter", "setpoint", "--map", "setpoint", "0", "1"], "--map 'setpoint'"),
    (["--parameter", "setpoint", "--points", "1"], "--points '1'"),
])
def test_bifurcation_controller_bad_options_are_one_line(capsys, extra, needle):
    argv = ["bifurcation", "--config", TORSIONAL, "--controller", "pi_speed", "--range", "1",
            "5", *extra]
    if "--range" in extra:
        i = argv.index("--range")
        del argv[i:i + 3]
    assert needle in run_error(capsys, argv)


def test_bifurcation_without_controller_refuses_controller_options(capsys):
    argv = ["bifurcation", "--config", TORSIONAL, "--range", "1", "2", "--gain", "kp=1"]
    assert "--gain needs --controller" in run_error(capsys, argv)
