"""Readiness of a node as a message, not as a log line.

Every drill_rig node owns a latched status topic ``~/status`` (``<namespace>/<node>/status``,
std_msgs/String holding one JSON object ``{"node", "pid", "state", "detail"}``, reliable,
transient-local, depth 1), so whoever starts it (``drill-rig up``, the experiment, the
tests) learns its state by subscribing, however late: DDS hands a late subscriber the
last status of each publisher. States, in order of a normal life:

* ``starting``: publishers, subscriptions and services exist;
* ``ready``: the node does its job (what that needs is the node's own rule: the plant
  once its start gate opened, the filter and recorder once their inputs and outputs
  are matched); ``detail`` may say more (matched counts, model, mode);
* ``stopping``: on a clean shutdown.

:class:`StatusPublisher` is the node side; :class:`StatusWatcher` follows given nodes from
a node of one's own, :class:`StatusMonitor` every node of a domain from a background
thread (what ``drill_rig.processes`` uses to know when a child it started is up: the
``pid`` field ties a status to a process, whatever its name or namespace).
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections.abc import Callable, Iterable

from drill_sim.io.topics import STATUS, STATUS_STATES


def status_qos():
    """Latched: reliable, transient-local, the last message only (the topic table's row)."""
    from drill_rig.interface import qos

    return qos(STATUS)


def status_topic(node_path: str) -> str:
    """The status topic of the node at ``node_path`` (``/ns/name`` or ``name``)."""
    return "/" + "/".join(p for p in (node_path.strip("/"), STATUS.removeprefix("~/")) if p)


class StatusPublisher:
    """Publishes the node's state on ``~/status``; only a change is sent."""

    def __init__(self, node, state: str = "starting", **detail) -> None:
        from std_msgs.msg import String

        self._node = node
        self._msg = String
        self._pub = node.create_publisher(String, STATUS, status_qos())
        self._last: tuple[str, str] | None = None
        self.set(state, **detail)

    def set(self, state: str, **detail) -> None:
        if state not in STATUS_STATES:
            raise ValueError(f"status state {state!r} is not one of {STATUS_STATES}")
        text = json.dumps({"node": self._node.get_fully_qualified_name(), "pid": os.getpid(),
                           "state": state, "detail": detail}, sort_keys=True)
        if self._last == (state, text):
            return
        self._last = (state, text)
        self._pub.publish(self._msg(data=text))

    @property
    def state(self) -> str | None:
        return None if self._last is None else self._last[0]


class StatusWatcher:
    """The last status of each watched node (by fully qualified name, ``/ns/name``)."""

    def __init__(self, node, node_paths: Iterable[str]) -> None:
        from std_msgs.msg import String

        self.statuses: dict[str, dict] = {}
        self._subs = []
        for path in node_paths:
            key = "/" + path.strip("/")
            self._subs.append(node.create_subscription(
                String, status_topic(key), self._callback(key), status_qos()))

    def _callback(self, key: str) -> Callable:
        def on_status(msg) -> None:
            try:
                self.statuses[key] = json.loads(msg.data)
            except ValueError:
                self.statuses[key] = {"node": key, "state": "invalid", "detail": {}}
        return on_status

    def state(self, node_path: str) -> str | None:
        status = self.statuses.get("/" + node_path.strip("/"))
        return None if status is None else status.get("state")

    def wait(self, node_paths: Iterable[str], state: str, spin_once: Callable[[float], None],
             timeout: float, alive: Callable[[], bool] = lambda: True) -> list[str]:
        """Spin (``spin_once(seconds)``) until every node in ``node_paths`` reports
        ``state``, ``timeout`` wall seconds pass or ``alive()`` turns false; the nodes
        still not there (empty when all are)."""
        paths = ["/" + p.strip("/") for p in node_paths]
        deadline = time.monotonic() + timeout
        while True:
            missing = [p for p in paths if self.state(p) != state]
            if not missing or time.monotonic() >= deadline or not alive():
                return missing
            spin_once(0.05)


class StatusMonitor:
    """The last status of every drill_rig node on a ROS domain, kept up to date by a
    background thread with an rclpy context of its own (the caller's rclpy use, if any,
    is left alone). New ``*/status`` topics are found by polling the ROS graph."""

    GRAPH_POLL_S = 0.2

    def __init__(self, domain_id: int | None = None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        # the monitor stays on this host, as every node the suite starts does
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self._context = Context()
        rclpy.init(context=self._context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self._node = rclpy.create_node(f"drill_rig_monitor_{os.getpid()}",
                                       context=self._context, enable_rosout=False,
                                       start_parameter_services=False)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._lock = threading.Lock()
        self._by_pid: dict[int, dict] = {}
        self._topics: set[str] = set()
        self._subs = []
        self._running = True
        self._thread = threading.Thread(target=self._spin, name="drill-rig-status",
                                        daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        next_poll = 0.0
        while self._running:
            now = time.monotonic()
            if now >= next_poll:
                self._discover()
                next_poll = now + self.GRAPH_POLL_S
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # noqa: BLE001 - the context is being shut down
                if not self._running:
                    return
                raise

    def _discover(self) -> None:
        from std_msgs.msg import String

        suffix = "/" + STATUS.removeprefix("~/")
        for name, types in self._node.get_topic_names_and_types():
            if (name.endswith(suffix) and name not in self._topics
                    and "std_msgs/msg/String" in types):
                self._topics.add(name)
                self._subs.append(self._node.create_subscription(
                    String, name, self._on_status, status_qos()))

    def _on_status(self, msg) -> None:
        try:
            status = json.loads(msg.data)
            pid = int(status["pid"])
        except (ValueError, KeyError, TypeError):
            return
        with self._lock:
            self._by_pid[pid] = status

    def status_of(self, pid: int) -> dict | None:
        """The last status published by the process ``pid`` (None if none arrived)."""
        with self._lock:
            return self._by_pid.get(pid)

    def close(self) -> None:
        if not self._running:
            return
        self._running = False
        self._thread.join(timeout=2.0)
        try:
            self._executor.shutdown(timeout_sec=1.0)
            self._node.destroy_node()
        finally:
            if self._context.ok():
                self._context.shutdown()


__all__ = ["StatusMonitor", "StatusPublisher", "StatusWatcher", "status_qos", "status_topic"]
