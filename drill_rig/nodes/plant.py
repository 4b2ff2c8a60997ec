"""The plant node: the simulated rig, voltage in, sensor topics out.

    drill-rig plant [--config torsional|full|FILE] [--sim-time] [--real-time-factor X]
                    [--rate HZ] [--ros-args -p NAME:=VALUE ... --params-file FILE]

A thin node over :class:`drill_sim.simulate.simulator.Simulator` (streaming, ``keep_dense=False``)
and :class:`drill_sim.measure.sensors.Sensors`. Every ``1/rate`` seconds of simulated time it
publishes (names from :mod:`drill_rig.interface`, all relative, so a namespace gives a
second rig), stamped with the simulation time:

* ``joint_states``: encoder angles of ``upper_disc``/``lower_disc``, quantised (section 3.1);
* ``lateral_displacement``: LVDT readings x0, y0 in the fixed frame with noise (m);
* ``brake_force``: force.x = brake-sensor force (N), torque.z = T_flb (N m);
* ``joint_states_true``: the simulator's exact state (angles, speeds, lateral x, y), with
  ``publish_true_state`` (off by default: the rig has no such sensor);
* ``applied_voltage``: the voltage the amplifier applies (after saturation / timeout),
  published at the tick it changes, at least every APPLIED_KEEPALIVE_S of simulated time
  while it does not, and at once when a new subscriber has matched (a zero-order hold
  of it is the applied voltage of every tick; ``bag_io.read_record`` reads it so).

Commands: ``motor_voltage`` (saturated at ``voltage_limit``, NaN/inf rejected with a
warning, falls to 0 V after ``command_timeout`` seconds of simulated time without a
command), ``hold_lower`` (hold the lower disc for that many seconds, figure 4.18c),
``kick_lower`` (add that many rad/s to omega_l), services ``reset`` (Trigger: back to rest)
and ``set_lateral_fixed`` (SetBool: fix/release the x/y constraints, figure 5.22).

Time: in real-time mode (the default) a wall-clock timer advances the simulation by the
elapsed wall time, so the stamps (simulation time, starting at 0) follow the wall clock
at ``rate``. In simulated-time mode (``sim_time:=true``) the node also publishes
``/clock`` and runs at ``real_time_factor`` times real time, or, with 0 (the default), as
fast as its reliable subscribers acknowledge (``wait_for_all_acked`` after every batch of
ticks).

Every rig parameter of :class:`drill_sim.model.parameters.RigParameters` is a ROS parameter and
can be changed at run time (``set_parameters``); the model is rebuilt keeping the state.
Setting ``config`` loads all rig parameters of another file at once. ``/diagnostics``
(about 1 Hz) reports the achieved rate, the real-time factor, the stick state of both
discs, the lateral constraints and the applied voltage.
"""

from __future__ import annotations

import argparse
import math
import os
import struct
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from drill_rig import interface
from drill_rig.cli import CommandParser
from drill_rig.params import (
    NodeParam,
    check_node_value,
    command_line_values,
    declare_node_parameters,
    declare_rig_parameters,
    read_node_parameters,
    read_rig_parameters,
    rig_changes,
    ros_value,
    split_ros_args,
    unknown_overrides,
)
from drill_rig.runner import run_node
from drill_rig.transport import cdr
from drill_rig.transport.raw_reader import RawReader
from drill_sim.measure.sensors import SensorConfig, Sensors
from drill_sim.model.inputs import FixLateral, Hold, InputError, Kick, ReleaseLateral, Voltage
from drill_sim.model.models import make_model
from drill_sim.model.parameters import (
    PARAMETER_NAMES,
    ParameterError,
    RigParameters,
    load_parameters,
)
from drill_sim.simulate.simulator import Segment, SimulationError, Simulator, Trajectory

START_WAIT_S = 60.0   # sim-time mode: longest wall wait for wait_for_subscribers

