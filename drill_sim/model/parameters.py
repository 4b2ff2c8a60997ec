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

Each field carries its :class:`ParameterInfo` (unit, thesis symbol and equation,
bounds, a one-line description); :data:`PARAMETERS` is that table, read by the
loader here, the ROS parameter descriptors (``drill_rig.params``) and the
estimator (``drill_sim.identification.stages``).

Sources: table 4.1 (torsional, lateral fixed), table 5.1 (torsional + lateral),
(3.34) bearing friction, (5.15) added mass, section 3.1 sensors.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import yaml

from drill_sim.model.friction import law_class, law_names, lower_friction, upper_friction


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
_MODEL_REFERENCES = {"torsional": "(4.1, laterally fixed)", "full": "(5.1, with lateral motion)"}


def _law_references(disc: str) -> dict[str, str]:
    """Registered law name -> its thesis reference, for one disc (read when asked)."""
    return {n: law_class(disc, n).reference for n in law_names(disc)}


@dataclass(frozen=True)
class ParameterInfo:
    """What one RigParameters field is: written once, on the field (see :func:`_param`).

    Read by the loader (types, bounds, required keys), the ROS parameter descriptors
    (:mod:`drill_rig.params`) and the estimator (bounds, scales). ``kind`` is ``float``,
    ``int``, ``bool``, ``list`` (of floats) or ``choice`` (a string from ``choices``).
    """

    unit: str                      # SI unit; "-" for a pure number, "" where none applies
    doc: str                       # one line: what it is
    symbol: str = ""               # thesis symbol
    ref: str = ""                  # thesis equation, table or section
    bound: str | None = None       # "> 0" or ">= 0"; None: any finite value
    typical: float | None = None   # magnitude to scale a fit whose start value is 0
    required: bool = False         # a file for a model using it must give it
    models: tuple[str, ...] = MODELS   # the models whose equations use it
    choices: Callable[[], Mapping[str, str]] | None = None   # choice -> thesis reference
    #: (lo, hi), inclusive: the plausible range (of each element, for a list); see
    #: PLAUSIBLE_WHY. The loader, the ROS descriptors and the docs take it from here
    plausible: tuple[float, float] | None = None
    name: str = ""                 # the rest is filled in from the field
    kind: str = ""
    default: Any = None

    def options(self) -> tuple[str, ...]:
        """The accepted strings of a ``choice`` parameter (read when asked: a friction
        law registered later is accepted too)."""
        return tuple(self.choices()) if self.choices else ()

    @property
    def description(self) -> str:
        """One line with symbol, meaning, unit and thesis reference (ROS descriptors)."""
        if self.kind == "choice":
            return f"{self.doc}: " + ", ".join(f"{n} {r}".strip()
                                                for n, r in self.choices().items())
        unit = f"list, {self.unit}" if self.kind == "list" else self.unit
        text = ", ".join(part for part in (self.symbol, self.doc, unit) if part)
        text = f"{text} ({self.ref})" if self.ref else text
        return f"{text}; plausible {self.range_text}" if self.plausible else text

    @property
    def range_text(self) -> str:
        """'[lo, hi] unit' of the plausible range ('' when there is none)."""
        if self.plausible is None:
            return ""
        lo, hi = self.plausible
        unit = self.unit if self.unit not in ("", "-") else ""
        return f"[{lo:g}, {hi:g}]" + (f" {unit}" if unit else "")


#: why a value outside a parameter's plausible range is refused (in every such message)
PLAUSIBLE_WHY = ("beyond what a tabletop drill-string rig can be (decades around the "
                 "thesis values)")


def _param(default: Any, unit: str, doc: str, **info: Any) -> Any:
    """A RigParameters field with its :class:`ParameterInfo`."""
    return field(default=default, metadata={"info": ParameterInfo(unit, doc, **info)})


_LATERAL = ("full",)


