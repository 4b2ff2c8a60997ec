"""Rig parameters: one frozen dataclass, one loader that validates every file.

The YAML files in ``config/`` use the ROS 2 parameter-file layout::

    /**:                      # or a node name, e.g. plant
      ros__parameters:
        model: torsional
        J_u: 0.4765
        ...

so the ROS plant node reads the same files. Parameter names are the thesis
symbols in snake_case (``dT_su`` is Delta T_su, ``k_lat``/``b_lat`` are the
lateral k and b of table 5.1). All values are SI: kg m^2, N m, N m s/rad, m,
kg, N/m, N s/m, V.

Sources: table 4.1 (torsional, lateral fixed), table 5.1 (torsional + lateral),
(3.34) bearing friction, (5.15) added mass, section 3.1 sensors.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


class ParameterError(ValueError):
    """A parameter file or override is unusable; the message names key and value."""


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e-5`` and ``1.0e5`` as floats.

    PyYAML follows YAML 1.1, where a float needs a dot and a signed exponent, so
    ``2e-5`` would be the string '2e-5'; the ROS 2 parameter parser (and YAML 1.2)
    read it as a number, and so must the core, since both read the same files.
    """


def _mapping_without_duplicates(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"parameter {key!r} appears twice (lines {seen[key] + 1} and "
                f"{key_node.start_mark.line + 1})", key_node.start_mark)
        seen[key] = key_node.start_mark.line
    return loader.construct_mapping(node, deep=deep)


# a key given twice would silently keep the last value: refuse it
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                        _mapping_without_duplicates)
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


MODELS = ("torsional", "full")
FRICTION_LAWS = ("stribeck", "coulomb", "coulomb_viscous", "neural")


