"""What a study computes at one point: each task a pure function of the parameters.

:func:`run_point` takes the task's options, the base parameters (a mapping) and a
:class:`~drill_sim.study.points.Point`, and returns one flat record (column -> number or
string) with the point's id and values, the task's columns, and ``error`` ("" or the
one-line reason the point failed: a failing point is a row, not a crash). Nothing in it
depends on the process it runs in, so Dask may run it anywhere, twice, or again.

Tasks (``task.kind``):

``bifurcation``
    the located bifurcation points of the voltage diagram over ``voltage_range`` as
    ``drill-sim bifurcation`` finds them (:func:`drill_sim.bifurcation.diagram.
    compute_diagram`, equilibrium and periodic branches): a column ``u_<label>`` per
    label of ``labels`` (default B C D E: the Hopf points B, C and the discontinuous
    folds D, E of figure 4.9), the markers of ``markers`` (default u_Ep, u_s1, u_s2,
    u_g2), and every point found as JSON (``bifurcations``).
``equilibria``
    the same from the equilibrium branches alone (Hopf points, equilibrium folds): no
    shooting, about a second per point.
``steady_state``
    the simulated steady state at each of ``voltages`` (or the varied u) from each of
    ``initial`` (``rest`` or a mapping of state values): held ``settle`` s, the last
    ``record`` s classified by the experiment's classifier
    (:func:`drill_sim.experiment.sweep.classify_step`, sections 4.3.1, 5.3.1), refined
    into ``stuck``, ``stick_slip`` (a limit cycle with stick phases), ``torsional_vibration``
    (a limit cycle without), ``whirl`` (constant speed with the disc's centre at a radius
    above ``whirl_radius``, full model) and ``steady_rotation``; its amplitude (max -
    min of omega_l, and of r), period, and the local stability of the rotating
    equilibrium there (``equilibrium``: stuck, stable, unstable or none).
``quantity``
    equilibrium quantities: markers (``quantities`` among u_Ep, u_En, d_min, u_s1,
    u_s2, u_g1, u_g2, omega_s1, ..., u_cc) and, at ``voltages`` (or the varied u), the
    rotating equilibrium's speed and stability (figure 5.15's regions).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
import traceback
from typing import Any

from drill_sim.study.checks import (
    VOLTAGE,
    SpecError,
    integer,
    number,
    number_list,
)

KINDS = ("bifurcation", "equilibria", "steady_state", "quantity")
DEFAULT_LABELS = ("B", "C", "D", "E")
DEFAULT_MARKERS = ("u_Ep", "u_s1", "u_s2", "u_g2")
STEADY_CLASSES = ("stuck", "stick_slip", "torsional_vibration", "whirl", "steady_rotation")
EQUILIBRIUM_CLASSES = ("stuck", "stable", "unstable", "none")
#: the columns every record has
BOOK_COLUMNS = {"point": "int", "error": "str"}


def _marker_names() -> tuple[str, ...]:
    from drill_sim.equilibria.markers import Markers

    return tuple(f.name for f in dataclasses.fields(Markers))


_KEYS = {
    "bifurcation": ("kind", "voltage_range", "labels", "markers", "n_samples"),
    "equilibria": ("kind", "voltage_range", "labels", "markers", "n_samples"),
    "steady_state": ("kind", "voltages", "initial", "settle", "record", "rate",
                     "stick_speed", "whirl_radius"),
    "quantity": ("kind", "quantities", "voltages"),
}


def _names(value: Any, key: str, allowed: tuple[str, ...]) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise SpecError(f"{key} = {value!r}: expected a non-empty list")
    for i, v in enumerate(value):
        if v not in allowed:
            raise SpecError(f"{key}[{i}] = {v!r}: unknown (valid: {', '.join(allowed)})")
    return tuple(value)


def _initial(value: Any, key: str) -> list:
    from drill_sim.model.models import FullModel, TorsionalModel

    names = set(TorsionalModel.state_names) | set(FullModel.state_names)
    if not isinstance(value, list) or not value:
        raise SpecError(f"{key} = {value!r}: expected a list of 'rest' or "
                        "{STATE: VALUE} mappings")
    out = []
    for i, ic in enumerate(value):
        if ic == "rest":
            out.append("rest")
            continue
        if not isinstance(ic, dict) or not ic:
            raise SpecError(f"{key}[{i}] = {ic!r}: expected 'rest' or {{STATE: VALUE}}")
        for s, v in ic.items():
            if s not in names:
                raise SpecError(f"{key}[{i}].{s}: unknown state (valid: "
                                f"{', '.join(sorted(names))})")
            number(v, f"{key}[{i}].{s}")
        out.append({s: float(v) for s, v in ic.items()})
    return out


def check_task(doc: dict, varied: list[str]) -> dict:
    """The task's options validated, with defaults filled in (a plain dict: it goes
    into the spec's digest and to the workers). ``varied``: the columns the grid or the
    samples vary (u among them or not)."""
    kind = doc.get("kind")
    if kind not in KINDS:
        raise SpecError(f"task.kind = {kind!r}: expected one of {', '.join(KINDS)}")
    unknown = [k for k in doc if k not in _KEYS[kind]]
    if unknown:
        raise SpecError(f"task.{unknown[0]}: unknown key for kind {kind} (known: "
                        f"{', '.join(_KEYS[kind][1:])})")
    out: dict[str, Any] = {"kind": kind}
    if kind in ("bifurcation", "equilibria"):
        if VOLTAGE in varied:
            raise SpecError(f"task.kind = {kind}: the diagram varies the voltage itself; "
                            "u cannot be a grid axis or sampled")
        if "voltage_range" not in doc:
            raise SpecError("task.voltage_range: missing ([FROM, TO], V)")
        r = number_list(doc["voltage_range"], "task.voltage_range")
        if len(r) != 2 or not r[0] < r[1]:
            raise SpecError(f"task.voltage_range = {doc['voltage_range']!r}: expected "
                            "[FROM, TO] with FROM < TO (empty range)")
        out["voltage_range"] = list(r)
        labels = doc.get("labels", list(DEFAULT_LABELS))
        if not isinstance(labels, list) or not labels or \
                not all(isinstance(x, str) and x.isalnum() for x in labels):
            raise SpecError(f"task.labels = {labels!r}: expected a list of point labels "
                            "(B, C, D, E, ...)")
        out["labels"] = list(labels)
        out["markers"] = list(_names(doc.get("markers", list(DEFAULT_MARKERS)),
                                     "task.markers", _marker_names()))
        out["n_samples"] = integer(doc.get("n_samples", 800), "task.n_samples", minimum=10)
    elif kind == "steady_state":
        out.update(_voltages(doc, varied))
        out["initial"] = _initial(doc.get("initial", ["rest"]), "task.initial")
        out["settle"] = number(doc.get("settle", 60.0), "task.settle", nonneg=True)
        out["record"] = number(doc.get("record", 30.0), "task.record", positive=True)
        out["rate"] = number(doc.get("rate", 200.0), "task.rate", positive=True)
        out["stick_speed"] = number(doc.get("stick_speed", 1e-2), "task.stick_speed",
                                    positive=True)
        out["whirl_radius"] = number(doc.get("whirl_radius", 1e-3), "task.whirl_radius",
                                     positive=True)
    else:
        out["quantities"] = list(_names(doc.get("quantities", list(DEFAULT_MARKERS)),
                                        "task.quantities", _marker_names()))
        if "voltages" in doc or VOLTAGE in varied:
            out.update(_voltages(doc, varied))
    return out


def _voltages(doc: dict, varied: list[str]) -> dict:
    if VOLTAGE in varied:
        if "voltages" in doc:
            raise SpecError("task.voltages: u is varied by the grid or the samples already")
        return {"voltages": None}
    if "voltages" not in doc:
        raise SpecError("task.voltages: missing (the voltages, V, or vary u)")
    return {"voltages": list(number_list(doc["voltages"], "task.voltages"))}


def expand(task: dict, voltage: float | None) -> list[tuple[dict, float | None]]:
    """The task's points per parameter set: (extra column values, voltage)."""
    kind = task["kind"]
    if kind not in ("steady_state", "quantity") or "voltages" not in task:
        return [({}, voltage)]
    volts = [voltage] if task["voltages"] is None else task["voltages"]
    extra_u = task["voltages"] is not None
    out = []
    for u in volts:
        if kind == "steady_state":
            for ic in task["initial"]:
                cols = ({VOLTAGE: float(u)} if extra_u else {}) | {"initial": _ic_text(ic)}
                out.append((cols, float(u)))
        else:
            out.append(({VOLTAGE: float(u)} if extra_u else {}, float(u)))
    return out


