"""Hopf points of an equilibrium: critical eigenvectors and the first Lyapunov coefficient.

At a Hopf point the linearisation A has a pair +-i omega on the imaginary axis
(figure 2.6). With A q = i omega q, A^T p = -i omega p, <p, q> = conj(p) . q = 1 and the
multilinear forms B, C of the Taylor expansion of the vector field f about the
equilibrium, Kuznetsov's formula (Elements of Applied Bifurcation Theory, (3.20)) is

    l1 = Re[ <p, C(q,q,qbar)> - 2 <p, B(q, A^-1 B(q,qbar))>
             + <p, B(qbar, (2 i omega - A)^-1 B(q,q))> ] / (2 omega)

l1 < 0: supercritical (a stable orbit is born, figure 2.5(a)); l1 > 0: subcritical (an
unstable orbit, figure 2.5(b)). B and C come from central differences of ``f`` along real
directions, combined by polarisation; ``f`` takes and returns arrays of shape (N, m) so all
evaluations of one coefficient run as one vectorised call.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

#: |l1| below this (relative to the scale of the coefficient) is reported "degenerate"
DEGENERATE_TOL = 1e-9


@dataclass(frozen=True)
class HopfData:
    omega: float          #: angular frequency of the crossing pair, rad/s
    q: np.ndarray         #: critical right eigenvector (A q = i omega q), unit norm
    p: np.ndarray         #: adjoint eigenvector, <p, q> = 1
    l1: float             #: first Lyapunov coefficient
    subtype: str          #: "subcritical" | "supercritical" | "degenerate"

    @property
    def period(self) -> float:
        return 2.0 * np.pi / self.omega


def critical_vectors(A: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """omega > 0 and eigenvectors q, p of the eigenvalue pair nearest the imaginary axis
    (among the non-real ones), normalised |q| = 1, <p, q> = 1."""
    ev, V = np.linalg.eig(A)
    cand = [i for i in range(ev.size) if ev[i].imag > 1e-12 * max(1.0, abs(ev[i]))]
    if not cand:
        raise ValueError("no complex eigenvalue pair: not a Hopf point")
    i = min(cand, key=lambda j: abs(ev[j].real))
    omega = float(ev[i].imag)
    q = V[:, i] / np.linalg.norm(V[:, i])
    evT, W = np.linalg.eig(A.T)
    k = int(np.argmin(np.abs(evT - np.conj(ev[i]))))
    p = W[:, k]
    p = p / np.conj(np.vdot(p, q))     # vdot conjugates its first argument: <p, q> = 1
    return omega, q, p


def _third(f, x0, dirs, h):
    """Directional third derivatives D^3 f(x0)[d, d, d] for each row d of ``dirs``."""
    pts = np.concatenate([x0 + 2 * h * dirs, x0 + h * dirs, x0 - h * dirs, x0 - 2 * h * dirs])
    F = f(pts).reshape(4, len(dirs), -1)
    return (F[0] - 2 * F[1] + 2 * F[2] - F[3]) / (2 * h ** 3)


def _second(f, x0, dirs, h):
    """Directional second derivatives D^2 f(x0)[d, d]."""
    pts = np.concatenate([x0 + h * dirs, x0[None, :] + 0 * dirs[:1], x0 - h * dirs])
    F = f(pts)
    n = len(dirs)
    return (F[:n] - 2 * F[n] + F[n + 1:]) / (h * h)


def _B(f, x0, u, v, h):
    """Symmetric bilinear form B(u, v) for complex u, v, by polarisation of D^2 f."""
    ur, ui, vr, vi = u.real, u.imag, v.real, v.imag
    dirs = np.array([ur + vr, ur - vr, ur + vi, ur - vi, ui + vr, ui - vr, ui + vi, ui - vi])
    D = _second(f, x0, dirs, h)
    b = lambda i: (D[2 * i] - D[2 * i + 1]) / 4.0  # noqa: E731  B(a, c) = (D(a+c)-D(a-c))/4
    return (b(0) - b(3)) + 1j * (b(1) + b(2))


def lyapunov_coefficient(f: Callable[[np.ndarray], np.ndarray], x0: np.ndarray,
                         A: np.ndarray, h: float = 1e-3) -> HopfData:
    """First Lyapunov coefficient of ``f`` (rows in, rows out) at the Hopf point ``x0``
    with Jacobian ``A`` (Kuznetsov's formula, module doc). ``h``: finite-difference step
    along the unit critical directions (in the coordinates of ``f``)."""
    x0 = np.asarray(x0, float)
    omega, q, p = critical_vectors(A)
    a, b = q.real, q.imag
    D3 = _third(f, x0, np.array([a, b, a + b, a - b]), h)
    C_abb = (D3[2] + D3[3] - 2 * D3[0]) / 6.0
    C_aab = (D3[2] - D3[3] - 2 * D3[1]) / 6.0
    C_qqqbar = D3[0] + C_abb + 1j * (C_aab + D3[1])
    B_qqbar = _B(f, x0, q, np.conj(q), h)
    B_qq = _B(f, x0, q, q, h)
    n = A.shape[0]
    s1 = np.linalg.solve(A, B_qqbar)
    s2 = np.linalg.solve(2j * omega * np.eye(n) - A, B_qq)
    term = (np.vdot(p, C_qqqbar) - 2.0 * np.vdot(p, _B(f, x0, q, s1, h))
            + np.vdot(p, _B(f, x0, np.conj(q), s2, h)))
    l1 = float(term.real / (2.0 * omega))
    scale = max(np.abs(np.vdot(p, C_qqqbar)), 1e-300) / (2.0 * omega)
    if abs(l1) <= DEGENERATE_TOL * max(scale, 1.0):
        subtype = "degenerate"
    else:
        subtype = "subcritical" if l1 > 0 else "supercritical"
    return HopfData(omega, q, p, l1, subtype)
