"""The filter node: velocities from the encoder angles, LVDT low-pass, radial displacement.

    drill-rig filter [--rate HZ] [--ros-args -p velocity_cutoff:=200.0 -p use_sim_time:=true]

``joint_states`` (encoder angles) -> ``joint_states_filtered`` (position = the angles,
velocity = the filtered speeds); ``lateral_displacement`` (LVDT x0, y0) ->
``lateral_filtered`` (Vector3Stamped: x0, y0, and r in z). The filtering, the sample
grid, gaps and restarts are :class:`drill_sim.rig.filter.RigFilter`; this node moves
bytes to and from it.

Every ``flush_period`` wall-clock seconds the node takes what its input readers have
queued (:class:`drill_rig.transport.raw_reader.RawReader`, no executor callback per
message), decodes a poll's messages of the plant's layout at once
(:mod:`drill_rig.transport.cdr`), filters and publishes the outputs serialized from CDR
templates: rclpy's per-message dispatch and (de)serialisation were most of the node's
time at several kHz of simulated time. The latency added is about ``flush_period``.

Status (``~/status``, :mod:`drill_rig.transport.status`): "starting", then "ready" with
``{"matched": {topic: subscribers}}`` once both outputs have a subscriber (a bring-up
that records waits for it, or the bag would lack the first samples).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from drill_rig import interface
from drill_rig.cli import CommandParser
from drill_rig.params import (
    NodeParam,
    check_node_value,
    command_line_values,
    declare_own_parameters,
    parse_node_args,
)
from drill_rig.runner import error_exit, run_node
from drill_rig.transport import cdr
from drill_rig.transport.acks import wait_for_acks
from drill_rig.transport.raw_reader import RawReader
from drill_rig.transport.status import StatusPublisher
from drill_sim.measure.sensors import VELOCITY_CUTOFF_RAD_S
from drill_sim.model.parameters import PARAMETER_NAMES, ParameterError
from drill_sim.rig.filter import LVDT_CUTOFF_HZ, FilterSettings, RigFilter

#: the inputs' queue: DDS acknowledges a sample once it is queued, not when it is
#: filtered, so a filter descheduled on a busy machine needs room (10 s of 1 kHz)
INPUT_QUEUE_DEPTH = 10_000
CLOSE_ACK_TIMEOUT_S = 2.0  # on shutdown, longest wait for the subscribers' acknowledgements
MATCH_CHECK_S = 0.1        # wall s between checks of the outputs' matched subscribers

FILTER_PARAMETERS = (
    NodeParam("rate", 0.0, "sample rate of the inputs, Hz (0 = from the stamps)",
              minimum=0.0),
    NodeParam("velocity_cutoff", VELOCITY_CUTOFF_RAD_S, "cut-off of the causal low-pass "
              "on the differentiated encoder angles, rad/s", minimum=0.0,
              exclusive_minimum=True),
    NodeParam("lvdt_cutoff", LVDT_CUTOFF_HZ, "cut-off of the causal low-pass on the LVDT "
              "readings, Hz", minimum=0.0, exclusive_minimum=True),
    NodeParam("flush_period", 0.005, "wall-clock seconds between filter runs over the "
              "buffered samples (the latency added)", minimum=0.0, exclusive_minimum=True,
              maximum=1.0),
    NodeParam("max_batch", 200, "filter as soon as this many samples are buffered",
              minimum=1),
)
_ROWS = {row.name: row for row in FILTER_PARAMETERS}
_CORE_KEYS = ("rate", "velocity_cutoff", "lvdt_cutoff")   # the RigFilter's settings


def _core_settings(settings: dict, source: str = "filter parameters") -> FilterSettings:
    return FilterSettings(**{k: settings[k] for k in _CORE_KEYS}).check(source)


def _stamps(rows) -> np.ndarray:
    return np.column_stack((rows["sec"], rows["nanosec"])).astype(np.int64)


class FilterNode(Node):
    """The filter node over :class:`drill_sim.rig.filter.RigFilter`."""

    def __init__(self, overrides: dict | None = None, node_name: str = "filter"):
        # undeclared names reach _on_set_parameters, which refuses them by name
        super().__init__(node_name, allow_undeclared_parameters=True)
        self.log = self.get_logger()
        self.settings = self._declare_parameters(overrides or {})
        self.core = RigFilter(_core_settings(self.settings),
                              warn=lambda text: self.log.warning(text))
        # outputs deep too: a flush sends bursts
        self.pub_joint = self.create_publisher(
            JointState, interface.JOINT_STATES_FILTERED,
            interface.queue_qos(interface.JOINT_STATES_FILTERED, INPUT_QUEUE_DEPTH))
        self.pub_lateral = self.create_publisher(
            interface.topic_class(interface.LATERAL_FILTERED), interface.LATERAL_FILTERED,
            interface.queue_qos(interface.LATERAL_FILTERED, INPUT_QUEUE_DEPTH))
        # serialized bytes straight to the rcl publishers (no rclpy Publisher.publish)
        self._publish_joint = self.pub_joint.handle.publish_raw
        self._publish_lateral = self.pub_lateral.handle.publish_raw
        # the layouts the plant sends, and ours
        self._in_joint = cdr.template(interface.JOINT_STATES)
        self._in_lateral = cdr.template(interface.LATERAL_DISPLACEMENT)
        self._out_joint = cdr.template(interface.JOINT_STATES_FILTERED)
        self._out_lateral = cdr.template(interface.LATERAL_FILTERED)
        # polled, not dispatched: (reader, one message, a poll's messages at once)
        self._inputs = ((RawReader.for_topic(self, interface.JOINT_STATES, INPUT_QUEUE_DEPTH),
                         self._on_joint_raw, self._joint_block),
                        (RawReader.for_topic(self, interface.LATERAL_DISPLACEMENT,
                                             INPUT_QUEUE_DEPTH),
                         self._on_lateral_raw, self._lateral_block))
        self._warned: set[str] = set()
        self.n_in = 0
        self.n_out = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._timer = self._steady_timer(self.settings["flush_period"], self.poll)
        self.status = StatusPublisher(self)
        self._matched: dict | None = None
        self._steady_timer(MATCH_CHECK_S, self._report_matches)
        self.log.info(f"filter: {self.settings['velocity_cutoff']:g} rad/s on the encoder "
                      f"speeds, {self.settings['lvdt_cutoff']:g} Hz on the LVDTs")

    # ------------------------------------------------------------------ setup
    def _declare_parameters(self, overrides: dict) -> dict:
        # a parameter file shared with the plant may name rig parameters: not ours, not bad
        return declare_own_parameters(self, FILTER_PARAMETERS, overrides, tuple(_ROWS),
                                      "filter parameters", ignore=PARAMETER_NAMES)

    def _steady_timer(self, period: float, callback):
        """A wall-clock timer (the flushes run in wall time, also in simulated time)."""
        return self.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.log.warning(text + " (warned once)")

    def _report_matches(self) -> None:
        """The outputs' subscriber counts, logged at every change (for people) and on
        ~/status: ready once both outputs are matched."""
        matched = {interface.JOINT_STATES_FILTERED: self.pub_joint.get_subscription_count(),
                   interface.LATERAL_FILTERED: self.pub_lateral.get_subscription_count()}
        if matched == self._matched:
            return
        self._matched = matched
        counts = list(matched.values())
        self.log.info(f"filter: outputs matched by {counts[0]} and {counts[1]} subscriber(s)")
        ready = self.status.state == "ready" or all(counts)
        self.status.set("ready" if ready else "starting", matched=matched)

    # ------------------------------------------------------------------ inputs
    def _on_joint_raw(self, data: bytes) -> None:
        """One serialized joint_states message."""
        self.n_in += 1
        fixed = self._in_joint.decode_fixed(data)
        if fixed is not None:                  # the plant's layout: names JOINTS
            self._add(self.core.add_joints, [fixed[:2]], [fixed[2:4]])   # positions
            return
        try:
            head, names, position, _, _ = cdr.decode_joint_state(data)
        except (cdr.CdrError, UnicodeDecodeError) as exc:
            self._warn_once("cdr", f"joint_states message not readable ({exc}) skipped")
            return
        try:
            names = list(names)
            values = [position[names.index(j)] for j in interface.JOINTS]
        except (ValueError, IndexError):
            self._warn_once("names", f"joint_states without positions of "
                            f"{list(interface.JOINTS)} (names {names}, "
                            f"{len(position)} positions) skipped")
            return
        self._add(self.core.add_joints, [(head.sec, head.nanosec)], [values])

    def _on_lateral_raw(self, data: bytes) -> None:
        """One serialized lateral_displacement message."""
        fixed = self._in_lateral.decode_fixed(data)
        if fixed is not None:
            self._add(self.core.add_lateral, [fixed[:2]], [fixed[2:4]])
            return
        try:
            head, xyz = cdr.decode_vector3_stamped(data)
        except (cdr.CdrError, UnicodeDecodeError) as exc:
            self._warn_once("cdr_lat", f"lateral_displacement message not readable ({exc}) "
                            "skipped")
            return
        self._add(self.core.add_lateral, [(head.sec, head.nanosec)], [xyz[:2]])

    def _add(self, add, stamps, values) -> None:
        add(stamps, values)
        if self.core.buffered >= self.settings["max_batch"]:
            self.flush()

    def _joint_block(self, datas: list[bytes]) -> bool:
        """A poll's joint_states messages of the plant's layout at once (False: nothing
        taken; then they go one by one)."""
        rows = self._in_joint.decode_block(datas)
        if rows is None or not self.core.add_joint_block(_stamps(rows), rows["position"]):
            return False
        self.n_in += len(datas)
        return True

    def _lateral_block(self, datas: list[bytes]) -> bool:
        """A poll's lateral_displacement messages at once: the LVDT readings x0, y0."""
        rows = self._in_lateral.decode_block(datas)
        return rows is not None and self.core.add_lateral_block(_stamps(rows),
                                                                rows["vector"][:, :2])

    def poll(self) -> int:
        """Take the queued input messages, filter and publish them; the number taken."""
        n = 0
        for reader, on_message, on_block in self._inputs:
            datas = [data for *_, data in reader.take()]
            n += len(datas)
            if datas and not on_block(datas):
                for data in datas:
                    on_message(data)
        self.flush()
        return n

    # ------------------------------------------------------------------ outputs
    def flush(self) -> None:
        """Filter what is buffered and publish it."""
        if len(self.core.joint):
            joints = self.core.take_joints()
            for data in self._out_joint.encode(sec=joints.stamps[:, 0],
                                               nanosec=joints.stamps[:, 1],
                                               position=joints.position,
                                               velocity=joints.velocity):
                self._publish_joint(data)
            self.n_out += len(joints.stamps)
        if len(self.core.lateral):
            lateral = self.core.take_lateral()
            for data in self._out_lateral.encode(sec=lateral.stamps[:, 0],
                                                 nanosec=lateral.stamps[:, 1],
                                                 vector=lateral.position):
                self._publish_lateral(data)

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, parameters):
        new = dict(self.settings)
        try:
            for p in parameters:
                if p.name == "use_sim_time":
                    continue
                if p.name not in _ROWS:
                    raise ParameterError(f"set_parameters: unknown parameter {p.name!r} "
                                         f"(known: {', '.join(_ROWS)})")
                new[p.name] = check_node_value(_ROWS[p.name], p.value, "set_parameters")
            _core_settings(new, "filter parameters")
        except ParameterError as exc:
            self.log.warning(f"rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        self.flush()                           # what came in under the old settings
        self.core.configure(**{k: new[k] for k in _CORE_KEYS})
        if new["flush_period"] != self.settings["flush_period"]:
            self.destroy_timer(self._timer)
            self._timer = self._steady_timer(new["flush_period"], self.poll)
        self.settings = new
        return SetParametersResult(successful=True)

    def close(self) -> None:
        """Filter and publish what is still queued or buffered, and wait (at most
        CLOSE_ACK_TIMEOUT_S) until the subscribers have it: a sample still in flight when
        the node is destroyed never reaches a recorder."""
        try:
            self.status.set("stopping")
            self.poll()
            wait_for_acks((self.pub_joint, self.pub_lateral), CLOSE_ACK_TIMEOUT_S)
        except Exception:  # noqa: BLE001 - shutting down
            pass


def parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="drill-rig filter", description="Velocities from the encoder angles "
                "(differentiation + causal low-pass), LVDT low-pass and r.",
                epilog="ROS options follow --ros-args: -p velocity_cutoff:=200.0, "
                "-p lvdt_cutoff:=5.0, -p rate:=1000.0, -p use_sim_time:=true, "
                "-r __ns:=/rig2.")
    p.add_argument("--rate", type=float, help="input sample rate, Hz (default: from the "
                   "stamps)")
    p.add_argument("--velocity-cutoff", type=float, help="rad/s (default 200)")
    p.add_argument("--lvdt-cutoff", type=float, help="Hz (default 5)")
    return p


def main(argv=None) -> int:
    args, ros_args = parse_node_args(parser(), argv)
    try:
        overrides = command_line_values(args, _ROWS, _CORE_KEYS)
    except ParameterError as exc:
        return error_exit(exc)
    return run_node(lambda: FilterNode(overrides), "drill_rig_filter", ros_args,
                    executor="events")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