def _ic_text(ic) -> str:
    return ic if isinstance(ic, str) else ",".join(f"{k}={v!r}" for k, v in ic.items())


def columns(task: dict) -> dict[str, str]:
    """The task's result columns and their types (float, int, str)."""
    kind = task["kind"]
    if kind in ("bifurcation", "equilibria"):
        return ({f"u_{lab}": "float" for lab in task["labels"]}
                | {m: "float" for m in task["markers"]}
                | {"n_bifurcations": "int", "bifurcations": "str"})
    if kind == "steady_state":
        return {"class": "str", "classifier": "str", "omega_l_mean": "float",
                "omega_l_max": "float", "omega_l_min": "float", "amplitude": "float",
                "period": "float", "n_cycles": "int", "r_mean": "float", "r_max": "float",
                "r_min": "float", "equilibrium": "str"}
    cols = {q: "float" for q in task["quantities"]}
    if "voltages" in task:
        cols |= {"omega_eq": "float", "equilibrium": "str", "n_equilibria": "int"}
    return cols


# ------------------------------------------------------------------ the computations
def diagram_points(params, task: dict) -> dict:
    """``bifurcation`` / ``equilibria``: the diagram's located points (module doc)."""
    from drill_sim.bifurcation.diagram import compute_diagram

    d = compute_diagram(params, "u", tuple(task["voltage_range"]),
                        periodic=task["kind"] == "bifurcation", n_samples=task["n_samples"])
    found = sorted(d.bifurcations, key=lambda b: b.p)
    rec = {f"u_{lab}": math.nan for lab in task["labels"]}
    for b in found:
        if b.label and f"u_{b.label}" in rec:
            rec[f"u_{b.label}"] = float(b.p)
    for m in task["markers"]:
        v = d.markers.get(m)
        rec[m] = math.nan if v is None else float(v)
    rec["n_bifurcations"] = len(found)
    rec["bifurcations"] = json.dumps([{"label": b.label, "type": b.type,
                                       "subtype": b.subtype, "u": float(b.p)}
                                      for b in found])
    return rec


