"""ROS parameters of the plant from :class:`drill_sim.model.parameters.RigParameters`.

Every field of ``RigParameters`` becomes a ROS parameter of the same name, declared with a
``ParameterDescriptor`` built from the field's metadata
(:data:`drill_sim.model.parameters.PARAMETERS`: description with the unit and thesis
reference, type, a range where one exists, the registered friction laws), so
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

import argparse
import array
import math
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from drill_sim.model.parameters import (
    PARAMETER_NAMES,
    PARAMETERS,
    ParameterError,
    RigParameters,
    parameters_from_mapping,
)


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
    """The ``ParameterDescriptor`` of one RigParameters field, from its metadata
    (:data:`drill_sim.model.parameters.PARAMETERS`)."""
    ParameterDescriptor, ParameterType, FloatingPointRange, IntegerRange = _ros()
    info = PARAMETERS[name]
    d = ParameterDescriptor(name=name, description=info.description)
    if info.kind == "list":
        # a double array (also when empty: see declare_rig_parameters); the integer and
        # empty arrays the command line and parameter files give are converted
        # (as_declared_type)
        d.type = ParameterType.PARAMETER_DOUBLE_ARRAY
        d.additional_constraints = "list of numbers"
    elif info.kind == "choice":
        d.type = ParameterType.PARAMETER_STRING
        d.additional_constraints = "one of " + "|".join(info.options())
    elif info.kind == "bool":
        d.type = ParameterType.PARAMETER_BOOL
    elif info.kind == "int":
        d.type = ParameterType.PARAMETER_INTEGER
        d.integer_range = [IntegerRange(from_value=0, to_value=2 ** 31 - 1, step=1)]
    else:
        d.type = ParameterType.PARAMETER_DOUBLE
        if info.plausible is not None:
            # the plausible range of the metadata (ROS ranges include the edges)
            lo, hi = info.plausible
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
        elif info.bound is not None:
            # ROS ranges include the edge: drill_sim rejects 0 where it must be > 0,
            # with its own message
            d.floating_point_range = [FloatingPointRange(from_value=0.0, to_value=math.inf,
                                                         step=0.0)]
        if info.bound is not None:
            d.additional_constraints = info.bound
    return d


def as_declared_type(param, declared: int):
    """``param`` (an rclpy Parameter) converted to the ROS type ``declared`` where the
    ``ros2`` tools and parameter files give another type for a value the node accepts:
    an integer for a double (``-p J_u:=1``, ``ros2 param set /plant J_u 1``), an integer
    array for a double array (``[1, 2]``), an empty array of any type for an empty double
    array (``[]``: rcl's YAML parser has no type for it and gives NOT_SET, ``ros2 param
    set`` a bool array). Anything else is returned as it is (the type check refuses it
    with ROS's own message)."""
    from rclpy.parameter import Parameter

    t, value = param.type_, param.value
    if declared == Parameter.Type.DOUBLE.value and t == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(value))
    if declared == Parameter.Type.DOUBLE_ARRAY.value and t != Parameter.Type.DOUBLE_ARRAY:
        if t == Parameter.Type.NOT_SET or (t.name.endswith("_ARRAY") and len(value) == 0):
            return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY, [])
        if t == Parameter.Type.INTEGER_ARRAY:
            return Parameter(param.name, Parameter.Type.DOUBLE_ARRAY,
                             [float(v) for v in value])
    return param


def _coerce_override(node, name: str, declared: int) -> None:
    """The start-up value (``-p``, ``--params-file``) of ``name`` as_declared_type."""
    overrides = node._parameter_overrides
    if name in overrides:
        overrides[name] = as_declared_type(overrides[name], declared)


def accept_cli_types(node) -> None:
    """Convert, before rclpy's type check, what ``ros2 param set``/``load`` send for a
    declared parameter (:func:`as_declared_type`); call after declaring."""
    def convert(parameters):
        return [as_declared_type(p, node.describe_parameter(p.name).type)
                if node.has_parameter(p.name) else p for p in parameters]

    node.add_pre_set_parameters_callback(convert)


