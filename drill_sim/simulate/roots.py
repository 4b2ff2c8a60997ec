"""Scalar root finding and minimisation without scipy (the simulator's hot path).

:func:`brent_root` is Brent's method (zeroin: bisection, secant and inverse
quadratic interpolation; Brent 1973, ch. 4), :func:`golden_min` a golden-section
search. Both are pure Python so that importing the simulator costs no
``scipy.optimize`` import.
"""

from __future__ import annotations

import math

_EPS = 2.220446049250313e-16


def brent_root(f, a: float, b: float, xtol: float = 1e-12, fa: float | None = None,
               fb: float | None = None, maxiter: int = 200) -> float:
    """A root of f in [a, b], where f(a) and f(b) differ in sign (or one is 0)."""
    fa = f(a) if fa is None else fa
    fb = f(b) if fb is None else fb
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if (fa > 0) == (fb > 0):
        raise ValueError(f"no sign change of f on [{a!r}, {b!r}]: f = {fa!r}, {fb!r}")
    c, fc = a, fa
    d = e = b - a
    for _ in range(maxiter):
        done, a, b, c, fa, fb, fc, d, e = brent_step(a, b, c, fa, fb, fc, d, e, xtol)
        if done:
            return b
        fb = f(b)
    return b


def brent_step(a, b, c, fa, fb, fc, d, e, xtol):
    """One iteration of Brent's method on the bracket state (b the best point, c the
    contrapoint, d, e the last two steps): (done, a, b, c, fa, fb, fc, d, e) with b the
    root when done, else the next point, whose f the caller evaluates into fb.

    Plain arithmetic only, so that the compiled kernel compiles this same function for
    its event functions (:mod:`drill_sim.simulate.kernel`)."""
    if (fb > 0) == (fc > 0):
        c, fc = a, fa
        d = e = b - a
    if abs(fc) < abs(fb):
        a, b, c = b, c, b
        fa, fb, fc = fb, fc, fb
    tol = 2.0 * _EPS * abs(b) + 0.5 * xtol
    m = 0.5 * (c - b)
    if abs(m) <= tol or fb == 0.0:
        return True, a, b, c, fa, fb, fc, d, e
    if abs(e) >= tol and abs(fa) > abs(fb):
        s = fb / fa
        if a == c:
            p, q = 2.0 * m * s, 1.0 - s
        else:
            q, r = fa / fc, fb / fc
            p = s * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
            q = (q - 1.0) * (r - 1.0) * (s - 1.0)
        if p > 0:
            q = -q
        else:
            p = -p
        if 2.0 * p < min(3.0 * m * q - abs(tol * q), abs(e * q)):
            e, d = d, p / q
        else:
            d = e = m
    else:
        d = e = m
    a, fa = b, fb
    b += d if abs(d) > tol else math.copysign(tol, m)
    return False, a, b, c, fa, fb, fc, d, e


_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


def golden_min(f, a: float, b: float, xtol: float = 1e-10) -> tuple[float, float]:
    """(x, f(x)) minimising a unimodal f on [a, b] by golden-section search."""
    x1 = b - _INV_PHI * (b - a)
    x2 = a + _INV_PHI * (b - a)
    f1, f2 = f(x1), f(x2)
    while b - a > xtol:
        if f1 < f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - _INV_PHI * (b - a)
            f1 = f(x1)
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + _INV_PHI * (b - a)
            f2 = f(x2)
    return (x1, f1) if f1 < f2 else (x2, f2)
