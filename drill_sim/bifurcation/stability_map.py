"""Two-parameter stability map of the equilibria (figure 5.15).

For each value of a second parameter (e.g. ``added_mass``, kg, figure 5.15) on a grid, the
equilibrium branches over the voltage are computed (:func:`voltage_branches`) and their
Hopf points and folds kept: the Hopf curves in the (u, NAME) plane bound the region where
the equilibria are unstable. ``unstable[i, j]`` says that at u = ``u[j]`` and NAME =
``values[i]`` no rotating equilibrium is stable (the rig cannot run at constant speed).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from drill_sim.equilibria.branches import BranchError, _with, check_parameter, voltage_branches
from drill_sim.model.parameters import RigParameters


@dataclass
class StabilityMap:
    """Hopf and fold points of the equilibria over (u, NAME), and the unstable region."""

    name: str
    values: np.ndarray                  #: NAME grid (its SI unit)
    u: np.ndarray                       #: voltage grid, V
    unstable: np.ndarray                #: (len(values), len(u)) bool
    hopf: list[tuple[float, float, str]] = field(default_factory=list)  #: (value, u, subtype)
    folds: list[tuple[float, float]] = field(default_factory=list)      #: (value, u)

    def to_dict(self) -> dict:
        return {"name": self.name, "values": self.values.tolist(), "u": self.u.tolist(),
                "unstable": self.unstable.astype(int).tolist(),
                "hopf": [{self.name: v, "u": u, "subtype": s} for v, u, s in self.hopf],
                "folds": [{self.name: v, "u": u} for v, u in self.folds]}


def stability_map(params: RigParameters, name: str, values_range: tuple[float, float],
                  u_range: tuple[float, float], *, n_values: int = 21, n_u: int = 201,
                  n_samples: int = 400) -> StabilityMap:
    """The map over ``name`` in ``values_range`` (``n_values`` values) against u in
    ``u_range`` (figure 5.15: added mass 0..5 kg against 0..5 V)."""
    check_parameter(params, name)
    if name == "u":
        raise BranchError("the map's second parameter must not be u itself")
    lo, hi = sorted(map(float, values_range))
    _with(params, name, lo)
    _with(params, name, hi)
    values = np.linspace(lo, hi, n_values)
    ug = np.linspace(*sorted(map(float, u_range)), n_u)
    unstable = np.zeros((n_values, n_u), bool)
    out = StabilityMap(name, values, ug, unstable)
    for i, v in enumerate(values):
        prm = dataclasses.replace(params, **{name: float(v)})
        an = voltage_branches(prm, (ug[0], ug[-1]), n=n_samples)
        exists = np.zeros(n_u, bool)
        stable = np.zeros(n_u, bool)
        if an.stuck is not None:
            inside = (ug >= an.stuck[0]) & (ug <= an.stuck[1])
            exists |= inside
            stable |= inside
        for curve, events in zip(an.curves, an.events, strict=True):
            p, st = curve.p, curve.stable
            lo_p, hi_p = np.minimum(p[:-1], p[1:]), np.maximum(p[:-1], p[1:])
            inside = (ug[None, :] >= lo_p[:, None]) & (ug[None, :] <= hi_p[:, None])
            exists |= inside.any(axis=0)
            stable |= (inside & (st[:-1] & st[1:])[:, None]).any(axis=0)
            for e in events:
                if e.type == "hopf":
                    out.hopf.append((float(v), float(e.p), e.hopf.subtype))
                elif e.type == "fold":
                    out.folds.append((float(v), float(e.p)))
        unstable[i] = exists & ~stable
    return out