@dataclass(frozen=True)
class RigParameters:
    """All parameters of the rig model, SI units.

    ``J_A`` is used by the torsional model (4.1); ``J_C, e, m_r, m_t, k_lat,
    b_lat`` by the full model (5.1). ``added_mass`` (Delta m, kg) placed at
    ``added_mass_radius`` (d_Delta, m) changes e, m_r, J_C as (5.15); read the
    effective values through :meth:`effective`.
    """

    model: str = "torsional"
    friction_law: str = "stribeck"
    # upper part: DC motor + upper disc (3.25), (3.28)
    J_u: float = 0.4765          # kg m^2
    k_m: float = 4.3228          # N m / V
    T_su: float = 0.37975        # N m
    dT_su: float = -0.00575      # N m
    b_u: float = 2.4245          # N m s / rad
    db_u: float = -0.0084        # N m s / rad
    # string and lower disc (3.33), (3.37), (3.38)
    k_theta: float = 0.0775      # N m / rad
    J_A: float = 0.0414          # kg m^2, about the geometric centre A
    J_C: float = 0.0412          # kg m^2, about the centre of mass C
    e: float = 0.00489           # m
    m_r: float = 9.9137          # kg
    m_t: float = 3.3202          # kg
    k_lat: float = 2974.25       # N / m
    b_lat: float = 25.0          # N s / m
    # lower friction, Stribeck law (4.2)
    T_sl: float = 0.2781         # N m, static level (stick interval half-width)
    T_cl: float = 0.0473         # N m, Coulomb level
    omega_sl: float = 1.4302     # rad / s, Stribeck velocity
    delta_sl: float = 2.0575     # -, Stribeck shape
    b_l: float = 0.0105          # N m s / rad, viscous
    # neural-network law (3.5): T_cl(w) = T_sl + sum nn_T_i tanh(nn_w_i |w|) + b_l |w|
    nn_T: tuple[float, ...] = ()  # N m
    nn_w: tuple[float, ...] = ()  # s / rad
    # bearing part of the lower friction (3.31), (3.34); brake radius (section 4.3.1)
    T_sla: float = 0.0171        # N m
    b_la: float = 0.0092         # N m s / rad
    r_brake: float = 0.042       # m
    # extra unbalance (5.15)
    added_mass: float = 0.0      # kg
    added_mass_radius: float = 0.1  # m
    # amplifier
    voltage_limit: float = 5.0   # V
    # full model only: start with the x/y constraints fixed (figure 5.22)
    lateral_fixed: bool = False
    # sensors (section 3.1)
    encoder_counts_upper: float = 54934.26   # counts per upper-disc revolution, 4*1000*3969/289
    encoder_counts_lower: float = 40000.0    # counts per lower-disc revolution
    lvdt_noise_std: float = 2.0e-5           # m, white noise on x0, y0
    brake_force_noise_std: float = 0.0       # N
    sensor_seed: int = 0

    # ------------------------------------------------------------------ derived
    @property
    def e_eff(self) -> float:
        """e_Delta of (5.15), m."""
        return (self.m_r * self.e + self.added_mass_radius * self.added_mass) / (
            self.m_r + self.added_mass)

    @property
    def m_r_eff(self) -> float:
        """m_r_Delta of (5.15), kg."""
        return self.m_r + self.added_mass

    @property
    def J_C_eff(self) -> float:
        """J_C_Delta of (5.15), kg m^2."""
        return self.J_C + self.added_mass_radius ** 2 * self.added_mass

    @property
    def J_A_eff(self) -> float:
        """Inertia of the lower disc about its axis when laterally fixed, kg m^2.

        Torsional model: J_A plus the added point mass, as in (3.30).
        Full model with the constraints fixed: J_C + m_r e^2, i.e. (3.23) read
        backwards with the (5.15) values, so that fixing the constraints of the
        full model gives exactly the torsional equations.
        """
        if self.model == "full":
            return self.J_C_eff + self.m_r_eff * self.e_eff ** 2
        return self.J_A + self.added_mass_radius ** 2 * self.added_mass

    @property
    def T_su_pos(self) -> float:
        """Upper static level for positive torque, T_cu(0+) = T_su + dT_su (3.26)."""
        return self.T_su + self.dT_su

    @property
    def T_su_neg(self) -> float:
        """Upper static level for negative torque, T_cu(0-) = T_su - dT_su (3.26)."""
        return self.T_su - self.dT_su

    @property
    def u_Ep(self) -> float:
        """(4.7): below this voltage no positive-velocity equilibrium exists, V."""
        return (self.T_su_pos + self.T_sl) / self.k_m

    @property
    def u_En(self) -> float:
        """(4.11): above this voltage no negative-velocity equilibrium exists, V."""
        return -(self.T_su_neg + self.T_sl) / self.k_m

    def replace(self, **changes: Any) -> RigParameters:
        """A validated copy with some values changed (same rules as a file)."""
        merged = self.as_dict()
        merged.update(changes)
        return parameters_from_mapping(merged, source="replace()")

    def as_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["nn_T"] = list(self.nn_T)
        out["nn_w"] = list(self.nn_w)
        return out


_FIELDS = {f.name: f for f in dataclasses.fields(RigParameters)}
_STRING_KEYS = {"model": MODELS, "friction_law": FRICTION_LAWS}
_LIST_KEYS = {"nn_T", "nn_w"}
_BOOL_KEYS = {"lateral_fixed"}
_INT_KEYS = {"sensor_seed"}
_POSITIVE = {"J_u", "k_m", "k_theta", "J_A", "J_C", "m_r", "k_lat", "r_brake",
             "omega_sl", "delta_sl", "voltage_limit", "encoder_counts_upper",
             "encoder_counts_lower"}
_NON_NEGATIVE = {"T_su", "b_u", "T_sl", "T_cl", "b_l", "e", "m_t", "b_lat", "T_sla",
                 "b_la", "added_mass", "added_mass_radius", "lvdt_noise_std",
                 "brake_force_noise_std"}
# keys whose absence from a file is an error, per model
REQUIRED = {
    "torsional": ("J_u", "k_m", "T_su", "dT_su", "b_u", "db_u", "k_theta", "J_A", "T_sl"),
    "full": ("J_u", "k_m", "T_su", "dT_su", "b_u", "db_u", "k_theta", "J_C", "e", "m_r",
             "m_t", "k_lat", "b_lat", "T_sl"),
}
PARAMETER_NAMES = tuple(_FIELDS)


