"""The bifurcation types of the diagram, each declared once: the registry.

A :class:`BifurcationType` says what a type is and everything the code does with it:

* where it is found (``kinds``: on equilibrium and/or periodic branches);
* its **test function** on a periodic branch point, ``test(problem, X, J, info, data)``
  (``problem`` the shooting problem, ``data`` the point's multipliers): a number that
  changes sign at the bifurcation; the continuation engine (:mod:`drill_sim.continuation`)
  evaluates it at every point, and locates a sign change between two points by the secant
  method on the arclength. Types without one are found another way, said in ``located``
  (the engine's turning-point test for folds, an eigenvalue count on equilibrium curves
  for Hopf points, the event sequence of the orbit for grazings);
* its **test on an equilibrium curve**, ``curve_test(samples)``: an array over the
  samples of an :class:`~drill_sim.equilibria.branches.EquilibriumCurve` whose sign
  changes are located by Brent's method on the curve (the voltage curves and the curves
  traced in another parameter alike);
* what a located zero **records**: ``record(point, where)`` with the located point (a
  :class:`~drill_sim.continuation.ContinuationPoint` on a periodic branch, a one-sample
  ``EquilibriumCurve`` on an equilibrium curve) and a text naming where it is; it
  returns the JSON fields of the bifurcation (a ``"subtype"`` key becomes the subtype),
  a message (str) why the zero is not this bifurcation, or None (drop it silently; on
  an equilibrium curve a message drops it too);
* how it is **labelled** (``label_rank``: 0 Hopf letters B, C, F, ...; 1 and 2 the other
  letters D, E, H, ... of figures 4.9/5.6; 3 numbered ``prefix``1, ``prefix``2, ...) and
  **drawn** (``marker``, ``color``; the label next to the marker).

Adding a type is one :func:`register` call (see docs/how-to-change.md); the periodic
branches detect through :func:`periodic_tests` and :func:`record_fields`, the
equilibrium curves through :func:`curve_tests` (which the diagram passes to them), the
result
types validate with :func:`get`, the diagram labels and the plot draws from here. The
JSON layout does not depend on the type: ``{"type": NAME, PARAMETER: value, "subtype":
..., "branch": ..., "label": ..., FIELDS...}``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BifurcationType:
    """One bifurcation type (module doc)."""

    name: str
    description: str
    kinds: tuple[str, ...]              #: "equilibrium" and/or "periodic"
    located: str                        #: how a point of this type is found and located
    marker: str = "o"                   #: matplotlib marker
    color: str = "k"                    #: matplotlib colour
    prefix: str = ""                    #: label prefix of numbered points (rank 3)
    test: Callable | None = None        #: test(problem, X, J, info, data) -> float
    #: test on an equilibrium curve: curve_test(samples) -> array, one value per sample
    #: of an :class:`~drill_sim.equilibria.branches.EquilibriumCurve` (p, omega, states,
    #: eigenvalues, u, r); its sign changes are located by Brent on the curve
    curve_test: Callable | None = None
    record: Callable | None = None      #: record(point, where) -> dict | str | None
    label_rank: Callable = lambda bif: 3

    def __post_init__(self):
        if not self.name.isidentifier():
            raise ValueError(f"bifurcation type name {self.name!r} must be an identifier "
                             "(it is a JSON value and a test-function key)")
        bad = set(self.kinds) - {"equilibrium", "periodic"}
        if not self.kinds or bad:
            raise ValueError(f"bifurcation type {self.name!r}: kinds {self.kinds!r} must "
                             "be 'equilibrium' and/or 'periodic'")
        if self.label_rank is not None and not callable(self.label_rank):
            raise ValueError(f"bifurcation type {self.name!r}: label_rank must be callable")


_REGISTRY: dict[str, BifurcationType] = {}


def register(kind: BifurcationType) -> BifurcationType:
    """Add a type (its name must be new); returns it."""
    if kind.name in _REGISTRY:
        raise ValueError(f"bifurcation type {kind.name!r} is registered already")
    _REGISTRY[kind.name] = kind
    return kind


def unregister(name: str) -> None:
    """Remove a type (e.g. a test-only one); an unknown name is an error."""
    get(name)
    del _REGISTRY[name]


def get(name: str) -> BifurcationType:
    """The registered type ``name``; ValueError naming the valid ones otherwise."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"bifurcation type {name!r} is not one of "
                         f"{tuple(_REGISTRY)}") from None


def names() -> tuple[str, ...]:
    """Names of the registered types, in registration order."""
    return tuple(_REGISTRY)


def periodic_tests(problem, X, J, info, data) -> dict[str, float]:
    """The test functions of all periodic types at one branch point (in registration
    order: the order in which zeros between two points are recorded)."""
    return {k.name: float(k.test(problem, X, J, info, data)) for k in _REGISTRY.values()
            if k.test is not None and "periodic" in k.kinds}


def curve_tests() -> tuple[BifurcationType, ...]:
    """The equilibrium types with a test on equilibrium curves, in registration order."""
    return tuple(k for k in _REGISTRY.values()
                 if k.curve_test is not None and "equilibrium" in k.kinds)


def record_fields(name: str, point, where: str):
    """What a located zero of ``name`` records (see :class:`BifurcationType`)."""
    kind = get(name)
    return {} if kind.record is None else kind.record(point, where)


