"""A test-side ROS node for the integration tests: subscribes, publishes, calls services.

Not a test module. Each test module gets its own ROS_DOMAIN_ID (the suite's, from
scripts/test, plus a per-module offset) so that a process left over by one module cannot
disturb another. The probe lives in its own rclpy Context on that domain; every wait is
bounded and spins the probe's executor while it waits.
"""

from __future__ import annotations

import os
import struct
import time
from collections.abc import Callable

from drill_rig import interface

DEFAULT_DOMAIN = 42
PROBE_QUEUE_DEPTH = 50_000   # samples per topic the probe's reader may hold


def domain_id(offset: int) -> int:
    """The suite's ROS_DOMAIN_ID (scripts/test sets one) plus ``offset``, within 0..232.

    The plant/filter/processes/bringup tests use offsets 30-34 (recorder 3, play 4,
    experiment 17, rig demo 18), away from other modules' domains."""
    base = int(os.environ.get("ROS_DOMAIN_ID", DEFAULT_DOMAIN))
    return (base + offset) % 233


def stamp_s(msg) -> float:
    s = msg.header.stamp
    return s.sec + s.nanosec * 1e-9


class Probe:
    """A controller-like node: ``sub(topic, type)`` keeps what arrives, ``pub(topic,
    value)`` sends a Float64, ``call(type, name, request)`` waits for a service, and
    ``spin_until(predicate, timeout)`` spins until the predicate holds (AssertionError
    when the time runs out)."""

    def __init__(self, domain: int, name: str = "test_probe"):
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received: dict[str, list] = {}     # topic -> serialized messages
        self._types: dict[str, object] = {}
        self._decoded: dict[str, list] = {}
        self._pubs: dict[str, object] = {}
        self.repeat: Callable[[], None] | None = None   # called while spinning (~20 Hz)
        self._last_repeat = 0.0

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    def sub(self, topic: str, msg_type, qos=None) -> list:
        """Keep every message of ``topic`` as serialized bytes (cheap in the callback,
        so the probe keeps up); :meth:`msgs` decodes them."""
        box = self.received.setdefault(topic, [])
        self._types[topic] = msg_type
        self._decoded[topic] = []
        if qos is None:
            # the rig's reliable QoS with a deep queue of our own: DDS acknowledges a
            # sample once it is in this queue, so a probe descheduled for a second on a
            # loaded machine must have room for what arrives meanwhile
            qos = interface.sensor_qos()
            qos.depth = PROBE_QUEUE_DEPTH
        self.node.create_subscription(msg_type, topic, box.append, qos, raw=True)
        return box

    def msgs(self, topic: str) -> list:
        """The messages of ``topic`` received so far, decoded."""
        from rclpy.serialization import deserialize_message

        box, done = self.received[topic], self._decoded[topic]
        if len(done) > len(box):          # the box was cleared
            done.clear()
        msg_type = self._types[topic]
        done.extend(deserialize_message(b, msg_type) for b in box[len(done):len(box)])
        return done

    def last(self, topic: str):
        """The last message of ``topic`` decoded, or None."""
        from rclpy.serialization import deserialize_message

        box = self.received.get(topic) or []
        return deserialize_message(box[-1], self._types[topic]) if box else None

    def clear(self) -> None:
        for topic in self.received:
            self.received[topic].clear()
            self._decoded[topic].clear()

    def pub(self, topic: str, value: float) -> None:
        """Publish a Float64 (the first time, after the plant has subscribed: a message
        sent before discovery matched the two ends would be lost)."""
        from std_msgs.msg import Float64

        if topic not in self._pubs:
            self.wait_for_subscriber(topic)
        self._pubs[topic].publish(Float64(data=float(value)))

    def wait_for_subscriber(self, topic: str, timeout: float = 20.0) -> None:
        """Until the plant subscribes to ``topic`` (so a command is not lost)."""
        from std_msgs.msg import Float64

        if topic not in self._pubs:
            self._pubs[topic] = self.node.create_publisher(Float64, topic,
                                                           interface.command_qos())
        pub = self._pubs[topic]
        self.spin_until(lambda: pub.get_subscription_count() > 0, timeout,
                        f"nobody subscribed to {topic}")

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._spin_once()

    def _spin_once(self) -> None:
        self.executor.spin_once(timeout_sec=0.01)
        now = time.monotonic()
        if self.repeat is not None and now - self._last_repeat > 0.05:
            self._last_repeat = now
            self.repeat()

    def spin_until(self, predicate: Callable[[], bool], timeout: float, what: str = "") -> None:
        end = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > end:
                raise AssertionError(f"timed out after {timeout:g} s waiting for "
                                     f"{what or predicate}{self._progress()}")
            self._spin_once()

    def _progress(self) -> str:
        """What a timed-out wait adds to its message (a subclass's counts)."""
        return ""

    def call(self, srv_type, name: str, request, timeout: float = 20.0):
        client = self.node.create_client(srv_type, name)
        try:
            self.spin_until(client.service_is_ready, timeout, f"service {name}")
            future = client.call_async(request)
            self.spin_until(future.done, timeout, f"the answer of {name}")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_parameters(self, node_name: str, values: dict, timeout: float = 20.0):
        """SetParameters on ``node_name``; the list of SetParametersResult."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        return self.call(SetParameters, f"{node_name}/set_parameters", request,
                         timeout).results

    def last_stamp(self, topic: str) -> float:
        """Header stamp (s) of the last message of a stamped topic, -1 before any."""
        box = self.received.get(topic) or []
        if not box:
            return -1.0
        data = box[-1]   # CDR: 4-byte encapsulation, then int32 sec, uint32 nanosec
        sec, nanosec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
        return sec + nanosec * 1e-9

    def wait_sim_time(self, topic: str, t: float, timeout: float) -> None:
        """Until a message of ``topic`` stamped at or after ``t`` (s) has arrived."""
        self.spin_until(lambda: self.last_stamp(topic) >= t, timeout,
                        f"{topic} to reach t = {t:g} s (last {self.last_stamp(topic):g} s)")