def _coerce(key: str, value: Any, source: str) -> Any:
    where = f"{source}: parameter {key!r}"
    if key in _STRING_KEYS:
        if not isinstance(value, str) or value not in _STRING_KEYS[key]:
            choices = "|".join(_STRING_KEYS[key])
            raise ParameterError(f"{where} = {value!r}: expected one of {choices}")
        return value
    if key in _BOOL_KEYS:
        if not isinstance(value, bool):
            raise ParameterError(f"{where} = {value!r}: expected true or false")
        return value
    if key in _LIST_KEYS:
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{where} = {value!r}: expected a list of numbers")
        return tuple(_number(f"{key}[{i}]", v, source) for i, v in enumerate(value))
    if key in _INT_KEYS:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParameterError(f"{where} = {value!r}: expected an integer")
        return value
    return _number(key, value, source)


def _number(key: str, value: Any, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{source}: parameter {key!r} = {value!r}: expected a number")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{source}: parameter {key!r} = {value!r}: must be finite")
    return value


def _check_physics(p: RigParameters, source: str) -> None:
    def bad(key: str, why: str) -> ParameterError:
        return ParameterError(f"{source}: parameter {key!r} = {getattr(p, key)!r}: {why}")

    for key in _POSITIVE:
        if getattr(p, key) <= 0:
            raise bad(key, "must be > 0")
    for key in _NON_NEGATIVE:
        if getattr(p, key) < 0:
            raise bad(key, "must be >= 0")
    if abs(p.dT_su) > p.T_su:
        raise bad("dT_su", f"|dT_su| must not exceed T_su = {p.T_su!r} (stick interval (3.26))")
    if abs(p.db_u) > p.b_u:
        raise bad("db_u", f"|db_u| must not exceed b_u = {p.b_u!r} (viscous slopes b_u +- db_u)")
    if p.friction_law == "stribeck" and p.T_cl > p.T_sl:
        raise bad("T_cl", f"Coulomb level above the static level T_sl = {p.T_sl!r}")
    if p.T_sla > p.T_sl:
        raise bad("T_sla", f"bearing static friction above the total T_sl = {p.T_sl!r}")
    if p.friction_law == "neural":
        if len(p.nn_T) != len(p.nn_w):
            raise bad("nn_w", f"needs as many weights as nn_T has entries ({len(p.nn_T)})")
        if not p.nn_T:
            raise bad("nn_T", "the neural law (3.5) needs at least one node")
    if p.model == "full":
        if p.m_r + p.m_t <= 0:
            raise bad("m_r", "m_r + m_t must be > 0")
        if p.J_C_eff <= 0:
            raise bad("J_C", "effective J_C must be > 0")
    elif p.lateral_fixed:
        pass  # meaningless but harmless for the torsional model


def parameters_from_mapping(values: Mapping[str, Any], source: str = "<mapping>",
                            require: bool = False) -> RigParameters:
    """Validate a flat name -> value mapping into :class:`RigParameters`.

    ``require=True`` (used for files) insists that the physics keys of the
    chosen model are present rather than falling back to the thesis values.
    """
    unknown = [k for k in values if k not in _FIELDS]
    if unknown:
        key = unknown[0]
        raise ParameterError(f"{source}: unknown parameter {key!r} = {values[key]!r} "
                             f"(known: {', '.join(PARAMETER_NAMES)})")
    coerced = {k: _coerce(k, v, source) for k, v in values.items()}
    model = coerced.get("model", RigParameters.model)
    if require:
        missing = [k for k in REQUIRED[model] if k not in coerced]
        if missing:
            raise ParameterError(f"{source}: missing parameter {missing[0]!r} "
                                 f"required by model {model!r}")
    params = RigParameters(**coerced)
    _check_physics(params, source)
    return params