def equilibrium_class(params, u: float) -> tuple[str, float, int]:
    """At voltage u: ``stuck`` (inside the stick range (4.7)), else ``stable`` if a
    rotating equilibrium is locally asymptotically stable (theorem 2.1), ``unstable``
    if none is, ``none`` if there is none; with that equilibrium's speed (rad/s; the
    stable one, else the slowest) and the number of rotating equilibria."""
    import numpy as np

    from drill_sim.equilibria.points import equilibria, equilibrium_set
    from drill_sim.equilibria.stability import spectrum
    from drill_sim.model.models import make_model

    if equilibrium_set(params, u) is not None:
        return "stuck", 0.0, 0
    eqs = equilibria(params, u)
    if not eqs:
        return "none", math.nan, 0
    model = make_model(params)
    for eq in eqs:
        sign = 1 if eq.omega > 0 else -1
        if bool(spectrum(model, np.atleast_2d(eq.state(params)), u, sign).stable[0]):
            return "stable", float(eq.omega), len(eqs)
    return "unstable", float(eqs[0].omega), len(eqs)


def steady_state(params, task: dict, u: float, ic) -> dict:
    """``steady_state``: simulate, classify, refine the class (module doc)."""
    import numpy as np

    from drill_sim.experiment.sweep import classify_step
    from drill_sim.model.models import make_model
    from drill_sim.simulate.simulator import simulate

    model = make_model(params)
    y0 = model.rest_state()
    if ic != "rest":
        for name, v in ic.items():
            if name not in model.state_names:
                raise ValueError(f"initial state {name!r} is not a state of the "
                                 f"{params.model} model")
            y0[model.state_names.index(name)] = v
    settle, record = task["settle"], task["record"]
    tr = simulate(model, settle + record, u, y0=y0).sample_rate(task["rate"])
    win = tr.t >= settle
    lateral = model.has_lateral and "x" in tr.state_names
    r = np.hypot(tr["x"][win], tr["y"][win]) if lateral else None
    step = classify_step(u, "up", tr.t[win], tr["omega_l"][win], r)
    if step.cls == "stuck":
        cls = "stuck"
    elif step.cls == "limit_cycle":
        cls = ("stick_slip" if step.omega_l_min_mean < task["stick_speed"]
               else "torsional_vibration")
    else:
        cls = ("whirl" if lateral and step.r_mean > task["whirl_radius"]
               else "steady_rotation")
    eq, _, _ = equilibrium_class(params, u)
    return {"class": cls, "classifier": step.cls, "omega_l_mean": step.omega_l_mean,
            "omega_l_max": step.omega_l_max_mean, "omega_l_min": step.omega_l_min_mean,
            "amplitude": step.omega_l_max_mean - step.omega_l_min_mean,
            "period": step.period, "n_cycles": int(step.n_cycles), "r_mean": step.r_mean,
            "r_max": step.r_max_mean, "r_min": step.r_min_mean, "equilibrium": eq}


