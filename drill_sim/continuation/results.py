"""Result types of the bifurcation analysis: branch points, branches, bifurcation points.

Shared by the equilibrium analysis, the periodic-orbit continuation and the diagram
(``drill-sim bifurcation``), and written to JSON by :meth:`Branch.to_dict` /
:meth:`Bifurcation.to_dict` in the layout the CLI documents:

    {"branches": [{"kind": "equilibrium"|"periodic", "parameter": "u", "points": [
         {"u": ..., "stable": ..., "omega_l_max": ..., "omega_l_min": ..., "r_max": ...,
          "r_min": ..., "period": ..., "multipliers": [[re, im], ...]}, ...]}, ...],
     "bifurcations": [{"type": "hopf", "u": ..., "subtype": "subcritical", "branch": 0}, ...]}

Units: the parameter in its SI unit (V for u), speeds in rad/s, r in m, period in s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drill_sim.continuation import bifurcation_types

BRANCH_KINDS = ("equilibrium", "periodic")


def _num(value):
    """JSON-safe float: NaN/inf become None."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


@dataclass
class BranchPoint:
    """One solution on a branch at parameter value ``p``.

    ``state`` is the model's state vector (equilibrium, or the orbit's point on its
    Poincare section); for an equilibrium max and min coincide and ``period`` is None.
    ``multipliers`` are the Floquet multipliers (periodic) and ``eigenvalues`` the
    eigenvalues of the linearisation (equilibrium); either may be empty.
    """

    p: float
    state: np.ndarray
    stable: bool
    omega_l_max: float
    omega_l_min: float
    r_max: float = 0.0
    r_min: float = 0.0
    period: float | None = None
    multipliers: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    eigenvalues: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    stick: bool = False  #: the orbit has a stick phase of the lower disc

    def to_dict(self, parameter: str = "u") -> dict:
        def pairs(values):
            return [[_num(z.real), _num(z.imag)] for z in np.asarray(values, complex)]

        return {
            parameter: _num(self.p), "stable": bool(self.stable),
            "omega_l_max": _num(self.omega_l_max), "omega_l_min": _num(self.omega_l_min),
            "r_max": _num(self.r_max), "r_min": _num(self.r_min),
            "period": _num(self.period), "stick": bool(self.stick),
            "multipliers": pairs(self.multipliers), "eigenvalues": pairs(self.eigenvalues),
            "state": [_num(v) for v in np.asarray(self.state, float)],
        }


@dataclass
class Branch:
    """A continuous family of equilibria or periodic orbits over one parameter."""

    kind: str  #: "equilibrium" | "periodic"
    parameter: str  #: parameter name as in RigParameters ("u" for the voltage)
    points: list[BranchPoint] = field(default_factory=list)
    label: str = ""  #: e.g. "e1", "p2" as in the thesis's figures
    origin: str = ""  #: how it started: "analytic", "hopf", "simulation", "period_doubling"
    end: str = ""  #: why it stopped: "range", "grazing", "no convergence: ...", ...

    def __post_init__(self):
        if self.kind not in BRANCH_KINDS:
            raise ValueError(f"branch kind {self.kind!r} is not one of {BRANCH_KINDS}")

    def array(self, name: str) -> np.ndarray:
        """A column of the branch, e.g. ``branch.array("omega_l_max")`` or ``"p"``."""
        return np.array([np.nan if getattr(pt, name) is None else getattr(pt, name)
                         for pt in self.points], float)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "parameter": self.parameter, "label": self.label,
                "origin": self.origin, "end": self.end,
                "points": [pt.to_dict(self.parameter) for pt in self.points]}


@dataclass
class Bifurcation:
    """A located bifurcation point at parameter value ``p``.

    ``type``: a name registered in :mod:`drill_sim.continuation.bifurcation_types`; ``subtype``
    refines it, e.g. hopf: "subcritical" | "supercritical" | "degenerate"."""

    type: str
    p: float
    subtype: str | None = None
    branch: int | None = None  #: index into the diagram's branch list
    parameter: str = "u"
    state: np.ndarray | None = None
    label: str = ""  #: e.g. "B", "C", "D", "E" as in figure 4.9
    data: dict = field(default_factory=dict)  #: extras (period, omega, l1, multiplier...)

    def __post_init__(self):
        bifurcation_types.get(self.type)      # ValueError naming the registered types

    def to_dict(self) -> dict:
        out = {"type": self.type, self.parameter: _num(self.p), "subtype": self.subtype,
               "branch": self.branch, "label": self.label}
        if self.state is not None:
            out["state"] = [_num(v) for v in np.asarray(self.state, float)]
        for key, value in self.data.items():
            out[key] = _num(value) if isinstance(value, (int, float, np.floating)) else value
        return out
