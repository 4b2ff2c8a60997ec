"""ROS parameters of the plant from :class:`drill_sim.model.parameters.RigParameters`.

Every field of ``RigParameters`` becomes a ROS parameter of the same name, declared with a
``ParameterDescriptor`` (description with the unit, type, a range where one exists), so
``--ros-args -p T_sl:=0.3`` and ``--ros-args --params-file config/full.yaml`` work as for
any ROS node. Values are validated by drill_sim's own loader
(:func:`drill_sim.model.parameters.parameters_from_mapping`): a bad value gives the same message
as a bad YAML file, naming key and value.

The nodes' own parameters (rate, command timeout, ...) are described by :class:`NodeParam`
rows and declared by :func:`declare_node_parameters`; :func:`check_node_value` validates
them the same way.

Also here: splitting ``argv`` into the node's options and ``--ros-args``, and finding the
config of ``--config FILE`` (a path, or a bare name ``torsional``/``full``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from drill_sim.model.parameters import (
    FRICTION_LAWS,
    MODELS,
    PARAMETER_NAMES,
    ParameterError,
    RigParameters,
    parameters_from_mapping,
)

# name -> description with unit (the thesis symbol and equation where there is one)
RIG_DESCRIPTIONS = {
    "model": "rig model: torsional (4.1, laterally fixed) or full (5.1, with lateral motion)",
    "friction_law": "lower friction law: stribeck (4.2), coulomb, coulomb_viscous, neural (3.5)",
    "J_u": "J_u, inertia of motor + upper disc, kg m^2 (3.28)",
    "k_m": "k_m, motor constant, N m / V (3.25)",
    "T_su": "T_su, upper static friction level, N m (3.26)",
    "dT_su": "Delta T_su, asymmetry of the upper static friction, N m (3.26)",
    "b_u": "b_u, upper viscous friction, N m s / rad (3.26)",
    "db_u": "Delta b_u, asymmetry of the upper viscous friction, N m s / rad (3.26)",
    "k_theta": "k_theta, torsional stiffness of the string, N m / rad (3.33)",
    "J_A": "J_A, lower-disc inertia about its axis (torsional model), kg m^2 (3.33)",
    "J_C": "J_C, lower-disc inertia about its centre of mass (full model), kg m^2 (3.37)",
    "e": "e, eccentricity of the lower disc's centre of mass, m (3.37)",
    "m_r": "m_r, rotating mass of the lower disc, kg (3.37)",
    "m_t": "m_t, translating (non-rotating) mass, kg (3.37)",
    "k_lat": "k, lateral stiffness, N / m (table 5.1)",
    "b_lat": "b, lateral damping, N s / m (table 5.1)",
    "T_sl": "T_sl, lower static friction level (brake normal force), N m (4.2)",
    "T_cl": "T_cl, lower Coulomb friction level, N m (4.2)",
    "omega_sl": "omega_sl, Stribeck velocity, rad / s (4.2)",
    "delta_sl": "delta_sl, Stribeck shape exponent, - (4.2)",
    "b_l": "b_l, lower viscous friction, N m s / rad (4.2)",
    "nn_T": "neural friction law (3.5): node amplitudes, N m (list)",
    "nn_w": "neural friction law (3.5): node weights, s / rad (list)",
    "T_sla": "T_sla, bearing part of the lower static friction, N m (3.34)",
    "b_la": "b_la, bearing viscous friction, N m s / rad (3.34)",
    "r_brake": "lever arm of the brake force sensor, m (section 4.3.1)",
    "added_mass": "Delta m, added point mass on the lower disc, kg (5.15)",
    "added_mass_radius": "d_Delta, radius of the added mass, m (5.15)",
    "voltage_limit": "amplifier limit: commands are saturated at +- this voltage, V",
    "lateral_fixed": "full model: start with the x/y constraints fixed (figure 5.22)",
    "encoder_counts_upper": "encoder counts per upper-disc revolution (section 3.1)",
    "encoder_counts_lower": "encoder counts per lower-disc revolution (section 3.1)",
    "lvdt_noise_std": "std of the white noise on each LVDT reading x0, y0, m",
    "brake_force_noise_std": "std of the white noise on the brake force sensor, N",
    "sensor_seed": "seed of the sensor noise generator (same seed, same noise)",
}
assert set(RIG_DESCRIPTIONS) == set(PARAMETER_NAMES), "describe every RigParameters field"

# fields drill_sim requires > 0 or >= 0 (ROS ranges accept the edge; drill_sim rejects 0
# where it must be > 0, with its own message)
_POSITIVE = {"J_u", "k_m", "k_theta", "J_A", "J_C", "m_r", "k_lat", "r_brake", "omega_sl",
             "delta_sl", "voltage_limit", "encoder_counts_upper", "encoder_counts_lower"}
_NON_NEGATIVE = {"T_su", "b_u", "T_sl", "T_cl", "b_l", "e", "m_t", "b_lat", "T_sla", "b_la",
                 "added_mass", "added_mass_radius", "lvdt_noise_std", "brake_force_noise_std"}
_LISTS = {"nn_T", "nn_w"}


def _ros():
    """The rcl_interfaces message classes (imported late: this module loads without ROS)."""
    from rcl_interfaces.msg import (
        FloatingPointRange,
        IntegerRange,
        ParameterDescriptor,
        ParameterType,
    )
    return ParameterDescriptor, ParameterType, FloatingPointRange, IntegerRange


def rig_descriptor(name: str):
    """The ``ParameterDescriptor`` of one RigParameters field."""
    ParameterDescriptor, ParameterType, FloatingPointRange, IntegerRange = _ros()
    default = getattr(RigParameters, name, None)
    d = ParameterDescriptor(name=name, description=RIG_DESCRIPTIONS[name])
    if name in _LISTS:
        # an empty list has no element type in ROS: accept any array, drill_sim checks it
        d.dynamic_typing = True
        d.additional_constraints = "list of numbers"
    elif name in ("model", "friction_law"):
        d.type = ParameterType.PARAMETER_STRING
        d.additional_constraints = "one of " + "|".join(MODELS if name == "model"
                                                        else FRICTION_LAWS)
    elif isinstance(default, bool):
        d.type = ParameterType.PARAMETER_BOOL
    elif isinstance(default, int):
        d.type = ParameterType.PARAMETER_INTEGER
        d.integer_range = [IntegerRange(from_value=0, to_value=2 ** 31 - 1, step=1)]
    else:
        d.type = ParameterType.PARAMETER_DOUBLE
        if name in _POSITIVE or name in _NON_NEGATIVE:
            d.floating_point_range = [FloatingPointRange(from_value=0.0, to_value=math.inf,
                                                         step=0.0)]
            d.additional_constraints = "> 0" if name in _POSITIVE else ">= 0"
    return d


def ros_value(name: str, value: Any) -> Any:
    """A RigParameters value as a ROS parameter value (tuples become lists of floats)."""
    if name in _LISTS:
        return [float(v) for v in value]
    return value


def from_ros_value(name: str, value: Any) -> Any:
    """A ROS parameter value as drill_sim expects it (arrays become lists)."""
    if name in _LISTS and value is not None and not isinstance(value, (str, bytes)):
        try:
            return list(value)
        except TypeError:
            return value
    return value


def declare_rig_parameters(node, params: RigParameters) -> None:
    """Declare every RigParameters field on ``node`` with ``params`` as defaults.

    Overrides given on the command line (``-p``, ``--params-file``) win over the
    defaults, as for every ROS parameter; read the result with :func:`read_rig_parameters`.
    """
    for name in PARAMETER_NAMES:
        node.declare_parameter(name, ros_value(name, getattr(params, name)),
                               rig_descriptor(name))


def read_rig_parameters(node, source: str = "plant parameters") -> RigParameters:
    """The node's current rig parameters, validated by drill_sim (ParameterError if bad)."""
    values = {name: from_ros_value(name, node.get_parameter(name).value)
              for name in PARAMETER_NAMES}
    return parameters_from_mapping(values, source=source)


