"""The rig's ROS 2 interface: the topic table of ``drill_sim.io.topics`` plus rclpy QoS.

The names, message types, QoS (as plain data), fields and layouts are in the table;
here the plain QoS becomes an rclpy ``QoSProfile`` (:func:`qos_profile`, :func:`qos`).
All names are relative, so pushing a node into a namespace (``--ros-args -r __ns:=/rig2``)
gives a second rig; ``/clock`` and ``/diagnostics`` are the only absolute names.
"""

from __future__ import annotations

import importlib
from dataclasses import replace

from drill_sim.io import topics as _topics
from drill_sim.io.topics import *  # noqa: F403 -- the names, joints and the table


def qos_profile(plain: _topics.QoS):
    """The rclpy QoSProfile (KEEP_LAST) of a plain :class:`drill_sim.io.topics.QoS`."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=plain.depth,
                      reliability=ReliabilityPolicy[plain.reliability.upper()],
                      durability=DurabilityPolicy[plain.durability.upper()])


def qos(topic: str):
    """The QoSProfile of ``topic`` from the table (namespaced names by their last part,
    topics not in the table as the sensor streams; see ``drill_sim.io.topics.find``)."""
    return qos_profile(_topics.qos_of(topic))


def queue_qos(topic: str, depth: int):
    """The QoSProfile of ``topic`` for a node that takes or sends it in bursts (the
    recorder, the player): a volatile topic gets a KEEP_LAST queue of at least ``depth``;
    a transient-local one keeps its own depth (what a late joiner is promised)."""
    plain = _topics.qos_of(topic)
    if plain.durability == "volatile":
        plain = replace(plain, depth=max(plain.depth, depth))
    return qos_profile(plain)


def message_class(msgtype: str):
    """'sensor_msgs/msg/JointState' -> the rclpy message class (ValueError naming the
    type if this Python has no such message package)."""
    try:
        pkg, sub, name = msgtype.split("/")
        return getattr(importlib.import_module(f"{pkg}.{sub}"), name)
    except (ValueError, ImportError, AttributeError):
        raise ValueError(f"message type {msgtype!r} is not available in this Python") from None


def topic_class(topic: str):
    """The rclpy message class of the rig topic ``topic`` (namespaced names by their last
    part); ValueError naming it if it is not in the table."""
    row = _topics.find(topic)
    if row is None:
        raise ValueError(f"topic {topic!r} is not in the topic table (drill_sim.io.topics)")
    return message_class(row.msgtype)


def sensor_qos():
    """QoS of the sensor streams: reliable, KEEP_LAST with a deep queue."""
    return qos_profile(_topics.SENSOR_QOS)


def command_qos():
    """QoS of commands (voltage, perturbations): reliable, last 10."""
    return qos_profile(_topics.COMMAND_QOS)


def event_qos():
    """QoS of the experiment events: reliable, transient-local, last 100."""
    return qos_profile(_topics.EVENT_QOS)
