"""A lean embedded Runge-Kutta stepper with dense output (Dormand-Prince 5(4)).

Same method, error norm and interpolant as ``scipy.integrate.RK45``
(Dormand & Prince 1980; dense output of Shampine 1986), with the PI step-size
controller of Hairer's DOPRI5 (beta = 0.04) and without the generic solver
machinery. The rig has 4 or 8 states, where numpy's per-call overhead
dominates, so the stages are combined with unrolled float arithmetic on
Python lists; numpy is used where many steps are processed at once (dense
output of a whole run).
"""

from __future__ import annotations

import math

import numpy as np

# Butcher tableau of Dormand-Prince 5(4)
C2, C3, C4, C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
A21 = 1 / 5
A31, A32 = 3 / 40, 9 / 40
A41, A42, A43 = 44 / 45, -56 / 15, 32 / 9
A51, A52, A53, A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
A61, A62, A63, A64, A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
B1, B3, B4, B5, B6 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
E1, E3, E4, E5, E6, E7 = (-71 / 57600, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525,
                          1 / 40)
# dense output: y(t0 + s h) = y0 + h * sum_k K_k (P[k] . [s, s^2, s^3, s^4])
P = np.array([
    [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0, 0, 0, 0],
    [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
])
ORDER = 5
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
BETA = 0.04                      # PI control (Hairer, Norsett & Wanner II.4, DOPRI5)
EXPO1 = 1.0 / ORDER - 0.75 * BETA


def step(fun, t, y, f, h, rtol, atol):
    """One Dormand-Prince attempt from (t, y) with f = fun(t, y); lists of floats.

    Returns ``(y_new, f_new, err_norm, K)`` with the 7 stages ``K``;
    ``err_norm <= 1`` means the step is acceptable (scipy's RMS norm).
    """
    k1 = f
    k2 = fun(t + C2 * h, [a + h * A21 * b for a, b in zip(y, k1)])
    k3 = fun(t + C3 * h, [a + h * (A31 * b + A32 * c) for a, b, c in zip(y, k1, k2)])
    k4 = fun(t + C4 * h, [a + h * (A41 * b + A42 * c + A43 * d)
                          for a, b, c, d in zip(y, k1, k2, k3)])
    k5 = fun(t + C5 * h, [a + h * (A51 * b + A52 * c + A53 * d + A54 * e)
                          for a, b, c, d, e in zip(y, k1, k2, k3, k4)])
    k6 = fun(t + h, [a + h * (A61 * b + A62 * c + A63 * d + A64 * e + A65 * g)
                     for a, b, c, d, e, g in zip(y, k1, k2, k3, k4, k5)])
    y_new = [a + h * (B1 * b + B3 * d + B4 * e + B5 * g + B6 * q)
             for a, b, d, e, g, q in zip(y, k1, k3, k4, k5, k6)]
    k7 = fun(t + h, y_new)
    acc = 0.0
    for a, an, tol, b, d, e, g, q, r in zip(y, y_new, atol, k1, k3, k4, k5, k6, k7):
        sc = tol + rtol * max(abs(a), abs(an))
        z = h * (E1 * b + E3 * d + E4 * e + E5 * g + E6 * q + E7 * r) / sc
        acc += z * z
    return y_new, k7, math.sqrt(acc / len(y)), (k1, k2, k3, k4, k5, k6, k7)


def dense_coefficients(K) -> np.ndarray:
    """Q (n x 4) of one step: y(t0 + s h) = y0 + h * Q @ [s, s^2, s^3, s^4]."""
    return np.asarray(K, dtype=float).T @ P


def weights(s: float) -> list[float]:
    """Stage weights of the interpolant at fraction s of a step."""
    pw = np.array((s, s * s, s ** 3, s ** 4))
    return (P @ pw).tolist()


def interpolate(y0, h, K, w) -> list[float]:
    """Dense output y0 + h * sum_k w_k K_k (lists of floats)."""
    w1, _, w3, w4, w5, w6, w7 = w
    k1, _, k3, k4, k5, k6, k7 = K
    return [a + h * (w1 * b + w3 * d + w4 * e + w5 * g + w6 * q + w7 * r)
            for a, b, d, e, g, q, r in zip(y0, k1, k3, k4, k5, k6, k7)]


def evaluate(y0, h, Q, s):
    """Dense output at fraction s (scalar) of one step from its Q."""
    return np.asarray(y0) + h * (Q @ np.array((s, s * s, s ** 3, s ** 4)))


def initial_step(fun, t, y, f, rtol, atol, max_step):
    """Starting step size (Hairer, Norsett & Wanner, sec. II.4), as scipy does."""
    scale = [a + abs(b) * rtol for a, b in zip(atol, y)]
    n = len(y)
    d0 = math.sqrt(sum((b / s) ** 2 for b, s in zip(y, scale)) / n)
    d1 = math.sqrt(sum((b / s) ** 2 for b, s in zip(f, scale)) / n)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, max_step)
    f1 = fun(t + h0, [a + h0 * b for a, b in zip(y, f)])
    d2 = math.sqrt(sum(((b - a) / s) ** 2 for a, b, s in zip(f, f1, scale)) / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / ORDER)
    return min(100 * h0, h1, max_step)


def accepted_factor(err_norm: float, err_old: float) -> float:
    """Growth factor after an accepted step (PI controller)."""
    if err_norm <= 0.0:
        return MAX_FACTOR
    fac = err_norm ** EXPO1 / err_old ** BETA
    return min(MAX_FACTOR, max(MIN_FACTOR, SAFETY / fac))


def rejected_factor(err_norm: float) -> float:
    """Shrink factor after a rejected step."""
    if not math.isfinite(err_norm):
        return MIN_FACTOR
    return min(1.0, max(MIN_FACTOR, SAFETY * err_norm ** (-EXPO1)))