def marker_of(name: str) -> tuple[str, str]:
    """(marker, colour) of a type; a black circle for an unknown one."""
    kind = _REGISTRY.get(name)
    return (kind.marker, kind.color) if kind is not None else ("o", "k")


# ------------------------------------------------------------------ the rig's types
def nearest_multiplier(multipliers: np.ndarray, value: float) -> complex:
    """The multiplier closest to ``value`` (+1 at a fold, -1 at a period doubling); NaN
    if there is none."""
    if not multipliers.size:
        return complex(math.nan)
    return complex(multipliers[int(np.argmin(np.abs(multipliers - value)))])


def _nontrivial(point) -> np.ndarray:
    return point.data.get("nontrivial", np.zeros(0))


def _record_fold(point, where):
    crit = nearest_multiplier(_nontrivial(point), 1.0)
    if not abs(crit - 1.0) < 0.2:
        return (f"turning point at {where} without a multiplier near +1 (closest "
                f"{crit:.3g}): not reported as a fold")
    return {"multiplier": crit.real}


def _test_period_doubling(problem, X, J, info, data) -> float:
    """det(I + M) over the nontrivial multipliers, prod(1 + mu): zero when a real
    multiplier passes -1."""
    return float(np.real(np.prod(1.0 + data["nontrivial"])))


def _record_period_doubling(point, where):
    crit = nearest_multiplier(_nontrivial(point), -1.0)
    if not abs(crit + 1.0) < 0.2:
        # det(M + I) also changes sign where the branch turns with a noisy Jacobian
        # (a stick-slip branch ending in a failed corrector): not a period doubling
        return (f"det(M + I) changes sign at {where} without a multiplier near -1 "
                f"(closest {crit:.3g}): not reported as a period doubling")
    return {"multiplier": crit.real}


def _test_neimark_sacker(problem, X, J, info, data) -> float:
    """The bialternate product prod_{i<j} (mu_i mu_j - 1) of the nontrivial multipliers:
    continuous in the multipliers whether they are real or complex; 0 for a pair on the
    unit circle (or a real reciprocal pair, a neutral saddle, sorted out when recorded).
    NaN (no test) with fewer than two multipliers."""
    mu = data["nontrivial"]
    if mu.size < 2:
        return math.nan
    i, j = np.triu_indices(mu.size, 1)
    return float(np.real(np.prod(mu[i] * mu[j] - 1.0)))


def _record_neimark_sacker(point, where):
    nontriv = _nontrivial(point)
    cplx = nontriv[np.abs(nontriv.imag) > 1e-9]
    if not cplx.size:
        return None
    k = int(np.argmin(np.abs(np.abs(cplx) - 1.0)))
    if abs(abs(cplx[k]) - 1.0) > 0.05:
        return None                     # a neutral saddle, not a Neimark-Sacker point
    return {"angle": float(abs(np.angle(cplx[k])))}


def _fold_rank(bif) -> int:
    # a periodic fold is a lettered point of figures 4.9/5.6 (H, ...); an equilibrium
    # fold (figure 5.16) is numbered LP1, LP2, ...
    return 2 if bif.data.get("kind") == "periodic" else 3


register(BifurcationType(
    "hopf", "a complex pair of eigenvalues of the equilibrium crosses the imaginary axis "
    "(sections 4.2.1, 5.2.1); subtype from the first Lyapunov coefficient",
    ("equilibrium",), "a change of the unstable eigenvalue counts on an equilibrium curve, "
    "bisected, then Brent on the critical pair's real part (drill_sim.equilibria.branches)",
    "o", "tab:red", label_rank=lambda bif: 0))
register(BifurcationType(
    "fold", "a turning point of a branch in the parameter (a multiplier +1 on a periodic "
    "branch, a real eigenvalue 0 on an equilibrium curve)", ("equilibrium", "periodic"),
    "the sign change of the tangent's parameter component (the continuation engine's "
    "turning-point test, secant on the arclength); on equilibrium curves du/domega",
    "s", "tab:purple", "LP", record=_record_fold, label_rank=_fold_rank))
register(BifurcationType(
    "period_doubling", "a real Floquet multiplier passes -1 (figure 5.9's cascade)",
    ("periodic",), "secant on the arclength for the zero of det(M + I)", "D", "tab:orange",
    "PD", test=_test_period_doubling, record=_record_period_doubling))
register(BifurcationType(
    "neimark_sacker", "a complex pair of Floquet multipliers crosses the unit circle",
    ("periodic",), "secant on the arclength for the zero of the bialternate product",
    "^", "tab:brown", "NS", test=_test_neimark_sacker,
    record=_record_neimark_sacker))
register(BifurcationType(
    "discontinuous_fold", "the branch turns back in p at a grazing, the multipliers jump "
    "instead of passing +1 (figure 4.9: D, E)", ("periodic",),
    "a grazing after which the next segment turns back in p (drill_sim.periodic.branches; "
    "drill_sim.bifurcation.diagram retypes such grazings)", "v", "tab:green",
    "DF", label_rank=lambda bif: 1))
register(BifurcationType(
    "grazing", "the orbit's event sequence changes: min omega_l reaches 0, or a stick "
    "phase shrinks to nothing", ("periodic",), "bisection of the continuation step to the "
    "first point whose event sequence differs (the engine's admissibility boundary)",
    "x", "tab:olive", "g"))
