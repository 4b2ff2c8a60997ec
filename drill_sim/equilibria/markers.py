"""Analytic markers of the bifurcation diagram (sections 4.2.1, 5.2.1).

* u_Ep (4.7), u_En (4.11): edges of the stuck rig's equilibrium set;
* d_min (4.20): the least friction damping d_l (4.18) of a stable equilibrium;
* omega_s1, omega_s2 and u_s1, u_s2 (4.30): where d_l = d_min, i.e. the Hopf points of
  the torsional model (points B and C of figure 4.9);
* omega_e1, omega_e2 (4.32): the extremes of the lower friction T_cl;
* omega_g1, omega_g2 and u_g1, u_g2 (4.31): bounds of global stability of the
  equilibria (u_g2 is the conservative estimate of fold E);
* omega_c (5.12), r_c (5.13), u_cc (5.14): the lateral critical speed, the whirl radius
  there and its voltage (full model).

A marker that does not exist for the given friction law (e.g. u_g1 when T_cl never
rises back to T_sl's level, figure 4.5(c)) is None.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from drill_sim.equilibria.points import whirl_torque
from drill_sim.model.friction import lower_friction, upper_friction
from drill_sim.model.parameters import RigParameters
from drill_sim.simulate.roots import brent_root

#: speed range searched for the friction markers, rad/s
OMEGA_SEARCH = (1e-7, 300.0)


@dataclass(frozen=True)
class Markers:
    """All analytic markers; V, rad/s, m, N m s/rad; None where undefined."""

    u_Ep: float
    u_En: float
    d_min: float
    omega_s1: float | None
    omega_s2: float | None
    u_s1: float | None
    u_s2: float | None
    omega_e1: float | None
    omega_e2: float | None
    omega_g1: float | None
    omega_g2: float | None
    u_g1: float | None
    u_g2: float | None
    omega_c: float | None = None
    r_c: float | None = None
    u_cc: float | None = None

    def to_dict(self) -> dict:
        return {k: (None if v is None else float(v)) for k, v in asdict(self).items()}


def d_min(params: RigParameters) -> float:
    """(4.20): d_min = max(d1, d2, d3), the least lower friction damping (4.18) for which
    the equilibrium of (4.1) is locally asymptotically stable (Routh-Hurwitz (4.17))."""
    J_u, J_A, k = params.J_u, params.J_A_eff, params.k_theta
    b = upper_friction(params).slope_of(1)    # upper damping at omega > 0, b_u + db_u
    d1 = -b * J_A / J_u
    s = J_u ** 2 * k + b ** 2 * J_A
    d2 = (-s + math.sqrt(s * s - 4.0 * J_u * J_A ** 2 * k * b ** 2)) / (2.0 * J_u * b)
    d3 = -b
    return max(d1, d2, d3)


def _level_roots(fun, lo: float, hi: float, n: int = 6000) -> list[float]:
    """All sign changes of ``fun`` on a geometric grid of [lo, hi], refined by Brent."""
    grid = np.geomspace(lo, hi, n)
    with np.errstate(over="ignore"):  # e.g. cosh of the neural law (3.5) at high speed
        F = fun(grid)
    out = []
    for i in np.flatnonzero(np.sign(F[:-1]) * np.sign(F[1:]) < 0):
        out.append(brent_root(lambda w: float(fun(np.array([w]))[0]), grid[i], grid[i + 1],
                              xtol=1e-14))
    return out


def voltage_at(params: RigParameters, omega: float) -> float:
    """The voltage whose rotating equilibrium has speed omega: (T_cu + T_cl + whirl
    torque) / k_m, the first equation of (4.5)/(5.3) solved for u_c, V."""
    up, lo = upper_friction(params), lower_friction(params)
    return float((up.slip_torque(omega) + lo.slip_torque(omega)
                  + whirl_torque(params, omega)) / params.k_m)


def _torsional_voltage(params: RigParameters, omega: float) -> float:
    """(4.30)/(4.31): (T_cu(w) + T_cl(w)) / k_m, the torsional model's voltage."""
    up, lo = upper_friction(params), lower_friction(params)
    return float((up.slip_torque(omega) + lo.slip_torque(omega)) / params.k_m)


def critical_speed(params: RigParameters) -> tuple[float, float] | None:
    """(5.12), (5.13): omega_c = sqrt(2 k^2 / (2 k M - b^2)), r_c = 2 k m_r e /
    (b sqrt(4 k M - b^2)) with M = m_r + m_t; None if 2 k M <= b^2 (no resonance peak)."""
    M = params.m_r_eff + params.m_t
    k, b = params.k_lat, params.b_lat
    if 2.0 * k * M - b * b <= 0 or b <= 0:
        return None
    omega_c = math.sqrt(2.0 * k * k / (2.0 * k * M - b * b))
    r_c = 2.0 * k * params.m_r_eff * params.e_eff / (b * math.sqrt(4.0 * k * M - b * b))
    return omega_c, r_c


def markers(params: RigParameters) -> Markers:
    """All markers of ``params`` (torsional ones with J_A_eff; lateral ones for the full
    model with the x/y constraints released)."""
    lo = lower_friction(params)
    dm = d_min(params)
    a, b = OMEGA_SEARCH
    s_roots = _level_roots(lambda w: lo.slope(w) - dm, a, b)
    w_s1 = s_roots[0] if s_roots else None
    w_s2 = s_roots[1] if len(s_roots) > 1 else None
    e_roots = _level_roots(lambda w: lo.slope(w), a, b)
    w_e1 = e_roots[0] if e_roots else None
    w_e2 = e_roots[1] if len(e_roots) > 1 else None
    w_g1 = w_g2 = None
    if w_e1 is not None and w_e2 is not None:
        T_e1 = float(lo.magnitude(w_e1))
        T_e2 = float(lo.magnitude(w_e2))
        # (4.31), read with figure 4.5(a): omega_g2 > omega_e2 where T_cl climbs back to
        # the highest friction met below it (the hump T_cl(omega_e1), or T_sl in stick);
        # omega_g1 < omega_e1 where T_cl first reaches the valley level T_cl(omega_e2)
        top = max(T_e1, lo.T_s)
        g2 = _level_roots(lambda w: lo.magnitude(w) - top, w_e2, b)
        w_g2 = g2[0] if g2 else None
        if T_e2 > lo.T_s:
            g1 = _level_roots(lambda w: lo.magnitude(w) - T_e2, a, w_e1)
            w_g1 = g1[0] if g1 else None

    def volt(w):
        return None if w is None else _torsional_voltage(params, w)

    lateral = critical_speed(params) if params.model == "full" and not params.lateral_fixed \
        else None
    omega_c = r_c = u_cc = None
    if lateral is not None:
        omega_c, r_c = lateral
        u_cc = voltage_at(params, omega_c)                  # (5.14)
    return Markers(u_Ep=params.u_Ep, u_En=params.u_En, d_min=dm, omega_s1=w_s1,
                   omega_s2=w_s2, u_s1=volt(w_s1), u_s2=volt(w_s2), omega_e1=w_e1,
                   omega_e2=w_e2, omega_g1=w_g1, omega_g2=w_g2, u_g1=volt(w_g1),
                   u_g2=volt(w_g2), omega_c=omega_c, r_c=r_c, u_cc=u_cc)
