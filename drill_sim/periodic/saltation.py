"""The saltation matrix: how a perturbation of the state jumps where the vector field does.

At an event on a switching surface h(x) = 0 (a stick onset, a slip onset of the rig's
Filippov system) the flow's Jacobian is multiplied by the saltation matrix; the
monodromy of a stick-slip orbit is the product of the smooth phases' sensitivities and
these jumps (docs/periodic-orbits.md). Used by the variational equations
(:mod:`drill_sim.periodic.variational`) and the finite-difference monodromy's checks
(:mod:`drill_sim.periodic.floquet`).
"""

from __future__ import annotations

import numpy as np


def saltation_matrix(f_minus, f_plus, grad_h) -> np.ndarray:
    """S = I + (f+ - f-) grad_h^T / (grad_h^T f-) at an event on h(x) = 0 with no state
    reset (Leine & Nijmeijer 2004; docs/periodic-orbits.md)."""
    fm, fp, g = (np.asarray(v, float) for v in (f_minus, f_plus, grad_h))
    den = float(g @ fm)
    if den == 0.0:
        raise ValueError("the orbit is tangent to the switching surface (grazing): "
                         "grad_h . f- = 0, no saltation matrix")
    return np.eye(fm.size) + np.outer(fp - fm, g) / den
