"""The plant node: the simulated rig, voltage in, sensor topics out.

    drill-rig plant [--config torsional|full|FILE] [--sim-time] [--lockstep]
                    [--real-time-factor X] [--rate HZ]
                    [--ros-args -p NAME:=VALUE ... --params-file FILE]

An rclpy node around :class:`drill_sim.rig.plant.RigPlant` (the amplifier, hold and
kick, the streaming simulator, the sensors). Every ``1/rate`` seconds of plant time it
publishes (names from :mod:`drill_rig.interface`, all relative, so a namespace gives a
second rig), stamped with the time of the sample (see Time below):

* ``joint_states``: encoder angles of ``upper_disc``/``lower_disc``, quantised (section 3.1),
  effort = [the voltage applied at that tick, 0.0];
* ``lateral_displacement``: LVDT readings x0, y0 in the fixed frame with noise (m);
* ``brake_force``: force.x = brake-sensor force (N), torque.z = T_flb (N m);
* ``joint_states_true``: the simulator's exact state (angles, speeds, lateral x, y), with
  ``publish_true_state`` (off by default: the rig has no such sensor);
* ``applied_voltage``: the voltage the amplifier applies (after saturation / timeout),
  at the tick it changes, at least every APPLIED_KEEPALIVE_S of plant time, and at once
  to a new subscriber (a zero-order hold of it is the applied voltage of every tick);
* ``~/status``: starting, ready, stopping (:mod:`drill_rig.transport.status`).

Commands: ``motor_voltage`` (saturated at ``voltage_limit``, NaN/inf rejected with a
warning) and ``joint_commands`` (sensor_msgs/JointState, name ``upper_disc``, effort
[V], stamp = the sample it answers; NaN/inf or beyond ``voltage_limit`` rejected naming
the value, the last valid command kept; :mod:`drill_rig.transport.commands`); the
voltage falls to 0 V after ``command_timeout`` seconds of plant time without one.
Each is dated by when it came and acts from the tick after that: a stamped one from the
tick after its sample (if that tick is already computed, at the next one, counted late),
``motor_voltage`` from the tick after its reception (real time, paced simulated time) or
after the tick at which it is taken (unpaced, lock-step). ``joint_states`` carries the
voltage applied at each tick as its effort. ``hold_lower`` (hold the lower disc for that
many seconds, figure 4.18c), ``kick_lower`` (add that many rad/s to omega_l), services
``reset`` (Trigger: back to rest) and ``set_lateral_fixed`` (SetBool: fix/release the x/y
constraints, figure 5.22).

Time (:mod:`drill_rig.transport.pacing`): in real-time mode (the default) the ticks
(one per batch while a stamped controller answers, the commands taken before each;
the plant waits for an answer it expects, :class:`AnswerPattern`, until the next tick is
ANSWER_BEHIND ticks overdue) follow the
node's ROS clock (the system clock, or ``/clock`` under ``use_sim_time``, which
the plant then waits for, saying so) and the stamps are that clock (epoch + plant time,
``stamp_epoch_ns`` on ``~/status`` and ``/diagnostics``). In simulated-time mode
(``sim_time:=true``) the node is the ``/clock`` source (its timers are steady, whatever
``use_sim_time`` says; ``/clock`` at most ``clock_hz`` times per second of plant and of
wall-clock time), stamps are plant time, and it runs at ``real_time_factor``
times real time, or, with 0 (the default), as fast as its reliable subscribers
acknowledge and its followers (``pace_topic``) keep up. In both modes
``wait_for_subscribers`` holds the plant's time at 0 until named peers have matched
(:mod:`drill_rig.transport.gate`), so a recorder started beside it has the first sample.
Lock-step (``lockstep:=true``, :mod:`drill_rig.transport.lockstep`): after each control
period's sample the plant waits for every registered controller's answer.

Every rig parameter of :class:`drill_sim.model.parameters.RigParameters` is a ROS parameter
and can be changed at run time; the model is rebuilt keeping the state. Setting
``config`` loads all rig parameters of another file at once. ``/diagnostics`` (about
1 Hz) reports the achieved rate, the real-time factor, the stick state of both discs,
the lateral constraints, the applied voltage and the command counts (received, applied,
superseded, rejected, late) and registered controllers.
"""

from __future__ import annotations

