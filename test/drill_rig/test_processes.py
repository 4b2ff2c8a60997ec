"""drill_rig.processes: nodes as child process groups, readiness, stop by PID."""

from __future__ import annotations

import os
import signal
import sys

import pytest
from ros_harness import domain_id

from drill_rig.processes import (
    ProcessError,
    ProcessGroup,
    fastdds_profile,
    node_command,
    node_env,
    start_node,
)

WAIT = 60.0


def test_children_get_local_discovery_and_their_domain():
    env = node_env({"PATH": "/bin", "ROS_DOMAIN_ID": "7"}, domain_id=55)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == "55" and env["PATH"] == "/bin"
    assert node_env({"ROS_DOMAIN_ID": "7"})["ROS_DOMAIN_ID"] == "7"     # inherited
    with pytest.raises(ValueError, match="domain_id = 300"):
        node_env({}, domain_id=300)


def test_children_get_the_shipped_fast_dds_profile_unless_one_is_set():
    profile = fastdds_profile()
    assert profile is not None and profile.endswith("config/fastdds_localhost.xml")
    assert node_env({})["FASTDDS_DEFAULT_PROFILES_FILE"] == profile
    for name in ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE"):
        env = node_env({name: "/home/me/mine.xml"})
        assert env[name] == "/home/me/mine.xml"
        assert env.get("FASTDDS_DEFAULT_PROFILES_FILE", "") in ("", "/home/me/mine.xml")


def test_the_fast_dds_profile_has_a_large_shared_memory_transport_and_fast_heartbeats():
    import xml.etree.ElementTree as ET

    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(fastdds_profile()).getroot()
    shm = [t for t in root.iterfind(".//d:transport_descriptor", ns)
           if t.findtext("d:type", namespaces=ns) == "SHM"]
    assert len(shm) == 1
    assert int(shm[0].findtext("d:segment_size", namespaces=ns)) >= 8 * 2**20
    assert int(shm[0].findtext("d:port_queue_capacity", namespaces=ns)) >= 8192
    participant = root.find(".//d:participant[@is_default_profile='true']", ns)
    used = [t.text for t in participant.iterfind(".//d:userTransports/d:transport_id", ns)]
    assert shm[0].findtext("d:transport_id", namespaces=ns) in used
    assert participant.findtext(".//d:useBuiltinTransports", namespaces=ns) == "false"
    beat = root.find(".//d:data_writer[@is_default_profile='true']/d:times/"
                     "d:heartbeat_period", ns)
    period = int(beat.findtext("d:sec", namespaces=ns)) + 1e-9 * int(
        beat.findtext("d:nanosec", namespaces=ns))
    assert period == pytest.approx(0.005)


def test_fast_dds_loads_the_profile_in_a_child_its_shared_memory_segment_is_8_MiB():
    """A child with node_env's environment: Fast DDS parses the profile without an
    error and maps a shared-memory segment of the profile's size (the default is 512 KiB)."""
    import subprocess

    code = ("import os, rclpy\n"
            "rclpy.init(); node = rclpy.create_node('profile_probe')\n"
            "sizes = [int(b, 16) - int(a, 16) for a, b in (line.split()[0].split('-') for line "
            "in open(f'/proc/{os.getpid()}/maps') if '/dev/shm/fastdds_' in line "
            "and 'port' not in line)]\n"
            "print('largest', max(sizes)); node.destroy_node(); rclpy.shutdown()\n")
    out = subprocess.run([sys.executable, "-c", code], env=node_env(domain_id=domain_id(33)),
                         capture_output=True, text=True, timeout=WAIT)
    assert out.returncode == 0, out.stderr
    assert "XMLPARSER" not in out.stderr and "rror" not in out.stderr, out.stderr
    largest = int(out.stdout.split("largest")[1])
    assert largest >= 8 * 2**20, out.stdout


def test_the_command_puts_namespace_and_ros_args_after_one_ros_args_flag():
    cmd = node_command("plant", ["--config", "full"], namespace="rig2",
                       ros_args=["-p", "rate:=500.0"])
    assert cmd[:3] == [sys.executable, "-m", "drill_rig.cli"]
    assert cmd[3:] == ["plant", "--config", "full", "--ros-args", "-r", "__ns:=/rig2",
                       "-p", "rate:=500.0"]
    cmd = node_command("plant", ["--ros-args", "-p", "x:=1"], namespace="/a")
    assert cmd.count("--ros-args") == 1 and cmd[-2:] == ["-r", "__ns:=/a"]


