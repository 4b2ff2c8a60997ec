"""`drill-rig up`: plant, filter and recorder as separate processes over DDS, all stopped
cleanly on SIGINT (the recorder last, so its bag is closed), nonzero exit if one dies."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("rclpy")

from ros_harness import Probe, domain_id  # noqa: E402

from drill_rig import interface  # noqa: E402
from drill_rig.bringup import main  # noqa: E402
from drill_rig.processes import node_env  # noqa: E402

WAIT = 90.0


class Up:
    """`drill-rig up ...` as a child process group, its stderr collected by a thread."""

    def __init__(self, args, domain):
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "drill_rig.cli", "up", *args],
            env=node_env(domain_id=domain), stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.popen.stderr:
            self.lines.append(line.rstrip("\n"))

    def text(self) -> str:
        return "\n".join(self.lines)

    def wait_for(self, pattern: str, timeout: float) -> re.Match:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = re.search(pattern, self.text())
            if m:
                return m
            if self.popen.poll() is not None and not self._reader.is_alive():
                break
            time.sleep(0.1)
        raise AssertionError(f"no {pattern!r} in the output of drill-rig up:\n{self.text()}")

    def stop(self, sig=signal.SIGINT, timeout: float = 60.0) -> int:
        if self.popen.poll() is None:
            os.killpg(self.popen.pid, sig)
        try:
            return self.popen.wait(timeout)
        finally:
            if self.popen.poll() is None:
                os.killpg(self.popen.pid, signal.SIGKILL)
                self.popen.wait(5)
            self._reader.join(5)


def test_up_runs_plant_filter_and_recorder_in_a_namespace_and_stops_them_on_sigint(
        tmp_path):
    from sensor_msgs.msg import JointState

    domain = domain_id(34)
    bag = tmp_path / "run"
    up = Up(["--config", "torsional", "--sim-time", "--real-time-factor", "4",
             "--namespace", "rig2", "--rate", "250", "--bag", str(bag)], domain)
    try:
        running = up.wait_for(r"running recorder \(pid (\d+)\), filter \(pid (\d+)\), "
                              r"plant \(pid (\d+)\)", WAIT)
        pids = [int(p) for p in running.groups()]
        probe = Probe(domain)
        try:
            probe.sub(f"/rig2/{interface.JOINT_STATES_FILTERED}", JointState)
            probe.wait_sim_time(f"/rig2/{interface.JOINT_STATES_FILTERED}", 1.0, WAIT)
        finally:
            probe.close()
        code = up.stop(signal.SIGINT)
    finally:
        up.stop(signal.SIGKILL)
    assert code == 0, up.text()
    assert "stopped (recorder 0, filter 0, plant 0)" in up.text()
    # the recorder stopped last and closed its bag
    assert up.text().index("[recorder] recorder: closed") > up.text().index("[plant]")
    assert (bag / "metadata.yaml").is_file()
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_up_exits_nonzero_when_a_child_dies():
    up = Up(["--config", "torsional", "--sim-time", "--no-filter"], domain_id(34))
    try:
        running = up.wait_for(r"plant \(pid (\d+)\)", WAIT)
        os.kill(int(running.group(1)), signal.SIGKILL)    # a child it started, by PID
        code = up.popen.wait(WAIT)
    finally:
        up.stop(signal.SIGKILL)
    assert code == 1
    assert re.search(r"plant \(pid \d+\) exited on its own with code -9", up.text())


def test_bad_arguments_are_one_line_errors_with_exit_2(capsys, tmp_path):
    assert main(["--config", "no_such_config"]) == 2
    assert capsys.readouterr().err.strip() == (
        "drill-rig: error: up: config file 'no_such_config' does not exist")
    assert main(["--config", "torsional", "--rate", "-5"]) == 2
    assert "--rate -5.0" in capsys.readouterr().err
    (tmp_path / "exists").mkdir()
    assert main(["--config", "torsional", "--bag", str(tmp_path / "exists")]) == 2
    assert "--bag" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main([])
    assert exit_.value.code == 2
    assert "the following arguments are required: --config" in capsys.readouterr().err


def test_up_with_a_controller_starts_it_with_its_parameters_and_stops_everything(tmp_path):
    """--controller beside plant and filter, parameters given to each node; the
    controller answers the plant's samples; Ctrl-C stops all of them, no orphans."""
    from rcl_interfaces.srv import GetParameters
    from sensor_msgs.msg import JointState

    domain = domain_id(8)
    up = Up(["--config", "torsional", "--controller", "pi_speed",
             "--controller-param", "pi_speed.setpoint:=3.0",
             "--filter-param", "velocity_cutoff:=150.0",
             "--plant-param", "command_timeout:=2.0"], domain)
    try:
        running = up.wait_for(r"running filter \(pid (\d+)\), controller \(pid (\d+)\), "
                              r"plant \(pid (\d+)\)", WAIT)
        pids = [int(p) for p in running.groups()]
        probe = Probe(domain)
        try:
            probe.sub(interface.JOINT_COMMANDS, JointState)
            probe.spin_until(lambda: len(probe.received[interface.JOINT_COMMANDS]) > 50, WAIT,
                             "answers of the controller")
            values = {}
            for node, name in (("/controller", "pi_speed.setpoint"),
                               ("/filter", "velocity_cutoff"), ("/plant", "command_timeout")):
                reply = probe.call(GetParameters, f"{node}/get_parameters",
                                   GetParameters.Request(names=[name]))
                values[name] = reply.values[0].double_value
        finally:
            probe.close()
        code = up.stop(signal.SIGINT)
    finally:
        up.stop(signal.SIGKILL)
    assert values == {"pi_speed.setpoint": 3.0, "velocity_cutoff": 150.0,
                      "command_timeout": 2.0}
    assert code == 0, up.text()
    assert "stopped (filter 0, controller 0, plant 0)" in up.text()
    for pid in pids:
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)