import argparse
import math
import sys
import textwrap
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as Clock_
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
from drill_rig.transport.commands import (
    AnswerPattern,
    Arrivals,
    CommandRefused,
    JointCommandDecoder,
    VoltageDecoder,
)
from drill_rig.transport.fastdds import use_profile
from drill_rig.transport.gate import START_WAIT_S, StartGate, parse_subscriber_gate
from drill_rig.transport.lockstep import CommandWait, Registry
from drill_rig.transport.pacing import BATCH_WALL_S, Followers, TickSchedule
from drill_rig.transport.plant_streams import APPLIED_KEEPALIVE_S, CLOCK_HZ, PlantStreams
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
    NodeParam("command_timeout", 1.0, "plant seconds without a voltage command "
              "(motor_voltage, joint_commands) after which the voltage falls to 0 V "
              "(0 = never)", minimum=0.0),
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
    NodeParam("clock_hz", CLOCK_HZ, "sim-time mode: the most /clock messages per second "
              "of plant time and per second of wall-clock time (at a high real-time factor "
              "the clock steps further; tools such as ros2 topic echo keep up with ~100 Hz)",
              minimum=0.0, exclusive_minimum=True, maximum=10000.0),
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
    NodeParam("lockstep", False, "lock-step mode (implies sim_time): after each control "
              "period's sample the plant waits until every registered controller has "
              "answered it (joint_commands stamped with that sample, or motor_voltage); a "
              "controller registers by answering", read_only=True),
    NodeParam("lockstep_period", 0.0, "lock-step: the controllers' control period, plant s "
              "(0 = every tick): the plant waits after the samples k with k % "
              "round(lockstep_period * rate) == 0", minimum=0.0),
    NodeParam("lockstep_timeout", 1.0, "lock-step: wall s the plant waits for an answer; a "
              "registered controller that does not answer in time is reported and dropped "
              "(the command timeout then brings 0 V), a new command publisher that has not "
              "answered yet is waited for this long, then the plant runs free until it "
              "answers", minimum=0.0, exclusive_minimum=True),
)
_NODE_ROWS = {row.name: row for row in PLANT_PARAMETERS}
_KNOWN = PARAMETER_NAMES + tuple(_NODE_ROWS)
#: our writers keep more than interface.SENSOR_QUEUE_DEPTH: in sim time 1000 samples
#: are a fraction of a second, and an unacknowledged sample pushed out of a KEEP_LAST
#: writer is lost for a subscriber descheduled that long
WRITER_QUEUE_DEPTH = 10_000
#: our voltage command readers keep this many untaken commands (the table's depth is 10)
COMMAND_QUEUE_DEPTH = 1000
ACK_TIMEOUT_S = 2.0        # unpaced sim time: longest wait for each writer's subscribers
CLOSE_ACK_TIMEOUT_S = 3.0  # on shutdown: longest wait until the subscribers have it all
DIAGNOSTICS_PERIOD_S = 1.0  # wall clock
#: real time, paced simulated time: the plant waits for an answer it expects until the
#: next tick is ANSWER_BEHIND ticks overdue (so a controller's hiccup of up to that long
#: loses no answer), further behind for ANSWER_CATCHING_UP of a tick (a round trip, so
#: the answers keep acting at their ticks while the plant catches up)
ANSWER_BEHIND = 20.0
ANSWER_CATCHING_UP = 0.5
#: plant s after a joint_commands publisher matched in which its first answer is expected
FIRST_ANSWER_S = 0.1
#: plant s since a stamped controller's last answer while it counts as answering
ANSWERING_S = 1.0
#: wall s between takes of hold_lower and kick_lower (a person's commands, dated when
#: taken; a take per tick costs a lock-step plant a tenth of its rate)
PERTURBATION_POLL_S = 0.005
#: lock-step: wall s after the start gate opened before the first tick, so that both
#: ends of each match (ours and the controller's) are in place for the first sample
LOCKSTEP_SETTLE_S = 0.25
_SENSOR_TOPICS = (interface.JOINT_STATES, interface.LATERAL_DISPLACEMENT, interface.BRAKE_FORCE,
                  interface.TRUE_STATE, interface.APPLIED_VOLTAGE)