def test_a_node_starts_in_its_own_process_group_and_stops_cleanly_on_sigint():
    proc = start_node("plant", ["--config", "torsional", "--sim-time"],
                      domain_id=domain_id(33))
    try:
        proc.wait_ready(WAIT)
        assert os.getpgid(proc.pid) == proc.pid != os.getpgid(0)
        assert proc.alive()
        # The status can be read before the reader thread has the start-up line.
        proc.wait_for_output(r"plant: model torsional", WAIT)
        mark = proc.mark()            # only lines after the mark count
        with pytest.raises(ProcessError, match="no line matching"):
            proc.wait_for_output(r"plant: model torsional", 0.5, since=mark)
    finally:
        code = proc.stop(timeout=10.0)
    assert code == 0 and not proc.alive()
    assert "plant: model torsional" in proc.output()


def test_a_node_that_fails_at_start_up_raises_with_its_error_line():
    proc = start_node("plant", ["--config", "no_such_config"], domain_id=domain_id(33))
    try:
        with pytest.raises(ProcessError, match="exited with code 2") as err:
            proc.wait_ready(WAIT)
        assert "drill-rig: error: config file 'no_such_config' does not exist" in str(
            err.value)
    finally:
        proc.stop()


def test_a_group_stops_in_reverse_start_order_and_reports_exit_codes(monkeypatch):
    """A child killed outright: the shared memory it may have left taken is freed before
    the others are stopped (and again after), and the others stop cleanly."""
    from drill_rig import processes

    freed = []
    monkeypatch.setattr(processes, "free_stuck_shm",
                        lambda: freed.append([p.alive() for p in group.processes]))
    with ProcessGroup(domain_id=domain_id(33)) as group:
        filt = group.start("filter")
        plant = group.start("plant", ["--config", "torsional", "--sim-time"])
        filt.wait_ready(WAIT)
        plant.wait_ready(WAIT)
        assert group.dead() == []
        os.kill(plant.pid, signal.SIGKILL)         # the child we started, by its PID
        plant.popen.wait(WAIT)
        assert group.dead() == [plant]
        codes = group.stop_all()
    assert codes == {"filter": 0, "plant": -signal.SIGKILL}
    assert not filt.alive()
    assert freed[0] == [True, False]               # the filter still running


#: a child that reports "starting", then "ready" after DELAY s, then waits to be stopped
_STATUS_CHILD = """
import sys, time, rclpy
from drill_rig.transport.status import StatusPublisher
delay = float(sys.argv[1])
rclpy.init(); node = rclpy.create_node('status_child', namespace='/rig9')
status = StatusPublisher(node)
time.sleep(delay)
status.set('ready', matched=3)
try:
    while True:
        rclpy.spin_once(node, timeout_sec=0.1)
except KeyboardInterrupt:
    pass
"""


def _status_child(delay: float):
    from drill_rig.processes import NodeProcess

    cmd = [sys.executable, "-c", _STATUS_CHILD, str(delay)]
    return NodeProcess("status_child", cmd, node_env(domain_id=domain_id(36)))


def test_a_node_is_ready_when_its_status_says_so_not_when_a_log_line_appears():
    proc = _status_child(delay=1.0)
    try:
        proc.wait_ready(WAIT)                       # its first status: starting
        status = proc.wait_status("ready", WAIT, accept=lambda s: s["detail"]["matched"] == 3)
        assert status["node"] == "/rig9/status_child" and status["pid"] == proc.pid
        assert proc.status()["state"] == "ready"
    finally:
        proc.stop()


def test_waiting_for_a_state_a_node_never_reports_names_the_node_and_what_it_said():
    proc = _status_child(delay=600.0)
    try:
        proc.wait_ready(WAIT)
        with pytest.raises(ProcessError, match=r"status_child \(pid \d+\) did not report "
                           r"status 'ready' within 1 s \(status .*'starting'"):
            proc.wait_status("ready", 1.0)
    finally:
        proc.stop()


def test_a_namespaced_rig_gets_its_own_clock_and_diagnostics():
    from drill_rig.processes import rig_remaps

    assert rig_remaps("") == rig_remaps(None) == rig_remaps("/") == []
    assert rig_remaps("/rig2") == rig_remaps("rig2") == [
        "-r", "/clock:=/rig2/clock", "-r", "/diagnostics:=/rig2/diagnostics"]
