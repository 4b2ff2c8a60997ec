"""The filter node: velocities from the encoder angles, LVDT low-pass, radial displacement.

    drill-rig filter [--rate HZ] [--ros-args -p velocity_cutoff:=200.0 -p use_sim_time:=true]

As on the rig (section 3.1): the encoder angles of ``joint_states`` are differentiated
numerically and low-passed causally at ``velocity_cutoff`` (200 rad/s) ->
``joint_states_filtered`` (position = the encoder angles, velocity = the filtered speeds);
the LVDT readings x0, y0 of ``lateral_displacement`` are low-passed at ``lvdt_cutoff``
(5 Hz) -> ``lateral_filtered`` (names x0, y0, r; r = hypot(x0, y0)). The filters are
:class:`drill_sim.measure.signals.Differentiator` and :class:`drill_sim.measure.signals.LowPass`
(2nd-order Butterworth). Outputs carry the stamps of their inputs, so the node works the
same in real time, in simulated time and on a played-back bag.

Samples are taken and filtered in chunks: every ``flush_period`` wall-clock seconds the
node takes what its input readers have queued (:class:`drill_rig.transport.raw_reader.RawReader`,
no executor callback per message), filtering every ``max_batch`` samples: that is what
lets a Python node keep up with several kHz of simulated time; the latency it adds is
about ``flush_period``. The inputs arrive serialized and are read with
:mod:`drill_rig.transport.cdr` (a fixed-layout fast path for what the plant sends), and the outputs
of a chunk are serialized at once from CDR templates: rclpy's per-message
(de)serialisation was most of the node's time.

The sample rate comes from the stamps (or the ``rate`` parameter): a duplicate or
out-of-order stamp is skipped, a gap of whole samples restarts the filters, stamps that
jump backwards by more than a second (a new run, a bag played again) or leave the sample
grid start a new stream; each kind is warned about once.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from drill_rig import interface
from drill_rig.cli import CommandParser
from drill_rig.params import (
    NodeParam,
    check_node_value,
    command_line_values,
    declare_node_parameters,
    read_node_parameters,
    split_ros_args,
    unknown_overrides,
)
from drill_rig.runner import run_node
from drill_rig.transport import cdr
from drill_rig.transport.raw_reader import RawReader
from drill_sim.measure.sensors import VELOCITY_CUTOFF_RAD_S
from drill_sim.measure.signals import Differentiator, LowPass
from drill_sim.model.parameters import PARAMETER_NAMES, ParameterError

LVDT_CUTOFF_HZ = 5.0       # section 3.1
RESTART_BACKWARDS_S = 1.0  # stamps this far back start a new stream
#: the inputs' queue: DDS acknowledges a sample once it is queued, not when it is
#: filtered, so a filter descheduled on a busy machine needs room (10 s of 1 kHz)
INPUT_QUEUE_DEPTH = 10_000
GRID_TOLERANCE = 0.25      # of a sample interval: further off the grid is a new stream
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


def _seconds(stamp: tuple[int, int]) -> float:
    return stamp[0] + stamp[1] * 1e-9


class Sampling:
    """Places the stamps of one stream on a uniform sample grid.

    ``place(t)`` returns ("ok", index), ("gap", index) (samples were lost: restart the
    filters), ("new", 0) (a new stream starts at this sample), ("skip", None) (duplicate
    or out of order) or ("pending", None) (first sample, the rate is not known yet).
    """

    def __init__(self, rate_hz: float = 0.0):
        self.fixed_rate = float(rate_hz) or None
        self.fs: float | None = self.fixed_rate
        self.t0: float | None = None     # stamp of grid index 0
        self.index: int | None = None

    def restart(self) -> None:
        self.fs, self.t0, self.index = self.fixed_rate, None, None

    def place(self, t: float) -> tuple[str, int | None]:
        if self.t0 is None:
            return self._start(t)
        if self.fs is None:                    # second sample: the rate
            if t <= self.t0:
                return self._start(t) if self.t0 - t > RESTART_BACKWARDS_S else ("skip", None)
            self.fs = round(1.0 / (t - self.t0), 3)
            self.index = 1
            return "first", 1
        k = (t - self.t0) * self.fs
        n = int(round(k))
        if n <= self.index:                    # not after the last sample
            if (self.index - k) / self.fs > RESTART_BACKWARDS_S:
                return self._start(t)
            return "skip", None
        if abs(k - n) > GRID_TOLERANCE:
            return self._start(t)
        gap = n - self.index > 1
        self.index = n
        return ("gap" if gap else "ok"), n

    def place_block(self, t: np.ndarray) -> np.ndarray | None:
        """Grid indices of the stamps ``t`` (s) if every one is the next sample of the
        grid (what :meth:`place` would call "ok" one by one), else None and nothing
        changed (then place them one by one)."""
        if self.fs is None or self.t0 is None or self.index is None or not t.size:
            return None
        k = (t - self.t0) * self.fs
        n = np.rint(k)
        expected = np.arange(self.index + 1, self.index + 1 + t.size)
        if not (np.array_equal(n, expected) and np.all(np.abs(k - n) <= GRID_TOLERANCE)):
            return None
        self.index = int(expected[-1])
        return expected

    def _start(self, t: float) -> tuple[str, int | None]:
        """A new stream starts at ``t``."""
        self.restart()
        self.t0, self.index = t, 0
        return ("new", 0) if self.fs else ("pending", None)


class _Stream:
    """Buffered samples of one input topic and the filters that run over them."""

    def __init__(self, name: str, width: int, rate_hz: float):
        self.name = name
        self.width = width
        self.sampling = Sampling(rate_hz)
        self.stamps: list = []        # header stamps (sec, nanosec) to publish with
        self.index: list[int] = []
        self.values: list[tuple] = []
        self.breaks: list[int] = []   # positions in the buffer where filters restart
        self.pending = None           # (stamp, values) of a first sample, rate unknown
        self.warned: set[str] = set()

    def add(self, stamp, values, warn) -> None:
        action, idx = self.sampling.place(_seconds(stamp))
        if action == "pending":
            self.pending = (stamp, values)
            return
        if action == "skip":
            if "skip" not in self.warned:
                warn(f"{self.name}: duplicate or out-of-order stamp {_seconds(stamp):.9f} s "
                     "skipped (warned once)")
                self.warned.add("skip")
            return
        if action in ("new", "gap"):
            self.breaks.append(len(self.stamps))
            if action == "gap" and "gap" not in self.warned:
                warn(f"{self.name}: samples missing before {_seconds(stamp):.6f} s; filters "
                     "restarted (warned once)")
                self.warned.add("gap")
            if action == "new" and self.stamps + self.index and "new" not in self.warned:
                warn(f"{self.name}: stamps jumped to {_seconds(stamp):.6f} s; a new stream "
                     "starts there (warned once)")
                self.warned.add("new")
        if action == "first":
            self.breaks.append(len(self.stamps))
            if self.pending is not None:
                self.stamps.append(self.pending[0])
                self.index.append(0)
                self.values.append(self.pending[1])
                self.pending = None
        self.stamps.append(stamp)
        self.index.append(idx)
        self.values.append(values)

    def add_block(self, stamps: np.ndarray, values: np.ndarray) -> bool:
        """Add samples (stamps (N, 2) sec/nanosec, values (N, width)) that continue the
        grid without a gap, in one go; False (nothing added) if they do not."""
        idx = self.sampling.place_block(stamps[:, 0] + stamps[:, 1] * 1e-9)
        if idx is None:
            return False
        self.stamps.extend(stamps.tolist())
        self.index.extend(idx.tolist())
        self.values.extend(values.tolist())
        return True

    def __len__(self) -> int:
        return len(self.stamps)

    def take(self):
        """(stamps (N, 2) sec/nanosec, index array, values (N, width), restart positions);
        the buffer is emptied."""
        out = (np.asarray(self.stamps, dtype=np.int64).reshape(-1, 2),
               np.asarray(self.index, dtype=float),
               np.asarray(self.values, dtype=float).reshape(-1, self.width), self.breaks)
        self.stamps, self.index, self.values, self.breaks = [], [], [], []
        return out


class FilterNode:
    """The filter: a ROS node (``self.node``) over drill_sim's streaming filters."""

    def __init__(self, overrides: dict | None = None, node_name: str = "filter"):
        from rclpy.clock import Clock, ClockType
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        # undeclared names reach _on_set_parameters, which refuses them by name
        self.node = node = Node(node_name, allow_undeclared_parameters=True)
        self.log = node.get_logger()
        defaults = dict(overrides or {})
        rows = [NodeParam(r.name, defaults.get(r.name, r.default), r.description, r.minimum,
                          r.exclusive_minimum, r.maximum, r.read_only)
                for r in FILTER_PARAMETERS]
        declare_node_parameters(node, rows)
        unknown = [n for n in unknown_overrides(node, tuple(_ROWS)) if n not in PARAMETER_NAMES]
        if unknown:
            raise ParameterError(f"unknown parameter {unknown[0]!r} (known: "
                                 f"{', '.join(_ROWS)})")
        self.settings = read_node_parameters(node, rows, source="filter parameters")
        self._check_cutoffs(self.settings)
        self._JointState = JointState
        self._reset_streams()

        from geometry_msgs.msg import Vector3Stamped

        qos = interface.sensor_qos()          # output: deep too, bursts of a flush
        qos.depth = INPUT_QUEUE_DEPTH
        qos_in = interface.sensor_qos()
        qos_in.depth = INPUT_QUEUE_DEPTH

        self.pub_joint = node.create_publisher(JointState, interface.JOINT_STATES_FILTERED, qos)
        self.pub_lateral = node.create_publisher(JointState, interface.LATERAL_FILTERED, qos)
        # serialized bytes straight to the rcl publishers (no rclpy Publisher.publish)
        self._publish_joint = self.pub_joint.handle.publish_raw
        self._publish_lateral = self.pub_lateral.handle.publish_raw
        # serialized in and out (drill_rig.transport.cdr): the layouts the plant sends, and ours
        self._in_joint = cdr.joint_state_template(interface.JOINTS, 2)
        self._in_lateral = cdr.vector3_stamped_template()
        self._out_joint = cdr.joint_state_template(interface.JOINTS, 2, 2)
        self._out_lateral = cdr.joint_state_template(interface.LATERAL_FILTERED_NAMES, 3)
        # the inputs are polled every flush_period (drill_rig.transport.raw_reader), not dispatched
        # one executor callback per message: at several kHz that dispatch was a third of
        # the node's CPU
        # one poll's messages of the plant's layout go through numpy at once
        # (_joint_block, _lateral_block); others, gaps and new streams one by one
        self._inputs = ((RawReader(node, JointState, interface.JOINT_STATES, qos_in),
                         self._on_joint_raw, self._joint_block),
                        (RawReader(node, Vector3Stamped, interface.LATERAL_DISPLACEMENT,
                                   qos_in), self._on_lateral_raw, self._lateral_block))
        node.add_on_set_parameters_callback(self._on_set_parameters)
        self._timer = node.create_timer(self.settings["flush_period"], self.poll,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._warned: set[str] = set()
        self.n_in = 0
        self.n_out = 0
        # "filter: outputs matched by A and B subscriber(s)" at every change: a process
        # that starts the plant after us waits for the recorder's match on this line
        # (drill_rig.nodes.experiment.start_plants), or the bag would lack the first samples
        self._matched = (0, 0)
        node.create_timer(MATCH_CHECK_S, self._report_matches,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.log.info(f"filter: {self.settings['velocity_cutoff']:g} rad/s on the encoder "
                      f"speeds, {self.settings['lvdt_cutoff']:g} Hz on the LVDTs")

    # ------------------------------------------------------------------ setup
    @staticmethod
    def _check_cutoffs(settings: dict) -> None:
        rate = settings["rate"]
        if rate:
            for key, hz in (("velocity_cutoff", settings["velocity_cutoff"] / (2 * math.pi)),
                            ("lvdt_cutoff", settings["lvdt_cutoff"])):
                if hz >= rate / 2:
                    raise ParameterError(f"filter parameters: parameter {key!r} = "
                                         f"{settings[key]!r} must be below the Nyquist "
                                         f"frequency {rate / 2:g} Hz of rate = {rate!r}")

    def _reset_streams(self) -> None:
        rate = self.settings["rate"]
        self.joint = _Stream(interface.JOINT_STATES, 2, rate)
        self.lateral = _Stream(interface.LATERAL_DISPLACEMENT, 2, rate)
        self._diff: list[Differentiator] | None = None
        self._lowpass: list[LowPass] | None = None
        self._fs_joint = self._fs_lateral = None

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.log.warning(text + " (warned once)")

    def _report_matches(self) -> None:
        matched = (self.pub_joint.get_subscription_count(),
                   self.pub_lateral.get_subscription_count())
        if matched != self._matched:
            self._matched = matched
            self.log.info(f"filter: outputs matched by {matched[0]} and {matched[1]} "
                          "subscriber(s)")

    # ------------------------------------------------------------------ inputs
    def _on_joint_raw(self, data: bytes) -> None:
        fixed = self._in_joint.decode_fixed(data)
        if fixed is not None:                  # the plant's layout: names JOINTS
            self.n_in += 1
            self._add_joint(fixed[:2], fixed[2:])
            return
        try:
            head, names, position, _, _ = cdr.decode_joint_state(data)
        except (cdr.CdrError, UnicodeDecodeError) as exc:
            self.n_in += 1
            self._warn_once("cdr", f"joint_states message not readable ({exc}) skipped")
            return
        self._on_joint_fields((head.sec, head.nanosec), names, position)

    def _on_joint(self, msg) -> None:
        """A sensor_msgs/JointState message object (the subscription takes raw bytes)."""
        stamp = msg.header.stamp
        self._on_joint_fields((stamp.sec, stamp.nanosec), msg.name, msg.position)

    def _on_joint_fields(self, stamp: tuple[int, int], names, position) -> None:
        self.n_in += 1
        try:
            names = list(names)
            iu = names.index(interface.JOINTS[0])
            il = names.index(interface.JOINTS[1])
            values = (position[iu], position[il])
        except (ValueError, IndexError):
            self._warn_once("names", f"joint_states without positions of "
                            f"{list(interface.JOINTS)} (names {names}, "
                            f"{len(position)} positions) skipped")
            return
        self._add_joint(stamp, values)

    def _add_joint(self, stamp: tuple[int, int], values: tuple[float, float]) -> None:
        if not (math.isfinite(values[0]) and math.isfinite(values[1])):
            self._warn_once("nan", f"joint_states with non-finite angles {values} skipped")
            return
        self.joint.add(stamp, values, self.log.warning)
        if len(self.joint) >= self.settings["max_batch"]:
            self.flush()

    def _on_lateral_raw(self, data: bytes) -> None:
        fixed = self._in_lateral.decode_fixed(data)
        if fixed is not None:
            self._on_lateral_fields(fixed[:2], fixed[2:4])
            return
        try:
            head, xyz = cdr.decode_vector3_stamped(data)
        except (cdr.CdrError, UnicodeDecodeError) as exc:
            self._warn_once("cdr_lat", f"lateral_displacement message not readable ({exc}) "
                            "skipped")
            return
        self._on_lateral_fields((head.sec, head.nanosec), xyz[:2])

    def _on_lateral(self, msg) -> None:
        """A geometry_msgs/Vector3Stamped message object."""
        stamp = msg.header.stamp
        self._on_lateral_fields((stamp.sec, stamp.nanosec), (msg.vector.x, msg.vector.y))

    def _on_lateral_fields(self, stamp: tuple[int, int], values) -> None:
        if not (math.isfinite(values[0]) and math.isfinite(values[1])):
            self._warn_once("nan_lat", f"lateral_displacement with non-finite values "
                            f"{tuple(values)} skipped")
            return
        self.lateral.add(stamp, tuple(values), self.log.warning)
        if len(self.lateral) >= self.settings["max_batch"]:
            self.flush()

    @staticmethod
    def _add_block(decoder, datas: list[bytes], values, stream) -> bool:
        """Messages ``datas`` of the plant's layout (``decoder``), finite
        (``values(rows)``), continuing the grid of ``stream``: added at once (True), else
        nothing is added (False)."""
        rows = decoder.decode_block(datas)
        if rows is None:
            return False
        v = values(rows)
        if not np.isfinite(v).all():
            return False
        stamps = np.column_stack((rows["sec"], rows["nanosec"])).astype(np.int64)
        return stream.add_block(stamps, v)

    def _joint_block(self, datas: list[bytes]) -> bool:
        """joint_states messages in one go (:meth:`_add_block`): the encoder angles."""
        if not self._add_block(self._in_joint, datas, lambda r: r["position"], self.joint):
            return False
        self.n_in += len(datas)
        return True

    def _lateral_block(self, datas: list[bytes]) -> bool:
        """lateral_displacement messages in one go: the LVDT readings x0, y0."""
        return self._add_block(self._in_lateral, datas, lambda r: r["vector"][:, :2],
                               self.lateral)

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

    # ------------------------------------------------------------------ filtering
    def flush(self) -> None:
        if len(self.joint):
            self._flush_joint()
        if len(self.lateral):
            self._flush_lateral()

    @staticmethod
    def _runs(n: int, breaks: list[int]):
        edges = sorted({0, n, *[b for b in breaks if 0 <= b < n]})
        return [(a, b, a in breaks) for a, b in zip(edges[:-1], edges[1:])]

    def _flush_joint(self) -> None:
        fs = self.joint.sampling.fs
        stamps, index, values, breaks = self.joint.take()
        if fs != self._fs_joint or self._diff is None:
            cutoff = self.settings["velocity_cutoff"]
            self._diff = [Differentiator(cutoff, fs) for _ in range(2)]
            self._fs_joint = fs
        velocity = np.empty_like(values)
        for a, b, restart in self._runs(len(stamps), breaks):
            t = index[a:b] / fs
            for j, d in enumerate(self._diff):
                if restart:
                    d.reset()
                velocity[a:b, j] = d.process(t, values[a:b, j])
        publish = self._publish_joint
        for data in self._out_joint.encode(sec=stamps[:, 0], nanosec=stamps[:, 1],
                                           position=values, velocity=velocity):
            publish(data)
        self.n_out += len(stamps)

    def _flush_lateral(self) -> None:
        fs = self.lateral.sampling.fs
        stamps, _, values, breaks = self.lateral.take()
        if fs != self._fs_lateral or self._lowpass is None:
            cutoff = 2 * math.pi * self.settings["lvdt_cutoff"]
            self._lowpass = [LowPass(cutoff, fs) for _ in range(2)]
            self._fs_lateral = fs
            breaks = sorted(set(breaks) | {0})
        out = np.empty_like(values)
        for a, b, restart in self._runs(len(stamps), breaks):
            for j, lp in enumerate(self._lowpass):
                if restart:
                    lp.reset(values[a, j])
                out[a:b, j] = lp.process(values[a:b, j])
        position = np.column_stack((out, np.hypot(out[:, 0], out[:, 1])))
        publish = self._publish_lateral
        for data in self._out_lateral.encode(sec=stamps[:, 0], nanosec=stamps[:, 1],
                                             position=position):
            publish(data)

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, parameters):
        from rcl_interfaces.msg import SetParametersResult

        new = dict(self.settings)
        try:
            for p in parameters:
                if p.name == "use_sim_time":
                    continue
                if p.name not in _ROWS:
                    raise ParameterError(f"set_parameters: unknown parameter {p.name!r} "
                                         f"(known: {', '.join(_ROWS)})")
                new[p.name] = check_node_value(_ROWS[p.name], p.value, "set_parameters")
            self._check_cutoffs(new)
        except ParameterError as exc:
            self.log.warning(f"rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        self.flush()
        changed = {k for k in new if new[k] != self.settings[k]}
        self.settings = new
        if changed & {"rate", "velocity_cutoff", "lvdt_cutoff"}:
            self._reset_streams()
        if "flush_period" in changed:
            from rclpy.clock import Clock, ClockType

            self.node.destroy_timer(self._timer)
            self._timer = self.node.create_timer(new["flush_period"], self.poll,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))
        return SetParametersResult(successful=True)

    def close(self) -> None:
        """Filter and publish what is still queued or buffered, and wait (at most
        CLOSE_ACK_TIMEOUT_S) until the subscribers have it: a sample still in flight when
        the node is destroyed never reaches a recorder."""
        from rclpy.duration import Duration

        try:
            self.poll()
            for pub in (self.pub_joint, self.pub_lateral):
                if pub.get_subscription_count():
                    pub.wait_for_all_acked(Duration(nanoseconds=int(CLOSE_ACK_TIMEOUT_S * 1e9)))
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
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    args = parser().parse_args(own)
    try:
        overrides = command_line_values(args, _ROWS, ("rate", "velocity_cutoff",
                                                      "lvdt_cutoff"))
    except ParameterError as exc:
        print(f"drill-rig: error: {exc}", file=sys.stderr)
        return 2
    return run_node(lambda: FilterNode(overrides), "drill_rig_filter", ros_args,
                    executor="events")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