PLANT_PARAMETERS = (
    NodeParam("rate", 1000.0, "sample rate of the sensor topics (simulated time), Hz",
              minimum=0.0, exclusive_minimum=True, maximum=20000.0),
    NodeParam("command_timeout", 1.0, "simulated seconds without a motor_voltage message "
              "after which the voltage falls to 0 V (0 = never)", minimum=0.0),
    NodeParam("sim_time", False, "simulated-time mode: publish /clock and run at "
              "real_time_factor (true) instead of following the wall clock (false)",
              read_only=True),
    NodeParam("real_time_factor", 0.0, "simulated-time mode: simulated seconds per wall "
              "second; 0 = as fast as the reliable subscribers acknowledge", minimum=0.0),
    NodeParam("publish_true_state", False, "also publish joint_states_true (the "
              "simulator's exact state; off by default: the rig's sensors are the encoders, "
              "the LVDTs and the brake force, and a sixth 1 kHz stream costs about a third "
              "of the simulated-time throughput, bench/bench_ros_throughput.py)"),
    NodeParam("pace_topic", ",".join((interface.JOINT_STATES_FILTERED,
                                      interface.EXPERIMENT_PROGRESS)),
              "sim-time mode, factor 0: stamped topics (comma-separated) of the nodes that "
              "follow us (the filter's output, the experiment's progress); the plant stays "
              "at most max_ahead seconds ahead of the last stamp of each once it has one "
              "('' = off)", read_only=True),
    NodeParam("max_ahead", 0.5, "sim-time mode, factor 0: how far (simulated s) the plant "
              "may run ahead of pace_topic", minimum=0.0, exclusive_minimum=True),
    NodeParam("config", "", "rig config (torsional|full|FILE); setting it at run time "
              "loads every rig parameter of that file"),
    NodeParam("wait_for_subscribers", "", "sim-time mode: 'TOPIC[:N],...' of our sensor "
              "topics (or pace topics); the clock stays at 0 until each has at least N "
              "(default 1) matched subscribers (a recorder, the filter), or publishers (the "
              f"experiment's progress), at most {START_WAIT_S:g} s ('' = start at once)",
              read_only=True),
)
_NODE_ROWS = {row.name: row for row in PLANT_PARAMETERS}

BATCH_WALL_S = 0.02        # a timer callback works at most this long before yielding
WRITER_QUEUE_DEPTH = 10_000  # samples each sensor writer keeps for slow readers
ACK_BATCH = 200            # sim-time mode, factor 0: ticks per batch (pace checked between)
#: sim-time mode, factor 0: ticks published between waits for the acknowledgements (far
#: below WRITER_QUEUE_DEPTH; a wait per batch stalled the plant ~15 % of the time at 5x)
ACK_EVERY = 1000
ACK_TIMEOUT_S = 2.0        # sim-time mode, factor 0: longest wait for the subscribers
CLOSE_ACK_TIMEOUT_S = 3.0  # on shutdown: longest wait until the subscribers have it all
CLOCK_HZ = 100.0           # /clock messages per simulated second in sim-time mode
#: applied_voltage is published when it changes and at least this often (simulated s):
#: one message per tick was a seventh of the messages of a tick for a value that is
#: constant for seconds (bench/bench_ros_throughput.py)
APPLIED_KEEPALIVE_S = 0.1
DIAGNOSTICS_PERIOD_S = 1.0  # wall clock
PACE_STALL_S = 2.0         # wall s without progress of pace_topic before going on alone
_CLOCK_CDR = struct.Struct("<4siI")   # rosgraph_msgs/Clock: encapsulation, sec, nanosec
MAX_LAG_S = 0.5            # real-time mode: further behind than this, drop the lag


def parse_subscriber_gate(text: str, publishers: dict) -> dict:
    """'joint_states:2,applied_voltage' -> {topic: (peers, N)} (N defaults to 1), with
    ``peers`` the entry of ``publishers`` (a callable giving the matched peers of that
    topic: subscribers of our publishers, publishers of our pace readers);
    ParameterError naming an unknown topic or a bad count."""
    gate = {}
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        name, _, count = item.partition(":")
        name = name.strip()
        if name not in publishers:
            raise ParameterError(f"plant parameters: parameter 'wait_for_subscribers' = "
                                 f"{text!r}: {name!r} is not a plant topic (one of "
                                 f"{', '.join(publishers)})")
        try:
            n = int(count) if count.strip() else 1
        except ValueError:
            n = -1
        if n < 1:
            raise ParameterError(f"plant parameters: parameter 'wait_for_subscribers' = "
                                 f"{text!r}: count {count!r} of {name!r} must be an "
                                 "integer >= 1")
        gate[name] = (publishers[name], n)
    return gate


def _stamp(t: float):
    from builtin_interfaces.msg import Time

    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def map_state(old_model, y, new_model) -> np.ndarray:
    """A state of ``old_model`` as a state of ``new_model`` (same names kept, others 0)."""
    out = new_model.rest_state()
    for i, name in enumerate(new_model.state_names):
        if name in old_model.state_names:
            out[i] = y[old_model.state_names.index(name)]
    return out


