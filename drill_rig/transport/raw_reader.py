"""Serialized messages taken straight from an rcl subscription, in batches, no executor.

An executor calls one Python callback per message; at several kHz per topic (a 1 kHz
plant at 5x real time, recorded on seven topics) that dispatch is a large part of a
node's CPU. A :class:`RawReader` is an rcl subscription of a node that no executor
dispatches (it is not in ``node.subscriptions``, but it is in the ROS graph under the
node's name, with its QoS); the node polls it when it suits it: :meth:`RawReader.take`
returns what is queued as ``(source_ns, received_ns, cdr_bytes)`` (the publisher's
timestamp of the publish call and the DDS reception time, both wall clock, ns),
:meth:`RawReader.take_latest` the newest message only.

    reader = RawReader(node, JointState, "joint_states", qos)
    for source_ns, received_ns, data in reader.take():
        ...
    reader.destroy()

:meth:`RawReader.for_topic` takes the message class and QoS from the topic table
(``drill_sim.io.topics``).

Polling costs about half the CPU per message of an executor callback
(``bench/bench_ros_throughput.py --threads`` prints the CPU per process and thread).
"""

from __future__ import annotations


class RawReader:
    """A serialized-message reader on ``topic`` of ``node``; see the module docstring.

    ``msg_class``: the rclpy message class; ``qos``: an rclpy QoSProfile (a KEEP_LAST
    depth of 1 makes DDS keep only the newest sample, for :meth:`take_latest`).
    """

    def __init__(self, node, msg_class, topic: str, qos) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.type_support import check_is_valid_msg_type

        check_is_valid_msg_type(msg_class)          # loads the type support
        self.msg_class = msg_class
        self.qos = qos
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_class, topic,
                                              qos.get_c_qos_profile(), None)
        self.topic = self.handle.get_topic_name()

    @classmethod
    def for_topic(cls, node, topic: str, depth: int | None = None) -> RawReader:
        """A reader on the rig topic ``topic`` (a name of the topic table, relative names
        in the node's namespace) with the table's message class and QoS; ``depth``
        replaces the table's KEEP_LAST depth (1: :meth:`take_latest` only)."""
        from drill_rig import interface

        qos = interface.qos(topic)
        if depth is not None:
            qos.depth = depth
        return cls(node, interface.topic_class(topic), topic, qos)

    def publisher_count(self) -> int:
        """Publishers matched on the topic."""
        return self.handle.get_publisher_count()

    def take(self, limit: int = 10_000) -> list[tuple[int, int, bytes]]:
        """Up to ``limit`` queued messages as (source_ns, received_ns, cdr_bytes), oldest
        first."""
        return self._take(limit, lambda info: info["source_timestamp"])

    def take_from(self, limit: int = 10_000) -> list[tuple[bytes, int, bytes]]:
        """Up to ``limit`` queued messages as (publisher, received_ns, cdr_bytes), oldest
        first: ``publisher`` is the writer's GID (bytes), which tells one publisher of the
        topic from another (the plant's lock-step registers controllers by it)."""
        return self._take(limit, _publisher)

    def _take(self, limit: int, first) -> list[tuple]:
        """Up to ``limit`` queued messages as (first(info), received_ns, cdr_bytes)."""
        out = []
        take, cls = self.handle.take_message, self.msg_class
        for _ in range(limit):
            got = take(cls, True)
            if got is None:
                break
            info = got[1]
            out.append((first(info), info["received_timestamp"], got[0]))
        return out

    def take_latest(self) -> bytes | None:
        """The newest queued message (older queued ones are dropped), or None."""
        got = self.take()
        return got[-1][2] if got else None

    def destroy(self) -> None:
        """Destroy the subscription (the reader is unusable afterwards)."""
        if self.handle is not None:
            self.handle.destroy_when_not_in_use()
            self.handle = None


def _publisher(info: dict) -> bytes:
    """The writer's GID of a taken message's info."""
    return bytes((info.get("publisher_gid") or {}).get("data", b""))
