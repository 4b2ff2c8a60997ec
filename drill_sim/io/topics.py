"""The rig's topics: one table of names, message types, QoS, publishers, fields, layouts.

:data:`TOPICS` holds one :class:`Topic` row per topic the plant, filter, experiment,
recorder, player and bag reading agree on; everything else derives from it: the name
constants below (``MOTOR_VOLTAGE``, ``JOINT_STATES``, ...), ``drill_rig.interface``'s rclpy
QoS profiles, the recorder's and player's types and QoS, the CDR byte templates of
``drill_rig.transport.cdr`` (from :attr:`Topic.layout`) and the columns
:func:`drill_sim.io.bags.read_record` takes (from :attr:`Field.record`). Adding a topic is
one row here (plus a codec in ``drill_rig.transport.cdr`` if its layout is new).

All names are relative, so pushing a node into a namespace (``--ros-args -r __ns:=/rig2``)
gives a second rig; ``/clock`` and ``/diagnostics`` are the only absolute names, and
``~/status`` is private to each node. No ROS import here: the core reads bags with it.

Units are SI at every topic (rad, rad/s, m, N, N m, V, s), as in ``drill_sim``.
"""

from __future__ import annotations

from dataclasses import dataclass

RELIABILITIES = ("reliable", "best_effort")
DURABILITIES = ("volatile", "transient_local")


@dataclass(frozen=True)
class QoS:
    """A topic's QoS as plain data: KEEP_LAST ``depth``, reliability, durability
    (``drill_rig.interface.qos_profile`` makes the rclpy QoSProfile)."""

    depth: int
    reliability: str = "reliable"
    durability: str = "volatile"

    def __post_init__(self) -> None:
        if not (isinstance(self.depth, int) and self.depth >= 1):
            raise ValueError(f"QoS depth {self.depth!r}: must be an integer >= 1")
        if self.reliability not in RELIABILITIES:
            raise ValueError(f"QoS reliability {self.reliability!r}: not one of "
                             f"{RELIABILITIES}")
        if self.durability not in DURABILITIES:
            raise ValueError(f"QoS durability {self.durability!r}: not one of {DURABILITIES}")


#: depth of the KEEP_LAST queues of the 1 kHz sensor streams: deep enough that a
#: subscriber that falls behind by a second loses nothing (reliable delivery)
SENSOR_QUEUE_DEPTH = 1000
#: the sensor streams: reliable, KEEP_LAST with a deep queue
SENSOR_QOS = QoS(depth=SENSOR_QUEUE_DEPTH)
#: commands (voltage, perturbations): reliable, the last 10
COMMAND_QOS = QoS(depth=10)
#: the experiment's events: reliable, transient-local, the last 100 (a late recorder
#: still gets them)
EVENT_QOS = QoS(depth=100, durability="transient_local")
#: latched state: reliable, transient-local, the last message only
LATCHED_QOS = QoS(depth=1, durability="transient_local")
#: /clock and /diagnostics: rclpy's default depth 10, reliable
DEFAULT_QOS = QoS(depth=10)


@dataclass(frozen=True)
class Field:
    """One value a topic carries: where it sits in the message, its unit and meaning.

    ``path``: ``"data"``, a dotted attribute path (``"vector.x"``, ``"wrench.force.x"``)
    or, in a JointState, (``"position"``|``"velocity"``|``"effort"``, joint name).
    ``record``: the :class:`drill_sim.io.bags.RigRecord` attribute that
    :func:`~drill_sim.io.bags.read_record` fills from it (None: not in the record).
    """

    path: str | tuple[str, str]
    unit: str
    meaning: str
    record: str | None = None


@dataclass(frozen=True)
class Layout:
    """A fixed CDR layout: ``codec`` names the byte template of ``drill_rig.transport.cdr``
    ("joint_state", "vector3_stamped", "wrench_stamped", "float64"); a JointState has
    fixed ``names`` and ``position``/``velocity``/``effort`` arrays of these lengths;
    ``frame_id``: the header's frame (one of FRAMES) of a stamped message."""

    codec: str
    names: tuple[str, ...] = ()
    position: int = 0
    velocity: int = 0
    effort: int = 0
    frame_id: str = ""


@dataclass(frozen=True)
class Legacy:
    """An older message type of a topic that bags recorded before it changed, with the
    fields the record reads from it (``drill_sim.io.bags`` reads both)."""

    msgtype: str
    fields: tuple[Field, ...]


