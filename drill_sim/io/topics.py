"""The rig's topics: names, message types and joint names, without ROS.

One place for what the plant, filter, experiment, recorder and bag reading agree on
(``drill_rig.interface`` adds the rclpy QoS profiles).
All names are relative, so pushing a node into a namespace (``--ros-args -r __ns:=/rig2``)
gives a second rig; ``/clock`` and ``/diagnostics`` are the only absolute names.

Units are SI at every topic (rad, rad/s, m, N, N m, V, s), as in ``drill_sim``.
"""

from __future__ import annotations

# --- commands into the plant -------------------------------------------------------
#: std_msgs/Float64, motor voltage in V (saturated at voltage_limit; NaN/inf rejected)
MOTOR_VOLTAGE = "motor_voltage"
#: std_msgs/Float64, hold the lower disc still for this many seconds (figure 4.18)
HOLD_LOWER = "hold_lower"
#: std_msgs/Float64, change omega_l by this many rad/s (a velocity kick)
KICK_LOWER = "kick_lower"
#: std_srvs/Trigger: back to rest (all angles, speeds and lateral state 0)
RESET = "reset"
#: std_srvs/SetBool: data=True fixes the x/y constraints, False releases them (fig. 5.22)
SET_LATERAL_FIXED = "set_lateral_fixed"

# --- what the plant publishes (stamped with the simulation time) --------------------
#: sensor_msgs/JointState, names JOINTS, position = encoder angles (quantised, rad)
JOINT_STATES = "joint_states"
#: geometry_msgs/Vector3Stamped, x = x0, y = y0: LVDT displacements in the fixed frame (m)
LATERAL_DISPLACEMENT = "lateral_displacement"
#: geometry_msgs/WrenchStamped, force.x = brake friction force (N) at r_brake,
#: torque.z = T_flb (N m): what the brake's force sensor reads (section 3.1)
BRAKE_FORCE = "brake_force"
#: sensor_msgs/JointState, names JOINTS + LATERAL_JOINTS: the simulator's true state
#: (position/velocity, no quantisation or noise) -- for tests and analysis, not for
#: controllers that should see what the rig's sensors see
TRUE_STATE = "joint_states_true"
#: std_msgs/Float64: the voltage the amplifier actually applies (after saturation / timeout),
#: sent at the tick it changes and at least every 0.1 s of plant time (plant.APPLIED_KEEPALIVE_S)
APPLIED_VOLTAGE = "applied_voltage"

# --- what the filter publishes ------------------------------------------------------
#: sensor_msgs/JointState, names JOINTS, position (rad) and velocity (rad/s): numerical
#: differentiation + causal 200 rad/s low-pass of the encoder angles, as on the rig
JOINT_STATES_FILTERED = "joint_states_filtered"
#: sensor_msgs/JointState, names LATERAL_FILTERED_NAMES, position = 5 Hz low-passed
#: x0, y0 and the radial displacement r = sqrt(x0^2 + y0^2) (m)
LATERAL_FILTERED = "lateral_filtered"

# --- what the experiment publishes (drill_rig.nodes.experiment) --------------------------
#: std_msgs/String, one JSON object per step event ("step_start", "record_start",
#: "step_end" with the CSV row, "lead_in", "done", "error"; fields namespace, step,
#: voltage, direction, t = plant time in s), so a bag can be cut into steps
EXPERIMENT_EVENT = "experiment_event"
#: sensor_msgs/JointState, header only: the plant time (stamp) of the last sample the
#: experiment has processed. In unpaced simulated time the plant paces on it (as on the
#: filter's output), so commands reach the plant at the plant time they were meant for
EXPERIMENT_PROGRESS = "experiment_progress"

# --- absolute topics ----------------------------------------------------------------
CLOCK = "/clock"            # rosgraph_msgs/Clock (simulated-time mode)
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray

JOINTS = ("upper_disc", "lower_disc")
LATERAL_JOINTS = ("lateral_x", "lateral_y")
LATERAL_FILTERED_NAMES = ("x0", "y0", "r")

#: topics a recorder takes by default (relative to its namespace)
RECORDED_TOPICS = (
    MOTOR_VOLTAGE, APPLIED_VOLTAGE, JOINT_STATES, LATERAL_DISPLACEMENT, BRAKE_FORCE,
    TRUE_STATE, JOINT_STATES_FILTERED, LATERAL_FILTERED,
)

#: depth of the KEEP_LAST queues of the 1 kHz sensor streams: deep enough that a
#: subscriber that falls behind by a second loses nothing (reliable delivery)
SENSOR_QUEUE_DEPTH = 1000

#: std_msgs/String, one JSON object {"node", "state", "detail"}, latched
#: (transient-local, depth 1): each node's own readiness (drill_rig.transport.status)
STATUS = "~/status"
#: the states a node reports on STATUS, in the order of a normal life
STATUS_STATES = ("starting", "ready", "stopping")
