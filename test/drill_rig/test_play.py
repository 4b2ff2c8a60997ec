"""drill-rig play over DDS: the bag's messages arrive as recorded, with a /clock made from
the log time, paced by --rate; Ctrl-C ends it cleanly; bad input is a one-line error."""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from drill_sim.io.bags import RigRecord, write_record

#: this module's offset from the suite's ROS_DOMAIN_ID (test_recorder uses 3)
DOMAIN_OFFSET = 4
N = 400            # samples at 200 Hz: 2 s of log time


@pytest.fixture(scope="module")
def domain_id():
    return (int(os.environ.get("ROS_DOMAIN_ID", "42")) + DOMAIN_OFFSET) % 233


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    t = 10.0 + np.arange(N) / 200.0
    rec = RigRecord(t=t, u=np.where(t < 11.0, 1.5, 2.5), theta_u=t, theta_l=0.5 * t,
                    omega_u=np.ones(N), omega_l=np.full(N, 0.5))
    path = tmp_path_factory.mktemp("play") / "small"
    write_record(path, rec, clock_period=0.5)     # a recorded /clock at 2 Hz: not replayed
    return path


class Listener:
    """Subscribes to joint_states, applied_voltage and /clock in a spinning thread."""

    def __init__(self, domain_id, namespace=""):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        from drill_rig import interface

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.rclpy, self.ctx = rclpy, rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = rclpy.create_node("test_play_listener", context=self.ctx)
        self.js, self.volt, self.clock = [], [], []
        ns = f"/{namespace}" if namespace else ""
        q = interface.sensor_qos()
        self.node.create_subscription(JointState, f"{ns}/joint_states", lambda m: self.js.append(
            (time.monotonic(), m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
             m.position[1])), q)
        self.node.create_subscription(Float64, f"{ns}/applied_voltage",
                                      lambda m: self.volt.append(m.data), q)
        self.node.create_subscription(Clock, "/clock", lambda m: self.clock.append(
            m.clock.sec + m.clock.nanosec * 1e-9), 10)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.stop = False
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while not self.stop:
            self.ex.spin_once(timeout_sec=0.05)

    def close(self):
        self.stop = True
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.ctx)


def play(args, domain_id, **kw):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.Popen([sys.executable, "-m", "drill_rig.cli", "play", *map(str, args)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, **kw)


def test_played_messages_arrive_with_a_clock_from_the_log_time_at_the_rate(bag, domain_id):
    listener = Listener(domain_id, namespace="replay")
    try:
        proc = play([bag, "--rate", "2", "--namespace", "replay", "--wait", "5"], domain_id)
        out, err = proc.communicate(timeout=60)
        time.sleep(0.3)
    finally:
        listener.close()
    assert proc.returncode == 0, err
    assert f"published {2 * N + 2} messages" in out   # joint_states (+filtered), 2 voltages
    wall, stamps, theta_l = (np.array(v) for v in zip(*listener.js, strict=True))
    np.testing.assert_allclose(stamps, 10.0 + np.arange(N) / 200.0, atol=1e-9)
    np.testing.assert_allclose(theta_l, 0.5 * stamps, rtol=1e-12)
    assert listener.volt == [1.5, 2.5]
    # 2 s of log time at --rate 2: about 1 s of wall time
    assert 0.8 < wall[-1] - wall[0] < 2.0
    clock = np.array(listener.clock)
    assert np.all(np.diff(clock) > 0)
    assert clock[0] == pytest.approx(10.0) and clock[-1] <= stamps[-1]
    # our own /clock at 100 Hz of log time, not the bag's 2 Hz one
    assert 150 <= clock.size <= 201


def test_ctrl_c_ends_play_early_and_cleanly(bag, domain_id):
    proc = play([bag, "--rate", "0.2", "--wait", "0"], domain_id)   # 10 s if left alone
    deadline = time.monotonic() + 30
    line = proc.stdout.readline()
    assert line.startswith("play: "), line
    time.sleep(1.0)
    os.killpg(proc.pid, signal.SIGINT)
    try:
        out, err = proc.communicate(timeout=max(1.0, deadline - time.monotonic()))
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, err
    assert "stopped early" in out


def test_bad_input_is_a_one_line_error(bag, tmp_path, domain_id):
    for args, expected in (([tmp_path / "nope"], "does not exist"),
                           ([bag, "--rate", "0"], "--rate 0.0: must be a finite number > 0"),
                           ([bag, "--topics", "/nothing"], "are not in the bag")):
        proc = play(args, domain_id)
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 2, (args, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("drill-rig: error: play: ") and \
            expected in lines[0], lines
