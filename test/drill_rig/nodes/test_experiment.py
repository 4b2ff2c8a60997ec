"""The experiment node and its CLI on the real plant and filter (DDS, simulated time).

The state machine itself is tested without ROS in test/drill_sim/experiment/test_controller.py.

Each test runs in its own ROS domain (scripts/test's ROS_DOMAIN_ID + an offset) and
stops every process it starts by PID.
"""

import json
import os
import sys
import time

import numpy as np
import pytest

from drill_rig.experiment_cli import main, parse_args
from drill_sim.experiment.sweep import SweepError, read_results_csv

DOMAIN = str((int(os.environ.get("ROS_DOMAIN_ID", "42")) + 17) % 233)
ENV = {**os.environ, "ROS_DOMAIN_ID": DOMAIN, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
       "MPLBACKEND": "Agg"}


@pytest.fixture
def domain(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", DOMAIN)
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return DOMAIN


def test_sweep_on_the_plant_gives_stuck_stick_slip_and_steady_rotation(tmp_path, run_bounded):
    """Below u_Ep the discs stay stuck; at 1 V stick-slip with a period of about 6.7 s;
    at 5 V (above fold E) steady rotation near the 8.83 rad/s of section 4.3.1."""
    out = tmp_path / "exp.csv"
    cmd = [sys.executable, "-m", "drill_rig.cli", "experiment", "--config", "torsional",
           "--voltages", "0.1,1,5", "--directions", "up", "--sim-time", "--rate", "100",
           "--first-settle", "4", "--settle", "7", "--record", "22", "--record-low", "6",
           "--output", str(out), "--plot", str(tmp_path / "exp.png"),
           "--bag", str(tmp_path / "bag")]
    rc, text = run_bounded(cmd, ENV, 240)
    assert rc == 0, text[-3000:]
    rows = {r.voltage: r for r in read_results_csv(out)}
    assert rows[0.1].cls == "stuck"
    assert rows[1.0].cls == "limit_cycle", rows[1.0]
    assert 6.0 < rows[1.0].period < 7.3
    assert abs(rows[1.0].omega_l_min_mean) < 0.3 < rows[1.0].omega_l_max_mean - 5
    assert rows[5.0].cls == "equilibrium"
    assert rows[5.0].omega_l_mean == pytest.approx(8.83, abs=0.3)
    assert (tmp_path / "exp.png").stat().st_size > 10_000
    # the bag holds the step events, one step_end per step
    from drill_sim.io.bags import read_events

    events = read_events(tmp_path / "bag" / "rig1", "rig1")
    ends = [e for e in events if e["event"] == "step_end"]
    assert [e["voltage"] for e in ends] == [0.1, 1.0, 5.0]
    assert ends[1]["result"]["class"] == "limit_cycle"


@pytest.mark.parametrize("argv, message", [
    (["--config", "torsional", "--voltages", "1,abc", "--output", "x.csv"], "'abc'"),
    (["--config", "torsional", "--voltages", "7", "--output", "x.csv"], "7 V is outside"),
    (["--config", "torsional", "--range", "0", "5", "0", "--output", "x.csv"], "step"),
    (["--config", "torsional", "--voltages", "1", "--perturb", "push:1", "--output",
      "x.csv"], "'push'"),
    (["--config", "torsional", "--voltages", "1", "--directions", "up,left", "--output",
      "x.csv"], "'left'"),
    (["--config", "torsional", "--voltages", "1"], "--output"),
    (["--config", "no_such_config", "--voltages", "1", "--output", "x.csv"],
     "no_such_config"),
    (["--config", "torsional", "--voltages", "1", "--output", "x.csv", "--plants", "0"],
     "--plants 0"),
    (["--config", "torsional", "--voltages", "1", "--output", "x.csv", "--settle", "nan"],
     "--settle"),
    (["--config", "torsional", "--voltages", "1", "--output", "x.csv", "--frobnicate"],
     "--frobnicate"),
    (["--config", "torsional", "--schedule", "missing.csv"], "--bag"),
    (["--config", "torsional", "--controller", "bang_bang", "--setpoints", "5", "--output",
      "x.csv"], "--controller 'bang_bang'"),
    (["--config", "torsional", "--controller", "pi_speed", "--voltages", "2", "--output",
      "x.csv"], "--setpoints or --range"),
    (["--config", "torsional", "--setpoints", "5", "--output", "x.csv"], "need --controller"),
])
def test_bad_command_lines_fail_with_one_line_naming_the_value(argv, message, capsys,
                                                               tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("drill-rig: error: "), err
    assert message in err[0]


def test_schedule_file_errors_name_the_row(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "s.csv").write_text("t,u\n0,1\n1,9\n")
    assert main(["--config", "torsional", "--schedule", "s.csv", "--bag", "b"]) == 2
    err = capsys.readouterr().err
    assert "row 3" in err and "9" in err and "amplifier" in err


def test_a_closed_loop_sweep_on_the_plant_says_the_controller_suppresses_stick_slip(
        tmp_path, run_bounded):
    """--controller: a controller node beside the plant (lock-step), the set-point swept:
    at 5 rad/s, where the open loop at the same voltage sticks and slips, the step is
    an equilibrium at the set-point: suppressed."""
    out = tmp_path / "closed.csv"
    cmd = [sys.executable, "-m", "drill_rig.cli", "experiment", "--config", "torsional",
           "--controller", "soft_torque", "--setpoints", "5", "--directions", "up",
           "--sim-time", "--rate", "100", "--control-period", "0.01",
           "--first-settle", "14", "--record", "4", "--output", str(out)]
    rc, text = run_bounded(cmd, ENV, 400)
    assert rc == 0, text[-3000:]
    assert out.read_text().startswith("setpoint,direction,class")
    [row] = read_results_csv(out)
    assert (row.voltage, row.cls) == (5.0, "equilibrium")
    assert row.omega_l_mean == pytest.approx(5.0, rel=0.02)
    assert "setpoint =  5.00 rad/s  equilibrium" in text and "suppressed" in text


def test_a_closed_loop_sweep_steps_the_controllers_setpoint():
    _, params = parse_args(["--config", "torsional", "--controller", "soft_torque",
                            "--setpoints", "8,5", "--directions", "down", "--output", "x.csv"])
    assert (params["quantity"], params["voltages"]) == ("setpoint", [8.0, 5.0])
    _, params = parse_args(["--config", "torsional", "--voltages", "1", "--output", "x.csv"])
    assert params["quantity"] == "voltage"


def test_the_default_split_runs_one_direction_per_plant():
    _, params = parse_args(["--config", "torsional", "--range", "0", "1", "0.5",
                            "--output", "x.csv"])
    assert params["namespaces"] == ["/rig1", "/rig2"]
    with pytest.raises(SweepError, match="--attach"):
        parse_args(["--attach", "/a", "--plants", "2", "--voltages", "1", "--output", "x.csv"])


def test_a_plant_that_dies_ends_the_run_with_an_error_naming_it(domain):
    """The plant is killed mid-sweep: the node reports the namespace within the stall
    timeout instead of waiting for ever; a plant that never comes is reported too."""
    from drill_rig.experiment_cli import run_sweep, start_plants

    group = start_plants("torsional", ["/dying"], sim_time=True, rate=200.0)
    try:
        plant = [p for p in group.processes if p.name == "plant"][0]
        killed = []

        def kill_after_start(node):
            if not killed and node.runs[0].ctl.n_msgs > 200:
                plant.stop(timeout=2.0)
                killed.append(time.monotonic())

        t0 = time.monotonic()
        rows, error = run_sweep({"voltages": [1.0], "directions": ["up"],
                                 "namespaces": ["/dying"], "stall_timeout": 3.0,
                                 "first_settle": 200.0}, progress=kill_after_start)
        assert killed and time.monotonic() - t0 < 60
        assert error is not None and "/dying" in error and "stopped" in error, error
        assert rows == []
        rows, error = run_sweep({"voltages": [1.0], "directions": ["up"],
                                 "namespaces": ["/nobody"], "start_timeout": 2.0})
        assert rows == [] and "plant /nobody: no message" in error, error
        assert "/nobody/filter status: none seen" in error
    finally:
        group.stop_all()


def test_parameters_are_checked_and_not_changed_mid_run(domain):
    import rclpy
    from rclpy.parameter import Parameter

    from drill_rig.nodes.experiment import ExperimentNode as cls

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        with pytest.raises(SweepError, match="frequency"):
            cls(parameter_overrides=[Parameter("frequency", value=3.0)], context=ctx)
        with pytest.raises(SweepError, match="outside"):
            cls(parameter_overrides=[Parameter("voltages", value=[1.0, 6.0])], context=ctx)
        with pytest.raises(SweepError, match="namespaces"):
            cls(parameter_overrides=[Parameter("namespaces", value=["rig1"])], context=ctx)
        with pytest.raises(SweepError, match="'command_subscribers' = 0"):
            cls(parameter_overrides=[Parameter("command_subscribers", value=0)], context=ctx)
        node = cls(parameter_overrides=[Parameter("voltages", value=[1.0])], context=ctx)
        result = node.set_parameters([Parameter("settle", value=5.0)])[0]
        assert not result.successful and "start a new experiment" in result.reason
        assert node.get_parameter("settle").value == 30.0
        # malformed samples on joint_states_filtered are skipped and counted, not fatal
        from sensor_msgs.msg import JointState

        run = node.runs[0]
        for names, velocity in ((["upper_disc", "lower_disc"], [0.0, float("nan")]),
                                (["upper_disc"], [1.0]), (["upper_disc", "lower_disc"], [])):
            run._on_joints(JointState(name=names, velocity=velocity))
        assert run.ctl.n_bad == 3 and run.ctl.n_msgs == 0 and node.error is None
        good = JointState(name=["upper_disc", "lower_disc"], velocity=[0.0, 1.0])
        good.header.stamp.sec = 5
        run._on_joints(good)
        # no plant subscribes to motor_voltage here: the run waits before its first command
        assert run.ctl.n_msgs == 1 and run.ctl.phase == "wait" and node.error is None
        assert node.status.state == "starting" and not node.finished
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_a_schedule_is_played_into_the_plant_and_recorded(tmp_path, run_bounded):
    """--schedule: the t,u steps reach the plant (applied_voltage in the bag) in order,
    each held for about its duration of simulated time: an identification record."""
    (tmp_path / "s.csv").write_text("t,u\n0,1.0\n2,2.5\n4,0.5\n6,0.5\n")
    cmd = [sys.executable, "-m", "drill_rig.cli", "experiment", "--config", "torsional",
           "--schedule", str(tmp_path / "s.csv"), "--sim-time", "--rate", "200",
           "--bag", str(tmp_path / "bag")]
    rc, text = run_bounded(cmd, ENV, 180)
    assert rc == 0, text[-3000:]
    from drill_sim.io.bags import open_bag, read_record

    bag = open_bag(tmp_path / "bag" / "rig1")
    # the record as identification reads it: applied voltage on the plant's time stamps
    rec = read_record(tmp_path / "bag" / "rig1", "/rig1")
    change = np.flatnonzero(np.diff(rec.u) != 0) + 1
    levels = [(float(rec.t[0]), float(rec.u[0]))] + [(float(rec.t[k]), float(rec.u[k]))
                                                     for k in change]
    # the applied voltage runs through the schedule's levels in order...
    steps = [(t, v) for t, v in levels if v != 0.0]
    assert [v for _, v in steps][:3] == [1.0, 2.5, 0.5], levels[:10]
    # ...each for about its time: the plant paces on the experiment's progress, so a
    # command reaches it within max_ahead (0.5 s) of the plant time it was sent for
    assert steps[2][0] - steps[1][0] == pytest.approx(2.0, abs=0.6), levels[:10]
    assert steps[1][0] - steps[0][0] == pytest.approx(2.0, abs=0.6), levels[:10]
    # the plant waited for the recorder (wait_for_subscribers), the experiment for the
    # plant and the recorder (command_subscribers): the bag has the run from t = 0 on,
    # and the commands and events that drove it
    first_stamp = next(m for _, _, m in bag.decoded(["/rig1/joint_states"])).header.stamp
    assert first_stamp.sec == 0 and first_stamp.nanosec <= 5_000_000
    commands = [m.data for _, _, m in bag.decoded(["/rig1/motor_voltage"])]
    assert [c for c in commands if c != 0.0][:1] == [1.0]
    events = [json.loads(m.data)["event"] for _, _, m in
              bag.decoded(["/rig1/experiment_event"])]
    assert events[0] == "schedule_start" and events[-1] == "done"