class PlantNode(Node):
    """The plant node; ``rig`` is its :class:`~drill_sim.rig.plant.RigPlant`."""

    def __init__(self, params: RigParameters, overrides: dict | None = None,
                 node_name: str = "plant"):
        # undeclared names reach _on_set_parameters, which refuses them by name
        super().__init__(node_name, allow_undeclared_parameters=True)
        own = self._declare_parameters(params, overrides or {})
        self.lockstep = bool(own["lockstep"])
        self.sim_time = bool(own["sim_time"]) or self.lockstep
        self.publish_true = bool(own["publish_true_state"])
        self.rig = RigPlant(read_rig_parameters(self, source="plant parameters"),
                            rate=own["rate"], command_timeout=own["command_timeout"])
        self._lockstep_period = float(own["lockstep_period"])
        self._pending_config: str | None = None
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # the ticks never follow the node's ROS clock in sim time (we are the /clock
        # source): steady timers, whatever use_sim_time says (issue: waiting on ourselves)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.use_sim_time = bool(self.get_parameter("use_sim_time").value)
        self._create_outputs()
        self.streams.clock_hz = own["clock_hz"]
        self._create_inputs()
        self._create_pacing(own)
        self._timer = self.create_timer(self.schedule.timer_period(self.rig.rate),
                                        self._on_timer, clock=self._steady)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=self._steady)
        self._stats = (time.monotonic(), 0, 0.0)   # wall, ticks, plant time
        factor = self.schedule.factor
        mode = ("lock-step simulated time" if self.lockstep else
                f"simulated time at {factor:g}x" if self.sim_time and factor > 0 else
                "simulated time, as fast as the subscribers keep up" if self.sim_time
                else "real time on /clock (use_sim_time)" if self.use_sim_time
                else "real time")
        self.mode = mode
        self.status = StatusPublisher(self, "starting", **self._status_detail())
        self.get_logger().info(f"plant: model {self.rig.params.model}, "
                               f"{self.rig.rate:g} Hz, {mode}")
        if self.sim_time and self.use_sim_time:
            self.get_logger().info(
                "plant: use_sim_time is true but this plant is the /clock source (sim_time): "
                "it steps on its own simulation and publishes /clock, it does not wait for it")
        self._waiting_for_clock = False
        self._started = False            # the first open timer callback anchors the clock

    def _status_detail(self, **more) -> dict:
        detail = {"model": self.rig.params.model, "mode": self.mode, "rate_hz": self.rig.rate,
                  "lockstep": self.lockstep, "stamp_epoch_ns": self.streams.epoch_ns}
        detail.update(more)
        return detail

    # ------------------------------------------------------------------ wiring
    def _declare_parameters(self, params: RigParameters, overrides: dict) -> dict:
        """Declare the rig's and the node's parameters; the node's values. A ``config``
        given as a ROS parameter (``-p config:=full``, a launch file's
        ``parameters=[{"config": ...}]``, a dump) gives the defaults of the rig
        parameters, as ``--config`` does; rig parameters given beside it win."""
        config = self._parameter_overrides.get("config")
        if config is not None and isinstance(config.value, str) and config.value:
            params = load_parameters(config.value, ignore=_NODE_ROWS)
            overrides = {**overrides, "config": config.value}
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
            self.pubs[interface.CLOCK] = self.create_publisher(Clock_, interface.CLOCK, 10)
        self.streams = PlantStreams(self.pubs)
        self.pub_diag = self.create_publisher(DiagnosticArray, interface.DIAGNOSTICS, 10)

    def _create_inputs(self) -> None:
        # commands are taken between batches of ticks (not executor callbacks): a timer
        # callback may run many ticks, and each command is dated by when it came (its
        # stamp, its reception), so it acts at its own tick
        # a deep queue: a 1 kHz controller answers a batch of samples in a burst, and a
        # KEEP_LAST reader drops the oldest of what it has not taken yet
        self._joint_commands = RawReader.for_topic(self, interface.JOINT_COMMANDS,
                                                   depth=COMMAND_QUEUE_DEPTH)
        self._motor_voltage = RawReader.for_topic(self, interface.MOTOR_VOLTAGE,
                                                  depth=COMMAND_QUEUE_DEPTH)
        self._joint_decoder = JointCommandDecoder()
        self.arrivals = Arrivals()
        self.answers = AnswerPattern()
        self._state_readers = 0          # joint_states readers, at the last _per_tick
        self._command_writers = 0        # joint_commands publishers, the same
        self._per_tick_until = 0         # tick index: ticks one at a time until then
        self._first_answer = (0, 0)      # tick indices: a first answer expected between
        self._voltage_decoder = VoltageDecoder()
        self._perturbations = [(RawReader.for_topic(self, topic), queue) for topic, queue in (
            (interface.HOLD_LOWER, self.rig.hold), (interface.KICK_LOWER, self.rig.kick))]
        self._perturbations_taken = -math.inf   # wall s
        self._command_wait = CommandWait(self, (self._joint_commands, self._motor_voltage))
        self.last_joint_command: bytes | None = None   # the last valid one taken
        self._refused: dict[str, float] = {}            # reason -> wall s of its warning
        self.create_service(Trigger, interface.RESET, self._on_reset)
        self.create_service(SetBool, interface.SET_LATERAL_FIXED, self._on_set_lateral)

    def _create_pacing(self, own: dict) -> None:
        followers = None
        self._paced_on_commands = False
        peers = {topic: pub.get_subscription_count for topic, pub in self.pubs.items()
                 if topic != interface.CLOCK}
        if self.sim_time:
            # only the newest stamp matters: depth 1
            readers = {topic: (_CommandFollower(self) if topic == interface.JOINT_COMMANDS
                               else RawReader.for_topic(self, topic, depth=1)) for topic in
                       (t.strip() for t in own["pace_topic"].split(",")) if topic}
            peers.update({topic: r.publisher_count for topic, r in readers.items()})
            self._paced_on_commands = (interface.JOINT_COMMANDS in readers
                                       and self.schedule_factor(own) == 0)
            followers = Followers(list(readers.values()), own["max_ahead"],
                                  lambda text: self.get_logger().warning(
                                      text, throttle_duration_sec=10.0))
        gate = parse_subscriber_gate(own["wait_for_subscribers"], peers)
        if self.lockstep:
            # the clock stays at 0 until a controller can hear and answer
            gate.setdefault(interface.JOINT_STATES,
                            (self.pubs[interface.JOINT_STATES].get_subscription_count, 1))
            gate[f"{interface.JOINT_COMMANDS}|{interface.MOTOR_VOLTAGE}"] = (
                self._command_publishers, 1)
        self.gate = StartGate(gate)     # real time too: a bag holds the run from its start
        self._settle_until = 0.0
        self.registry = Registry(own["lockstep_timeout"], self._report_drop)
        # real time: the ticks follow the node's ROS clock (system time, or /clock under
        # use_sim_time), and the stamps are that clock's: epoch + plant time
        clock = None if self.sim_time else (lambda: self.get_clock().now().nanoseconds)
        self.schedule = TickSchedule(
            self.sim_time, self.schedule_factor(own), followers,
            lambda: wait_for_acks(self._reliable, ACK_TIMEOUT_S),
            lambda text: self.get_logger().warning(text, throttle_duration_sec=5.0),
            **({"clock_ns": clock} if clock else {}))
        self.streams.epoch_ns = self._epoch_said = self.schedule.epoch_ns

    def schedule_factor(self, own: dict) -> float:
        """The real-time factor the schedule runs at (lock-step: 0, unpaced)."""
        return 0.0 if self.lockstep else float(own["real_time_factor"])

    def _command_publishers(self) -> int:
        return self._joint_commands.publisher_count() + self._motor_voltage.publisher_count()

    def _remake_timer(self) -> None:
        self.destroy_timer(self._timer)
        self._timer = self.create_timer(self.schedule.timer_period(self.rig.rate),
                                        self._on_timer, clock=self._steady)

    def _reanchor(self) -> None:
        self.schedule.reanchor(self.rig.t)
        self._epoch_changed()

    def _epoch_changed(self) -> None:
        """Real time: a new epoch (re-anchored) goes on ~/status."""
        if self._epoch_said != self.schedule.epoch_ns:
            self.streams.epoch_ns = self._epoch_said = self.schedule.epoch_ns
            self.status.set(self.status.state, **self._status_detail(t=self.rig.t))

    # ------------------------------------------------------------------ ticks
    def _clock_running(self) -> bool:
        """Real time under use_sim_time: False (saying so once) until a /clock source
        has set the node's clock; then anchor the ticks on it."""
        if self.sim_time or not self.use_sim_time:
            return True
        if self.get_clock().now().nanoseconds > 0:
            if self._waiting_for_clock:
                self._waiting_for_clock = False
                self._reanchor()
                self.get_logger().info("plant: /clock is running; the ticks follow it")
            return True
        if not self._waiting_for_clock:
            self._waiting_for_clock = True
            why = ("waiting for /clock: use_sim_time is true and this plant is not the clock "
                   "source (sim_time is false); start a clock source (a sim-time plant, "
                   "drill-rig play) or drop use_sim_time")
            self.get_logger().warning(f"plant: {why}")
            self.status.set("starting", **self._status_detail(waiting_for=why))
        return False

    def _on_timer(self) -> None:
        if not self._clock_running():
            return
        is_open, said = self.gate.poll()
        if said:
            self._say(said[0], said[1])
        if is_open and not self._started:
            # the clock starts now, not at construction: the node's start-up (spin, the
            # garbage collector's freeze) would otherwise be a lag caught up at once
            self._started = True
            self._reanchor()
            if self.lockstep:
                self._settle_until = time.monotonic() + LOCKSTEP_SETTLE_S
        if not is_open or time.monotonic() < self._settle_until:
            return
        if self._pending_config is not None:
            self._apply_config(self._pending_config)
        try:
            if self.lockstep:
                self._run_lockstep()
            else:
                self._run_batches()
        except Exception as exc:  # noqa: BLE001 - the node keeps serving (docs/robustness.md)
            # RigPlant trips itself on a numerical failure; anything else trips it here
            notice = self.rig.trip(f"{type(exc).__name__} in the tick: {exc}")
            self.get_logger().error(notice.text)
        if self.status.state == "starting" and self.rig.n_ticks:
            self.status.set("ready", **self._status_detail(t=self.rig.t))

    def _run_batches(self) -> None:
        """The ticks the schedule (drill_rig.transport.pacing) allows now; paced on a
        stamped controller (pace_topic joint_commands), wait for its answers on the
        command subscriptions within BATCH_WALL_S instead of returning at once."""
        start = time.monotonic()
        epoch = self.schedule.epoch_ns
        while True:
            self._take_commands()
            for n in self.schedule.batches(self.rig, per_tick=self._per_tick()):
                self._take_commands()
                if self.schedule.factor > 0:
                    self._await_answer()
                self._publish(self.rig.advance(n, true_state=self.publish_true))
            left = BATCH_WALL_S - (time.monotonic() - start)
            if not self._paced_on_commands or left <= 0 or \
                    not self.schedule.blocked(self.rig.t):
                break
            self._command_wait.wait(min(left, 0.005))
        if self.schedule.epoch_ns != epoch:     # the lag was dropped
            self._epoch_changed()

    def _per_tick(self) -> bool:
        """Run the ticks one at a time (paced modes): while a stamped controller answers,
        a joint_commands publisher is matched, or for ANSWERING_S after a new reader of
        joint_states matched (a controller's first answers can come before its publisher
        is matched here; in chunks of ticks they would act at one tick). A new
        joint_commands publisher opens FIRST_ANSWER_S in which its first answer is
        expected to every later sample (:meth:`_expects`)."""
        k = self._tick_index(self.rig.t)
        window = round(ANSWERING_S * self.rig.rate)
        readers = self.streams.subscribers(interface.JOINT_STATES)
        writers = self._joint_commands.publisher_count()
        if readers > self._state_readers:
            self._per_tick_until = k + window
        if writers > self._command_writers:
            self._first_answer = (k, k + round(FIRST_ANSWER_S * self.rig.rate))
        self._state_readers, self._command_writers = readers, writers
        return (k < self._per_tick_until or writers > 0
                or self.answers.answering(k, window))

    def _expects(self, k: int) -> tuple[bool, bool]:
        """(an answer to sample ``k`` is expected and has not come, it would be the
        first): the AnswerPattern's expectation, or, before any answer, a new
        joint_commands publisher's first answer, to the samples published after it
        matched (within FIRST_ANSWER_S)."""
        if self.answers.last is not None:
            return self.answers.expects(k), False
        after, until = self._first_answer
        return after < k < until and self._command_writers > 0, True

    def _await_answer(self) -> None:
        """Real time and paced simulated time: wait for the answer expected to the last
        sample (:meth:`_expects`) until the next tick is ANSWER_BEHIND ticks overdue, and
        further behind for ANSWER_CATCHING_UP of a tick: an answer delayed by a hiccup of
        the controller (or of the plant, which then computes its ticks back to back)
        would otherwise act a tick late and be superseded. A plant further behind still
        catches up (at least 1 / ANSWER_CATCHING_UP ticks per tick of wall time, less the
        ticks' own cost), so that waiting for a slow controller never grows into a lag.
        A first answer is waited for at most ANSWER_CATCHING_UP of a tick (the
        controller may not hear the samples yet), never past the bound."""
        rig = self.rig
        k = self._tick_index(rig.t)
        expected, first = self._expects(k)
        if not expected:
            return
        tick_wall = 1.0 / (rig.rate * self.schedule.factor)
        budget = self.schedule.due_in(rig.t + 1.0 / rig.rate) + ANSWER_BEHIND * tick_wall
        grace = ANSWER_CATCHING_UP * tick_wall
        deadline = time.monotonic() + (min(budget, grace) if first else max(budget, grace))
        while self._expects(k)[0]:
            left = deadline - time.monotonic()
            if left <= 0 or not self._command_wait.wait(left):
                return
            self._take_commands()

    def _publish(self, samples) -> None:
        for notice in samples.notices:
            self._say(notice.level, notice.text)
        self.streams.epoch_ns = self.schedule.epoch_ns   # a lag dropped in this batch
        self.streams.publish(samples)
        if len(samples):
            self.arrivals.published(float(samples.t[-1]))

    def _control_ticks(self) -> int:
        """Lock-step: ticks per control period (N)."""
        return max(1, round(self._lockstep_period * self.rig.rate))

    def _tick_index(self, t: float) -> int:
        """k of the tick at plant time ``t`` (k / rate after the start, in sim time)."""
        return round(t * self.rig.rate)

    def _run_lockstep(self) -> None:
        """Lock-step (drill_rig.transport.lockstep): a control period of ticks, publish,
        wait for the registered controllers' answers to its last sample; at most
        BATCH_WALL_S per callback (the executor serves services and parameters between)."""
        start = time.monotonic()
        registry, rig = self.registry, self.rig
        taken = False              # the commands were taken since the last tick
        while True:
            if not taken:
                self._take_commands()
            taken = False
            if not registry.ready(self._command_publishers):
                left = BATCH_WALL_S - (time.monotonic() - start)
                if left <= 0:
                    return
                if self._command_wait.wait(min(left, registry.time_left())):
                    self._take_commands()
                taken = True
                continue
            if time.monotonic() - start >= BATCH_WALL_S or self.schedule.blocked(rig.t):
                return
            n = self._control_ticks()
            n -= self._tick_index(rig.t) % n
            self._publish(rig.advance(n, true_state=self.publish_true))
            self.schedule.published(n)
            registry.start(self._tick_index(rig.t))
            # the registered controllers' answers come a round trip later: wait for them
            # (the wait set returns at once if one is there) instead of taking now
            taken = registry.count > 0

    def _report_drop(self, text: str) -> None:
        self.get_logger().warning(text)

    def _take_commands(self) -> None:
        """Queue the commands that arrived, each dated by when it came: joint_commands at
        the sample it answers (its stamp), motor_voltage at the tick of its reception
        (real time, paced simulated time) or now (unpaced and lock-step), the
        perturbations now."""
        rig = self.rig
        awaiting = self.registry.awaiting
        for publisher, _, data in self._joint_commands.take_from():
            try:
                stamp_ns, u = self._joint_decoder.decode(data, rig.params.voltage_limit)
            except CommandRefused as exc:
                rig.refuse()
                self._warn_refused(f"{exc}; keeping {rig.amplifier.command:g} V")
                if awaiting is not None:
                    self.registry.answer(publisher, awaiting)   # it answered, if badly
                continue
            t = rig.tick_at_or_before((stamp_ns - self.streams.epoch_ns) * 1e-9)
            rig.command(t, u)
            self.answers.answered(self._tick_index(t))
            self.last_joint_command = data
            if self.lockstep:
                self.registry.answer(publisher, self._tick_index(t))
        for publisher, received_ns, data in self._motor_voltage.take_from():
            t = self._arrival(received_ns)
            try:
                rig.command(t, self._voltage_decoder.decode(data))
            except CommandRejected as exc:
                self.get_logger().warning(exc.notice.text, throttle_duration_sec=1.0)
            if awaiting is not None:
                self.registry.answer(publisher, awaiting)
        now = time.monotonic()
        if now - self._perturbations_taken < PERTURBATION_POLL_S:
            return
        self._perturbations_taken = now
        for reader, queue in self._perturbations:
            for *_, data in reader.take():
                try:
                    queue(rig.t, self._voltage_decoder.decode(data))
                except CommandRejected as exc:
                    self._say(exc.notice.level, exc.notice.text)

    def _warn_refused(self, text: str) -> None:
        """A refused command's warning, at most once a second per reason (the text up to
        its value), so that each kind of bad value is named."""
        reason = text.split(" = ")[0] + text.split(" rejected")[1][:12] \
            if " rejected" in text else text
        now = time.monotonic()
        if now - self._refused.get(reason, -math.inf) >= 1.0:
            self._refused[reason] = now
            self.get_logger().warning(text)

    def _arrival(self, received_ns: int) -> float:
        """The tick of a motor_voltage (plant time, s): in real time and paced simulated
        time the last tick published before its reception (Arrivals); unpaced and
        lock-step, the tick at which it is taken."""
        rig = self.rig
        if self.schedule.factor == 0:
            return rig.t
        t = self.arrivals.tick_before(received_ns)
        return rig.t if t is None else t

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
        self.arrivals.clear()
        self.answers.clear()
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
                    load_parameters(value, ignore=_NODE_ROWS)  # refuse a bad file now
            new = rig_changes(self.rig.params, rig) if rig else None
        except (ParameterError, InputError) as exc:
            self.get_logger().warning(f"rejected: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        for name in ("sim_time", "lockstep"):
            if name in own and own[name] != getattr(self, name):
                return SetParametersResult(successful=False,
                                           reason=f"{name} is fixed at start-up")
        if new is not None:
            self.get_logger().info(self.rig.set_parameters(
                new, lateral_changed="lateral_fixed" in rig))
        self._apply_node_parameters(own)
        for p in parameters:
            if p.name == "use_sim_time":     # real time: follow /clock from now on (or not)
                self.use_sim_time = bool(p.value)
        return SetParametersResult(successful=True)

    def _apply_node_parameters(self, own: dict) -> None:
        if "rate" in own and own["rate"] != self.rig.rate:
            self.rig.set_rate(own["rate"])
            self.arrivals.clear()
            self.answers.clear()
            self._reanchor()
            self._remake_timer()
        if "command_timeout" in own:
            self.rig.command_timeout = own["command_timeout"]
        if "lockstep_period" in own:
            self._lockstep_period = float(own["lockstep_period"])
        if "lockstep_timeout" in own:
            self.registry.timeout = float(own["lockstep_timeout"])
        if "real_time_factor" in own and own["real_time_factor"] != self.schedule.factor \
                and self.sim_time and not self.lockstep:
            self.schedule.set_factor(float(own["real_time_factor"]), self.rig.t)
            self._remake_timer()
        if "clock_hz" in own:
            self.streams.clock_hz = own["clock_hz"]
        if "publish_true_state" in own:
            self.publish_true = bool(own["publish_true_state"])
        if own.get("config"):
            self._pending_config = own["config"]

    def _apply_config(self, config: str) -> None:
        """Set every rig parameter from ``config`` (atomically, through the callback)."""
        self._pending_config = None
        try:
            params = load_parameters(config, ignore=_NODE_ROWS)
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
        if self.registry.last_drop:
            level, message = DiagnosticStatus.WARN, self.registry.last_drop
        if self._waiting_for_clock:
            level, message = DiagnosticStatus.WARN, "waiting for /clock (use_sim_time)"
        if s.fault:
            level, message = DiagnosticStatus.ERROR, s.fault
        counts = self.rig.counts
        values = {
            "rate_hz": f"{ticks / wall:.1f}", "rate_setpoint_hz": f"{self.rig.rate:g}",
            "real_time_factor": f"{rtf:.3f}", "sim_time_s": f"{s.t:.3f}",
            "stick_upper": str(s.stick_upper).lower(), "stick_lower": str(s.stick_lower).lower(),
            "lateral_fixed": str(s.lateral_fixed).lower(), "held": str(s.held).lower(),
            "applied_voltage": f"{s.applied_voltage:g}",
            "commanded_voltage": f"{s.commanded_voltage:g}", "model": s.model,
            "mode": "lockstep" if self.lockstep else "sim_time" if self.sim_time
            else "real_time",
            "commands_received": str(counts.received), "commands_applied": str(counts.applied),
            "commands_superseded": str(counts.superseded),
            "commands_rejected": str(counts.rejected), "commands_late": str(counts.late),
            "lockstep": str(self.lockstep).lower(), "controllers": str(self.registry.count),
            "controllers_dropped": str(self.registry.dropped),
            "voltage_limit": f"{self.rig.params.voltage_limit:g}",
            "command_timeout": f"{self.rig.command_timeout:g}",
            "stamp_epoch_ns": str(self.streams.epoch_ns),
            "fault": s.fault,
        }
        status = DiagnosticStatus(level=level, name=self.get_fully_qualified_name(),
                                  message=message, hardware_id="drill_rig simulated rig",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
            self.streams.epoch_ns + round(s.t * 1e9), 10**9)
        self.pub_diag.publish(msg)


class _CommandFollower:
    """joint_commands as a pace topic (``pace_topic:=joint_commands``, unpaced simulated
    time): the stamp of the last valid command the plant has taken, so the plant stays at
    most max_ahead ahead of its stamped controller (below one tick: it waits for each
    answer) from t = 0 on. Taking the commands here, not from a reader of its own, the
    pace never lets a tick run before the command that allowed it is queued."""

    from_start = True

    def __init__(self, node: PlantNode) -> None:
        self._node = node
        self.topic = interface.JOINT_COMMANDS

    def publisher_count(self) -> int:
        return self._node._joint_commands.publisher_count()

    def take_latest(self) -> bytes | None:
        self._node._take_commands()
        data, self._node.last_joint_command = self._node.last_joint_command, None
        return data


# ---------------------------------------------------------------------- command line
def parameter_help() -> str:
    """The node parameters of PLANT_PARAMETERS, one paragraph each (for --help)."""
    lines = ["node parameters (--ros-args -p NAME:=VALUE; defaults in brackets):"]
    for row in PLANT_PARAMETERS:
        default = str(row.default).lower() if isinstance(row.default, bool) else \
            repr(row.default) if isinstance(row.default, str) else f"{row.default:g}"
        flags = " (read-only: fixed at start-up)" if row.read_only else ""
        lines.append(textwrap.fill(f"{row.name} [{default}]: {row.description}{flags}",
                                   width=88, initial_indent="  ", subsequent_indent="      "))
    return "\n".join(lines)


def parser() -> argparse.ArgumentParser:
    limits = ", ".join(f"{name} {load_parameters(name).voltage_limit:g} V"
                       for name in ("torsional", "full"))
    p = CommandParser(
        prog="drill-rig plant", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="The simulated drill-string rig: motor_voltage or joint_commands in, "
        "encoder/LVDT/brake-force topics out.",
        epilog=textwrap.fill(
            "Commands: motor_voltage (std_msgs/Float64, V) is saturated at +-voltage_limit "
            f"(the amplifier's range, a rig parameter: {limits}); joint_commands "
            "(sensor_msgs/JointState, name [upper_disc], effort [V], stamp = the sample "
            "answered) beyond it is rejected; after command_timeout plant seconds without "
            "a command the voltage falls to 0 V. ROS options follow --ros-args: -p "
            "NAME:=VALUE for any rig parameter (T_sl, added_mass, voltage_limit, ...) or "
            "node parameter, --params-file FILE, -r __ns:=/rig2.", width=88)
        + "\n\n" + parameter_help())
    p.add_argument("--config", help="rig config: torsional, full or a YAML file "
                   "(ROS 2 parameter layout)")
    p.add_argument("--sim-time", action="store_true", help="simulated-time mode (publishes "
                   "/clock)")
    p.add_argument("--lockstep", action="store_true", help="lock-step simulated time: wait "
                   "for the controllers' answers (parameter lockstep)")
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
        params = (load_parameters(args.config, ignore=_NODE_ROWS) if args.config
                  else RigParameters())
    except ParameterError as exc:
        return error_exit(exc)
    if args.sim_time:
        overrides["sim_time"] = True
    if args.lockstep:
        overrides["lockstep"] = True
    if args.config:
        overrides["config"] = args.config
    if args.sim_time or args.lockstep or any(
            flag in a.lower() for a in ros_args for flag in ("sim_time:=true",
                                                              "lockstep:=true")):
        use_profile()      # unpaced sim time waits for acknowledgements: fast heartbeats
    # the events executor: the pace subscription delivers one message per filtered sample,
    # more than the single-threaded executor dispatches at simulated-time rates
    return run_node(lambda: PlantNode(params, overrides), "drill_rig_plant", ros_args,
                    executor="events")


__all__ = ["APPLIED_KEEPALIVE_S", "PLANT_PARAMETERS", "PlantNode", "main", "parser",
           "parse_subscriber_gate"]


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
