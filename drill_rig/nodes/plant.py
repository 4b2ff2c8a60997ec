"""The plant node: the simulated rig, voltage in, sensor topics out.

    drill-rig plant [--config torsional|full|FILE] [--sim-time] [--real-time-factor X]
                    [--rate HZ] [--ros-args -p NAME:=VALUE ... --params-file FILE]

An rclpy node around :class:`drill_sim.rig.plant.RigPlant` (the amplifier, hold and
kick, the streaming simulator, the sensors). Every ``1/rate`` seconds of plant time it
publishes (names from :mod:`drill_rig.interface`, all relative, so a namespace gives a
second rig), stamped with the plant time:

* ``joint_states``: encoder angles of ``upper_disc``/``lower_disc``, quantised (section 3.1);
* ``lateral_displacement``: LVDT readings x0, y0 in the fixed frame with noise (m);
* ``brake_force``: force.x = brake-sensor force (N), torque.z = T_flb (N m);
* ``joint_states_true``: the simulator's exact state (angles, speeds, lateral x, y), with
  ``publish_true_state`` (off by default: the rig has no such sensor);
* ``applied_voltage``: the voltage the amplifier applies (after saturation / timeout),
  at the tick it changes, at least every APPLIED_KEEPALIVE_S of plant time, and at once
  to a new subscriber (a zero-order hold of it is the applied voltage of every tick);
* ``~/status``: starting, ready, stopping (:mod:`drill_rig.transport.status`).

Commands: ``motor_voltage`` (saturated at ``voltage_limit``, NaN/inf rejected with a
warning, falls to 0 V after ``command_timeout`` seconds of plant time without a
command), ``hold_lower`` (hold the lower disc for that many seconds, figure 4.18c),
``kick_lower`` (add that many rad/s to omega_l), services ``reset`` (Trigger: back to rest)
and ``set_lateral_fixed`` (SetBool: fix/release the x/y constraints, figure 5.22). A
command acts at the plant time it was taken (between two batches of ticks).

Time (:mod:`drill_rig.transport.pacing`): in real-time mode (the default) a wall-clock
timer advances the plant by the elapsed wall time. In simulated-time mode
(``sim_time:=true``) the node also publishes ``/clock`` and runs at ``real_time_factor``
times real time, or, with 0 (the default), as fast as its reliable subscribers
acknowledge and its followers (``pace_topic``) keep up. In both modes
``wait_for_subscribers`` holds the plant's time at 0 until named peers have matched
(:mod:`drill_rig.transport.gate`), so a recorder started beside it has the first sample.

Every rig parameter of :class:`drill_sim.model.parameters.RigParameters` is a ROS parameter
and can be changed at run time; the model is rebuilt keeping the state. Setting
``config`` loads all rig parameters of another file at once. ``/diagnostics`` (about
1 Hz) reports the achieved rate, the real-time factor, the stick state of both discs,
the lateral constraints and the applied voltage.
"""

from __future__ import annotations

import argparse
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64
from std_srvs.srv import SetBool, Trigger

from drill_rig import interface
from drill_rig.cli import CommandParser
from drill_rig.params import (
    NodeParam,
    check_node_value,
    command_line_values,
    declare_own_parameters,
    declare_rig_parameters,
    parse_node_args,
    read_rig_parameters,
    rig_changes,
    ros_value,
)
from drill_rig.runner import error_exit, run_node
from drill_rig.transport.acks import wait_for_acks
from drill_rig.transport.fastdds import use_profile
from drill_rig.transport.gate import START_WAIT_S, StartGate, parse_subscriber_gate
from drill_rig.transport.pacing import Followers, TickSchedule
from drill_rig.transport.plant_streams import APPLIED_KEEPALIVE_S, PlantStreams
from drill_rig.transport.raw_reader import RawReader
from drill_rig.transport.status import StatusPublisher
from drill_sim.model.inputs import InputError
from drill_sim.model.parameters import (
    PARAMETER_NAMES,
    ParameterError,
    RigParameters,
    load_parameters,
)
from drill_sim.rig.plant import CommandRejected, RigPlant

