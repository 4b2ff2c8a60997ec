"""Local stability of the rig's rotating equilibria: Jacobians and eigenvalues (2.9).

The linearisation is that of the smooth *slip* vector field (both discs slipping with
the sign of omega_eq), the only one Lyapunov's indirect method (theorem 2.1) applies to
(section 4.2.1: omega_eq != 0). The cyclic coordinate theta_u is dropped: the reduced
state is the model's state without its first entry,

* torsional (4.1): ``[alpha, omega_u, omega_l]``, analytic Jacobian (its Routh-Hurwitz
  conditions are (4.17));
* full (5.1): ``[alpha, x, y, omega_u, omega_l, xdot, ydot]`` (co-rotating frame, so a
  whirl is a fixed point), central differences of ``model.accelerations``, checked in
  the tests against (5.6) (which orders the states ``[omega_u, x, y, alpha, xdot, ydot,
  alpha_dot]``).

Everything is vectorised over many equilibria at once: states ``Y`` of shape (N, n).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drill_sim.model.models import FullModel, RigModel

#: real parts below -STABLE_MARGIN count as stable (theorem 2.1, with rounding)
STABLE_MARGIN = 0.0


def reduced_indices(model: RigModel) -> list[int]:
    """Entries of the model state kept in the reduced state: all but theta_u, and for the
    full model with the x/y constraints fixed also without the (frozen) lateral states."""
    if isinstance(model, FullModel) and model.params.lateral_fixed:
        return [model.ALPHA, model.OMEGA_U, model.OMEGA_L]
    return list(range(1, model.n))


def reduced_names(model: RigModel) -> tuple[str, ...]:
    """Names of the reduced state."""
    return tuple(model.state_names[i] for i in reduced_indices(model))


def vector_field(model: RigModel, Y: np.ndarray, u, sign: int) -> np.ndarray:
    """dY/dt of the slip field with both discs slipping with ``sign`` (4.1)/(5.1).

    ``Y``: (N, n) full states; ``u``: V, scalar or (N,). Returns (N, n).
    """
    Y = np.atleast_2d(np.asarray(Y, float))
    cols = [Y[:, i] for i in range(Y.shape[1])]
    fixed = model.params.lateral_fixed if isinstance(model, FullModel) else True
    acc = model.accelerations(cols, u, sign, sign, fixed, xp=np)
    out = np.zeros_like(Y)
    if isinstance(model, FullModel):
        out[:, 0] = Y[:, 4]
        out[:, 1] = Y[:, 5] - Y[:, 4]
        if not fixed:
            out[:, 2], out[:, 3] = Y[:, 6], Y[:, 7]
            out[:, 6], out[:, 7] = acc.xddot, acc.yddot
        out[:, 4], out[:, 5] = acc.domega_u, acc.domega_l
    else:
        out[:, 0] = Y[:, 2]
        out[:, 1] = Y[:, 3] - Y[:, 2]
        out[:, 2], out[:, 3] = acc.domega_u, acc.domega_l
    return out


def jacobian(model: RigModel, Y: np.ndarray, u, sign: int = 1) -> np.ndarray:
    """Jacobians (N, m, m) of the reduced slip field at states ``Y`` (N, n), (2.9).

    Torsional: analytic. Full: central differences with steps scaled by
    ``model.state_scale()`` (relative accuracy ~1e-9 on the entries).
    """
    Y = np.atleast_2d(np.asarray(Y, float))
    N, n = Y.shape
    p = model.params
    if not isinstance(model, FullModel):
        d_u = model.upper.slope_of(sign)
        d_l = model.lower.slope(Y[:, 3])                     # (4.18)
        J = np.zeros((N, 3, 3))
        J[:, 0, 1], J[:, 0, 2] = -1.0, 1.0                    # alpha' = w_l - w_u
        J[:, 1, 0], J[:, 1, 1] = p.k_theta / p.J_u, -d_u / p.J_u
        J[:, 2, 0], J[:, 2, 2] = -p.k_theta / p.J_A_eff, -d_l / p.J_A_eff
        return J
    scale = model.state_scale()
    idx = reduced_indices(model)
    J = np.zeros((N, len(idx), len(idx)))
    u = np.broadcast_to(np.asarray(u, float), (N,))
    for k, j in enumerate(idx):
        h = 1e-6 * scale[j]
        Yp, Ym = Y.copy(), Y.copy()
        Yp[:, j] += h
        Ym[:, j] -= h
        diff = vector_field(model, Yp, u, sign) - vector_field(model, Ym, u, sign)
        J[:, :, k] = diff[:, idx] / (2.0 * h)
    return J


@dataclass
class Spectrum:
    """Eigenvalues (N, m) of the reduced Jacobians and what they say (theorem 2.1)."""

    eigenvalues: np.ndarray

    @property
    def stable(self) -> np.ndarray:
        """All real parts negative: locally asymptotically stable."""
        return np.all(self.eigenvalues.real < -STABLE_MARGIN, axis=-1)

    @property
    def unstable_real(self) -> np.ndarray:
        """Number of real eigenvalues in the right half-plane."""
        ev = self.eigenvalues
        return np.sum((ev.real > 0) & (np.abs(ev.imag) <= _real_tol(ev)), axis=-1)

    @property
    def unstable_complex(self) -> np.ndarray:
        """Number of non-real eigenvalues in the right half-plane (pairs count 2)."""
        ev = self.eigenvalues
        return np.sum((ev.real > 0) & (np.abs(ev.imag) > _real_tol(ev)), axis=-1)


def _real_tol(ev: np.ndarray) -> np.ndarray:
    return 1e-9 * np.maximum(1.0, np.max(np.abs(ev), axis=-1, keepdims=True))


def spectrum(model: RigModel, Y: np.ndarray, u, sign: int = 1) -> Spectrum:
    """Eigenvalues of the linearisation at the equilibria ``Y`` (N, n)."""
    return Spectrum(np.linalg.eigvals(jacobian(model, Y, u, sign)))


def critical_pair_real_part(eigenvalues: np.ndarray) -> np.ndarray:
    """Largest real part among the non-real eigenvalues (NaN if all are real): the test
    function whose sign change marks a Hopf point (figure 2.6)."""
    ev = np.atleast_2d(eigenvalues)
    complex_ = np.abs(ev.imag) > _real_tol(ev)
    re = np.where(complex_, ev.real, -np.inf)
    out = re.max(axis=-1)
    return np.where(np.isfinite(out), out, np.nan)


def pad_theta(model: RigModel, vectors: np.ndarray) -> np.ndarray:
    """Reduced vectors (..., m) -> model state order (..., n), zeros elsewhere (theta_u)."""
    v = np.asarray(vectors)
    out = np.zeros(v.shape[:-1] + (model.n,), v.dtype)
    out[..., reduced_indices(model)] = v
    return out