def rig_changes(current: RigParameters, changes: Mapping[str, Any],
                source: str = "set_parameters") -> RigParameters:
    """``current`` with ``changes`` (ROS values by name), validated by drill_sim."""
    merged = current.as_dict()
    merged.update({k: from_ros_value(k, v) for k, v in changes.items()})
    return parameters_from_mapping(merged, source=source)


# ------------------------------------------------------------- nodes' own parameters
@dataclass(frozen=True)
class NodeParam:
    """One of a node's own parameters: default, description (with unit), limits."""

    name: str
    default: Any
    description: str
    minimum: float | None = None      # inclusive
    exclusive_minimum: bool = False   # value must be > minimum
    maximum: float | None = None
    read_only: bool = False


def declare_node_parameters(node, rows: Sequence[NodeParam]) -> None:
    ParameterDescriptor, ParameterType, FloatingPointRange, IntegerRange = _ros()
    for row in rows:
        d = ParameterDescriptor(name=row.name, description=row.description,
                                read_only=row.read_only)
        if isinstance(row.default, bool):
            d.type = ParameterType.PARAMETER_BOOL
        elif isinstance(row.default, float):
            d.type = ParameterType.PARAMETER_DOUBLE
            if row.minimum is not None:
                hi = math.inf if row.maximum is None else row.maximum
                d.floating_point_range = [FloatingPointRange(from_value=float(row.minimum),
                                                             to_value=hi, step=0.0)]
        elif isinstance(row.default, int):
            d.type = ParameterType.PARAMETER_INTEGER
        elif isinstance(row.default, str):
            d.type = ParameterType.PARAMETER_STRING
        if row.exclusive_minimum:
            d.additional_constraints = f"> {row.minimum:g}"
        node.declare_parameter(row.name, row.default, d)