@dataclass(frozen=True)
class Topic:
    """One row of the topic table (see the module docstring).

    ``name``: relative (in the node's namespace), absolute (``/clock``) or private
    (``~/status``); ``msgtype``: e.g. "std_msgs/msg/Float64"; ``publisher``: who publishes
    it; ``carries``: what it means, ``fields`` the values in it; ``layout``: the fixed
    CDR layout the rig publishes it with (None: built by rclpy); ``recorded``: a
    recorder takes it by default.
    """

    name: str
    msgtype: str
    qos: QoS
    publisher: str
    carries: str
    fields: tuple[Field, ...] = ()
    layout: Layout | None = None
    recorded: bool = False
    legacy: tuple[Legacy, ...] = ()

    def fields_of(self, msgtype: str) -> tuple[Field, ...]:
        """The fields of the topic carried as ``msgtype`` (its own, or a legacy type's)."""
        if msgtype == self.msgtype:
            return self.fields
        for old in self.legacy:
            if old.msgtype == msgtype:
                return old.fields
        raise KeyError(f"topic {self.name!r} is never {msgtype!r} (it is {self.msgtype!r})")

    def msgtypes(self) -> tuple[str, ...]:
        """The message types a bag may hold the topic as (its own first)."""
        return (self.msgtype, *(old.msgtype for old in self.legacy))

    @property
    def private(self) -> bool:
        """A node's own topic (``~/...``), one per node rather than one per rig."""
        return self.name.startswith("~")


#: the frames of the stamped topics (header.frame_id): the rig's fixed frame, in which
#: the encoders measure the disc angles (about its vertical z axis) and the LVDTs the lower
#: disc's displacement (x, y horizontal); and the brake's frame at the brake pad (x along
#: the friction force on the lower disc's rim, z the disc axis), in which the brake force
#: and torque are given
RIG_BASE = "rig_base"
BRAKE = "brake"
FRAMES = (RIG_BASE, BRAKE)

JOINTS = ("upper_disc", "lower_disc")
LATERAL_JOINTS = ("lateral_x", "lateral_y")
#: the joint names of lateral_filtered as bags before the Vector3Stamped hold it
LATERAL_FILTERED_NAMES = ("x0", "y0", "r")


def _per_joint(seq: str, joints, unit: str, meaning: str, record=None) -> tuple[Field, ...]:
    """One Field per joint of a JointState array ``seq`` (``record``: names, or None)."""
    records = record or (None,) * len(joints)
    return tuple(Field((seq, j), unit, f"{meaning} ({j})", r) for j, r in zip(joints, records))


_FLOAT64 = Layout("float64")

