"""RawReader (drill_rig.transport.raw_reader): an rcl subscription that no executor dispatches; the
node takes what is queued in one call, serialized, in the order it was published."""

import os
import time

import numpy as np
import pytest

#: this module's offset from the suite's ROS_DOMAIN_ID (other DDS test modules use others)
from drill_rig import interface
from drill_rig.transport import cdr

#: this module's offset from the suite's ROS_DOMAIN_ID (other DDS test modules use others)
DOMAIN_OFFSET = 41


@pytest.fixture(scope="module")
def ros():
    rclpy = pytest.importorskip("rclpy")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = rclpy.Context()
    rclpy.init(context=ctx,
               domain_id=(int(os.environ.get("ROS_DOMAIN_ID", "42")) + DOMAIN_OFFSET) % 233)
    node = rclpy.create_node("test_raw_reader", context=ctx)
    yield rclpy, ctx, node
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def _wait(cond, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def test_take_returns_every_queued_message_in_order_and_no_executor_takes_them(ros):
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from drill_rig.transport.raw_reader import RawReader

    rclpy, ctx, node = ros
    qos = interface.sensor_qos()
    pub = node.create_publisher(JointState, "raw_reader_js", qos)
    reader = RawReader(node, JointState, "raw_reader_js", qos)
    try:
        assert reader.topic == "/raw_reader_js"
        _wait(lambda: reader.publisher_count() == 1 and pub.get_subscription_count() == 1)
        assert reader.take() == []
        n = 300
        t = np.arange(n) * 1e-3
        sec, nanosec = cdr.stamps(t)
        sent = cdr.joint_state_template(interface.JOINTS, 2).encode(
            sec=sec, nanosec=nanosec, position=np.column_stack((t, -t)))
        for data in sent:
            pub.publish(data)
        ex = SingleThreadedExecutor(context=ctx)     # spinning the node takes nothing
        ex.add_node(node)
        ex.spin_once(timeout_sec=0.05)
        ex.remove_node(node)
        got = []
        _wait(lambda: got.extend(reader.take(limit=120)) or len(got) >= n)
        assert [data for _, _, data in got] == sent            # bytes as published
        source = [s for s, _, _ in got]
        assert source == sorted(source)
        assert all(s <= r for s, r, _ in got)                  # published, then received
        assert reader.take() == []
    finally:
        reader.destroy()
        node.destroy_publisher(pub)


def test_a_depth_one_reader_keeps_only_the_newest_message(ros):
    from std_msgs.msg import Float64

    from drill_rig.transport.raw_reader import RawReader

    _, _, node = ros
    qos = interface.sensor_qos()
    pub = node.create_publisher(Float64, "raw_reader_u", qos)
    latest_qos = interface.sensor_qos()
    latest_qos.depth = 1
    reader = RawReader(node, Float64, "raw_reader_u", latest_qos)
    try:
        _wait(lambda: reader.publisher_count() == 1)
        assert reader.take_latest() is None
        encode = cdr.float64_template().encode
        for data in encode(data=np.arange(50, dtype=float)):
            pub.publish(data)
        newest = encode(data=np.array([49.0]))[0]
        seen = []
        _wait(lambda: seen.append(reader.take_latest()) or seen[-1] == newest)
        assert all(s is None or s in encode(data=np.arange(50, dtype=float)) for s in seen)
        assert reader.take_latest() is None
    finally:
        reader.destroy()
        node.destroy_publisher(pub)


def test_a_reader_for_a_table_topic_has_its_type_and_qos(ros):
    from drill_rig.transport.raw_reader import RawReader

    _, _, node = ros
    pub = node.create_publisher(interface.topic_class(interface.EXPERIMENT_EVENT),
                                "/rawns/" + interface.EXPERIMENT_EVENT,
                                interface.qos(interface.EXPERIMENT_EVENT))
    pub.publish(pub.msg_type(data="sent before the reader existed"))
    reader = RawReader.for_topic(node, "/rawns/" + interface.EXPERIMENT_EVENT)
    latest = RawReader.for_topic(node, interface.APPLIED_VOLTAGE, depth=1)
    try:
        assert latest.topic == "/applied_voltage"
        _wait(lambda: reader.publisher_count() == 1)
        got = []          # transient local, as the table says: the late reader gets it
        _wait(lambda: got.extend(reader.take()) or got)
        from rclpy.serialization import deserialize_message

        assert deserialize_message(got[0][2], pub.msg_type).data == \
            "sent before the reader existed"
    finally:
        reader.destroy()
        latest.destroy()
        node.destroy_publisher(pub)
