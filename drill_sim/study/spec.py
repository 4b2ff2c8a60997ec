"""The study spec: what to vary and what to compute at each point (docs/studies.md).

A spec is a YAML mapping::

    name: fig4_14_viscous_friction     # optional, for titles
    config: torsional                  # parameter file (relative to the spec) or shipped name
    set: {T_sl: 0.3}                   # optional overrides of the file's values
    grid:                              # one or two axes ...
      - parameter: b_l                 # a rig parameter, or u (the motor voltage, V)
        values: [0.008, 0.0105, 0.014] # ... a list, or range: [FROM, TO, N]
      - name: dT_sl                    # an offset axis: the value is added to
        offset: [T_sl, T_cl]           #   each of these parameters' base values
        range: [-0.03, 0.03, 3]
    samples:                           # ... or N random parameter sets (not both)
      n: 32
      seed: 1
      uniform: {T_sl: [0.25, 0.30]}    # independent uniform boxes, and/or
      normal:                          # a normal distribution: mean and covariance
        estimate: est.json             #   of `drill-sim estimate --json`
        parameters: [T_sl, b_l]        #   optional subset of its free parameters
        scale: 1.0                     #   optional factor on the standard deviations
    task:
      kind: bifurcation                # | equilibria | steady_state | quantity
      ...                              # the task's own keys (:mod:`drill_sim.study.tasks`)

Every problem raises :class:`SpecError` with one line naming the key (``grid[0].range``,
``task.voltages``, ...) and the offending value.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from drill_sim.model.parameters import (
    PARAMETERS,
    ParameterError,
    RigParameters,
    load_parameters,
    parameters_from_mapping,
    read_text_file,
)
from drill_sim.study.checks import (
    VOLTAGE,
    SpecError,
    _mapping,
    float_parameter,
    integer,
    number,
    number_list,
)
from drill_sim.study.tasks import check_task

TOP_KEYS = ("name", "description", "config", "set", "grid", "samples", "task")
AXIS_KEYS = ("parameter", "name", "offset", "values", "range")
SAMPLE_KEYS = ("n", "seed", "uniform", "normal")
NORMAL_KEYS = ("estimate", "parameters", "scale")
#: the largest number of points a spec may ask for (a typo like range: [0, 5, 1e6] is
#: caught here, not after hours)
MAX_POINTS = 1_000_000


@dataclass(frozen=True)
class Axis:
    """One grid axis: ``name`` (a parameter, ``u``, or an offset axis's label), its
    ``values``, and ``offset``: the parameters the value is added to (empty: the value
    replaces the parameter ``name``)."""

    name: str
    values: tuple[float, ...]
    offset: tuple[str, ...] = ()


@dataclass(frozen=True)
class Normal:
    """A normal distribution over ``names`` with ``mean`` and covariance ``cov``."""

    names: tuple[str, ...]
    mean: tuple[float, ...]
    cov: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class Samples:
    n: int
    seed: int
    uniform: dict = field(default_factory=dict)      #: name -> (lo, hi)
    normal: Normal | None = None


@dataclass(frozen=True)
class StudySpec:
    """A validated spec. ``base``: the rig parameters every point starts from;
    ``task``: the task's validated options (``kind`` among them); ``text``: the spec
    as written (kept in the output folder)."""

    name: str
    base: RigParameters
    task: dict
    grid: tuple[Axis, ...] = ()
    samples: Samples | None = None
    description: str = ""
    text: str = ""
    source: str = "<spec>"

    def digest(self) -> str:
        """A hash of what determines the points and their results (not of comments or
        of the spec's file name): the output folder of a study keeps it, and ``--resume``
        refuses a folder made by another spec."""
        doc = {"base": self.base.as_dict(), "task": self.task,
               "grid": [[a.name, list(a.values), list(a.offset)] for a in self.grid],
               "samples": None if self.samples is None else
               {"n": self.samples.n, "seed": self.samples.seed,
                "uniform": {k: list(v) for k, v in self.samples.uniform.items()},
                "normal": None if self.samples.normal is None else
                [list(self.samples.normal.names), list(self.samples.normal.mean),
                 [list(r) for r in self.samples.normal.cov]]}}
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


# ------------------------------------------------------------------ parts of the spec
def _check_count(n: int, key: str) -> None:
    """A count of points beyond MAX_POINTS is refused before any point is made."""
    if n > MAX_POINTS:
        raise SpecError(f"{key} = {n}: more than the {MAX_POINTS} points a study may have")


def _axis(doc: Any, key: str) -> Axis:
    doc = _mapping(doc, key, AXIS_KEYS)
    offset: tuple[str, ...] = ()
    if "offset" in doc:
        raw = doc["offset"]
        names = [raw] if isinstance(raw, str) else raw
        if not isinstance(names, list) or not names:
            raise SpecError(f"{key}.offset = {raw!r}: expected a parameter or a list of them")
        offset = tuple(float_parameter(n, f"{key}.offset[{i}]") for i, n in enumerate(names))
        if "name" not in doc:
            raise SpecError(f"{key}.name: an offset axis needs a name (e.g. dT_sl)")
        name = doc["name"]
        if not isinstance(name, str) or not name.isidentifier() or name in PARAMETERS \
                or name == VOLTAGE:
            raise SpecError(f"{key}.name = {name!r}: expected an identifier that is not "
                            "a parameter name")
        if "parameter" in doc:
            raise SpecError(f"{key}.parameter: an offset axis has a name, not a parameter")
    else:
        if "parameter" not in doc:
            raise SpecError(f"{key}.parameter: missing (a rig parameter or u)")
        name = float_parameter(doc["parameter"], f"{key}.parameter", allow_voltage=True)
        if "name" in doc:
            raise SpecError(f"{key}.name: only an offset axis is named")
    if ("values" in doc) == ("range" in doc):
        raise SpecError(f"{key}: give either values: [...] or range: [FROM, TO, N]")
    if "values" in doc:
        values = number_list(doc["values"], f"{key}.values")
        if len(set(values)) != len(values):
            raise SpecError(f"{key}.values = {list(values)!r}: a value appears twice")
    else:
        r = doc["range"]
        if not isinstance(r, list) or len(r) != 3:
            raise SpecError(f"{key}.range = {r!r}: expected [FROM, TO, N]")
        lo, hi = number(r[0], f"{key}.range[0]"), number(r[1], f"{key}.range[1]")
        n = integer(r[2], f"{key}.range[2]", minimum=1)
        _check_count(n, f"{key}.range[2]")
        if n == 0 or (n > 1 and lo == hi):
            raise SpecError(f"{key}.range = {r!r}: empty range")
        if n == 1 and lo != hi:
            raise SpecError(f"{key}.range = {r!r}: one value needs FROM = TO")
        values = tuple(float(v) for v in (
            [lo] if n == 1 else [lo + (hi - lo) * i / (n - 1) for i in range(n)]))
    return Axis(name, values, offset)


def _normal(doc: Any, key: str, folder: Path) -> Normal:
    doc = _mapping(doc, key, NORMAL_KEYS)
    if "estimate" not in doc:
        raise SpecError(f"{key}.estimate: missing (the JSON of drill-sim estimate --json, "
                        "whose standard errors and correlations give the covariance)")
    path = doc["estimate"]
    if not isinstance(path, str):
        raise SpecError(f"{key}.estimate = {path!r}: expected a file name")
    p = Path(path) if Path(path).is_absolute() else folder / path
    try:
        report = json.loads(p.read_text())
    except OSError as exc:
        raise SpecError(f"{key}.estimate = {path!r}: cannot read ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise SpecError(f"{key}.estimate = {path!r}: not JSON ({exc.msg})") from None
    params = report.get("parameters") if isinstance(report, dict) else None
    corr = report.get("correlation") if isinstance(report, dict) else None
    if not isinstance(params, dict) or not params or corr is None:
        raise SpecError(f"{key}.estimate = {path!r}: no covariance (needs 'parameters' "
                        "with std_error and 'correlation', as drill-sim estimate --json "
                        "writes)")
    free = list(params)
    names = doc.get("parameters", free)
    if not isinstance(names, list) or not names:
        raise SpecError(f"{key}.parameters = {names!r}: expected a list of parameters")
    for i, n in enumerate(names):
        if n not in free:
            raise SpecError(f"{key}.parameters[{i}] = {n!r}: not a fitted parameter of "
                            f"{path} ({', '.join(free)})")
    scale = number(doc.get("scale", 1.0), f"{key}.scale", positive=True)
    idx = [free.index(n) for n in names]
    try:
        std = [float(params[n]["std_error"]) * scale for n in names]
        mean = [float(params[n]["value"]) for n in names]
        c = [[float(corr[i][j]) if corr[i][j] is not None else math.nan for j in idx]
             for i in idx]
    except (KeyError, TypeError, ValueError, IndexError):
        raise SpecError(f"{key}.estimate = {path!r}: no covariance (std_error or "
                        "correlation missing or malformed)") from None
    if not all(math.isfinite(v) for row in c for v in row) or \
            not all(math.isfinite(s) and s >= 0 for s in std):
        raise SpecError(f"{key}.estimate = {path!r}: the covariance is not finite "
                        "(the fit did not determine the parameters)")
    cov = tuple(tuple(c[i][j] * std[i] * std[j] for j in range(len(names)))
                for i in range(len(names)))
    return Normal(tuple(names), tuple(mean), cov)


def _samples(doc: Any, key: str, folder: Path) -> Samples:
    doc = _mapping(doc, key, SAMPLE_KEYS)
    if "n" not in doc:
        raise SpecError(f"{key}.n: missing (the number of samples)")
    n = integer(doc["n"], f"{key}.n", minimum=1)
    _check_count(n, f"{key}.n")
    if "seed" not in doc:
        raise SpecError(f"{key}.seed: missing (the same seed gives the same samples)")
    seed = integer(doc["seed"], f"{key}.seed")
    uniform = {}
    for name, box in _mapping(doc.get("uniform", {}), f"{key}.uniform").items():
        k = f"{key}.uniform.{name}"
        float_parameter(name, k, allow_voltage=True)
        lo_hi = number_list(box, k)
        if len(lo_hi) != 2 or not lo_hi[0] < lo_hi[1]:
            raise SpecError(f"{k} = {box!r}: expected [LOW, HIGH] with LOW < HIGH")
        uniform[name] = lo_hi
    normal = _normal(doc["normal"], f"{key}.normal", folder) if "normal" in doc else None
    if not uniform and normal is None:
        raise SpecError(f"{key}: give uniform: {{NAME: [LOW, HIGH]}} and/or normal: "
                        "{estimate: FILE.json}")
    if normal is not None:
        both = sorted(set(uniform) & set(normal.names))
        if both:
            raise SpecError(f"{key}.uniform.{both[0]}: also in normal")
    return Samples(n, seed, uniform, normal)


def _base(doc: dict, folder: Path, source: str) -> RigParameters:
    config = doc.get("config")
    if not isinstance(config, str):
        raise SpecError(f"config = {config!r}: missing or not a file name (a parameter "
                        "YAML, or the shipped name torsional|full)")
    path = folder / config
    target = str(path) if path.is_file() else config
    overrides = _mapping(doc.get("set", {}), "set")
    for name in overrides:
        if name not in PARAMETERS:
            raise SpecError(f"set.{name}: unknown parameter")
    try:
        return load_parameters(target, overrides)
    except ParameterError as exc:
        raise SpecError(f"config: {exc}") from None


def parse_spec(text: str, source: str = "<spec>", folder: Path | None = None) -> StudySpec:
    """Validate a spec's YAML text (``folder``: where relative file names start)."""
    folder = folder or Path(".")
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise SpecError(f"malformed YAML{where}: "
                        f"{getattr(exc, 'problem', None) or exc}") from None
    doc = _mapping(doc, "spec", TOP_KEYS)
    base = _base(doc, folder, source)
    if ("grid" in doc) == ("samples" in doc):
        raise SpecError("grid / samples: give one of them (what to vary)")
    grid: tuple[Axis, ...] = ()
    samples = None
    if "grid" in doc:
        raw = doc["grid"]
        if not isinstance(raw, list) or not 1 <= len(raw) <= 2:
            raise SpecError(f"grid = {raw!r}: expected a list of one or two axes")
        grid = tuple(_axis(a, f"grid[{i}]") for i, a in enumerate(raw))
        if len(grid) == 2 and grid[0].name == grid[1].name:
            raise SpecError(f"grid[1]: {grid[1].name!r} is already grid[0]")
        n = math.prod(len(a.values) for a in grid)
        if n > MAX_POINTS:
            raise SpecError(f"grid: {n} points, more than {MAX_POINTS}")
    else:
        samples = _samples(doc["samples"], "samples", folder)
    if "task" not in doc:
        raise SpecError("task: missing (what to compute at each point)")
    varied = ([a.name for a in grid] if grid else
              list(samples.uniform) + list(samples.normal.names if samples.normal else ()))
    task = check_task(_mapping(doc["task"], "task"), varied)
    name = doc.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise SpecError(f"name = {name!r}: expected a string")
    desc = doc.get("description", "")
    _check_points(base, grid)
    return StudySpec(name, base, task, grid, samples, str(desc), text, source)


def _check_points(base: RigParameters, grid: tuple[Axis, ...]) -> None:
    """Each grid value alone must give valid parameters (a range's end outside a
    bound is a spec error, not hundreds of failed points)."""
    for i, axis in enumerate(grid):
        for v in (axis.values[0], axis.values[-1]):
            if axis.name == VOLTAGE:
                continue
            changes = ({n: getattr(base, n) + v for n in axis.offset} if axis.offset
                       else {axis.name: v})
            merged = base.as_dict()
            merged.update(changes)
            try:
                parameters_from_mapping(merged, source=f"grid[{i}] value {v!r}")
            except ParameterError as exc:
                raise SpecError(str(exc)) from None


def load_spec(path: str | Path) -> StudySpec:
    """Read and validate a spec file (relative names inside start at its folder)."""
    p = Path(path)
    try:
        text = read_text_file(p)
    except ParameterError as exc:
        raise SpecError(str(exc)) from None
    try:
        return parse_spec(text, str(p), p.parent)
    except SpecError as exc:
        raise SpecError(f"{path}: {exc}") from None


__all__ = ["Axis", "Normal", "Samples", "SpecError", "StudySpec", "VOLTAGE", "load_spec",
           "parse_spec", "number", "integer", "number_list", "float_parameter"]