def command_line_values(args, rows: dict, keys) -> dict:
    """The node parameters given as ``--options`` (``args.<key>`` not None), validated by
    :func:`check_node_value`; ParameterError naming the first bad one."""
    values = {}
    for key in keys:
        value = getattr(args, key)
        if value is not None:
            values[key] = check_node_value(rows[key], value, "command line")
    return values


def check_node_value(row: NodeParam, value: Any, source: str) -> Any:
    """Validate one node parameter; ParameterError naming it and the value if bad."""
    where = f"{source}: parameter {row.name!r} = {value!r}"
    if isinstance(row.default, bool):
        if not isinstance(value, bool):
            raise ParameterError(f"{where}: expected true or false")
        return value
    if isinstance(row.default, str):
        if not isinstance(value, str):
            raise ParameterError(f"{where}: expected a string")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{where}: expected a number")
    if not math.isfinite(value):
        raise ParameterError(f"{where}: must be finite")
    if row.minimum is not None:
        if row.exclusive_minimum and not value > row.minimum:
            raise ParameterError(f"{where}: must be > {row.minimum:g}")
        if value < row.minimum:
            raise ParameterError(f"{where}: must be >= {row.minimum:g}")
    if row.maximum is not None and value > row.maximum:
        raise ParameterError(f"{where}: must be <= {row.maximum:g}")
    return value


def read_node_parameters(node, rows: Sequence[NodeParam], source: str) -> dict[str, Any]:
    return {row.name: check_node_value(row, node.get_parameter(row.name).value, source)
            for row in rows}


def unknown_overrides(node, known: Sequence[str]) -> list[str]:
    """Names given with ``-p``/``--params-file`` that the node does not declare."""
    builtin = {"use_sim_time", "start_type_description_service"}
    overrides = getattr(node, "_parameter_overrides", {}) or {}
    return [n for n in overrides if n not in known and n not in builtin
            and not n.startswith("qos_overrides.")]


# ------------------------------------------------------------------------ argv helpers
def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the node's own options, the ``--ros-args ...`` part including the flag)."""
    argv = list(argv)
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        return argv[:i], argv[i:]
    return argv, []


__all__ = ["RIG_DESCRIPTIONS", "rig_descriptor", "declare_rig_parameters",
           "read_rig_parameters", "rig_changes", "NodeParam", "declare_node_parameters",
           "check_node_value", "read_node_parameters", "unknown_overrides", "split_ros_args",
           "ros_value", "from_ros_value", "ParameterError"]