@dataclass(frozen=True)
class RigParameters:
    """All parameters of the rig model, SI units; :data:`PARAMETERS` says what each is.

    ``J_A`` is used by the torsional model (4.1); ``J_C, e, m_r, m_t, k_lat,
    b_lat`` by the full model (5.1). ``added_mass`` (Delta m, kg) placed at
    ``added_mass_radius`` (d_Delta, m) changes e, m_r, J_C as (5.15); read the
    effective values through :meth:`effective`. ``friction_law`` and
    ``upper_friction_law`` name laws of the registry of :mod:`drill_sim.model.friction`.
    """

    model: str = _param("torsional", "", "rig model",
                        choices=lambda: _MODEL_REFERENCES)
    friction_law: str = _param("stribeck", "", "lower friction law",
                               choices=partial(_law_references, "lower"))
    upper_friction_law: str = _param("asymmetric", "", "upper friction law",
                                     choices=partial(_law_references, "upper"))
    # upper part: DC motor + upper disc (3.25), (3.28)
    J_u: float = _param(0.4765, "kg m^2", "inertia of motor + upper disc", symbol="J_u",
                        ref="3.28", bound="> 0", required=True,
                        plausible=(0.0001, 1e10))   # 1e10: a drive at a set speed (a belt)
    k_m: float = _param(4.3228, "N m / V", "motor constant", symbol="k_m", ref="3.25",
                        bound="> 0", required=True, plausible=(0.001, 1000.0))
    T_su: float = _param(0.37975, "N m", "upper static friction level", symbol="T_su",
                         ref="3.26", bound=">= 0", typical=0.4, required=True,
                         plausible=(0.0, 100.0))
    dT_su: float = _param(-0.00575, "N m", "asymmetry of the upper static friction",
                          symbol="Delta T_su", ref="3.26", typical=0.01, required=True,
                          plausible=(-100.0, 100.0))
    b_u: float = _param(2.4245, "N m s / rad", "upper viscous friction", symbol="b_u",
                        ref="3.26", bound=">= 0", typical=2.0, required=True,
                        plausible=(0.0, 1000.0))
    db_u: float = _param(-0.0084, "N m s / rad", "asymmetry of the upper viscous friction",
                         symbol="Delta b_u", ref="3.26", typical=0.01, required=True,
                         plausible=(-1000.0, 1000.0))
    # string and lower disc (3.33), (3.37), (3.38)
    k_theta: float = _param(0.0775, "N m / rad", "torsional stiffness of the string",
                            symbol="k_theta", ref="3.33", bound="> 0", required=True,
                            plausible=(1e-09, 10000.0))   # 1e-9: no string (the upper part alone)
    J_A: float = _param(0.0414, "kg m^2", "lower-disc inertia about its axis (torsional "
                        "model)", symbol="J_A", ref="3.33", bound="> 0", required=True,
                        models=("torsional",), plausible=(1e-05, 100.0))
    J_C: float = _param(0.0412, "kg m^2", "lower-disc inertia about its centre of mass "
                        "(full model)", symbol="J_C", ref="3.37", bound="> 0", required=True,
                        models=_LATERAL, plausible=(1e-05, 100.0))
    e: float = _param(0.00489, "m", "eccentricity of the lower disc's centre of mass",
                      symbol="e", ref="3.37", bound=">= 0", typical=0.005, required=True,
                      models=_LATERAL, plausible=(0.0, 1.0))
    m_r: float = _param(9.9137, "kg", "rotating mass of the lower disc", symbol="m_r",
                        ref="3.37", bound="> 0", required=True, models=_LATERAL,
                        plausible=(0.001, 1000.0))
    m_t: float = _param(3.3202, "kg", "translating (non-rotating) mass", symbol="m_t",
                        ref="3.37", bound=">= 0", typical=3.0, required=True, models=_LATERAL,
                        plausible=(0.0, 1000.0))
    k_lat: float = _param(2974.25, "N / m", "lateral stiffness", symbol="k", ref="table 5.1",
                          bound="> 0", required=True, models=_LATERAL, plausible=(0.1, 10000000.0))
    b_lat: float = _param(25.0, "N s / m", "lateral damping", symbol="b", ref="table 5.1",
                          bound=">= 0", typical=25.0, required=True, models=_LATERAL,
                          plausible=(0.0, 100000.0))
    # lower friction: the Stribeck law (4.2) and its special cases
    T_sl: float = _param(0.2781, "N m", "lower static friction level (brake normal force)",
                         symbol="T_sl", ref="4.2", bound=">= 0", typical=0.3, required=True,
                         plausible=(0.0, 100.0))
    T_cl: float = _param(0.0473, "N m", "lower Coulomb friction level", symbol="T_cl",
                         ref="4.2", bound=">= 0", typical=0.05, plausible=(0.0, 100.0))
    omega_sl: float = _param(1.4302, "rad / s", "Stribeck velocity", symbol="omega_sl",
                             ref="4.2", bound="> 0",
                             plausible=(1e-9, 1000.0))   # 1e-9: a static/Coulomb jump
    delta_sl: float = _param(2.0575, "-", "Stribeck shape exponent", symbol="delta_sl",
                             ref="4.2", bound="> 0", plausible=(0.01, 100.0))
    b_l: float = _param(0.0105, "N m s / rad", "lower viscous friction", symbol="b_l",
                        ref="4.2", bound=">= 0", typical=0.01, plausible=(0.0, 1000.0))
    # neural-network law (3.5): T_cl(w) = T_sl + sum nn_T_i tanh(nn_w_i |w|) + b_l |w|
    nn_T: tuple[float, ...] = _param((), "N m", "node amplitudes of the neural friction "
                                     "law", ref="3.5", plausible=(-100.0, 100.0))
    nn_w: tuple[float, ...] = _param((), "s / rad", "node weights of the neural friction "
                                     "law", ref="3.5", plausible=(-1000.0, 1000.0))
    # bearing part of the lower friction (3.31), (3.34); brake radius (section 4.3.1)
    T_sla: float = _param(0.0171, "N m", "bearing part of the lower static friction",
                          symbol="T_sla", ref="3.34", bound=">= 0", typical=0.02,
                          plausible=(0.0, 100.0))
    b_la: float = _param(0.0092, "N m s / rad", "bearing viscous friction", symbol="b_la",
                         ref="3.34", bound=">= 0", typical=0.01, plausible=(0.0, 1000.0))
    r_brake: float = _param(0.042, "m", "lever arm of the brake force sensor",
                            ref="section 4.3.1", bound="> 0", plausible=(0.001, 1.0))
    # extra unbalance (5.15)
    added_mass: float = _param(0.0, "kg", "added point mass on the lower disc",
                               symbol="Delta m", ref="5.15", bound=">= 0", plausible=(0.0, 100.0))
    added_mass_radius: float = _param(0.1, "m", "radius of the added mass",
                                      symbol="d_Delta", ref="5.15", bound=">= 0",
                                      plausible=(0.0, 1.0))
    voltage_limit: float = _param(5.0, "V", "amplifier limit: commands are saturated at "
                                  "+- this voltage", bound="> 0", plausible=(0.001, 1000.0))
    lateral_fixed: bool = _param(False, "", "full model: start with the x/y constraints "
                                 "fixed", ref="figure 5.22", models=_LATERAL)
    # sensors (section 3.1)
    encoder_counts_upper: float = _param(4000 * 3969 / 289, "counts / rev",
                                         "upper-disc encoder resolution, 4 x 1000 x "
                                         "3969/289 exactly (whole motor-encoder pulses)",
                                         ref="section 3.1", bound="> 0",
                                         plausible=(1.0, 1000000000.0))
    encoder_counts_lower: float = _param(40000.0, "counts / rev", "lower-disc encoder "
                                         "resolution, 4 x 10000", ref="section 3.1",
                                         bound="> 0", plausible=(1.0, 1000000000.0))
    lvdt_noise_std: float = _param(2.0e-5, "m", "std of the white noise on each LVDT "
                                   "reading x0, y0", bound=">= 0", plausible=(0.0, 0.1))
    brake_force_noise_std: float = _param(0.0, "N", "std of the white noise on the brake "
                                          "force sensor", bound=">= 0", plausible=(0.0, 1000.0))
    sensor_seed: int = _param(0, "", "seed of the sensor noise generator (same seed, same "
                              "noise)")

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
        """Upper static level for positive torque, T_cu(0+) (T_su + dT_su in (3.26)), N m."""
        return upper_friction(self).hi

    @property
    def T_su_neg(self) -> float:
        """Upper static level for negative torque, -T_cu(0-) (T_su - dT_su in (3.26)), N m."""
        return -upper_friction(self).lo

    @property
    def u_Ep(self) -> float:
        """(4.7): below this voltage no positive-velocity equilibrium exists, V."""
        return (self.T_su_pos + lower_friction(self).hi) / self.k_m

    @property
    def u_En(self) -> float:
        """(4.11): above this voltage no negative-velocity equilibrium exists, V."""
        return -(self.T_su_neg + lower_friction(self).hi) / self.k_m

    def replace(self, **changes: Any) -> RigParameters:
        """A validated copy with some values changed (same rules as a file)."""
        merged = self.as_dict()
        merged.update(changes)
        return parameters_from_mapping(merged, source="replace()")

    def as_dict(self) -> dict[str, Any]:
        """Field name -> value, lists where the field is a tuple (as in a YAML file)."""
        # every value is a number, a string or a tuple of numbers: a shallow copy is a
        # copy (dataclasses.asdict recurses into each; replace() runs per fit evaluation)
        out = {name: getattr(self, name) for name in PARAMETERS}
        for name, info in PARAMETERS.items():
            if info.kind == "list":
                out[name] = list(out[name])
        return out


