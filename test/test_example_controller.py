"""The example controller of the README ("Driving the rig from your controller"): the
README shows docs/examples/speed_controller.py as it is, and that file, run as a user
would run it, answers every sample with its stamp and a PI voltage."""

from __future__ import annotations

import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "docs" / "examples" / "speed_controller.py"
WAIT = 60.0


def test_the_readme_shows_the_example_file_as_it_is():
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## Driving the rig from your controller"):]
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert blocks and blocks[0] == EXAMPLE.read_text()


def _reference(t, theta_u, setpoint=5.0, kp=1.0, ki=0.5, limit=5.0, cutoff=20.0):
    """What the example computes, written out again: differentiate, low-pass, PI."""
    out, omega, integral = [0.0], 0.0, 0.0
    for i in range(1, len(t)):
        dt = t[i] - t[i - 1]
        a = math.exp(-2 * math.pi * cutoff * dt)
        omega = a * omega + (1 - a) * (theta_u[i] - theta_u[i - 1]) / dt
        e = setpoint - omega
        u = kp * e + ki * integral
        if abs(u) < limit:
            integral += e * dt
        out.append(max(-limit, min(limit, u)))
    return out


def test_the_example_controller_answers_every_sample_with_its_stamp():
    pytest.importorskip("rclpy")
    from ros_harness import Probe, domain_id
    from sensor_msgs.msg import JointState

    from drill_rig import interface
    from drill_rig.processes import node_env

    dom = domain_id(7)
    probe = Probe(dom)
    proc = subprocess.Popen([sys.executable, str(EXAMPLE), "--ros-args", "-p",
                             "setpoint:=8.0"], env=node_env(domain_id=dom),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        got = probe.sub(interface.JOINT_COMMANDS, JointState)
        pub = probe.node.create_publisher(JointState, interface.JOINT_STATES,
                                          interface.sensor_qos())
        probe.spin_until(lambda: pub.get_subscription_count() > 0, WAIT,
                         "the example's subscription")
        probe.spin_for(0.5)       # its publisher matched too
        t = np.arange(1, 401) * 1e-3
        count = 2 * np.pi / 4000
        theta_u = np.round(1.5 * t ** 2 / count) * count
        for ti, qu in zip(t, theta_u):
            m = JointState(name=list(interface.JOINTS), position=[float(qu), 0.0])
            ns = round(ti * 1e9)
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns, 10**9)
            pub.publish(m)
        probe.spin_until(lambda: len(got) >= t.size, WAIT, "an answer to every sample")
        answers = probe.msgs(interface.JOINT_COMMANDS)
        assert [round((a.header.stamp.sec + a.header.stamp.nanosec * 1e-9) * 1e3)
                for a in answers] == list(range(1, t.size + 1))
        assert all(list(a.name) == ["upper_disc"] for a in answers)
        want = _reference(t, theta_u, setpoint=8.0)
        assert np.allclose([a.effort[0] for a in answers], want, atol=1e-9)
        assert max(want) == 5.0      # saturated at the limit
    finally:
        probe.close()
        _interrupt(proc)
    assert proc.returncode == 0, proc.stdout.read()


def test_the_example_drives_the_plant_in_lockstep_every_answer_at_the_next_tick():
    """As the README says to run it: the plant in lock-step waits for the example's
    answer to every sample, and applies it from the next tick on."""
    pytest.importorskip("rclpy")
    from ros_harness import Probe, domain_id
    from sensor_msgs.msg import JointState

    from drill_rig import interface
    from drill_rig.processes import ProcessGroup, node_env
    from drill_rig.transport import cdr

    dom = domain_id(9)
    n = 2000
    probe = Probe(dom)
    proc = subprocess.Popen([sys.executable, str(EXAMPLE), "--ros-args", "-p",
                             "setpoint:=5.0", "-p", "use_sim_time:=true"],
                            env=node_env(domain_id=dom), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        states = probe.sub(interface.JOINT_STATES, JointState)
        answers = probe.sub(interface.JOINT_COMMANDS, JointState)
        with ProcessGroup(domain_id=dom) as group:
            group.start("plant", ["--config", "torsional", "--sim-time"], ros_args=[
                "-p", "lockstep:=true",
                "-p", f"wait_for_subscribers:={interface.JOINT_STATES}:2"]).wait_ready(WAIT)
            probe.spin_until(lambda: len(states) > n and len(answers) >= n, WAIT + 30 * n / 1000,
                             f"{n} lock-step samples and answers")
            assert group.stop_all() == {"plant": 0}
        rows = cdr.template(interface.JOINT_STATES).decode_block(states[:n + 1])
        sent = {(a.header.stamp.sec, a.header.stamp.nanosec): a.effort[0]
                for a in probe.msgs(interface.JOINT_COMMANDS)}
    finally:
        probe.close()
        _interrupt(proc)
    stamps = list(zip(rows["sec"].tolist(), rows["nanosec"].tolist()))
    assert all(s in sent for s in stamps[:n])                  # every sample answered
    applied = rows["effort"][1:, 0]                            # the voltage of tick k+1
    limit = 5.0
    want = np.clip([sent[s] for s in stamps[:n]], -limit, limit)
    assert np.array_equal(applied, want)
    assert applied.max() == 5.0                                # it starts saturated


def _interrupt(proc: subprocess.Popen) -> None:
    """Ctrl-C to the example, as a user stops it; killed if it is still there after 10 s."""
    proc.send_signal(2)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(5)
