"""drill_rig.interface: the rclpy QoS profiles come from the topic table's plain QoS."""

import pytest

from drill_rig import interface
from drill_sim.io import topics

rclpy = pytest.importorskip("rclpy")

from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy  # noqa: E402


def _plain(profile):
    assert profile.history == HistoryPolicy.KEEP_LAST
    return profile.depth, profile.reliability, profile.durability


REL, BEST = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
VOL, LATCH = DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL


def test_the_named_profiles_are_what_the_nodes_had():
    assert _plain(interface.sensor_qos()) == (1000, REL, VOL)
    assert _plain(interface.command_qos()) == (10, REL, VOL)
    assert _plain(interface.event_qos()) == (100, REL, LATCH)


def test_every_row_of_the_table_has_its_profile():
    for row in topics.TOPICS_TABLE:
        assert _plain(interface.qos(row.name)) == (
            row.qos.depth, REL if row.qos.reliability == "reliable" else BEST,
            VOL if row.qos.durability == "volatile" else LATCH), row.name
    assert _plain(interface.qos_profile(topics.QoS(3, "best_effort"))) == (3, BEST, VOL)
    assert _plain(interface.qos("/rig2/not_a_rig_topic")) == (1000, REL, VOL)


def test_a_queue_is_deepened_on_volatile_topics_only():
    assert _plain(interface.queue_qos("/rig2/joint_states", 10_000)) == (10_000, REL, VOL)
    assert _plain(interface.queue_qos(interface.CLOCK, 10_000)) == (10_000, REL, VOL)
    assert _plain(interface.queue_qos("/rig2/experiment_event", 10_000)) == (100, REL, LATCH)
    assert _plain(interface.queue_qos(interface.MOTOR_VOLTAGE, 5)) == (10, REL, VOL)


def test_the_status_topic_is_latched_from_the_table():
    from drill_rig.transport.status import status_qos

    assert _plain(status_qos()) == (1, REL, LATCH)


def test_message_classes_come_from_the_table():
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    assert interface.topic_class("/rig2/joint_states_filtered") is JointState
    assert interface.topic_class(interface.EXPERIMENT_EVENT) is String
    assert interface.message_class("std_msgs/msg/String") is String
    with pytest.raises(ValueError, match="'no_msgs/msg/X' is not available"):
        interface.message_class("no_msgs/msg/X")
    with pytest.raises(ValueError, match="'/rig2/nope' is not in the topic table"):
        interface.topic_class("/rig2/nope")


def test_a_new_topic_is_one_table_row(monkeypatch, tmp_path):
    """The recipe "add a topic": a row (here a motor current with the Float64 codec) and
    its QoS, message class, CDR template and bag type follow, with nothing else edited."""
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64

    from drill_rig.transport import cdr
    from drill_sim.io.bags import BagWriter, open_bag

    row = topics.Topic("motor_current_test", "std_msgs/msg/Float64", topics.SENSOR_QOS,
                       "plant", "the motor current",
                       (topics.Field("data", "A", "motor current"),), topics.Layout("float64"))
    monkeypatch.setitem(topics.TOPICS, row.name, row)
    assert _plain(interface.qos("/rig2/" + row.name)) == (1000, REL, VOL)
    assert interface.topic_class(row.name) is Float64
    data = cdr.template(row.name).encode(data=[1.25, -2.5])
    assert [deserialize_message(d, Float64).data for d in data] == [1.25, -2.5]
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("/rig2/" + row.name)
        bag.write("/rig2/" + row.name, 0, data[0])
    assert open_bag(tmp_path / "bag").topics == {"/rig2/" + row.name: "std_msgs/msg/Float64"}