def ros_value(name: str, value: Any) -> Any:
    """A RigParameters value as a ROS parameter value (tuples become lists of floats)."""
    if PARAMETERS[name].kind == "list":
        return [float(v) for v in value]
    return value


def from_ros_value(name: str, value: Any) -> Any:
    """A ROS parameter value as drill_sim expects it (arrays become lists)."""
    info = PARAMETERS.get(name)
    is_list = info is not None and info.kind == "list"
    if is_list and value is not None and not isinstance(value, (str, bytes)):
        try:
            return list(value)
        except TypeError:
            return value
    return value


def declare_rig_parameters(node, params: RigParameters) -> None:
    """Declare every RigParameters field on ``node`` with ``params`` as defaults.

    Overrides given on the command line (``-p``, ``--params-file``) win over the
    defaults, as for every ROS parameter, converted as :func:`as_declared_type` does;
    read the result with :func:`read_rig_parameters`. The list parameters are declared
    as double arrays, also when empty (rclpy would type an empty default as a byte
    array: ``ros2 param get`` said "Byte values are: []").
    """
    from rclpy.parameter import Parameter

    for name in PARAMETER_NAMES:
        d = rig_descriptor(name)
        _coerce_override(node, name, d.type)
        if PARAMETERS[name].kind != "list":
            node.declare_parameter(name, ros_value(name, getattr(params, name)), d)
            continue
        override = node._parameter_overrides.get(name)
        value = (override.value if override is not None
                 else ros_value(name, getattr(params, name)))
        node.declare_parameter(name, Parameter.Type.DOUBLE_ARRAY, d, ignore_override=True)
        if isinstance(value, (list, tuple, array.array)) and all(
                isinstance(v, float) for v in value):
            node.set_parameters([Parameter(name, Parameter.Type.DOUBLE_ARRAY, list(value))])
        else:       # a string or a mixed list: drill_sim's message names it
            raise ParameterError(f"parameter {name!r} = {value!r}: expected a list of "
                                 "numbers")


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
        _coerce_override(node, row.name, d.type)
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


def declare_own_parameters(node, rows: Sequence[NodeParam], overrides: Mapping[str, Any],
                           known: Sequence[str], source: str,
                           ignore: Sequence[str] = ()) -> dict[str, Any]:
    """Declare a node's own parameters (``rows``, defaults replaced by the command line's
    ``overrides``), refuse a ``-p``/``--params-file`` name outside ``known`` (and
    ``ignore``), and return the values as read and checked."""
    rows = [replace(r, default=overrides.get(r.name, r.default)) for r in rows]
    declare_node_parameters(node, rows)
    accept_cli_types(node)
    unknown = [n for n in unknown_overrides(node, known) if n not in ignore]
    if unknown:
        raise ParameterError(f"unknown parameter {unknown[0]!r} (known: {', '.join(known)})")
    return read_node_parameters(node, rows, source=source)


# ------------------------------------------------------------------------ argv helpers
def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(the node's own options, the ``--ros-args ...`` part including the flag)."""
    argv = list(argv)
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        return argv[:i], argv[i:]
    return argv, []


def parse_node_args(parser: argparse.ArgumentParser,
                    argv: Sequence[str] | None = None) -> tuple[argparse.Namespace, list[str]]:
    """(the node's own options parsed by ``parser``, the ``--ros-args ...`` part) of
    ``argv`` (default: the process's command line)."""
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    return parser.parse_args(own), ros_args


__all__ = ["rig_descriptor", "declare_rig_parameters", "declare_own_parameters",
           "read_rig_parameters", "rig_changes", "NodeParam", "declare_node_parameters",
           "check_node_value", "read_node_parameters", "as_declared_type",
           "accept_cli_types", "unknown_overrides", "split_ros_args",
           "parse_node_args",
           "ros_value", "from_ros_value", "ParameterError"]
