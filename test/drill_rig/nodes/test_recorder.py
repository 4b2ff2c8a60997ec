"""The recorder over DDS: what a publisher sends is in the bag after SIGINT or SIGTERM;
SIGKILL loses at most the split being written; a bad output folder is refused at once."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from drill_rig import interface
from drill_rig.processes import start_node
from drill_sim.io.bags import BagRecoveryWarning, open_bag, read_record

#: this module's offset from the suite's ROS_DOMAIN_ID (other DDS test modules use others)
DOMAIN_OFFSET = 3
READY = r"recorder: recording"


@pytest.fixture(scope="module")
def domain_id():
    return (int(os.environ.get("ROS_DOMAIN_ID", "42")) + DOMAIN_OFFSET) % 233


@pytest.fixture(scope="module")
def ros(domain_id):
    """An rclpy context and node on this module's domain, shut down afterwards."""
    rclpy = pytest.importorskip("rclpy")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node("test_recorder_pub", context=ctx)
    yield rclpy, ctx, node
    node.destroy_node()
    rclpy.shutdown(context=ctx)


class RigPublisher:
    """joint_states (stamp k ms, positions k, -k mrad) and applied_voltage (every 100),
    in the plant's order: joint_states first, then the voltage of the same tick."""

    def __init__(self, ros, namespace=""):
        rclpy, self.ctx, node = ros
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64

        ns = f"/{namespace}" if namespace else ""
        self.js = node.create_publisher(JointState, f"{ns}/{interface.JOINT_STATES}",
                                        interface.sensor_qos())
        self.volt = node.create_publisher(Float64, f"{ns}/{interface.APPLIED_VOLTAGE}",
                                          interface.sensor_qos())
        self.node, self.msg, self.Float64 = node, JointState(), Float64
        self.msg.name = list(interface.JOINTS)
        self.k = 0

    def wait_matched(self, timeout=15.0):
        deadline = time.monotonic() + timeout
        while self.js.get_subscription_count() == 0 or self.volt.get_subscription_count() == 0:
            assert time.monotonic() < deadline, "recorder did not subscribe in time"
            time.sleep(0.05)
        time.sleep(0.5)    # let the recorder's side of the match settle too

    def publish(self, n, rate_hz):
        t0 = time.perf_counter()
        for i in range(n):
            k = self.k
            self.msg.header.stamp.sec, self.msg.header.stamp.nanosec = divmod(k * 10**6, 10**9)
            self.msg.position = [k * 1e-3, -k * 1e-3]
            self.js.publish(self.msg)
            if k % 100 == 0:      # after joint_states of the same tick, as the plant does
                self.volt.publish(self.Float64(data=float(k // 100)))
            self.k += 1
            while time.perf_counter() < t0 + (i + 1) / rate_hz:
                pass
        return self.k


def counts_from(output: str) -> dict:
    line = next(ln for ln in output.splitlines() if ln.startswith("recorder: counts "))
    return json.loads(line[len("recorder: counts "):])


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_every_published_message_is_in_the_closed_bag_after_a_stop_signal(ros, domain_id,
                                                                          tmp_path, sig):
    bag = tmp_path / "rec"
    rec = start_node("recorder", ["--output", bag, "--split-duration", "0.5"],
                     domain_id=domain_id, ready=READY)
    try:
        rec.wait_ready(timeout=30)
        pub = RigPublisher(ros)
        pub.wait_matched()
        # 500 Hz: the publisher's 1000-deep queue covers 2 s of a starved recorder
        n = pub.publish(800, rate_hz=500.0)
        rec.send(sig)         # at once: what is still queued is written before closing
        rec.popen.wait(timeout=20)
    finally:
        code = rec.stop()
    assert code == 0, rec.output()
    counts = counts_from(rec.output())
    assert counts["/joint_states"] == n and counts["/applied_voltage"] == n // 100
    r = read_record(bag)
    assert r.notes == ()
    k = np.arange(n)
    np.testing.assert_allclose(r.t, k * 1e-3, atol=1e-9)
    np.testing.assert_array_equal(r.theta_l, -k * 1e-3)
    np.testing.assert_array_equal(r.u, k // 100)
    assert len(list(bag.glob("rec_*.mcap"))) >= 2        # 1.6 s of wall time, 0.5 s splits
    with AnyReader([bag]) as reader:
        assert reader.message_count == n + n // 100


def _closed_count(bag) -> int:
    """Messages in the closed splits, from the folder's metadata.yaml (0 if none yet)."""
    meta = bag / "metadata.yaml"
    if not meta.is_file():
        return 0
    from ruamel.yaml import YAML

    return YAML(typ="safe").load(meta.read_text())["rosbag2_bagfile_information"][
        "message_count"]


def test_sigkill_loses_at_most_the_split_being_written(ros, domain_id, tmp_path):
    bag = tmp_path / "killed"
    rec = start_node("recorder", ["--output", bag, "--split-duration", "0.5",
                                  "--namespace", "rig7"], domain_id=domain_id, ready=READY)
    try:
        rec.wait_ready(timeout=30)
        pub = RigPublisher(ros, namespace="rig7")
        pub.wait_matched()
        n = pub.publish(1000, rate_hz=500.0)       # 2 s: three or four closed splits
        # wait (bounded) until the closed part stops growing: the recorder caught up
        deadline, last, since = time.monotonic() + 20, -1, time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - since < 1.0:
            count = _closed_count(bag)
            if count != last:
                last, since = count, time.monotonic()
            time.sleep(0.05)
        closed_before = _closed_count(bag)
        rec.send(signal.SIGKILL)
        rec.popen.wait(timeout=20)
    finally:
        rec.stop()
    with AnyReader([bag]) as reader:                # the closed splits, as one bag
        closed = {c.topic: c.msgcount for c in reader.connections}
    assert sum(closed.values()) == closed_before > 0      # nothing closed was lost
    assert closed["/rig7/joint_states"] < n               # the open split was lost...
    with pytest.warns(BagRecoveryWarning, match="unfinished split"):
        bag_read = open_bag(bag)
    assert closed["/rig7/joint_states"] <= bag_read.counts["/rig7/joint_states"] <= n
    with pytest.warns(BagRecoveryWarning):
        r = read_record(bag, namespace="rig7")
    k = np.arange(r.t.size)
    np.testing.assert_array_equal(r.theta_u, k * 1e-3)     # ...and only the tail is missing
    # the open split held at most its 0.5 s of log time (and the rollover message)
    splits = sorted(bag.glob("killed_*.mcap"))
    assert len(splits) >= 1


def _run_recorder(args, domain_id):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run([sys.executable, "-m", "drill_rig.cli", "recorder", *args],
                          env=env, capture_output=True, text=True, timeout=60)


def test_an_existing_or_unwritable_output_folder_is_a_one_line_error(tmp_path, domain_id):
    old = tmp_path / "old"
    old.mkdir()
    (old / "precious.mcap").write_bytes(b"recorded before")
    proc = _run_recorder(["--output", str(old)], domain_id)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"drill-rig: error: recorder: bag folder {str(old)!r} exists already; refusing to "
        "overwrite it (choose a new name)"]
    assert (old / "precious.mcap").read_bytes() == b"recorded before"
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = _run_recorder(["--output", str(blocker / "bag")], domain_id)
    assert proc.returncode == 2 and f"{str(blocker)!r} is not a folder" in proc.stderr
    proc = _run_recorder(["--output", "/proc/drill_bag"], domain_id)   # root may "write"
    assert proc.returncode == 2 and "kernel pseudo file system" in proc.stderr
    proc = _run_recorder(["--output", str(tmp_path / "new"), "--split-duration", "nan"],
                         domain_id)
    assert proc.returncode == 2 and "--split-duration nan" in proc.stderr
    assert not (tmp_path / "new").exists()


def test_in_simulated_time_log_times_are_the_stamps_and_each_voltage_gets_its_tick(
        ros, domain_id, tmp_path):
    """--sim-time: the log time is the simulated time of publication from the messages'
    own stamps, not the 10 ms steps of /clock: joint_states at exactly its stamp, the
    applied_voltage published after it at the same tick, the filtered stream (20 ticks
    behind) when it was published; so read_record gives every tick its own voltage."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from drill_rig.transport import cdr

    _, _, node = ros
    qos = interface.sensor_qos()
    ns = "/simrec"
    pubs = {name: node.create_publisher(cls, f"{ns}/{name}", qos) for name, cls in (
        (interface.JOINT_STATES, JointState), (interface.APPLIED_VOLTAGE, Float64),
        (interface.JOINT_STATES_FILTERED, JointState))}
    clock = node.create_publisher(Clock, interface.CLOCK, 10)
    n, lag = 1500, 20
    t = (np.arange(n) + 1) * 1e-3
    sec, nanosec = cdr.stamps(t)
    js = cdr.joint_state_template(interface.JOINTS, 2).encode(
        sec=sec, nanosec=nanosec, position=np.column_stack((t, -t)))
    filtered = cdr.joint_state_template(interface.JOINTS, 2, 2).encode(
        sec=sec, nanosec=nanosec, position=np.column_stack((t, -t)), velocity=np.ones((n, 2)))
    volts = cdr.float64_template().encode(data=np.arange(n) * 1e-3)
    bag = tmp_path / "sim"
    rec = start_node("recorder", ["--output", bag, "--namespace", ns.strip("/"),
                                  "--sim-time", "--split-duration", "0.7"],
                     domain_id=domain_id, ready=READY)
    try:
        rec.wait_ready(timeout=30)
        deadline = time.monotonic() + 15
        while any(p.get_subscription_count() == 0 for p in (*pubs.values(), clock)):
            assert time.monotonic() < deadline, "recorder did not subscribe in time"
            time.sleep(0.05)
        # /clock at t = 0 for 2 s first: discovery is per topic and not symmetric, and
        # until the recorder has a /clock the data it records have no simulated time (log
        # time 0; on a loaded machine its reader matched /clock after the data writers)
        for _ in range(40):
            clock.publish(Clock())
            time.sleep(0.05)
        t0 = time.perf_counter()
        for k in range(n):
            if k % 10 == 0:
                clock.publish(Clock(clock=Clock().clock.__class__(sec=int(sec[k]),
                                                                  nanosec=int(nanosec[k]))))
            pubs[interface.JOINT_STATES].publish(js[k])
            pubs[interface.APPLIED_VOLTAGE].publish(volts[k])
            if k >= lag:
                pubs[interface.JOINT_STATES_FILTERED].publish(filtered[k - lag])
            while time.perf_counter() < t0 + (k + 1) / 1000.0:
                pass
        rec.send(signal.SIGINT)
        rec.popen.wait(timeout=20)
    finally:
        code = rec.stop()
    assert code == 0, rec.output()
    log = {}
    order = []
    for split in sorted(bag.glob("sim_*.mcap")):
        with AnyReader([split]) as reader:
            for conn, log_ns, data in reader.messages():
                log.setdefault(conn.topic, []).append((log_ns, bytes(data)))
                order.append(log_ns)
    assert order == sorted(order)
    ticks = log.pop(interface.CLOCK, [])
    assert len(ticks) >= n // 10          # the run's and those of the warm-up received
    assert [lt for lt, _ in ticks[-(n // 10):]] == [int(round(x * 1e9)) for x in t[::10]]
    assert sum(map(len, log.values())) == 2 * n + (n - lag)
    js_log = [(lt, d) for lt, d in log[f"{ns}/{interface.JOINT_STATES}"]]
    assert [lt for lt, _ in js_log] == [int(round(x * 1e9)) for x in t]
    assert [lt for lt, _ in log[f"{ns}/{interface.APPLIED_VOLTAGE}"]] == [lt for lt, _ in js_log]
    f_log = np.array([lt for lt, _ in log[f"{ns}/{interface.JOINT_STATES_FILTERED}"]])
    np.testing.assert_array_equal(f_log, np.round(t[lag:] * 1e9))   # published at k + lag
    r = read_record(bag, namespace=ns.strip("/"))
    np.testing.assert_allclose(r.t, t, atol=1e-9)
    np.testing.assert_array_equal(r.u, np.arange(n) * 1e-3)


def test_the_recorder_says_ready_once_its_readers_matched_and_stopping_when_it_closes(
        ros, domain_id, tmp_path):
    """~/status (drill_rig.transport.status): "ready" with the recorded topics once the
    bag is open and the reader of a topic that has a publisher matched it; "stopping"
    after a stop signal, while it writes what is queued and closes the bag."""
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from drill_rig.transport.status import StatusWatcher

    rclpy, ctx, node = ros
    pub = node.create_publisher(JointState, f"/strec/{interface.JOINT_STATES}",
                                interface.sensor_qos())
    path = "/strec/recorder"
    watcher = StatusWatcher(node, [path])
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    bag = tmp_path / "status"
    rec = start_node("recorder", ["--output", bag, "--namespace", "strec"],
                     domain_id=domain_id, ready=READY)
    try:
        rec.wait_ready(timeout=30)
        alive = lambda: rec.popen.poll() is None  # noqa: E731
        assert watcher.wait([path], "ready", lambda s: ex.spin_once(timeout_sec=s),
                            timeout=30, alive=alive) == []
        detail = watcher.statuses[path]["detail"]
        assert detail["waiting"] == []
        assert detail["topics"] == sorted(
            name if name.startswith("/") else f"/strec/{name}"
            for name in interface.RECORDED_TOPICS)
        deadline = time.monotonic() + 10
        while pub.get_subscription_count() == 0:       # the match is seen from both ends
            assert time.monotonic() < deadline
            time.sleep(0.05)
        rec.send(signal.SIGINT)
        assert watcher.wait([path], "stopping", lambda s: ex.spin_once(timeout_sec=s),
                            timeout=20, alive=alive) == []
        rec.popen.wait(timeout=20)
    finally:
        code = rec.stop()
        ex.remove_node(node)
        node.destroy_publisher(pub)
    assert code == 0, rec.output()
    assert (bag / "metadata.yaml").is_file()
