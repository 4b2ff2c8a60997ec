"""The main job (drill_rig.demo) in a short version: a few voltages, short windows."""

import os
import sys

import pytest

from drill_rig.demo import expected_class, main, model_thresholds
from drill_sim.experiment.sweep import read_results_csv

DOMAIN = str((int(os.environ.get("ROS_DOMAIN_ID", "42")) + 18) % 233)


def test_model_classes_follow_the_bifurcation_points(torsional_params):
    th = model_thresholds(torsional_params)
    assert th["u_Ep"] == pytest.approx(0.1509, abs=1e-3)
    assert expected_class(0.1, "up", th) == "stuck"
    assert expected_class(3.7, "up", th) == "limit_cycle"     # below fold E
    assert expected_class(3.7, "down", th) == "equilibrium"   # coexistence
    assert expected_class(1.5, "down", th) == "limit_cycle"   # below Hopf C
    assert expected_class(4.0, "up", th) == "equilibrium"


def test_bad_demo_arguments_fail_with_one_line(capsys):
    assert main(["--voltages", "1,x"]) == 2
    assert main(["--rate", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("drill-rig: error: demo:") for e in err)


def test_short_demo_classes_match_the_model(tmp_path, run_bounded):
    """Stuck at 0.1 V both ways; at 3 V stick-slip going up (with the hold) and steady
    rotation coming down from 5 V (coexistence); steady rotation at 5 V."""
    env = {**os.environ, "ROS_DOMAIN_ID": DOMAIN, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-m", "drill_rig.demo", "--output", str(tmp_path),
           "--voltages", "0.1,3,5", "--first-settle", "5", "--settle", "6", "--record", "15",
           "--record-low", "6", "--no-diagram", "--configs", "torsional",
           "--no-closed-loop"]
    rc, text = run_bounded(cmd, env, 300)
    assert rc == 0, text[-3000:]
    got = {(r.direction, r.voltage): r.cls for r in read_results_csv(tmp_path / "torsional.csv")}
    assert got == {("up", 0.1): "stuck", ("up", 3.0): "limit_cycle", ("up", 5.0): "equilibrium",
                   ("down", 5.0): "equilibrium", ("down", 3.0): "equilibrium",
                   ("down", 0.1): "stuck"}
    summary = (tmp_path / "summary.txt").read_text()
    assert "classes matching the model: 6 of 6" in summary
    assert (tmp_path / "torsional_diagram.png").stat().st_size > 10_000
    assert (tmp_path / "bag" / "torsional" / "up" / "metadata.yaml").exists()
    # each plant's bag places its voltages on its own plant time (the two plants' clocks
    # differ; /diagnostics, shared by both, must not lend one plant's time to the other)
    import numpy as np

    from drill_sim.io.bags import read_events, read_record

    for ns in ("up", "down"):
        bag = tmp_path / "bag" / "torsional" / ns
        rec = read_record(bag, f"/{ns}")
        for ev in read_events(bag, f"/{ns}"):
            if ev["event"] == "record_start":
                k = int(np.searchsorted(rec.t, ev["t"]))
                assert rec.u[k] == ev["voltage"], (ns, ev, rec.t[k], rec.u[k])


@pytest.mark.slow      # bench/slow_checks.sh: over 40 s
def test_the_closed_loop_of_the_demo_suppresses_the_stick_slip_of_the_open_loop(tmp_path):
    """The open loop at the set-point's steady-rotation voltage sticks and slips; the
    controller node, lock-step with its plant, holds 5 rad/s +- 2 %; the plot is drawn."""
    from drill_rig.demo_loop import plot_loops, run_loop_demo

    res = run_loop_demo("torsional", "soft_torque", 5.0, 12.0, 1000.0, lambda text: None,
                        domain=(int(DOMAIN) - 18 + 9) % 233)
    assert res["u_open"] == pytest.approx(2.904, abs=0.01)
    open_ = res["traces"]["/open"].verdict(5.0, window=8.0)
    closed = res["traces"]["/closed"].verdict(5.0, window=2.0)
    assert open_["sticks"] >= 1 and not open_["suppressed"]
    assert closed["suppressed"] and closed["sticks"] == 0, closed
    assert res["traces"]["/closed"].t.size == 12_000
    plot_loops(res, tmp_path / "closed_loop.png", 2.0)
    assert (tmp_path / "closed_loop.png").stat().st_size > 10_000
