"""The rig's ROS 2 interface: the topic table of ``drill_sim.io.topics`` plus QoS profiles.

All names are relative, so pushing a node into a namespace (``--ros-args -r __ns:=/rig2``)
gives a second rig; ``/clock`` and ``/diagnostics`` are the only absolute names.
"""

from __future__ import annotations

from drill_sim.io.topics import *  # noqa: F403 -- the names, types and joints
from drill_sim.io.topics import SENSOR_QUEUE_DEPTH


def sensor_qos():
    """QoS of the sensor streams: reliable, KEEP_LAST with a deep queue (ros-notes.md)."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SENSOR_QUEUE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE)


def command_qos():
    """QoS of commands (voltage, perturbations): reliable, last 10."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE)


def event_qos():
    """QoS of the experiment events: reliable, last 100 (a late recorder still gets them)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
