"""The rig's equations of motion (4.1), (5.1) and the lower friction laws, written once.

Every function here is plain scalar Python on ``math`` and serves three callers from
this one source:

* the Python models (:mod:`drill_sim.model.models`) call them as they are, on floats;
* :mod:`drill_sim.simulate.kernel` compiles them with numba (``njit``) into the
  simulation kernel, which is the simulator's default integrator;
* :data:`vectorised` holds the same functions re-bound to numpy (``math.exp`` ->
  ``numpy.exp`` ...), for the post-processing of sampled trajectories (arrays of states).

So a change to an equation here changes all three. The model parameters enter as one
float array ``P`` (indices below, filled by :func:`model_parameters`); the friction
torque of a slipping lower disc enters as ``T_slip`` (computed from the lower law:
:func:`lower_magnitude` in compiled code, the law object in Python), so that laws
without a compiled form can still use these equations.
"""

from __future__ import annotations

import math
import types

import numpy as np

# indices into the model parameter array P
K_M, K_TH, J_U, J_LOCK, C_POS, D_POS, C_NEG, D_NEG, M_TOT, EPS, J_LOW, K_LAT, B_LAT, J_RED = \
    range(14)
N_PARAMETERS = 14


def model_parameters(model) -> np.ndarray:
    """The parameter array P of a model (both models; the lateral entries are 0 for the
    torsional one)."""
    p = model.params
    P = np.zeros(N_PARAMETERS)
    P[K_M], P[K_TH], P[J_U], P[J_LOCK] = p.k_m, p.k_theta, p.J_u, p.J_A_eff
    P[C_POS], P[D_POS] = model.upper.offset(1), model.upper.slope_of(1)
    P[C_NEG], P[D_NEG] = model.upper.offset(-1), model.upper.slope_of(-1)
    if model.has_lateral:
        P[M_TOT] = p.m_r_eff + p.m_t
        P[EPS] = p.m_r_eff * p.e_eff                      # m_r e, kg m
        P[J_LOW] = p.J_C_eff + p.m_r_eff * p.e_eff ** 2
        P[K_LAT], P[B_LAT] = p.k_lat, p.b_lat
        P[J_RED] = P[J_LOW] - P[EPS] ** 2 / P[M_TOT]      # > 0: J_C + m_r e^2 m_t / M
    return P


# ---------------------------------------------------------------- friction (3.2, 4.1)
def stribeck_magnitude(w, T_sl, T_cl, omega_sl, delta_sl, b_l):
    """Stribeck law (4.2): T_cl + (T_sl - T_cl) exp(-|w/omega_sl|^delta_sl) + b_l w."""
    return T_cl + (T_sl - T_cl) * math.exp(-(abs(w) / omega_sl) ** delta_sl) + b_l * w


def coulomb_magnitude(w, T_sl):
    """Coulomb law (figure 3.9a): T_sl."""
    return T_sl + 0.0 * w


def coulomb_viscous_magnitude(w, T_sl, b_l):
    """Coulomb + viscous law (figure 3.9c): T_sl + b_l w."""
    return T_sl + b_l * w


def neural_magnitude(w, T_sl, b_l, nn_T, nn_w):
    """Neural-network law (3.5): T_sl + sum_i nn_T_i tanh(nn_w_i w) + b_l w."""
    total = T_sl + b_l * w
    for i in range(len(nn_T)):
        total = total + nn_T[i] * math.tanh(nn_w[i] * w)
    return total


#: law ids of the compiled lower laws (FrictionLaw.kernel_id)
STRIBECK, COULOMB, COULOMB_VISCOUS, NEURAL = range(4)


def lower_magnitude(lid, L, w):
    """T_cl(w) of the lower law ``lid`` with parameters ``L`` (LowerFriction.kernel_parameters)."""
    if lid == STRIBECK:
        return stribeck_magnitude(w, L[0], L[1], L[2], L[3], L[4])
    if lid == COULOMB:
        return coulomb_magnitude(w, L[0])
    if lid == COULOMB_VISCOUS:
        return coulomb_viscous_magnitude(w, L[0], L[1])
    n = int(L[2])
    return neural_magnitude(w, L[0], L[1], L[3:3 + n], L[3 + n:3 + 2 * n])