def test_bad_node_parameters_and_controllers_are_one_line_errors(capsys):
    assert main(["--config", "torsional", "--plant-param", "T_sl=0.3"]) == 2
    assert "--plant-param 'T_sl=0.3': expected NAME:=VALUE" in capsys.readouterr().err
    assert main(["--config", "torsional", "--controller", "bang_bang"]) == 2
    assert "--controller 'bang_bang': unknown control law" in capsys.readouterr().err
    assert main(["--config", "torsional", "--controller-param", "pi_speed.kp:=1"]) == 2
    assert "--controller-param needs --controller NAME" in capsys.readouterr().err
    assert main(["--config", "torsional", "--control-period", "0.01"]) == 2
    assert "needs --controller NAME or --lockstep" in capsys.readouterr().err
    assert main(["--config", "torsional", "--params-file", "/no/such.yaml"]) == 2
    assert "--params-file '/no/such.yaml': no such file" in capsys.readouterr().err
def _bag_times(bag_dir):
    """Per topic of a bag: (log times ns, header stamps ns or clock values ns, status
    names of a DiagnosticArray)."""
    from drill_sim.io.bags import open_bag

    bag = open_bag(bag_dir)
    out: dict[str, tuple[list, list, set]] = {}
    for topic, t_ns, msg in bag.decoded():
        logs, stamps, names = out.setdefault(topic, ([], [], set()))
        logs.append(t_ns)
        stamp = msg.clock if hasattr(msg, "clock") else getattr(msg, "header", None)
        stamp = getattr(stamp, "stamp", stamp)
        stamps.append(None if stamp is None else stamp.sec * 10**9 + stamp.nanosec)
        names.update(s.name for s in getattr(msg, "status", ()))
    return out