def _info(f: dataclasses.Field) -> ParameterInfo:
    info = f.metadata["info"]
    default = f.default
    kind = ("bool" if isinstance(default, bool) else "int" if isinstance(default, int)
            else "float" if isinstance(default, float) else "list"
            if isinstance(default, tuple) else "choice")
    return dataclasses.replace(info, name=f.name, kind=kind, default=default)


#: name -> what the parameter is, in field order (the one table of parameter metadata)
PARAMETERS: dict[str, ParameterInfo] = {f.name: _info(f)
                                        for f in dataclasses.fields(RigParameters)}
PARAMETER_NAMES = tuple(PARAMETERS)
# keys whose absence from a file is an error, per model
REQUIRED = {model: tuple(n for n, i in PARAMETERS.items() if i.required and model in i.models)
            for model in MODELS}


def _coerce(key: str, value: Any, source: str) -> Any:
    where = f"{source}: parameter {key!r}"
    kind = PARAMETERS[key].kind
    if kind == "choice":
        choices = PARAMETERS[key].options()
        if not isinstance(value, str) or value not in choices:
            raise ParameterError(f"{where} = {value!r}: expected one of {'|'.join(choices)}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{where} = {value!r}: expected true or false")
        return value
    if kind == "list":
        if not isinstance(value, (list, tuple)):
            raise ParameterError(f"{where} = {value!r}: expected a list of numbers")
        return tuple(_number(f"{key}[{i}]", v, source) for i, v in enumerate(value))
    if kind == "int":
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

    for key, info in PARAMETERS.items():
        value = getattr(p, key)
        if (info.bound == "> 0" and value <= 0) or (info.bound == ">= 0" and value < 0):
            raise bad(key, f"must be {info.bound}")
        if info.plausible is not None:
            lo, hi = info.plausible
            for v in (value if info.kind == "list" else (value,)):
                if not lo <= v <= hi:
                    raise bad(key, f"{'element ' + repr(v) + ' ' if info.kind == 'list' else ''}"
                              f"not in {info.range_text}: {PLAUSIBLE_WHY}")
    for law in (upper_friction(p), lower_friction(p)):
        problem = law.problem()
        if problem is not None:
            raise bad(*problem)
    if p.T_sla > p.T_sl:
        raise bad("T_sla", f"bearing static friction above the total T_sl = {p.T_sl!r}")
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
    unknown = [k for k in values if k not in PARAMETERS]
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
    if name not in PARAMETERS:
        raise ParameterError(f"--set {text!r}: unknown parameter {name!r}")
    try:
        value = yaml.load(raw, Loader=_Loader) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ParameterError(f"--set {text!r}: value is not valid YAML"
                             f"{_yaml_problem(exc)}") from None
    return name, value


