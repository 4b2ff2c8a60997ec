"""Closed-form stick phase of the torsional model (docs/simulation.md, stick phases).

While the lower disc sticks (omega_l = 0) and the upper disc slips with sign
s_u under a constant voltage, (4.1) reduces to a linear system in
z = (omega_u, alpha)::

    J_u omega_u' = k_m u + k_theta alpha - c - d omega_u,    alpha' = -omega_u

with T_fu = c + d omega_u the slip branch of the upper law (3.26): every upper law
of :mod:`drill_sim.model.friction` is affine on each slip branch. Its solution is
z(tau) = z* + a1 v1 exp(l1 tau) + a2 v2 exp(l2 tau), z* = (0, (c - k_m u) / k_theta),
v = (-l, 1). The phase ends where the holding torque -k_theta alpha reaches
+-T_sl (stick -> slip) or where omega_u reaches 0 (the upper disc stops); both
are roots of sums of two exponentials, found here without any time stepping.
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from drill_sim.simulate.roots import brent_root


class TorsionalStickPhase:
    """Exact solution of one lower-stick phase from (theta_u0, alpha0, omega_u0) at t0."""

    def __init__(self, model, t0: float, y0, u: float, s_u: int):
        p = model.params
        c, d = model.upper.offset(s_u), model.upper.slope_of(s_u)
        J, k = p.J_u, p.k_theta
        self.t0 = t0
        self.theta0, self.alpha0, w0 = float(y0[0]), float(y0[1]), float(y0[2])
        self.alpha_star = (c - p.k_m * u) / k
        disc = cmath.sqrt((d / J) ** 2 - 4.0 * k / J)
        l1, l2 = (-d / J + disc) / 2.0, (-d / J - disc) / 2.0
        if abs(l1 - l2) < 1e-9 * max(1.0, abs(l1)):
            raise ArithmeticError("repeated eigenvalue: no closed form used")
        da = self.alpha0 - self.alpha_star
        a1 = (w0 + l2 * da) / (l2 - l1)
        self.lam = (l1, l2)
        self.amp = (a1, da - a1)                 # alpha - alpha* = a1 e^{l1 t} + a2 e^{l2 t}
        self.complex = abs(disc.imag) > 0.0

    # -- scalar evaluations (root finding) -------------------------------------
    def alpha(self, tau: float) -> float:
        (l1, l2), (a1, a2) = self.lam, self.amp
        return self.alpha_star + (a1 * cmath.exp(l1 * tau) + a2 * cmath.exp(l2 * tau)).real

    def omega_u(self, tau: float) -> float:
        (l1, l2), (a1, a2) = self.lam, self.amp
        return -(l1 * a1 * cmath.exp(l1 * tau) + l2 * a2 * cmath.exp(l2 * tau)).real

    def state(self, tau: float) -> list[float]:
        a = self.alpha(tau)
        return [self.theta0 - (a - self.alpha0), a, self.omega_u(tau), 0.0]

    # -- vectorised evaluation (dense output) -----------------------------------
    def states(self, t: np.ndarray) -> np.ndarray:
        tau = np.asarray(t, dtype=float) - self.t0
        (l1, l2), (a1, a2) = self.lam, self.amp
        e1, e2 = np.exp(l1 * tau), np.exp(l2 * tau)
        alpha = self.alpha_star + (a1 * e1 + a2 * e2).real
        omega = -(l1 * a1 * e1 + l2 * a2 * e2).real
        return np.column_stack([self.theta0 - (alpha - self.alpha0), alpha, omega,
                                np.zeros_like(alpha)])

    # -- first event ------------------------------------------------------------
    def _brackets(self, span: float):
        """Sub-intervals of [0, span] on which g is monotone (real eigenvalues: g is a
        constant plus two exponentials, so its derivative vanishes at most once) or
        shorter than a quarter period (complex eigenvalues)."""
        if self.complex:
            step = 0.25 * math.pi / abs(self.lam[0].imag)
            n = max(1, int(math.ceil(span / step)))
            return np.linspace(0.0, span, n + 1).tolist()
        return [0.0, span]

    def first_crossing(self, g, span: float, split: float | None, xtol: float):
        """First tau in (0, span] where g changes from > 0 to <= 0, or None."""
        points = self._brackets(span)
        if split is not None and 0.0 < split < span:
            points = sorted(set(points) | {split})
        ga = g(points[0])
        for a, b in zip(points[:-1], points[1:]):
            gb = g(b)
            if ga > 0 >= gb:
                r = brent_root(g, a, b, xtol=xtol, fa=ga, fb=gb)
                step = xtol
                while g(r) > 0 and r < b:       # return the far side of the crossing
                    r = min(b, r + step)
                    step *= 2.0
                return r
            ga = gb
        return None

    def extremum(self, scale_1: complex, scale_2: complex) -> float | None:
        """tau where d/dtau (scale_1 e^{l1 tau} + scale_2 e^{l2 tau}) = 0 (real case)."""
        if self.complex:
            return None
        (l1, l2) = (self.lam[0].real, self.lam[1].real)
        num, den = -(scale_2.real * l2), scale_1.real * l1
        if den == 0.0 or num / den <= 0.0:
            return None
        return math.log(num / den) / (l1 - l2)
