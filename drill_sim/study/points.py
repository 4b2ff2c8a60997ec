"""The points of a study: a grid over one or two axes, or N random samples.

A :class:`Point` carries its id (its place in the study, 0..N-1: grid points in
row-major order, the first axis slowest; samples in drawing order), the values of what
is varied (the table's columns) and the parameter changes and voltage they mean. The
same spec gives the same points in the same order on every machine (samples from
``numpy.random.default_rng(seed)``), so ``--resume`` and any number of workers agree on
what point ``id`` is.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from drill_sim.study.checks import VOLTAGE
from drill_sim.study.spec import StudySpec
from drill_sim.study.tasks import expand


@dataclass(frozen=True)
class Point:
    """``values``: column -> value of what is varied; ``changes``: the rig parameters
    set at this point; ``voltage``: the motor voltage, V, if the point fixes one."""

    id: int
    values: dict
    changes: dict
    voltage: float | None = None


def _grid(spec: StudySpec) -> list[tuple[dict, dict, float | None]]:
    out = []
    for combo in itertools.product(*(a.values for a in spec.grid)):
        values, changes, voltage = {}, {}, None
        for axis, v in zip(spec.grid, combo, strict=True):
            values[axis.name] = float(v)
            if axis.name == VOLTAGE:
                voltage = float(v)
            elif axis.offset:
                for n in axis.offset:
                    changes[n] = float(getattr(spec.base, n) + v)
            else:
                changes[axis.name] = float(v)
        out.append((values, changes, voltage))
    return out


def _samples(spec: StudySpec) -> list[tuple[dict, dict, float | None]]:
    s = spec.samples
    rng = np.random.default_rng(s.seed)
    columns: dict[str, np.ndarray] = {}
    # one draw per distribution, in a fixed order: the uniform boxes by name, then the
    # normal; adding a box does not change the normal draws' stream position silently
    for name in sorted(s.uniform):
        lo, hi = s.uniform[name]
        columns[name] = rng.uniform(lo, hi, s.n)
    if s.normal is not None:
        draws = rng.multivariate_normal(np.array(s.normal.mean), np.array(s.normal.cov),
                                        size=s.n, method="svd")
        for k, name in enumerate(s.normal.names):
            columns[name] = draws[:, k]
    out = []
    for i in range(s.n):
        values = {name: float(col[i]) for name, col in columns.items()}
        voltage = values.get(VOLTAGE)
        changes = {k: v for k, v in values.items() if k != VOLTAGE}
        out.append((values, changes, voltage))
    return out


def study_points(spec: StudySpec) -> list[Point]:
    """All points of the study, with the task's own expansion (e.g. several voltages
    or initial conditions per parameter set, :func:`drill_sim.study.tasks.expand`)."""
    base = _grid(spec) if spec.grid else _samples(spec)
    points = []
    for values, changes, voltage in base:
        for extra, v in expand(spec.task, voltage):
            points.append(Point(len(points), {**values, **extra}, changes, v))
    return points


def point_columns(spec: StudySpec) -> list[str]:
    """The columns of what is varied, in table order."""
    points = study_points(spec)
    return list(points[0].values) if points else []


__all__ = ["Point", "study_points", "point_columns"]
