"""Energy and Lyapunov functions of the rig (4.22), (3.13), (5.7).

With a monotone lower friction law these do not increase along solutions
(4.24), (5.9): a property the simulator must reproduce, and a check that the
integrated equations are those of the Lagrangian (3.11)-(3.14).
"""

from __future__ import annotations

import numpy as np

from drill_sim.model.models import FullModel, RigModel, TorsionalModel


def lyapunov_torsional(model: TorsionalModel, Y: np.ndarray, omega_eq: float,
                       alpha_eq: float) -> np.ndarray:
    """V_t (4.22) = k_theta/2 (alpha - alpha_eq)^2 + J_u/2 (w_u - w_eq)^2 + J_A/2 (w_l - w_eq)^2.

    ``Y``: states (N, 4) of :class:`TorsionalModel`; J.
    """
    p = model.params
    a, wu, wl = Y[:, 1], Y[:, 2], Y[:, 3]
    return (0.5 * p.k_theta * (a - alpha_eq) ** 2 + 0.5 * p.J_u * (wu - omega_eq) ** 2
            + 0.5 * p.J_A_eff * (wl - omega_eq) ** 2)


def kinetic_energy(model: FullModel, Y: np.ndarray) -> np.ndarray:
    """Kinetic energy T(q, qdot) of (3.13) for states (N, 8) of :class:`FullModel`, J.

    With alpha_dot = w_l - w_u the unbalance velocity terms combine into
    e w_l (sin, cos) of alpha.
    """
    p = model.params
    m_r, e = p.m_r_eff, p.e_eff
    a, x, y, wu, wl, xd, yd = (Y[:, i] for i in range(1, 8))
    s, c = np.sin(a), np.cos(a)
    vx, vy = xd - y * wu, yd + x * wu          # geometric centre, fixed-frame speed
    return (0.5 * m_r * ((vx - e * wl * s) ** 2 + (vy + e * wl * c) ** 2)
            + 0.5 * p.m_t * (vx ** 2 + vy ** 2) + 0.5 * p.J_u * wu ** 2
            + 0.5 * p.J_C_eff * wl ** 2)


def potential_energy(model: FullModel, Y: np.ndarray, alpha_eq: float = 0.0) -> np.ndarray:
    """V(q - q_eq) of (3.13): k/2 (x^2 + y^2) + k_theta/2 (alpha - alpha_eq)^2, J."""
    p = model.params
    return 0.5 * p.k_lat * (Y[:, 2] ** 2 + Y[:, 3] ** 2) + 0.5 * p.k_theta * (
        Y[:, 1] - alpha_eq) ** 2


def lyapunov_full(model: FullModel, Y: np.ndarray, alpha_eq: float) -> np.ndarray:
    """V_i (5.7) about a point (0, 0, 0, alpha_eq) of the equilibrium set (5.5), J."""
    return kinetic_energy(model, Y) + potential_energy(model, Y, alpha_eq)


def lyapunov(model: RigModel, Y: np.ndarray, omega_eq: float, alpha_eq: float) -> np.ndarray:
    """(4.22) for the torsional model, (5.7) for the full one (omega_eq must be 0 there)."""
    if isinstance(model, FullModel):
        if omega_eq != 0.0:
            raise ValueError(f"(5.7) is defined about the equilibrium set (omega_eq = 0), "
                             f"got omega_eq = {omega_eq!r}")
        return lyapunov_full(model, Y, alpha_eq)
    return lyapunov_torsional(model, Y, omega_eq, alpha_eq)
