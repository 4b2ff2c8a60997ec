"""Equilibria of the rig at a constant voltage (sections 4.2.1, 5.2.1).

Rotating equilibria (both discs at omega_eq != 0) solve (4.5)/(4.9) for the
torsional model and (5.2)/(5.3) for the full model; the latter adds the
torque b (m_r e)^2 omega^5 / D(omega) that the lateral damper takes from a
whirl of radius r_eq (5.11). Several roots are returned when the unbalance is
large enough for (5.4) to fail (figure 5.16). Between u_En and u_Ep (4.7),
(4.11) the rig rests on the equilibrium set (4.14), (4.15), (4.27), (5.5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drill_sim.model.friction import lower_friction, upper_friction
from drill_sim.model.models import make_model
from drill_sim.model.parameters import RigParameters
from drill_sim.simulate.roots import brent_root


@dataclass(frozen=True)
class Equilibrium:
    """A rotating equilibrium: speed (rad/s), twist alpha (rad), whirl x, y, r (m)."""

    u: float
    omega: float
    alpha: float
    x: float = 0.0
    y: float = 0.0

    @property
    def r(self) -> float:
        return math.hypot(self.x, self.y)

    def state(self, params: RigParameters) -> np.ndarray:
        """The state vector of the model selected by ``params.model``."""
        if params.model == "full":
            return np.array([0.0, self.alpha, self.x, self.y, self.omega, self.omega, 0.0, 0.0])
        return np.array([0.0, self.alpha, self.omega, self.omega])


@dataclass(frozen=True)
class EquilibriumSet:
    """The rig at rest: omega_u = omega_l = 0 and alpha in [alpha_min, alpha_max] (4.14)."""

    u: float
    alpha_min: float
    alpha_max: float


def _lateral(params: RigParameters):
    lateral = params.model == "full" and not params.lateral_fixed
    M = params.m_r_eff + params.m_t
    eps = params.m_r_eff * params.e_eff
    return lateral, M, eps, params.k_lat, params.b_lat


def whirl_denominator(params: RigParameters, omega):
    """D(omega) = M^2 w^4 + b^2 w^2 - 2 k M w^2 + k^2 of (5.2), M = m_r + m_t."""
    _, M, _, k, b = _lateral(params)
    w2 = np.asarray(omega, dtype=float) ** 2
    return M * M * w2 * w2 + b * b * w2 - 2.0 * k * M * w2 + k * k


def whirl_radius(params: RigParameters, omega):
    """r_eq (5.11) of the steady whirl at speed omega, m (0 for the torsional model)."""
    lateral, _, eps, _, _ = _lateral(params)
    if not lateral:
        return np.zeros_like(np.asarray(omega, dtype=float))
    omega = np.asarray(omega, dtype=float)
    return eps * omega ** 2 / np.sqrt(whirl_denominator(params, omega))


def whirl_torque(params: RigParameters, omega):
    """Torque b (m_r e)^2 omega^5 / D(omega) the lateral damper draws at a whirl, N m."""
    lateral, _, eps, _, b = _lateral(params)
    omega = np.asarray(omega, dtype=float)
    if not lateral:
        return np.zeros_like(omega)
    return b * eps ** 2 * omega ** 5 / whirl_denominator(params, omega)


def residual(params: RigParameters, u: float, omega):
    """Left side of the first equation of (4.5)/(5.3) (times the denominator), N m:
    k_m u - T_fu(w) - T_fl(w) - whirl torque."""
    up, lo = upper_friction(params), lower_friction(params)
    omega = np.asarray(omega, dtype=float)
    return (params.k_m * u - up.slip_torque(omega) - lo.slip_torque(omega)
            - whirl_torque(params, omega))


def _roots(params: RigParameters, u: float, sign: int, n_grid: int = 4000) -> list[float]:
    up = upper_friction(params)
    slope = up.slope_of(sign)
    w_max = abs(params.k_m * u) / slope + 1.0        # beyond it the residual has the sign -sign
    grid = sign * np.concatenate([np.geomspace(1e-9, 1e-2, 200), np.linspace(1e-2, w_max, n_grid)])
    F = residual(params, u, grid)
    roots = []
    for i in np.flatnonzero(np.sign(F[:-1]) * np.sign(F[1:]) <= 0):
        a, b = grid[i], grid[i + 1]
        if F[i] == 0:
            roots.append(float(a))
            continue
        if F[i + 1] == 0:
            continue
        roots.append(brent_root(lambda w: float(residual(params, u, w)), a, b, xtol=1e-14))
    return sorted(set(roots), key=abs)


def alpha_eq(params: RigParameters, omega: float) -> float:
    """Twist at a rotating equilibrium, second equation of (4.5)/(5.2), rad."""
    T_fl = float(lower_friction(params).slip_torque(omega))
    return -(T_fl + float(whirl_torque(params, omega))) / params.k_theta


def whirl_position(params: RigParameters, omega: float, alpha: float) -> tuple[float, float]:
    """x_eq, y_eq of (5.2) in the co-rotating frame, m."""
    lateral, M, eps, k, b = _lateral(params)
    if not lateral:
        return 0.0, 0.0
    D = float(whirl_denominator(params, omega))
    w2 = omega * omega
    c, s = math.cos(alpha), math.sin(alpha)
    x = (eps * w2 * (k - M * w2) * c + b * eps * omega * w2 * s) / D
    y = (eps * w2 * (k - M * w2) * s - b * eps * omega * w2 * c) / D
    return x, y


def equilibria(params: RigParameters, u: float) -> list[Equilibrium]:
    """All rotating equilibria at voltage u, slowest first (empty inside the stick range)."""
    out = []
    for sign in (1, -1):
        for w in _roots(params, u, sign):
            if w == 0.0:
                continue
            a = alpha_eq(params, w)
            x, y = whirl_position(params, w, a)
            out.append(Equilibrium(u, w, a, x, y))
    return out


def equilibrium(params: RigParameters, u: float) -> Equilibrium:
    """The rotating equilibrium at u; an error if there is none or several."""
    eqs = equilibria(params, u)
    if len(eqs) != 1:
        raise ValueError(f"u = {u!r} V has {len(eqs)} rotating equilibria "
                         f"(u_En = {params.u_En:.6g} V, u_Ep = {params.u_Ep:.6g} V)")
    return eqs[0]


def equilibrium_set(params: RigParameters, u: float) -> EquilibriumSet | None:
    """(4.14), (4.15): the resting equilibria for u_En <= u <= u_Ep, else None."""
    if not params.u_En <= u <= params.u_Ep:
        return None
    # alpha where the upper law's and the lower law's stick intervals hold the disc
    up, lo = upper_friction(params), lower_friction(params)
    k, kt = params.k_m, params.k_theta
    a_min = max((-k * u + up.lo) / kt, lo.lo / kt)
    a_max = min((-k * u + up.hi) / kt, lo.hi / kt)
    return EquilibriumSet(u, a_min, a_max)


def model_residual(params: RigParameters, eq: Equilibrium) -> float:
    """Largest |d/dt| of the model's own right-hand side at ``eq`` (0 up to rounding):
    ties the closed-form (4.5)/(5.2) to the equations the simulator integrates."""
    m = make_model(params)
    s = 1 if eq.omega > 0 else -1
    f = np.array(m.rhs(eq.state(params).tolist(), eq.u, s, s, params.lateral_fixed))
    f[m.THETA_U] = 0.0
    return float(np.max(np.abs(f)))