def config_dir() -> Path | None:
    """The folder holding the shipped ``torsional.yaml``/``full.yaml``, if found: beside
    the source tree, in the Python prefix (pip), in the install prefix holding this
    package (a colcon install: PREFIX/lib/pythonX.Y/site-packages/drill_sim), or in a
    prefix of AMENT_PREFIX_PATH (a sourced ROS workspace)."""
    import os

    package = Path(__file__).resolve().parents[1]  # drill_sim/
    candidates = [package.parent / "config"]
    candidates.append(Path(sys.prefix) / "share" / "drill_rig" / "config")
    if len(package.parents) > 3:
        candidates.append(package.parents[3] / "share" / "drill_rig" / "config")
    candidates += [Path(prefix) / "share" / "drill_rig" / "config"
                   for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
                   if prefix]
    for c in candidates:
        if (c / "torsional.yaml").is_file():
            return c
    return None


def resolve_config(path_or_name: str | Path) -> Path:
    """A config path; a bare name like ``torsional`` means the shipped file."""
    p = Path(path_or_name)
    if p.is_file():
        return p
    if p.is_dir():
        raise ParameterError(f"config {str(path_or_name)!r}: is a directory, expected a "
                             "YAML file (or torsional|full)")
    if not p.suffix and p.parent == Path("."):
        d = config_dir()
        if d is not None and (d / f"{p.name}.yaml").is_file():
            return d / f"{p.name}.yaml"
    raise ParameterError(f"config file {str(path_or_name)!r} does not exist")