PLANT_PARAMETERS = (
    NodeParam("rate", 1000.0, "sample rate of the sensor topics (plant time), Hz",
              minimum=0.0, exclusive_minimum=True, maximum=20000.0),
    NodeParam("command_timeout", 1.0, "plant seconds without a motor_voltage message "
              "after which the voltage falls to 0 V (0 = never)", minimum=0.0),
    NodeParam("sim_time", False, "simulated-time mode: publish /clock and run at "
              "real_time_factor (true) instead of following the wall clock (false)",
              read_only=True),
    NodeParam("real_time_factor", 0.0, "simulated-time mode: plant seconds per wall "
              "second; 0 = as fast as the reliable subscribers acknowledge", minimum=0.0),
    NodeParam("publish_true_state", False, "also publish joint_states_true (the "
              "simulator's exact state; off by default: the rig's sensors are the encoders, "
              "the LVDTs and the brake force, and every 1 kHz stream costs simulated-time "
              "throughput, docs/performance.md)"),
    NodeParam("pace_topic", ",".join((interface.JOINT_STATES_FILTERED,
                                      interface.EXPERIMENT_PROGRESS)),
              "sim-time mode, factor 0: stamped topics (comma-separated) of the nodes that "
              "follow us (the filter's output, the experiment's progress); the plant stays "
              "at most max_ahead seconds ahead of the last stamp of each once it has one "
              "('' = off)", read_only=True),
    NodeParam("max_ahead", 0.5, "sim-time mode, factor 0: how far (plant s) the plant "
              "may run ahead of pace_topic", minimum=0.0, exclusive_minimum=True),
    NodeParam("config", "", "rig config (torsional|full|FILE); setting it at run time "
              "loads every rig parameter of that file"),
    NodeParam("wait_for_subscribers", "", "'TOPIC[:N],...' of our sensor topics (or, in "
              "sim-time mode, pace topics); the plant's time stays at 0 until each has at "
              "least N (default 1) matched subscribers (a recorder, the filter), or "
              f"publishers (the experiment's progress), at most {START_WAIT_S:g} s "
              "('' = start at once)",
              read_only=True),
)
_NODE_ROWS = {row.name: row for row in PLANT_PARAMETERS}
_KNOWN = PARAMETER_NAMES + tuple(_NODE_ROWS)
#: our writers keep more than interface.SENSOR_QUEUE_DEPTH: in sim time 1000 samples
#: are a fraction of a second, and an unacknowledged sample pushed out of a KEEP_LAST
#: writer is lost for a subscriber descheduled that long
WRITER_QUEUE_DEPTH = 10_000
ACK_TIMEOUT_S = 2.0        # unpaced sim time: longest wait for each writer's subscribers
CLOSE_ACK_TIMEOUT_S = 3.0  # on shutdown: longest wait until the subscribers have it all
DIAGNOSTICS_PERIOD_S = 1.0  # wall clock
_SENSOR_TOPICS = (interface.JOINT_STATES, interface.LATERAL_DISPLACEMENT, interface.BRAKE_FORCE,
                  interface.TRUE_STATE, interface.APPLIED_VOLTAGE)