def _ros_parameters(doc: Any, source: str) -> dict[str, Any]:
    if not isinstance(doc, dict) or not doc:
        raise ParameterError(
            f"{source}: expected '<node or /**>: ros__parameters: ...' at top level")
    if len(doc) != 1:
        raise ParameterError(f"{source}: expected one node section, found {list(doc)!r}")
    (node, section), = doc.items()
    if not isinstance(section, dict) or "ros__parameters" not in section:
        raise ParameterError(f"{source}: section {node!r} has no 'ros__parameters' mapping")
    extra = [k for k in section if k != "ros__parameters"]
    if extra:
        raise ParameterError(f"{source}: unexpected key {extra[0]!r} beside ros__parameters")
    params = section["ros__parameters"]
    if not isinstance(params, dict):
        raise ParameterError(f"{source}: ros__parameters must be a mapping, got {params!r}")
    return params


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """' at line L, column C: problem' on one line (PyYAML's own message spans several)."""
    mark = getattr(exc, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    return f"{where}: {problem}"


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``NAME=VALUE`` (VALUE in YAML syntax: 3.0, true, [1, 2], stribeck)."""
    if "=" not in text:
        raise ParameterError(f"--set {text!r}: expected NAME=VALUE")
    name, raw = text.split("=", 1)
    name = name.strip()
    if name not in _FIELDS:
        raise ParameterError(f"--set {text!r}: unknown parameter {name!r}")
    try:
        value = yaml.load(raw, Loader=_Loader) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ParameterError(f"--set {text!r}: value is not valid YAML"
                             f"{_yaml_problem(exc)}") from None
    return name, value


def config_dir() -> Path | None:
    """The folder holding the shipped ``torsional.yaml``/``full.yaml``, if found."""
    package = Path(__file__).resolve().parents[1]  # drill_sim/
    candidates = [package.parent / "config"]
    candidates.append(Path(sys.prefix) / "share" / "drill_rig" / "config")
    for c in candidates:
        if (c / "torsional.yaml").is_file():
            return c
    return None


def resolve_config(path_or_name: str | Path) -> Path:
    """A config path; a bare name like ``torsional`` means the shipped file."""
    p = Path(path_or_name)
    if p.is_file():
        return p
    if not p.suffix and p.parent == Path("."):
        d = config_dir()
        if d is not None and (d / f"{p.name}.yaml").is_file():
            return d / f"{p.name}.yaml"
    raise ParameterError(f"config file {str(path_or_name)!r} does not exist")


def load_parameters(path: str | Path, overrides: Mapping[str, Any] | None = None) -> RigParameters:
    """Read and validate a ROS 2 parameter YAML, then apply ``overrides``.

    Raises :class:`ParameterError` (one line, naming file, key and value) for a
    malformed YAML, an unknown key, a wrong type or a non-physical value.
    """
    path = resolve_config(path)
    source = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParameterError(f"{source}: cannot read ({exc.strerror})") from None
    try:
        doc = yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise ParameterError(f"{source}: malformed YAML{_yaml_problem(exc)}") from None
    values = dict(_ros_parameters(doc, source))
    params = parameters_from_mapping(values, source=source, require=True)
    if overrides:
        merged = params.as_dict()
        merged.update(overrides)
        params = parameters_from_mapping(merged, source=f"{source} with --set")
    return params


def to_yaml(params: RigParameters, node: str = "/**") -> str:
    """The parameters in the same ROS 2 layout as ``config/``."""
    values = params.as_dict()
    if params.model == "torsional":
        for k in ("J_C", "e", "m_r", "m_t", "k_lat", "b_lat", "lateral_fixed"):
            values.pop(k)
    else:
        values.pop("J_A")
    if params.friction_law != "neural":
        values.pop("nn_T")
        values.pop("nn_w")
    return yaml.safe_dump({node: {"ros__parameters": values}}, sort_keys=False)


__all__ = ["RigParameters", "ParameterError", "load_parameters", "parameters_from_mapping",
           "parse_override", "to_yaml", "resolve_config", "config_dir", "PARAMETER_NAMES",
           "MODELS", "FRICTION_LAWS"]