def quantities(params, task: dict, u: float | None) -> dict:
    """``quantity``: markers, and the equilibrium at u (module doc)."""
    from drill_sim.equilibria.markers import markers

    m = markers(params).to_dict()
    rec = {q: math.nan if m[q] is None else float(m[q]) for q in task["quantities"]}
    if "voltages" in task:
        eq, omega, n = equilibrium_class(params, u)
        rec |= {"omega_eq": omega, "equilibrium": eq, "n_equilibria": n}
    return rec


def _compute(task: dict, params, point) -> dict:
    kind = task["kind"]
    if kind in ("bifurcation", "equilibria"):
        return diagram_points(params, task)
    if kind == "steady_state":
        ic = task["initial"][[_ic_text(i) for i in task["initial"]].index(
            point.values["initial"])]
        return steady_state(params, task, point.voltage, ic)
    return quantities(params, task, point.voltage)


#: the modules each task kind computes with (imported lazily: the client that checks a
#: spec needs none of them)
TASK_MODULES = {
    "bifurcation": ("drill_sim.bifurcation.diagram",),
    "equilibria": ("drill_sim.bifurcation.diagram",),
    "steady_state": ("drill_sim.experiment.sweep", "drill_sim.simulate.simulator",
                     "drill_sim.equilibria.stability"),
    "quantity": ("drill_sim.equilibria.markers", "drill_sim.equilibria.stability"),
}


def prepare_worker(task: dict) -> float:
    """Import what ``task`` computes with and load the compiled kernel in this process
    (a worker, before its first point: scipy.signal alone takes about a second, the
    kernel another, and a point should not carry them); the seconds it took."""
    import importlib

    from drill_sim.simulate.warm import preload

    t0 = time.perf_counter()
    for name in TASK_MODULES.get(task["kind"], ()):
        importlib.import_module(name)
    preload()
    return time.perf_counter() - t0


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return f"{type(exc).__name__}: {text}"


def run_point(task: dict, base: dict, point) -> dict:
    """One point's record (module doc); ``_seconds``: its wall time (kept beside the
    table, not in it: the table must not depend on the machine)."""
    from drill_sim.model.parameters import parameters_from_mapping

    t0 = time.perf_counter()
    rec: dict[str, Any] = {"point": point.id, **point.values}
    try:
        merged = dict(base)
        merged.update(point.changes)
        params = parameters_from_mapping(merged, source=f"point {point.id}")
        rec.update(_compute(task, params, point))
        rec["error"] = ""
    except Exception as exc:   # a failing point is recorded, and the study goes on
        rec["error"] = _one_line(exc)
        last = traceback.extract_tb(exc.__traceback__)[-1:]
        if last:
            rec["error"] += f" ({last[0].filename.rsplit('/', 1)[-1]}:{last[0].lineno})"
    rec["_seconds"] = time.perf_counter() - t0
    return rec


__all__ = ["KINDS", "STEADY_CLASSES", "EQUILIBRIUM_CLASSES", "check_task", "expand",
           "columns", "run_point", "diagram_points", "steady_state", "quantities",
           "equilibrium_class"]