TOPICS_TABLE: tuple[Topic, ...] = (
    # --- commands into the plant ---------------------------------------------------
    Topic("motor_voltage", "std_msgs/msg/Float64", COMMAND_QOS, "experiment or a controller",
          "the motor voltage to apply (saturated at voltage_limit; NaN/inf rejected)",
          (Field("data", "V", "commanded motor voltage", "u"),), _FLOAT64, recorded=True),
    Topic("joint_commands", "sensor_msgs/msg/JointState", COMMAND_QOS, "a controller",
          "the motor voltage answering one sample: name [upper_disc], effort [V], stamp = "
          "the stamp of the joint_states sample it answers (acts from the next tick on; the "
          "pairing of ros2_control's topic-based hardware interface)",
          (Field(("effort", "upper_disc"), "V", "commanded motor voltage"),),
          Layout("joint_state", JOINTS[:1], effort=1), recorded=True),
    Topic("speed_setpoint", "std_msgs/msg/Float64", COMMAND_QOS, "experiment or a user",
          "the speed set-point of the controller node's law",
          (Field("data", "rad/s", "speed set-point"),), _FLOAT64, recorded=True),
    Topic("hold_lower", "std_msgs/msg/Float64", COMMAND_QOS, "experiment",
          "hold the lower disc still for this many seconds (thesis figure 4.18)",
          (Field("data", "s", "hold duration"),), _FLOAT64),
    Topic("kick_lower", "std_msgs/msg/Float64", COMMAND_QOS, "experiment",
          "change omega_l by this much (a velocity kick)",
          (Field("data", "rad/s", "velocity change of the lower disc"),), _FLOAT64),
    # --- what the plant publishes (stamped with the simulation time, bar the voltage) -
    Topic("applied_voltage", "std_msgs/msg/Float64", SENSOR_QOS, "plant",
          "the voltage the amplifier actually applies (after saturation / timeout), sent at "
          "the tick it changes and at least every 0.1 s of plant time",
          (Field("data", "V", "applied motor voltage", "u"),), _FLOAT64, recorded=True),
    Topic("joint_states", "sensor_msgs/msg/JointState", SENSOR_QOS, "plant",
          "encoder angles (quantised), names JOINTS; effort [the voltage applied at this "
          "tick (V), 0.0] (the lower disc has no actuator)",
          _per_joint("position", JOINTS, "rad", "encoder angle", ("theta_u", "theta_l"))
          + (Field(("effort", JOINTS[0]), "V", "voltage applied at the tick"),),
          Layout("joint_state", JOINTS, position=2, effort=2, frame_id=RIG_BASE),
          recorded=True),
    Topic("lateral_displacement", "geometry_msgs/msg/Vector3Stamped", SENSOR_QOS, "plant",
          "LVDT displacements x0, y0 of the lower disc in the fixed frame",
          (Field("vector.x", "m", "LVDT x0", "x0"), Field("vector.y", "m", "LVDT y0", "y0")),
          Layout("vector3_stamped", frame_id=RIG_BASE), recorded=True),
    Topic("brake_force", "geometry_msgs/msg/WrenchStamped", SENSOR_QOS, "plant",
          "what the brake's force sensor reads (thesis section 3.1)",
          (Field("wrench.force.x", "N", "brake friction force at r_brake", "brake_force"),
           Field("wrench.torque.z", "N m", "brake torque T_flb")),
          Layout("wrench_stamped", frame_id=BRAKE), recorded=True),
    Topic("joint_states_true", "sensor_msgs/msg/JointState", SENSOR_QOS, "plant",
          "the simulator's true state, names JOINTS + LATERAL_JOINTS (no quantisation or "
          "noise) -- for tests and analysis, not for controllers that should see what the "
          "rig's sensors see",
          _per_joint("position", JOINTS, "rad", "angle")
          + _per_joint("position", LATERAL_JOINTS, "m", "displacement")
          + _per_joint("velocity", JOINTS, "rad/s", "speed")
          + _per_joint("velocity", LATERAL_JOINTS, "m/s", "speed"),
          Layout("joint_state", JOINTS + LATERAL_JOINTS, position=4, velocity=4,
                 frame_id=RIG_BASE),
          recorded=True),
    # --- what the filter publishes -------------------------------------------------
    Topic("joint_states_filtered", "sensor_msgs/msg/JointState", SENSOR_QOS, "filter",
          "numerical differentiation + causal 200 rad/s low-pass of the encoder angles, as "
          "on the rig, names JOINTS",
          _per_joint("position", JOINTS, "rad", "encoder angle")
          + _per_joint("velocity", JOINTS, "rad/s", "filtered speed", ("omega_u", "omega_l")),
          Layout("joint_state", JOINTS, position=2, velocity=2, frame_id=RIG_BASE),
          recorded=True),
    Topic("lateral_filtered", "geometry_msgs/msg/Vector3Stamped", SENSOR_QOS, "filter",
          "5 Hz low-passed LVDT readings x0, y0 in the fixed frame, and in z the radial "
          "displacement r = sqrt(x0^2 + y0^2) of the lower disc (not a vertical "
          "displacement: the disc moves in the horizontal plane)",
          (Field("vector.x", "m", "low-passed x0"),
           Field("vector.y", "m", "low-passed y0"),
           Field("vector.z", "m", "radial displacement sqrt(x0^2 + y0^2)", "r")),
          Layout("vector3_stamped", frame_id=RIG_BASE), recorded=True,
          # bags recorded before: a JointState with names x0, y0, r
          legacy=(Legacy("sensor_msgs/msg/JointState",
                         (Field(("position", "x0"), "m", "low-passed x0"),
                          Field(("position", "y0"), "m", "low-passed y0"),
                          Field(("position", "r"), "m", "radial displacement", "r"))),)),
    # --- what the experiment publishes ---------------------------------------------
    Topic("experiment_event", "std_msgs/msg/String", EVENT_QOS, "experiment",
          'one JSON object per step event ("step_start", "record_start", "step_end" with '
          'the CSV row, "lead_in", "done", "error"; fields namespace, step, voltage, '
          "direction, t = plant time in s), so a bag can be cut into steps", recorded=True),
    Topic("experiment_progress", "sensor_msgs/msg/JointState", SENSOR_QOS, "experiment",
          "header only: the plant time (stamp) of the last sample the experiment has "
          "processed; in unpaced simulated time the plant paces on it"),
    # --- absolute and private topics -----------------------------------------------
    Topic("/clock", "rosgraph_msgs/msg/Clock", DEFAULT_QOS, "plant (sim time) or player",
          "the simulation time", recorded=True),
    Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", DEFAULT_QOS, "plant",
          "the plant's health (pace, amplifier state)", recorded=True),
    Topic("~/status", "std_msgs/msg/String", LATCHED_QOS, "every drill_rig node",
          'one JSON object {"node", "state", "detail"}: the node\'s own readiness '
          "(drill_rig.transport.status)"),
)