# ---------------------------------------------------------------- models
def upper_acc(P, alpha, omega_u, u, s_u):
    """(d(omega_u)/dt, T_fu) of the first equation of (4.1)/(5.1) in upper mode s_u; stuck
    (s_u = 0): T_fu is the holding torque k_m u + k_theta alpha."""
    if s_u == 0:
        return 0.0 * omega_u, P[K_M] * u + P[K_TH] * alpha
    if s_u > 0:
        T_fu = P[C_POS] + P[D_POS] * omega_u
    else:
        T_fu = P[C_NEG] + P[D_NEG] * omega_u
    return (P[K_M] * u + P[K_TH] * alpha - T_fu) / P[J_U], T_fu


def torsional_acc(P, alpha, omega_u, omega_l, u, s_u, s_l, T_slip):
    """(d(omega_u)/dt, d(omega_l)/dt, T_fu, T_fl) of (4.1); stuck lower disc: T_fl is the
    holding torque -k_theta alpha."""
    dwu, T_fu = upper_acc(P, alpha, omega_u, u, s_u)
    if s_l == 0:
        return dwu, 0.0 * omega_l, T_fu, -P[K_TH] * alpha
    return dwu, (-P[K_TH] * alpha - T_slip) / P[J_LOCK], T_fu, T_slip


def full_acc(P, alpha, x, y, wu, wl, xd, yd, u, s_u, s_l, fixed, T_slip):
    """(d(omega_u)/dt, d(omega_l)/dt, xddot, yddot, T_fu, T_fl) of (5.1).

    The last three equations are linear in (xddot, yddot, d(omega_l)/dt) with the
    symmetric mass matrix of docs/model.md, solved in closed form; with the lower disc
    stuck, d(omega_l)/dt = 0 is the extra equation and T_fl (the holding torque) the
    unknown. With the x/y constraints fixed the lower equation is the torsional one
    with J = J_C + m_r e^2.
    """
    k_th = P[K_TH]
    dwu, T_fu = upper_acc(P, alpha, wu, u, s_u)
    zero = 0.0 * wl
    if fixed:
        if s_l == 0:
            return dwu, zero, zero, zero, T_fu, -k_th * alpha
        return dwu, (-k_th * alpha - T_slip) / P[J_LOW], zero, zero, T_fu, T_slip
    M, eps, k, b = P[M_TOT], P[EPS], P[K_LAT], P[B_LAT]
    c, s = math.cos(alpha), math.sin(alpha)
    wu2, wl2 = wu * wu, wl * wl
    # r2, r3: lateral equations with the omega_l-dot terms moved left
    r2 = M * (dwu * y + 2.0 * wu * yd + wu2 * x) - b * (xd - wu * y) - k * x + eps * c * wl2
    r3 = -M * (dwu * x + 2.0 * wu * xd - wu2 * y) - b * (yd + wu * x) - k * y + eps * s * wl2
    # r4: lower-disc equation without T_fl
    r4 = (-eps * dwu * (x * c + y * s) - 2.0 * eps * wu * (xd * c + yd * s)
          - eps * wu2 * (x * s - y * c) - k_th * alpha)
    if s_l == 0:
        xdd, ydd = r2 / M, r3 / M
        return dwu, zero, xdd, ydd, T_fu, r4 + eps * (s * xdd - c * ydd)
    es, ec = eps * s, eps * c
    dwl = (r4 - T_slip + (es * r2 - ec * r3) / M) / P[J_RED]
    return dwu, dwl, (r2 + es * dwl) / M, (r3 - ec * dwl) / M, T_fu, T_slip


#: the functions of this module, in dependency order (callees first)
FUNCTIONS = ("stribeck_magnitude", "coulomb_magnitude", "coulomb_viscous_magnitude",
             "neural_magnitude", "lower_magnitude", "upper_acc", "torsional_acc", "full_acc")


def rebind(namespace: dict) -> types.SimpleNamespace:
    """The functions of this module with their globals replaced by ``namespace`` entries
    (e.g. ``math`` -> numpy); calls between them go to the re-bound versions."""
    ns = dict(globals())
    ns.update(namespace)
    out = {}
    for name in FUNCTIONS:
        fn = globals()[name]
        ns[name] = out[name] = types.FunctionType(fn.__code__, ns, name, fn.__defaults__)
    return types.SimpleNamespace(**out)


class _NumpyMath:
    """``math`` for arrays."""

    exp, cos, sin, tanh = np.exp, np.cos, np.sin, np.tanh


#: the same functions on numpy arrays (post-processing of sampled trajectories)
vectorised = rebind({"math": _NumpyMath})
