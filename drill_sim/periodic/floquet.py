"""Monodromy matrix and Floquet multipliers of a periodic orbit of the nonsmooth flow.

Finite differences of the event-aware flow (thesis 2.2.2, after Leine et al. 1998): the
orbit is started at a point of a slip phase, each coordinate perturbed in turn, every run
integrated over the same period T, and column j of the monodromy matrix is
(x_T,j - x_T) / xi. The perturbed runs must pass through the same event sequence as the
orbit (docs/periodic-orbits.md): if one does not (near a grazing), the step is reduced, then the
matrix is returned with ``consistent = False`` and a message saying which run differed.

For an autonomous orbit one multiplier is 1 (eigenvector f(x0), thesis 2.2.2); an orbit
with a stick phase of the lower disc has a multiplier 0, because entering stick the
saltation matrix S = I + (f+ - f-) grad h^T / (grad h^T f-) (docs/periodic-orbits.md) maps onto a
space of one dimension less.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drill_sim.model.models import RigModel
from drill_sim.periodic.flow import SHOOTING_RTOL, Flow, free_indices
from drill_sim.periodic.variational import sensitivity


@dataclass
class Monodromy:
    """Monodromy matrix over the reduced state ``indices`` (theta_u left out)."""

    matrix: np.ndarray
    multipliers: np.ndarray      #: eigenvalues, largest modulus first
    indices: np.ndarray
    start: np.ndarray            #: full state the matrix refers to
    period: float
    flow_direction: np.ndarray   #: f(start) on ``indices``
    trivial_error: float         #: |M f - f| / |f|: how well the multiplier 1 comes out
    consistent: bool
    message: str = ""

    def trivial(self) -> complex:
        """The multiplier closest to 1 (the flow direction)."""
        return complex(self.multipliers[np.argmin(np.abs(self.multipliers - 1.0))])


def slip_start(flow: Flow, state, period: float, samples: int = 2001) -> np.ndarray:
    """A point of the orbit through ``state`` in the middle of its longest slip phase of
    the lower disc (largest |omega_l|), where finite differences do not straddle events."""
    run = flow.run(state, period, dense=True)
    t = np.linspace(0.0, run.T, samples)
    Y, _ = run.simulator.sample(t)
    y = Y[int(np.argmax(np.abs(Y[:, flow.model.OMEGA_L])))].copy()
    return y


def monodromy(model: RigModel, u: float, state, period: float, *,
              rtol: float = SHOOTING_RTOL, step: float = 1e-6,
              from_slip: bool = True, method: str = "fd") -> Monodromy:
    """Monodromy matrix of the orbit through ``state`` with period ``period`` (s) at
    voltage ``u`` (V) by forward differences of the event-aware flow (``method`` "fd"),
    or from the variational equations with saltation matrices along one run
    ("variational", :mod:`drill_sim.periodic.variational`; exact up to the integration
    tolerance, always ``consistent``).

    ``from_slip``: first move the start to the middle of a slip phase (see
    :func:`slip_start`). Raises nothing for inconsistent event sequences; see
    ``Monodromy.consistent``."""
    if method not in ("fd", "variational"):
        raise ValueError(f"method {method!r}: choose 'fd' or 'variational'")
    flow = Flow(model, u, rtol=rtol)
    y0 = slip_start(flow, state, period) if from_slip else np.asarray(state, float)
    y0[model.THETA_U] = 0.0
    idx = free_indices(model, stick=False)
    base = flow.run(y0, period, dense=method == "variational")
    sc = model.state_scale()[idx]
    message = ""
    consistent = True
    if method == "variational":
        M = sensitivity(flow, base)[np.ix_(idx, idx)]
        return _result(flow, M, y0, idx, period, True, "")
    for attempt in range(3):
        h = step * 10.0 ** (-attempt) * np.maximum(sc, np.abs(y0[idx]))
        M = np.empty((idx.size, idx.size))
        bad = []
        for j in range(idx.size):
            yj = y0.copy()
            yj[idx[j]] += h[j]
            run = flow.run(yj, period)
            if run.signature != base.signature:
                bad.append((model.state_names[idx[j]], run.signature))
            M[:, j] = (run.y[idx] - base.y[idx]) / h[j]
        if not bad:
            break
    if bad:
        consistent = False
        name, sig = bad[0]
        message = (f"perturbing {name} changes the event sequence from "
                   f"{list(base.signature)} to {list(sig)} (orbit near a grazing): the "
                   "finite-difference monodromy is not reliable there")
    return _result(flow, M, y0, idx, period, consistent, message)


def _result(flow, M, y0, idx, period, consistent, message) -> Monodromy:
    f = flow.field(y0)[idx]
    mu = np.linalg.eigvals(M)
    mu = mu[np.argsort(-np.abs(mu))]
    err = float(np.linalg.norm(M @ f - f) / max(np.linalg.norm(f), 1e-300))
    return Monodromy(M, mu, idx, y0, float(period), f, err, consistent, message)