#: parameters every rclpy node has, which a ``ros2 param dump`` of a node lists beside
#: its own (``qos_overrides`` as a nested mapping); load_parameters skips them
ROS_NODE_KEYS = ("use_sim_time", "start_type_description_service", "qos_overrides")


def load_parameters(path: str | Path, overrides: Mapping[str, Any] | None = None,
                    ignore: Sequence[str] = ()) -> RigParameters:
    """Read and validate a ROS 2 parameter YAML, then apply ``overrides``.

    The keys of ROS_NODE_KEYS and ``ignore`` (a node's own parameters: the plant's rate,
    ...) are skipped, so a ``ros2 param dump`` of the plant loads as its config.
    Raises :class:`ParameterError` (one line, naming file, key and value) for a
    malformed YAML, an unknown key, a wrong type or a non-physical value.
    """
    path = resolve_config(path)
    source = str(path)
    doc = load_yaml_file(path)
    skip = set(ROS_NODE_KEYS) | set(ignore)
    values = {k: v for k, v in _ros_parameters(doc, source).items() if k not in skip}
    params = parameters_from_mapping(values, source=source, require=True)
    if overrides:
        merged = params.as_dict()
        merged.update(overrides)
        params = parameters_from_mapping(merged, source=f"{source} with --set")
    return params


def read_text_file(path: str | Path) -> str:
    """The UTF-8 text of a configuration file; ParameterError naming the file and why
    (unreadable, a folder, not UTF-8: a binary file given by mistake)."""
    source = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise ParameterError(f"{source}: cannot read ({exc.strerror})") from None
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{source}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at "
                             f"{exc.start}); expected a YAML file") from None


def load_yaml_file(path: str | Path):
    """The YAML document of a configuration file, read as every config of the suite is
    (duplicate keys refused, ROS 2's number forms); ParameterError, one line naming
    the file, for a file that cannot be read or parsed."""
    text = read_text_file(path)
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as exc:
        raise ParameterError(f"{path}: malformed YAML{_yaml_problem(exc)}") from None


def to_yaml(params: RigParameters, node: str = "/**") -> str:
    """The parameters in the same ROS 2 layout as ``config/``."""
    values = params.as_dict()
    used = set(lower_friction(params).parameter_names())
    for name, info in PARAMETERS.items():
        # what the model's equations do not use; lists only for the law that reads them
        if params.model not in info.models or (info.kind == "list" and name not in used):
            values.pop(name)
    return yaml.safe_dump({node: {"ros__parameters": values}}, sort_keys=False)


__all__ = ["RigParameters", "ParameterError", "load_parameters", "parameters_from_mapping",
           "parse_override", "to_yaml", "resolve_config", "config_dir", "read_text_file",
           "load_yaml_file", "PARAMETER_NAMES",
           "PARAMETERS", "ParameterInfo", "REQUIRED", "MODELS", "PLAUSIBLE_WHY", "ROS_NODE_KEYS"]