#: the table by name
TOPICS: dict[str, Topic] = {row.name: row for row in TOPICS_TABLE}
if len(TOPICS) != len(TOPICS_TABLE):
    raise ValueError("the topic table names a topic twice")


def find(topic: str) -> Topic | None:
    """The row of ``topic``: its own name, else (a namespaced name such as
    ``/rig2/joint_states``) the relative row named by its last part; None if not the rig's.
    """
    row = TOPICS.get(topic)
    if row is None and "/" in topic:
        row = TOPICS.get(topic.rsplit("/", 1)[-1])
    return row


def qos_of(topic: str) -> QoS:
    """QoS of ``topic`` (see :func:`find`); a topic not in the table gets SENSOR_QOS."""
    row = find(topic)
    return SENSOR_QOS if row is None else row.qos


# --- the names other code uses, from the table --------------------------------------
MOTOR_VOLTAGE = TOPICS["motor_voltage"].name
JOINT_COMMANDS = TOPICS["joint_commands"].name
SPEED_SETPOINT = TOPICS["speed_setpoint"].name
HOLD_LOWER = TOPICS["hold_lower"].name
KICK_LOWER = TOPICS["kick_lower"].name
JOINT_STATES = TOPICS["joint_states"].name
LATERAL_DISPLACEMENT = TOPICS["lateral_displacement"].name
BRAKE_FORCE = TOPICS["brake_force"].name
TRUE_STATE = TOPICS["joint_states_true"].name
APPLIED_VOLTAGE = TOPICS["applied_voltage"].name
JOINT_STATES_FILTERED = TOPICS["joint_states_filtered"].name
LATERAL_FILTERED = TOPICS["lateral_filtered"].name
EXPERIMENT_EVENT = TOPICS["experiment_event"].name
EXPERIMENT_PROGRESS = TOPICS["experiment_progress"].name
CLOCK = TOPICS["/clock"].name
DIAGNOSTICS = TOPICS["/diagnostics"].name
#: each node's own readiness, latched (drill_rig.transport.status)
STATUS = TOPICS["~/status"].name
#: the states a node reports on STATUS, in the order of a normal life
STATUS_STATES = ("starting", "ready", "stopping")

#: topics a recorder takes by default (the relative ones in its namespace)
RECORDED_TOPICS = tuple(row.name for row in TOPICS_TABLE if row.recorded)

# --- services (not topics: request/response, no QoS history) ------------------------
#: std_srvs/Trigger: back to rest (all angles, speeds and lateral state 0)
RESET = "reset"
#: std_srvs/SetBool: data=True fixes the x/y constraints, False releases them (fig. 5.22)
SET_LATERAL_FIXED = "set_lateral_fixed"

__all__ = ["Topic", "QoS", "Field", "Layout", "Legacy", "RIG_BASE", "BRAKE", "FRAMES",
           "TOPICS_TABLE", "TOPICS", "find", "qos_of",
           "APPLIED_VOLTAGE", "BRAKE_FORCE", "CLOCK", "COMMAND_QOS", "DEFAULT_QOS",
           "DIAGNOSTICS", "DURABILITIES", "EVENT_QOS", "EXPERIMENT_EVENT",
           "EXPERIMENT_PROGRESS", "HOLD_LOWER", "JOINTS", "JOINT_STATES",
           "JOINT_COMMANDS", "JOINT_STATES_FILTERED", "KICK_LOWER", "LATCHED_QOS",
           "LATERAL_DISPLACEMENT",
           "LATERAL_FILTERED", "LATERAL_FILTERED_NAMES", "LATERAL_JOINTS", "MOTOR_VOLTAGE",
           "RECORDED_TOPICS", "RELIABILITIES", "RESET", "SENSOR_QOS", "SENSOR_QUEUE_DEPTH",
           "SET_LATERAL_FIXED", "SPEED_SETPOINT", "STATUS", "STATUS_STATES", "TRUE_STATE"]