class PlantNode:
    """The plant: a ROS node (``self.node``) around a streaming Simulator."""

    def __init__(self, params: RigParameters, overrides: dict | None = None,
                 node_name: str = "plant"):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Vector3Stamped, WrenchStamped
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64
        from std_srvs.srv import SetBool, Trigger

        # undeclared names reach _on_set_parameters, which refuses them by name
        self.node = node = Node(node_name, allow_undeclared_parameters=True)
        self.log = node.get_logger()
        declare_rig_parameters(node, params)
        defaults = dict(overrides or {})
        rows = [NodeParam(r.name, defaults.get(r.name, r.default), r.description, r.minimum,
                          r.exclusive_minimum, r.maximum, r.read_only)
                for r in PLANT_PARAMETERS]
        declare_node_parameters(node, rows)
        unknown = unknown_overrides(node, PARAMETER_NAMES + tuple(_NODE_ROWS))
        if unknown:
            raise ParameterError(f"unknown parameter {unknown[0]!r} (known: "
                                 f"{', '.join(PARAMETER_NAMES + tuple(_NODE_ROWS))})")
        self.params = read_rig_parameters(node, source="plant parameters")
        own = read_node_parameters(node, rows, source="plant parameters")
        self.rate = float(own["rate"])
        self.command_timeout = float(own["command_timeout"])
        self.sim_time = bool(own["sim_time"])
        self.real_time_factor = float(own["real_time_factor"])
        self.publish_true = bool(own["publish_true_state"])
        self.max_ahead = float(own["max_ahead"])

        self.model = make_model(self.params)
        self.sim = Simulator(self.model, keep_dense=False)
        self.sensors = Sensors(SensorConfig.from_parameters(self.params))
        self.command = 0.0                 # last valid commanded voltage, V
        self.command_time: float | None = None   # simulation time of that command
        self.timed_out = False
        self.volt = Voltage.make(0.0, self.params.voltage_limit)
        self.hold_end: float | None = None
        self._t_base = 0.0                 # tick k is at t_base + k / rate
        self._k = 0
        self._saturation_warned = False
        self._pending_config: str | None = None
        self._rebuild_pending: RigParameters | None = None
        self._stats = {"ticks": 0, "wall": time.monotonic(), "sim": 0.0}
        self.n_ticks = 0

        sensor_qos, command_qos = interface.sensor_qos(), interface.command_qos()
        # our writers keep more than interface.SENSOR_QUEUE_DEPTH: in sim time 1000
        # samples are a fraction of a second, and an unacknowledged sample pushed out
        # of a KEEP_LAST writer is lost for a subscriber descheduled that long
        sensor_qos.depth = WRITER_QUEUE_DEPTH
        self._JointState, self._Float64 = JointState, Float64
        self._Vector3Stamped, self._WrenchStamped, self._Clock = (Vector3Stamped, WrenchStamped,
                                                                  Clock)
        self._DiagnosticArray = DiagnosticArray
        self.pub_joint = node.create_publisher(JointState, interface.JOINT_STATES, sensor_qos)
        self.pub_lateral = node.create_publisher(Vector3Stamped,
                                                 interface.LATERAL_DISPLACEMENT, sensor_qos)
        self.pub_brake = node.create_publisher(WrenchStamped, interface.BRAKE_FORCE,
                                               sensor_qos)
        self.pub_true = node.create_publisher(JointState, interface.TRUE_STATE, sensor_qos)
        self.pub_applied = node.create_publisher(Float64, interface.APPLIED_VOLTAGE,
                                                 sensor_qos)
        self.pub_diag = node.create_publisher(DiagnosticArray, interface.DIAGNOSTICS, 10)
        self.pub_clock = (node.create_publisher(Clock, interface.CLOCK, 10)
                          if self.sim_time else None)
        self._reliable = [self.pub_joint, self.pub_lateral, self.pub_brake, self.pub_true,
                          self.pub_applied]
        # the sensor messages of a batch of ticks are serialized at once (drill_rig.transport.cdr)
        self._cdr_joint = cdr.joint_state_template(interface.JOINTS, 2)
        self._cdr_lateral = cdr.vector3_stamped_template()
        self._cdr_brake = cdr.wrench_stamped_template()
        self._cdr_true = cdr.joint_state_template(interface.JOINTS + interface.LATERAL_JOINTS,
                                                  4, 4)
        self._cdr_applied = cdr.float64_template()

        # commands are polled between batches of ticks (not executor callbacks): a timer
        # callback may run up to BATCH_WALL_S, far more than command_timeout of simulated
        # time in unpaced sim time, and a command must act at the tick it arrived for
        self._cmd_reader = RawReader(node, Float64, interface.MOTOR_VOLTAGE, command_qos)
        from rclpy.serialization import deserialize_message

        self._deserialize = deserialize_message
        self._hold_reader = RawReader(node, Float64, interface.HOLD_LOWER, command_qos)
        self._kick_reader = RawReader(node, Float64, interface.KICK_LOWER, command_qos)
        node.create_service(Trigger, interface.RESET, self._on_reset)
        node.create_service(SetBool, interface.SET_LATERAL_FIXED, self._on_set_lateral)
        node.add_on_set_parameters_callback(self._on_set_parameters)
        # back-pressure in unpaced sim time: DDS acknowledges a sample when it reaches
        # the reader's queue, not when the node has processed it, so a slow subscriber
        # would lose samples; the filter's output stamps say how far it has got
        self._pace_subs: list = []
        self._paced: list[list | None] = []     # per pace topic, see _pace_blocked
        if self.sim_time:
            # only the newest stamp matters: a depth-1 reader polled once per batch of
            # ticks (drill_rig.transport.raw_reader), not an executor callback per filtered sample
            pace_qos = interface.sensor_qos()
            pace_qos.depth = 1
            for topic in (t.strip() for t in own["pace_topic"].split(",")):
                if topic:
                    self._pace_subs.append(RawReader(node, JointState, topic, pace_qos))
                    self._paced.append(None)

        # the gate's topics: subscribers of our sensor topics, publishers of the pace topics
        peers = {name: pub.get_subscription_count for name, pub in (
            (interface.JOINT_STATES, self.pub_joint),
            (interface.LATERAL_DISPLACEMENT, self.pub_lateral),
            (interface.BRAKE_FORCE, self.pub_brake), (interface.TRUE_STATE, self.pub_true),
            (interface.APPLIED_VOLTAGE, self.pub_applied))}
        for name, reader in zip(own["pace_topic"].split(","), self._pace_subs):
            peers[name.strip()] = reader.publisher_count
        self._gate = parse_subscriber_gate(own["wait_for_subscribers"], peers)
        self._gate_since = time.monotonic()
        if not self.sim_time:
            self._gate = {}

        self._wall_anchor = time.monotonic()
        self._sim_anchor = 0.0
        self._clock_next = 0.0
        self._unacked = 0                  # ticks published since the last ack wait
        self._applied_last: tuple[float, float] | None = None  # (t, u) last published
        self._applied_subs = 0             # subscribers of applied_voltage at that time
        self._make_timer()
        node.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        mode = (f"simulated time at {self.real_time_factor:g}x" if self.sim_time
                and self.real_time_factor > 0 else
                "simulated time, as fast as the subscribers keep up" if self.sim_time
                else "real time")
        self.log.info(f"plant: model {self.params.model}, {self.rate:g} Hz, {mode}")

    # ------------------------------------------------------------------ timing
    def _make_timer(self) -> None:
        if getattr(self, "_timer", None) is not None:
            self.node.destroy_timer(self._timer)
        unpaced = self.sim_time and self.real_time_factor == 0
        if unpaced:
            period = 0.001      # a blocked callback returns at once; no busy loop
        elif self.sim_time:
            period = 0.01       # 10 ms of wall time per batch of ticks (see _on_timer)
        else:
            period = min(1.0 / self.rate, 0.001)
        self._timer = self.node.create_timer(period, self._on_timer)

    @property
    def t(self) -> float:
        """The simulation time of the last published sample, s."""
        return self._t_base + self._k / self.rate

    def _pace(self) -> float:
        """Simulated seconds per wall second, or 0 for unpaced."""
        if not self.sim_time:
            return 1.0
        return self.real_time_factor

    def _reanchor(self) -> None:
        self._wall_anchor = time.monotonic()
        self._sim_anchor = self.t

    def _gate_closed(self) -> bool:
        """Sim time: True while a wait_for_subscribers topic lacks subscribers (bounded)."""
        missing = {name: (count(), n) for name, (count, n) in self._gate.items() if count() < n}
        waited = time.monotonic() - self._gate_since
        if missing and waited < START_WAIT_S:
            return True
        if missing:
            self.log.warning("starting without all subscribers after "
                             f"{START_WAIT_S:g} s: " + ", ".join(
                                 f"{k} has {have} of {n}" for k, (have, n) in missing.items()))
        else:
            self.log.info(f"plant: subscribers matched after {waited:.2f} s; clock starts")
        self._gate = {}
        self._reanchor()
        return False

    def _on_timer(self) -> None:
        if self._gate and self._gate_closed():
            return
        if self._pending_config is not None:
            self._apply_config(self._pending_config)
        start = time.monotonic()
        pace = self._pace()
        try:
            self._poll_commands()
            if pace > 0:
                target = self._sim_anchor + (start - self._wall_anchor) * pace
                due = int(math.floor((target - self.t) * self.rate + 1e-9))
                if due / self.rate > MAX_LAG_S * pace:
                    if not self.sim_time:
                        self.log.warning(f"plant cannot keep up with real time at "
                                         f"{self.rate:g} Hz: {due} ticks behind, "
                                         "dropping the lag", throttle_duration_sec=5.0)
                    self._reanchor()
                    due = 1
                # chunks of 10 ms of wall time (commands act within that); in simulated
                # time no further ahead of the followers than max_ahead
                chunk = max(1, int(self.rate * 0.01 * pace))
                while due > 0 and time.monotonic() - start < BATCH_WALL_S:
                    if self.sim_time and self._pace_blocked():
                        break
                    n = min(due, chunk)
                    self._poll_commands()
                    self._run_ticks(n)
                    due -= n
            else:
                n = max(1, min(ACK_BATCH, int(self.rate * 0.2)))
                while time.monotonic() - start < BATCH_WALL_S and not self._pace_blocked():
                    self._poll_commands()
                    self._run_ticks(n)
                    self._unacked += n
                    if self._unacked >= ACK_EVERY:
                        self._unacked = 0
                        for pub in self._reliable:
                            if pub.get_subscription_count():
                                pub.wait_for_all_acked(_duration(ACK_TIMEOUT_S))
        except SimulationError as exc:
            self.log.error(f"simulation failed: {exc}; resetting to rest")
            self._reset_state()

    def _pace_blocked(self) -> bool:
        """True while a following node (a pace topic with a publisher that has sent a
        stamp) is more than max_ahead behind its last stamp. A follower counts from its
        first stamp on (one whose own subscriptions are still in discovery has nothing to
        report, and waiting for it would wait for ever), and one that makes no progress
        for PACE_STALL_S of wall time is left behind, with a warning, until it moves."""
        now = time.monotonic()
        for i, reader in enumerate(self._pace_subs):
            if reader.publisher_count() == 0:
                self._paced[i] = None          # gone; a new one starts afresh
                continue
            latest = reader.take_latest()
            state = self._paced[i]             # [last stamp, wall time it changed]
            if latest is not None:
                sec, nanosec = cdr.read_stamp(latest)
                stamp = sec + nanosec * 1e-9
                if state is None or stamp != state[0]:
                    state = self._paced[i] = [stamp, now]
            if state is None or self.t - state[0] <= self.max_ahead:
                continue
            if now - state[1] <= PACE_STALL_S:
                return True
            self.log.warning(f"{reader.topic} has not followed for {PACE_STALL_S:g} s (at "
                             f"{state[0]:.3f} s, plant at {self.t:.3f} s): going on without "
                             "it", throttle_duration_sec=10.0)
        return False

    # ------------------------------------------------------------------ ticks
    def _voltage_now(self, t: float) -> None:
        """Let the command time out at exactly command_time + timeout."""
        if (self.command_timeout > 0 and self.command_time is not None and not self.timed_out
                and t >= self.command_time + self.command_timeout):
            t_out = self.command_time + self.command_timeout
            if t_out > self.sim.t:
                self.sim.advance(t_out, self.volt)
            self.timed_out = True
            self.log.warning(f"no motor_voltage for {self.command_timeout:g} s: voltage "
                             f"falls from {self.volt.constant:g} V to 0 V")
            self._set_voltage(0.0)

    def _set_voltage(self, u: float) -> None:
        volt = Voltage.make(u, self.params.voltage_limit)
        if volt.constant != self.volt.constant:   # same value: keep the object (look-ahead)
            self.volt = volt
            self.sim.voltage_step(volt)

    def _run_ticks(self, n: int) -> None:
        sim, rate = self.sim, self.rate
        model = self.model
        times = np.empty(n)
        Y = np.empty((n, model.n))
        seg_idx = np.empty(n, dtype=int)
        segments: list[Segment] = []
        keys: dict = {}
        for i in range(n):
            self._k += 1
            t = self._t_base + self._k / rate
            if self.hold_end is not None and self.hold_end <= t:
                if self.hold_end > sim.t:
                    sim.advance(self.hold_end, self.volt)
                sim.release_hold(self.volt)
                self.hold_end = None
            self._voltage_now(t)
            sim.advance(t, self.volt)
            times[i] = t
            Y[i] = sim.y
            mode = sim.mode
            key = (mode, id(self.volt))
            if key not in keys:
                keys[key] = len(segments)
                segments.append(Segment(t, t, mode, self.volt))
            seg_idx[i] = keys[key]
        self.n_ticks += n
        self._publish(Trajectory.build(model, times, Y, seg_idx, segments))

    def _publish(self, tr: Trajectory) -> None:
        model = self.model
        theta_u = tr["theta_u"]
        theta_l = tr.theta_l
        if model.has_lateral:
            x, y = tr["x"], tr["y"]
            xdot, ydot = tr["xdot"], tr["ydot"]
        else:
            x = y = xdot = ydot = np.zeros(tr.t.size)
        reading = self.sensors.read(tr.t, theta_u, theta_l, tr.T_flb, x, y)
        n = tr.t.size
        zero = np.zeros(n)
        sec, nanosec = cdr.stamps(tr.t)
        js = self._cdr_joint.encode(sec=sec, nanosec=nanosec, position=np.column_stack(
            (reading.theta_u, reading.theta_l)))
        lat = self._cdr_lateral.encode(sec=sec, nanosec=nanosec, vector=np.column_stack(
            (reading.x0, reading.y0, zero)))
        wr = self._cdr_brake.encode(sec=sec, nanosec=nanosec, wrench=np.column_stack(
            (reading.brake_force, zero, zero, zero, zero, tr.T_flb)))
        true = (self._cdr_true.encode(
            sec=sec, nanosec=nanosec,
            position=np.column_stack((theta_u, theta_l, x, y)),
            velocity=np.column_stack((tr["omega_u"], tr["omega_l"], xdot, ydot)))
            if self.publish_true else None)
        ticks = self._applied_ticks(tr.t, tr.u)
        applied = (dict(zip(ticks, self._cdr_applied.encode(data=tr.u[ticks])))
                   if ticks else {})
        # a volatile writer without readers delivers to nobody (a reader matched later
        # does not get old samples): skip the publish calls, the costly part of a tick
        # (the rcl publishers' publish_raw: rclpy's Publisher.publish wrapper and the
        # Clock message objects cost several us per message at 5-7 messages per tick)
        streams = [(pub.handle.publish_raw, data) for pub, data in (
            (self.pub_joint, js), (self.pub_lateral, lat), (self.pub_brake, wr),
            (self.pub_true, true))
                   if data is not None and pub.get_subscription_count()]
        publish_applied = self.pub_applied.handle.publish_raw
        for k, t in enumerate(tr.t.tolist()):
            for publish_raw, data in streams:
                publish_raw(data[k])
            if k in applied:                  # after the sensors of its tick, as before
                publish_applied(applied[k])
            if self.pub_clock is not None and t >= self._clock_next - 1e-12:
                self.pub_clock.handle.publish_raw(_CLOCK_CDR.pack(
                    cdr.ENCAPSULATION_LE, int(sec[k]), int(nanosec[k])))
                self._clock_next = t + 1.0 / CLOCK_HZ
        self._last_stick = (bool(tr.stick_upper[-1]), bool(tr.stick_lower[-1]))

    def _applied_ticks(self, t: np.ndarray, u: np.ndarray) -> list[int]:
        """Indices of the ticks (times ``t`` s, applied voltages ``u`` V) at which
        applied_voltage is published: where u changes, APPLIED_KEEPALIVE_S after the last
        one, and the first tick after a new subscriber matched; [] without subscribers."""
        n_sub = self.pub_applied.get_subscription_count()
        if n_sub > self._applied_subs:
            self._applied_last = None          # a new subscriber: publish at once
        self._applied_subs = n_sub
        if not n_sub:
            return []
        out = []
        last = self._applied_last
        every = APPLIED_KEEPALIVE_S - 1e-9
        for k, (tk, uk) in enumerate(zip(t.tolist(), u.tolist())):
            if last is None or uk != last[1] or tk - last[0] >= every:
                out.append(k)
                last = (tk, uk)
        self._applied_last = last
        return out

    def close(self) -> None:
        """On shutdown (drill_rig.runner): wait, at most CLOSE_ACK_TIMEOUT_S in all, until
        every subscriber has received what was published. A sample that a reader has not
        received when the writer goes is lost, and a recorder that a busy machine has
        starved may be seconds behind when the plant is stopped first."""
        deadline = time.monotonic() + CLOSE_ACK_TIMEOUT_S
        for pub in self._reliable:
            left = deadline - time.monotonic()
            if left > 0 and pub.get_subscription_count():
                pub.wait_for_all_acked(_duration(left))

    # ------------------------------------------------------------------ commands
    def _poll_commands(self) -> None:
        """Apply the motor_voltage, hold_lower and kick_lower commands that arrived, each
        topic in order."""
        for reader, apply in ((self._cmd_reader, self._on_voltage),
                              (self._hold_reader, self._on_hold),
                              (self._kick_reader, self._on_kick)):
            for *_, data in reader.take():
                apply(self._deserialize(data, self._Float64))

    def _on_voltage(self, msg) -> None:
        u = msg.data
        if not isinstance(u, float) or not math.isfinite(u):
            self.log.warning(f"motor_voltage = {u!r} V rejected: not a finite number; "
                             f"keeping {self.command:g} V", throttle_duration_sec=1.0)
            return
        limit = self.params.voltage_limit
        if abs(u) > limit:
            if not self._saturation_warned:
                self.log.warning(f"motor_voltage = {u:g} V saturated at +-{limit:g} V as the "
                                 "amplifier does")
                self._saturation_warned = True
        else:
            self._saturation_warned = False
        self.command = u
        self.command_time = self.sim.t
        if self.timed_out:
            self.log.info(f"motor_voltage resumed: {u:g} V")
        self.timed_out = False
        self._set_voltage(u)

    def _on_hold(self, msg) -> None:
        d = msg.data
        if not math.isfinite(d) or d <= 0:
            self.log.warning(f"hold_lower = {d!r} s rejected: the hold duration must be a "
                             "positive number of seconds")
            return
        self.sim.apply(Hold(self.sim.t, d), self.volt)
        self.hold_end = self.sim.t + d
        self.log.info(f"holding the lower disc for {d:g} s from t = {self.sim.t:.6f} s")

    def _on_kick(self, msg) -> None:
        dw = msg.data
        if not math.isfinite(dw):
            self.log.warning(f"kick_lower = {dw!r} rad/s rejected: not a finite number")
            return
        if self.hold_end is not None:
            self.log.warning(f"kick_lower = {dw:g} rad/s rejected: the lower disc is held "
                             f"until t = {self.hold_end:.3f} s")
            return
        self.sim.apply(Kick(self.sim.t, dw), self.volt)
        self.log.info(f"kick of {dw:g} rad/s to the lower disc at t = {self.sim.t:.6f} s")

    def _reset_state(self) -> None:
        """Rest: angles, speeds, lateral state 0, no hold, 0 V until the next command."""
        fixed = self.sim.fixed
        self.sim = Simulator(self.model, t0=self.sim.t, keep_dense=False,
                             lateral_fixed=fixed if self.model.has_lateral else None)
        self.sensors.reset()
        self.hold_end = None
        self.command, self.command_time, self.timed_out = 0.0, None, False
        self.volt = Voltage.make(0.0, self.params.voltage_limit)

    def _on_reset(self, request, response):
        self._reset_state()
        response.success = True
        response.message = f"rig at rest at t = {self.sim.t:.6f} s, 0 V until the next command"
        self.log.info(response.message)
        return response

    def _on_set_lateral(self, request, response):
        fix = bool(request.data)
        if not self.model.has_lateral:
            response.success = False
            response.message = ("set_lateral_fixed: the torsional model (model: torsional) "
                                "has no lateral constraints; use the full config (model: full)")
            self.log.warning(response.message)
            return response
        self.sim.apply((FixLateral if fix else ReleaseLateral)(self.sim.t), self.volt)
        response.success = True
        response.message = (f"lateral constraints {'fixed' if fix else 'released'} at "
                            f"t = {self.sim.t:.3f} s")
        self.log.info(response.message)
        return response

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, parameters):
        from rcl_interfaces.msg import SetParametersResult

        rig, own = {}, {}
        for p in parameters:
            if p.name in _NODE_ROWS:
                own[p.name] = p.value
            elif p.name in PARAMETER_NAMES:
                rig[p.name] = p.value
            elif p.name != "use_sim_time":
                reason = (f"unknown parameter {p.name!r} = {p.value!r}: neither a rig "
                          "parameter (drill_sim RigParameters) nor one of the plant's "
                          f"({', '.join(_NODE_ROWS)})")
                self.log.warning(f"rejected: {reason}")
                return SetParametersResult(successful=False, reason=reason)
        try:
            for name, value in own.items():
                check_node_value(_NODE_ROWS[name], value, "set_parameters")
                if name == "config" and value:
                    load_parameters(value)          # refuse a bad file now, with its message
            new = rig_changes(self.params, rig) if rig else None
        except (ParameterError, InputError) as exc:
            self.log.warning(f"rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        if "sim_time" in own and own["sim_time"] != self.sim_time:
            return SetParametersResult(successful=False,
                                       reason="sim_time is fixed at start-up")
        if new is not None:
            self._rebuild(new, lateral_changed="lateral_fixed" in rig)
        if "rate" in own and own["rate"] != self.rate:
            self._t_base, self._k = self.t, 0
            self.rate = float(own["rate"])
            self._reanchor()
            self._make_timer()
        if "command_timeout" in own:
            self.command_timeout = float(own["command_timeout"])
        if "real_time_factor" in own and own["real_time_factor"] != self.real_time_factor:
            self.real_time_factor = float(own["real_time_factor"])
            self._reanchor()
            self._make_timer()
        if "publish_true_state" in own:
            self.publish_true = bool(own["publish_true_state"])
        if own.get("config"):
            self._pending_config = own["config"]
        return SetParametersResult(successful=True)

    def _apply_config(self, config: str) -> None:
        """Set every rig parameter from ``config`` (atomically, through the callback)."""
        from rclpy.parameter import Parameter

        self._pending_config = None
        try:
            params = load_parameters(config)
        except ParameterError as exc:
            self.log.error(f"config {config!r}: {exc}")
            return
        result = self.node.set_parameters_atomically(
            [Parameter(n, value=ros_value(n, getattr(params, n))) for n in PARAMETER_NAMES])
        if result.successful:
            self.log.info(f"loaded config {config!r}: model {params.model}")
        else:
            self.log.error(f"config {config!r} rejected: {result.reason}")

    def _rebuild(self, params: RigParameters, lateral_changed: bool = False) -> None:
        """New model from ``params``, same state (and hold, voltage and time)."""
        old_model, old_sim = self.model, self.sim
        model = make_model(params)
        y = map_state(old_model, old_sim.y, model)
        if not model.has_lateral:
            fixed = None
        elif lateral_changed or not old_model.has_lateral:
            fixed = params.lateral_fixed
        else:
            fixed = old_sim.fixed
        volt = Voltage.make(self.command if not self.timed_out else 0.0,
                            params.voltage_limit)
        sim = Simulator(model, y0=y, t0=old_sim.t, keep_dense=False, lateral_fixed=fixed)
        if self.hold_end is not None:
            sim.apply(Hold(sim.t, max(self.hold_end - sim.t, 1e-9)), volt)
        rng = self.sensors._rng                # keep the noise stream going
        self.sensors = Sensors(SensorConfig.from_parameters(params))
        self.sensors._rng = rng
        self.params, self.model, self.sim, self.volt = params, model, sim, volt
        self.log.info(f"model rebuilt at t = {sim.t:.6f} s ({params.model})")

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        now = time.monotonic()
        wall = now - self._stats["wall"]
        ticks = self.n_ticks - self._stats["ticks"]
        sim_dt = self.t - self._stats["sim"]
        self._stats = {"ticks": self.n_ticks, "wall": now, "sim": self.t}
        if wall <= 0:
            return
        stick_u, stick_l = getattr(self, "_last_stick", (True, True))
        achieved = ticks / wall
        rtf = sim_dt / wall
        level = DiagnosticStatus.OK
        message = "running"
        if not self.sim_time and rtf < 0.95:
            level, message = DiagnosticStatus.WARN, "slower than real time"
        if self.timed_out:
            level, message = DiagnosticStatus.WARN, "command timed out: 0 V"
        values = {
            "rate_hz": f"{achieved:.1f}", "rate_setpoint_hz": f"{self.rate:g}",
            "real_time_factor": f"{rtf:.3f}", "sim_time_s": f"{self.t:.3f}",
            "stick_upper": str(stick_u).lower(), "stick_lower": str(stick_l).lower(),
            "lateral_fixed": str(bool(self.sim.fixed)).lower(),
            "held": str(self.hold_end is not None).lower(),
            "applied_voltage": f"{self.volt.constant:g}",
            "commanded_voltage": f"{self.command:g}", "model": self.params.model,
            "mode": "sim_time" if self.sim_time else "real_time",
        }
        status = DiagnosticStatus(level=level, name=f"{self.node.get_fully_qualified_name()}",
                                  message=message, hardware_id="drill_rig simulated rig",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        msg = self._DiagnosticArray(status=[status])
        msg.header.stamp = _stamp(self.t)
        self.pub_diag.publish(msg)


# Fast DDS sends its periodic heartbeat every 3 s by default, and a writer learns that a
# reader has a sample only from the reader's answer to a heartbeat: wait_for_all_acked
# then takes 1.5 s per batch. In sim-time mode the plant's writers beat every 5 ms
# instead (measured: 50-message batches acknowledged in ~5 ms). Applied only when the
# user has not chosen a profile file.
FASTDDS_WRITER_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="drill_rig_plant_writer" is_default_profile="true">
      <times>
        <heartbeat_period><sec>0</sec><nanosec>5000000</nanosec></heartbeat_period>
      </times>
    </data_writer>
  </profiles>
</dds>
"""


def use_fast_heartbeats(env=os.environ) -> str | None:
    """Point Fast DDS at :data:`FASTDDS_WRITER_PROFILE` unless a profile file is set.

    Call before ``rclpy.init``. Returns the path used, or None if the user's stays.
    """
    if env.get("FASTDDS_DEFAULT_PROFILES_FILE") or env.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        return None
    path = Path(tempfile.gettempdir()) / f"drill_rig_plant_fastdds_{os.getuid()}.xml"
    if not path.is_file() or path.read_text() != FASTDDS_WRITER_PROFILE:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(FASTDDS_WRITER_PROFILE)
        tmp.replace(path)
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(path)
    return str(path)


def _duration(seconds: float):
    from rclpy.duration import Duration

    return Duration(nanoseconds=int(seconds * 1e9))


# ---------------------------------------------------------------------- command line


def parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="drill-rig plant", description="The simulated drill-string rig: "
                "motor_voltage in, encoder/LVDT/brake-force topics out.",
                epilog="ROS options follow --ros-args: -p NAME:=VALUE for any rig parameter "
                "(T_sl, added_mass, lvdt_noise_std, ...) or node parameter (rate, "
                "command_timeout, real_time_factor), --params-file FILE, -r __ns:=/rig2.")
    p.add_argument("--config", help="rig config: torsional, full or a YAML file "
                   "(ROS 2 parameter layout)")
    p.add_argument("--sim-time", action="store_true", help="simulated-time mode (publishes "
                   "/clock)")
    p.add_argument("--real-time-factor", type=float, help="sim-time pace (0 = as fast as "
                   "the subscribers keep up)")
    p.add_argument("--rate", type=float, help="sample rate, Hz (default 1000)")
    p.add_argument("--command-timeout", type=float, help="s without a command before 0 V")
    return p


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = split_ros_args(argv)
    args = parser().parse_args(own)
    try:
        overrides = command_line_values(args, _NODE_ROWS, ("real_time_factor", "rate",
                                                           "command_timeout"))
        params = load_parameters(args.config) if args.config else RigParameters()
    except ParameterError as exc:
        print(f"drill-rig: error: {exc}", file=sys.stderr)
        return 2
    if args.sim_time:
        overrides["sim_time"] = True
    if args.config:
        overrides["config"] = args.config
    if args.sim_time or any("sim_time:=true" in a.lower() for a in ros_args):
        use_fast_heartbeats()
    # the events executor: the pace subscription (one message per filtered sample) through
    # the single-threaded executor held the plant at ~0.8x real time (bench/bench_plant.py)
    return run_node(lambda: PlantNode(params, overrides), "drill_rig_plant", ros_args,
                    executor="events")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
