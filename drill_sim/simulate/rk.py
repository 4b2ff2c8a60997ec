"""Lean embedded Runge-Kutta steppers with dense output: DOP853 and Dormand-Prince 5(4).

Same methods, error norms and interpolants as ``scipy.integrate.DOP853`` and
``RK45`` (Hairer, Norsett & Wanner, *Solving ODEs I*, II.4-II.6, II.10), with
the step-size control of Hairer's Fortran codes, but without the generic
solver machinery: the rig has 4 or 8 states, where numpy's per-call overhead
would dominate, so each method's step is generated once from its Butcher
tableau as straight-line float arithmetic on Python lists (zero coefficients
dropped). Dense output is computed only for the steps a caller samples or
searches for an event.

A method's dense output is a matrix ``Cm`` (n x d) with
``y(t0 + s h) = y0 + Cm @ [s, s^2, ..., s^d]``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from drill_sim.simulate import dop853_coefficients as _d8


@dataclass(frozen=True)
class Method:
    """An embedded explicit Runge-Kutta pair as the simulator uses it."""

    name: str
    error_order: int          # order of the error estimator (step control exponent)
    step: Callable            # (fun, t, y, f, h, rtol, atol) -> (y_new, f_new, err_norm, K)
    dense: Callable           # (fun, t0, y0, h, K, y1) -> Cm (n x d ndarray)
    safety: float
    min_factor: float
    max_factor: float
    beta: float               # PI controller weight of the previous error (0: I-control)
    n_k: int                  # stages kept per step (FSAL stage included)

    @property
    def expo1(self) -> float:
        return 1.0 / (self.error_order + 1) - 0.75 * self.beta

    def accepted_factor(self, err_norm: float, err_old: float) -> float:
        """Growth factor after an accepted step."""
        if err_norm <= 0.0:
            return self.max_factor
        fac = err_norm ** self.expo1 / err_old ** self.beta
        return min(self.max_factor, max(self.min_factor, self.safety / fac))

    def rejected_factor(self, err_norm: float) -> float:
        """Shrink factor after a rejected step."""
        if not math.isfinite(err_norm):
            return self.min_factor
        return min(1.0, max(self.min_factor, self.safety * err_norm ** (-self.expo1)))


def _combination(coefs) -> tuple[str, str, str]:
    """Source pieces for sum_j c_j k_j over the nonzero c_j."""
    terms = [(j, float(c)) for j, c in enumerate(coefs) if c != 0.0]
    names = ", ".join(f"q{j}" for j, _ in terms)
    stages = ", ".join(f"k{j}" for j, _ in terms)
    expr = " + ".join(f"{c!r} * q{j}" for j, c in terms)
    return names, stages, expr


def _generate_step(name: str, C, A, B, error: str, E=None, E5=None, E3=None) -> Callable:
    """Compile the step of a tableau into straight-line Python."""
    s = len(B)
    src = [f"def step_{name}(fun, t, y, f, h, rtol, atol):", "    k0 = f"]
    for i in range(1, s):
        names, stages, expr = _combination(A[i][:i])
        src.append(f"    k{i} = fun(t + {float(C[i])!r} * h, "
                   f"[a + h * ({expr}) for a, {names} in zip(y, {stages})])")
    names, stages, expr = _combination(B)
    src.append(f"    y_new = [a + h * ({expr}) for a, {names} in zip(y, {stages})]")
    src.append(f"    k{s} = fun(t + h, y_new)")
    if error == "rms":                       # Dormand-Prince 5(4): scipy's RMS norm
        names, stages, expr = _combination(E)
        src += ["    acc = 0.0",
                f"    for a, an, tol, {names} in zip(y, y_new, atol, {stages}):",
                "        z = h * (" + expr + ") / (tol + rtol * max(abs(a), abs(an)))",
                "        acc += z * z",
                "    err = math.sqrt(acc / len(y))"]
    else:                                    # DOP853: combined 5th/3rd order estimate
        n5, st5, ex5 = _combination(E5)
        n3, st3, ex3 = _combination(E3)
        both = sorted(set(st5.split(", ")) | set(st3.split(", ")), key=lambda v: int(v[1:]))
        qs = ", ".join("q" + v[1:] for v in both)
        src += ["    a5 = 0.0", "    a3 = 0.0",
                f"    for a, an, tol, {qs} in zip(y, y_new, atol, {', '.join(both)}):",
                "        sc = tol + rtol * max(abs(a), abs(an))",
                "        z5 = (" + ex5 + ") / sc",
                "        z3 = (" + ex3 + ") / sc",
                "        a5 += z5 * z5", "        a3 += z3 * z3",
                "    if a5 == 0.0 and a3 == 0.0:", "        err = 0.0", "    else:",
                "        err = abs(h) * a5 / math.sqrt((a5 + 0.01 * a3) * len(y))"]
    src.append(f"    return y_new, k{s}, err, ({', '.join(f'k{j}' for j in range(s + 1))})")
    namespace = {"math": math}
    exec(compile("\n".join(src), f"<{name} step>", "exec"), namespace)
    return namespace[f"step_{name}"]


# ------------------------------------------------------------------ Dormand-Prince 5(4)
_DP5_C = [0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0]
_DP5_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
]
_DP5_B = [35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]
_DP5_E = [-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40]
# interpolant of Shampine (1986): y(t0 + s h) = y0 + h * K.T @ P @ [s, s^2, s^3, s^4]
DP5_P = np.array([
    [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0, 0, 0, 0],
    [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
])


def _dense_dp5(fun, t0, y0, h, K, y1):
    return h * (np.asarray(K, dtype=float).T @ DP5_P)


DP5 = Method("RK45", error_order=4, step=_generate_step("dp5", _DP5_C, _DP5_A, _DP5_B, "rms",
                                                       E=_DP5_E),
             dense=_dense_dp5, safety=0.9, min_factor=0.2, max_factor=10.0, beta=0.04, n_k=7)

# ------------------------------------------------------------------ DOP853
_N8 = _d8.N_STAGES
# y(t0 + s h) - y0 = s(F0 + (1-s)(F1 + s(F2 + (1-s)(F3 + s(F4 + (1-s)(F5 + s F6)))))):
# the basis polynomials of F0..F6 as rows of monomial coefficients of s^1..s^7
_NESTED = [np.poly1d([1, 0])]
for _k in range(1, 7):
    _NESTED.append(_NESTED[-1] * (np.poly1d([-1, 1]) if _k % 2 else np.poly1d([1, 0])))
DOP853_BASIS = np.array([[p.coeffs[::-1][j] if j < len(p.coeffs) else 0.0 for j in range(1, 8)]
                         for p in _NESTED])


def _dense_dop853(fun, t0, y0, h, K, y1):
    y0a, y1a = np.asarray(y0, dtype=float), np.asarray(y1, dtype=float)
    Karr = np.empty((_d8.N_STAGES_EXTENDED, y0a.size))
    Karr[:_N8 + 1] = K
    for s in range(_N8 + 1, _d8.N_STAGES_EXTENDED):
        Karr[s] = fun(t0 + _d8.C[s] * h, (y0a + h * (_d8.A[s, :s] @ Karr[:s])).tolist())
    dy = y1a - y0a
    f0, f1 = Karr[0], Karr[_N8]
    F = np.empty((7, y0a.size))
    F[0] = dy
    F[1] = h * f0 - dy
    F[2] = 2 * dy - h * (f1 + f0)
    F[3:] = h * (_d8.D @ Karr)
    return F.T @ DOP853_BASIS


DOP853 = Method("DOP853", error_order=7,
                step=_generate_step("dop853", _d8.C, _d8.A[:_N8, :_N8].tolist(), _d8.B.tolist(),
                                    "dop853", E5=_d8.E5.tolist(), E3=_d8.E3.tolist()),
                dense=_dense_dop853, safety=0.9, min_factor=0.333, max_factor=6.0, beta=0.0,
                n_k=_N8 + 1)

METHODS = {"DOP853": DOP853, "RK45": DP5}


def evaluate(y0, Cm, s: float) -> np.ndarray:
    """Dense output of one step at fraction s from its coefficient matrix."""
    d = Cm.shape[1]
    return np.asarray(y0, dtype=float) + Cm @ (s ** np.arange(1, d + 1))


def hermite(y0, f0, y1, f1, h, s: float) -> list[float]:
    """Cubic Hermite interpolation inside a step (cheap screening of events)."""
    h00 = 2 * s ** 3 - 3 * s * s + 1
    h10 = s ** 3 - 2 * s * s + s
    h01 = -2 * s ** 3 + 3 * s * s
    h11 = s ** 3 - s * s
    return [h00 * a + h10 * h * b + h01 * c + h11 * h * d
            for a, b, c, d in zip(y0, f0, y1, f1)]


def clip_step(h: float, remaining: float, max_step: float, lookahead: bool):
    """(h, lands) for the next step with ``remaining`` seconds left in the phase: h at most
    max_step; ``lands`` when the step reaches the end (within 1e-12 relative), and then
    h is cut to end there exactly unless a streaming caller looks ahead (it keeps the
    whole step and stops on the interpolant). Plain arithmetic: the compiled kernel
    compiles this same function."""
    if h > max_step:
        h = max_step
    lands = h >= remaining * (1 - 1e-12)
    if lands and not lookahead:
        h = remaining
    return h, lands


def initial_step(fun, t, y, f, rtol, atol, max_step, error_order: int):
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
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (error_order + 1))
    return min(100 * h0, h1, max_step)
