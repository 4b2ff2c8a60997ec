"""The controllers' parameter file (``config/controllers.yaml``): default law and gains.

ROS 2 parameter-file layout, read as it is by the ``controller`` node (nested keys are
its parameter names, ``pi_speed.kp``) and by :func:`load_controller_config`::

    /**:
      ros__parameters:
        controller: soft_torque        # the law run unless another is asked for
        period: 0.001                  # s, control period (answers every N-th sample)
        pi_speed:    {setpoint: 5.0, ramp: 1.0, kp: -0.454, ki: 0.2, cutoff_hz: 20.0}
        soft_torque: {setpoint: 5.0, kp: 1.0, ki: 0.5, impedance: 0.06, ...}

A law's section may leave tunables out (they keep the law's defaults). Every problem
(malformed YAML, an unknown law or tunable, a value that is no finite number in the
tunable's range) is a :class:`~drill_sim.model.parameters.ParameterError` of one line
naming the file, the key and the value, as for the rig's parameter files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from drill_sim.control.laws import ControlLaw, controller_class, controller_names
from drill_sim.model.inputs import InputError
from drill_sim.model.parameters import (
    ParameterError,
    _ros_parameters,
    config_dir,
    load_yaml_file,
)

#: default control period, s (every sample of the 1 kHz plant)
DEFAULT_PERIOD = 0.001
#: file name of the shipped controllers' file in config/
CONTROLLERS_FILE = "controllers.yaml"


@dataclass
class ControllerConfig:
    """A controllers' file: ``default`` (the law name), ``period`` (s) and, per law,
    the tunables it sets (``laws[name][tunable] = value``, checked)."""

    source: str
    default: str
    period: float = DEFAULT_PERIOD
    laws: dict[str, dict[str, float]] = field(default_factory=dict)

    def make(self, name: str | None = None, period: float | None = None,
             limit: float = 5.0, **overrides) -> ControlLaw:
        """The law ``name`` (default: ``default``) with the file's tunables, then
        ``overrides``; InputError naming a bad override."""
        name = name or self.default
        cls = controller_class(name)
        values = {**self.laws.get(name, {}), **overrides}
        return cls(self.period if period is None else period, limit, **values)


def resolve_controllers(path: str | Path | None = None) -> Path:
    """The controllers' file: ``path``, or the shipped ``config/controllers.yaml``."""
    if path is not None:
        p = Path(path)
        if p.is_file():
            return p
        raise ParameterError(f"controllers file {str(path)!r} does not exist")
    d = config_dir()
    if d is None or not (d / CONTROLLERS_FILE).is_file():
        raise ParameterError(f"no shipped {CONTROLLERS_FILE} found (give the file's path)")
    return d / CONTROLLERS_FILE


def _period(value, source: str) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):
        raise ParameterError(f"{source}: period = {value!r}: must be a positive number of "
                             "seconds")
    return float(value)


def controller_config_from_mapping(values: dict, source: str = "<mapping>"
                                   ) -> ControllerConfig:
    """Check the ``ros__parameters`` mapping of a controllers' file."""
    names = controller_names()
    default, period, laws = None, DEFAULT_PERIOD, {}
    for key, value in values.items():
        if key == "controller":
            if not isinstance(value, str) or value not in names:
                raise ParameterError(f"{source}: controller = {value!r}: unknown controller "
                                     f"(known: {', '.join(names)})")
            default = value
        elif key == "period":
            period = _period(value, source)
        elif key in names:
            if not isinstance(value, dict):
                raise ParameterError(f"{source}: {key} = {value!r}: expected a mapping of "
                                     "tunable: value")
            rows = {row.name: row for row in controller_class(key).tunables}
            checked = {}
            for name, v in value.items():
                if name not in rows:
                    raise ParameterError(f"{source}: {key}.{name} = {v!r}: unknown tunable of "
                                         f"{key} (known: {', '.join(rows)})")
                try:
                    checked[name] = rows[name].check(v, key)
                except InputError as exc:
                    raise ParameterError(f"{source}: {exc}") from None
            laws[key] = checked
        else:
            raise ParameterError(f"{source}: unknown key {key!r} = {value!r} (expected "
                                 f"controller, period or a controller: {', '.join(names)})")
    if default is None:
        raise ParameterError(f"{source}: missing key 'controller' (the default law: one of "
                             f"{', '.join(names)})")
    return ControllerConfig(source, default, period, laws)


def load_controller_config(path: str | Path | None = None) -> ControllerConfig:
    """Read and check a controllers' file (default: the shipped one); see the module
    docstring. ParameterError (one line) for any problem."""
    p = resolve_controllers(path)
    source = str(p)
    doc = load_yaml_file(p)
    return controller_config_from_mapping(dict(_ros_parameters(doc, source)), source)


__all__ = ["CONTROLLERS_FILE", "ControllerConfig", "DEFAULT_PERIOD",
           "controller_config_from_mapping", "load_controller_config", "resolve_controllers"]