class PlantNode(Node):
    """The plant node; ``rig`` is its :class:`~drill_sim.rig.plant.RigPlant`."""

    def __init__(self, params: RigParameters, overrides: dict | None = None,
                 node_name: str = "plant"):
        # undeclared names reach _on_set_parameters, which refuses them by name
        super().__init__(node_name, allow_undeclared_parameters=True)
        own = self._declare_parameters(params, overrides or {})
        self.sim_time = bool(own["sim_time"])
        self.publish_true = bool(own["publish_true_state"])
        self.rig = RigPlant(read_rig_parameters(self, source="plant parameters"),
                            rate=own["rate"], command_timeout=own["command_timeout"])
        self._pending_config: str | None = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._create_outputs()
        self._create_inputs()
        self._create_pacing(own)
        self._timer = self.create_timer(self.schedule.timer_period(self.rig.rate),
                                        self._on_timer)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self._stats = (time.monotonic(), 0, 0.0)   # wall, ticks, plant time
        factor = self.schedule.factor
        mode = (f"simulated time at {factor:g}x" if self.sim_time and factor > 0 else
                "simulated time, as fast as the subscribers keep up" if self.sim_time
                else "real time")
        self.status = StatusPublisher(self, "starting", model=self.rig.params.model,
                                      mode=mode, rate_hz=self.rig.rate)
        self.get_logger().info(f"plant: model {self.rig.params.model}, "
                               f"{self.rig.rate:g} Hz, {mode}")

    # ------------------------------------------------------------------ wiring
    def _declare_parameters(self, params: RigParameters, overrides: dict) -> dict:
        """Declare the rig's and the node's parameters; the node's values."""
        declare_rig_parameters(self, params)
        return declare_own_parameters(self, PLANT_PARAMETERS, overrides, _KNOWN,
                                      "plant parameters")

    def _create_outputs(self) -> None:
        self.pubs = {topic: self.create_publisher(
                         interface.topic_class(topic), topic,
                         interface.queue_qos(topic, WRITER_QUEUE_DEPTH))
                     for topic in _SENSOR_TOPICS}
        self._reliable = list(self.pubs.values())   # the writers whose readers we wait for
        if self.sim_time:
            self.pubs[interface.CLOCK] = self.create_publisher(Clock, interface.CLOCK, 10)
        self.streams = PlantStreams(self.pubs)
        self.pub_diag = self.create_publisher(DiagnosticArray, interface.DIAGNOSTICS, 10)

    def _create_inputs(self) -> None:
        # commands are taken between batches of ticks (not executor callbacks): a timer
        # callback may run many ticks, and a command must act at the tick it arrived for
        self._commands = [(RawReader.for_topic(self, topic), queue) for topic, queue in (
            (interface.MOTOR_VOLTAGE, self.rig.command), (interface.HOLD_LOWER, self.rig.hold),
            (interface.KICK_LOWER, self.rig.kick))]
        self.create_service(Trigger, interface.RESET, self._on_reset)
        self.create_service(SetBool, interface.SET_LATERAL_FIXED, self._on_set_lateral)

    def _create_pacing(self, own: dict) -> None:
        followers = None
        peers = {topic: pub.get_subscription_count for topic, pub in self.pubs.items()
                 if topic != interface.CLOCK}
        if self.sim_time:
            # only the newest stamp matters: depth 1
            readers = {topic: RawReader.for_topic(self, topic, depth=1) for topic in
                       (t.strip() for t in own["pace_topic"].split(",")) if topic}
            peers.update({topic: r.publisher_count for topic, r in readers.items()})
            followers = Followers(list(readers.values()), own["max_ahead"],
                                  lambda text: self.get_logger().warning(
                                      text, throttle_duration_sec=10.0))
        gate = parse_subscriber_gate(own["wait_for_subscribers"], peers)
        self.gate = StartGate(gate)     # real time too: a bag holds the run from its start
        self.schedule = TickSchedule(
            self.sim_time, own["real_time_factor"], followers,
            lambda: wait_for_acks(self._reliable, ACK_TIMEOUT_S),
            lambda text: self.get_logger().warning(text, throttle_duration_sec=5.0))

    def _remake_timer(self) -> None:
        self.destroy_timer(self._timer)
        self._timer = self.create_timer(self.schedule.timer_period(self.rig.rate),
                                        self._on_timer)

    # ------------------------------------------------------------------ ticks
    def _on_timer(self) -> None:
        is_open, said = self.gate.poll()
        if said:
            self._say(said[0], said[1])
            self.schedule.reanchor(self.rig.t)
        if not is_open:
            return
        if self._pending_config is not None:
            self._apply_config(self._pending_config)
        try:
            self._take_commands()
            for n in self.schedule.batches(self.rig):
                self._take_commands()
                samples = self.rig.advance(n, true_state=self.publish_true)
                for notice in samples.notices:
                    self._say(notice.level, notice.text)
                self.streams.publish(samples)
        except Exception as exc:  # noqa: BLE001 - the node keeps serving (docs/robustness.md)
            # RigPlant trips itself on a numerical failure; anything else trips it here
            notice = self.rig.trip(f"{type(exc).__name__} in the tick: {exc}")
            self.get_logger().error(notice.text)
        if self.status.state == "starting" and self.rig.n_ticks:
            self.status.set("ready", model=self.rig.params.model, t=self.rig.t)

    def _take_commands(self) -> None:
        """Queue the commands that arrived, each topic in order, at the current time."""
        for reader, queue in self._commands:
            for *_, data in reader.take():
                try:
                    queue(self.rig.t, deserialize_message(data, Float64).data)
                except CommandRejected as exc:
                    if exc.notice.kind == "voltage_rejected":
                        self.get_logger().warning(exc.notice.text, throttle_duration_sec=1.0)
                    else:
                        self._say(exc.notice.level, exc.notice.text)

    def _say(self, level: str, text: str) -> None:
        # one call site per severity: rclpy refuses a severity change at a call site
        if level == "info":
            self.get_logger().info(text)
        elif level == "warning":
            self.get_logger().warning(text)
        else:
            self.get_logger().error(text)

    def close(self) -> None:
        """On shutdown (drill_rig.runner): say so, then wait, at most
        CLOSE_ACK_TIMEOUT_S in all, until every subscriber has what was published."""
        self.status.set("stopping")
        wait_for_acks(self._reliable, CLOSE_ACK_TIMEOUT_S, shared=True)

    # ------------------------------------------------------------------ services
    def _on_reset(self, request, response):
        response.success, response.message = True, self.rig.reset()
        self.get_logger().info(response.message)
        return response

    def _on_set_lateral(self, request, response):
        try:
            response.success, response.message = True, self.rig.set_lateral(request.data)
            self.get_logger().info(response.message)
        except InputError as exc:
            response.success, response.message = False, str(exc)
            self.get_logger().warning(response.message)
        return response

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, parameters) -> SetParametersResult:
        rig = {p.name: p.value for p in parameters if p.name in PARAMETER_NAMES}
        own = {p.name: p.value for p in parameters if p.name in _NODE_ROWS}
        for p in parameters:
            if p.name not in _KNOWN and p.name != "use_sim_time":
                reason = (f"unknown parameter {p.name!r} = {p.value!r}: neither a rig "
                          "parameter (drill_sim RigParameters) nor one of the plant's "
                          f"({', '.join(_NODE_ROWS)})")
                self.get_logger().warning(f"rejected: {reason}")
                return SetParametersResult(successful=False, reason=reason)
        try:
            for name, value in own.items():
                check_node_value(_NODE_ROWS[name], value, "set_parameters")
                if name == "config" and value:
                    load_parameters(value)          # refuse a bad file now, with its message
            new = rig_changes(self.rig.params, rig) if rig else None
        except (ParameterError, InputError) as exc:
            self.get_logger().warning(f"rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        if "sim_time" in own and own["sim_time"] != self.sim_time:
            return SetParametersResult(successful=False, reason="sim_time is fixed at start-up")
        if new is not None:
            self.get_logger().info(self.rig.set_parameters(
                new, lateral_changed="lateral_fixed" in rig))
        self._apply_node_parameters(own)
        return SetParametersResult(successful=True)

    def _apply_node_parameters(self, own: dict) -> None:
        if "rate" in own and own["rate"] != self.rig.rate:
            self.rig.set_rate(own["rate"])
            self.schedule.reanchor(self.rig.t)
            self._remake_timer()
        if "command_timeout" in own:
            self.rig.command_timeout = own["command_timeout"]
        if "real_time_factor" in own and own["real_time_factor"] != self.schedule.factor \
                and self.sim_time:
            self.schedule.set_factor(float(own["real_time_factor"]), self.rig.t)
            self._remake_timer()
        if "publish_true_state" in own:
            self.publish_true = bool(own["publish_true_state"])
        if own.get("config"):
            self._pending_config = own["config"]

    def _apply_config(self, config: str) -> None:
        """Set every rig parameter from ``config`` (atomically, through the callback)."""
        self._pending_config = None
        try:
            params = load_parameters(config)
        except ParameterError as exc:
            self.get_logger().error(f"config {config!r}: {exc}")
            return
        result = self.set_parameters_atomically(
            [Parameter(n, value=ros_value(n, getattr(params, n))) for n in PARAMETER_NAMES])
        if result.successful:
            self.get_logger().info(f"loaded config {config!r}: model {params.model}")
        else:
            self.get_logger().error(f"config {config!r} rejected: {result.reason}")

    # ------------------------------------------------------------------ diagnostics
    def _publish_diagnostics(self) -> None:
        s = self.rig.status()
        now = time.monotonic()
        wall, ticks, t = now - self._stats[0], s.n_ticks - self._stats[1], s.t - self._stats[2]
        self._stats = (now, s.n_ticks, s.t)
        if wall <= 0:
            return
        rtf = t / wall
        level, message = DiagnosticStatus.OK, "running"
        if not self.sim_time and rtf < 0.95:
            level, message = DiagnosticStatus.WARN, "slower than real time"
        if s.timed_out:
            level, message = DiagnosticStatus.WARN, "command timed out: 0 V"
        if s.fault:
            level, message = DiagnosticStatus.ERROR, s.fault
        values = {
            "rate_hz": f"{ticks / wall:.1f}", "rate_setpoint_hz": f"{self.rig.rate:g}",
            "real_time_factor": f"{rtf:.3f}", "sim_time_s": f"{s.t:.3f}",
            "stick_upper": str(s.stick_upper).lower(), "stick_lower": str(s.stick_lower).lower(),
            "lateral_fixed": str(s.lateral_fixed).lower(), "held": str(s.held).lower(),
            "applied_voltage": f"{s.applied_voltage:g}",
            "commanded_voltage": f"{s.commanded_voltage:g}", "model": s.model,
            "mode": "sim_time" if self.sim_time else "real_time",
            "fault": s.fault,
        }
        status = DiagnosticStatus(level=level, name=self.get_fully_qualified_name(),
                                  message=message, hardware_id="drill_rig simulated rig",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(round(s.t * 1e9), 10**9)
        self.pub_diag.publish(msg)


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
    args, ros_args = parse_node_args(parser(), argv)
    try:
        overrides = command_line_values(args, _NODE_ROWS, ("real_time_factor", "rate",
                                                           "command_timeout"))
        params = load_parameters(args.config) if args.config else RigParameters()
    except ParameterError as exc:
        return error_exit(exc)
    if args.sim_time:
        overrides["sim_time"] = True
    if args.config:
        overrides["config"] = args.config
    if args.sim_time or any("sim_time:=true" in a.lower() for a in ros_args):
        use_profile()      # unpaced sim time waits for acknowledgements: fast heartbeats
    # the events executor: the pace subscription delivers one message per filtered sample,
    # more than the single-threaded executor dispatches at simulated-time rates
    return run_node(lambda: PlantNode(params, overrides), "drill_rig_plant", ros_args,
                    executor="events")


__all__ = ["APPLIED_KEEPALIVE_S", "PLANT_PARAMETERS", "PlantNode", "main", "parser",
           "parse_subscriber_gate"]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