@pytest.mark.slow      # bench/slow_checks.sh: over 40 s
def test_two_sim_time_rigs_in_two_namespaces_keep_their_own_time_and_bags(tmp_path):
    """`up --namespace rigN --sim-time --bag` twice, the second started when the first
    is seconds ahead: each rig runs on its own /rigN/clock, each bag holds only its rig's
    topics (its own clock and diagnostics), every message of the plant is logged at its
    stamp (the filter's at the plant time it was published) and the clock in each bag
    never goes back."""
    from rosgraph_msgs.msg import Clock

    domain = domain_id(35)
    bags = {ns: tmp_path / ns for ns in ("rigA", "rigB")}
    ups = {}
    probe = Probe(domain)
    try:
        for ns in bags:
            probe.sub(f"/{ns}/clock", Clock)
        ups["rigA"] = Up(["--config", "torsional", "--sim-time", "--real-time-factor", "4",
                          "--namespace", "rigA", "--rate", "250", "--bag",
                          str(bags["rigA"])], domain)
        ups["rigA"].wait_for(r"running recorder", WAIT)
        probe.spin_until(lambda: len(probe.msgs("/rigA/clock")) > 0
                         and probe.msgs("/rigA/clock")[-1].clock.sec >= 3, WAIT,
                         "rigA's clock to reach 3 s")
        ups["rigB"] = Up(["--config", "torsional", "--sim-time", "--real-time-factor", "4",
                          "--namespace", "rigB", "--rate", "250", "--bag",
                          str(bags["rigB"])], domain)
        ups["rigB"].wait_for(r"running recorder", WAIT)
        probe.spin_until(lambda: len(probe.msgs("/rigB/clock")) > 0
                         and probe.msgs("/rigB/clock")[-1].clock.sec >= 2, WAIT,
                         "rigB's clock to reach 2 s")
        assert probe.msgs("/rigA/clock")[-1].clock.sec >= 4       # A kept going, ahead
        codes = {ns: up.stop(signal.SIGINT) for ns, up in ups.items()}
    finally:
        probe.close()
        for up in ups.values():
            up.stop(signal.SIGKILL)
    assert codes == {"rigA": 0, "rigB": 0}, {ns: up.text() for ns, up in ups.items()}
    for ns, bag in bags.items():
        times = _bag_times(bag)
        assert f"/{ns}/{interface.JOINT_STATES}" in times
        assert {f"/{ns}/clock", f"/{ns}/diagnostics"} <= set(times)
        foreign = [t for t in times if not t.startswith(f"/{ns}/")]
        assert foreign == [], f"{ns}'s bag holds {foreign}"
        clock_logs, clock_values, _ = times[f"/{ns}/clock"]
        assert clock_logs == clock_values            # log time = the simulated time
        assert all(b >= a for a, b in zip(clock_values, clock_values[1:]))
        for topic in (interface.JOINT_STATES, interface.LATERAL_DISPLACEMENT,
                      interface.BRAKE_FORCE):
            logs, stamps, _ = times[f"/{ns}/{topic}"]
            assert logs == stamps, f"{ns} {topic}: log times differ from the stamps"
        # the filter's output: logged at the plant time it was published, not before its
        # stamp (how long after depends on how the filter was scheduled)
        logs, stamps, _ = times[f"/{ns}/{interface.JOINT_STATES_FILTERED}"]
        assert min(a - b for a, b in zip(logs, stamps)) >= 0
        logs, stamps, names = times[f"/{ns}/diagnostics"]
        assert names == {f"/{ns}/plant"}
        assert max(abs(a - b) for a, b in zip(logs, stamps)) < 0.5e9


def test_a_dump_of_the_plant_is_a_config_for_up_and_experiment(tmp_path):
    """`ros2 param dump /plant` holds the plant's own parameters beside the rig's: the
    bring-up's config check skips them, as the plant does."""
    from drill_rig.bringup import plant_parameter_names
    from drill_sim.model.parameters import ParameterError, load_parameters

    dump = tmp_path / "tuned.yaml"
    config = Path(__file__).resolve().parents[2] / "config" / "torsional.yaml"
    dump.write_text(config.read_text()
                    + "    rate: 500.0\n    lockstep: false\n    use_sim_time: false\n")
    assert {"rate", "sim_time", "lockstep", "command_timeout"} <= set(plant_parameter_names())
    assert load_parameters(dump, ignore=plant_parameter_names()).T_sl == 0.2781
    with pytest.raises(ParameterError, match="unknown parameter 'rate'"):
        load_parameters(dump)
