"""Sensitivity of the event-aware flow to its initial state (and the voltage) from the
variational equations with saltation matrices (thesis 2.2.2; Leine & Nijmeijer 2004).

Within a phase of constant mode the fundamental matrix solves
Phi' = A(x(t)) Phi, A = df/dx of that mode's field, along the trajectory the simulator
computed: x(t) is read from its dense output, and Phi is advanced with the Dormand-Prince
8(5,3) tableau on the simulator's own steps (its stage times), so one flow run with
dense output gives the whole monodromy matrix instead of one run per state coordinate.
The torsional model's closed-form stick phases (and phases at rest) have a constant
A: there Phi = expm(A tau). At each event where the field jumps from f- to f+ across
h(x) = 0 the matrix is multiplied by the saltation matrix

    S = I + (f+ - f-) grad_h^T / (grad_h^T f-)

(:func:`drill_sim.periodic.floquet.saltation_matrix`): h = omega at a slip -> stick or a
reversal of a disc, h = holding torque - stick bound at a stick -> slip. Entering stick
the image of S loses the omega_l direction (the zero Floquet multiplier of every orbit
with a stick phase). A run that stops on the stick-onset section ends with the
projection I - f- grad_h^T / (grad_h^T f-) (the return time varies with the start).

The voltage enters as an extra state u' = 0 (``with_u``): the last column of the result
is then d x(T) / d u, so a shooting Newton step needs the one run it evaluates.

A(x) is the field's Jacobian by central differences; its error (~1e-10 relative) is far
below the integration tolerance of the shooting runs. A run integrated on the compiled
kernel has its Runge-Kutta phases carried there too (``kernel.variational_steps``: the
compiled right-hand side, the same differences and tableau); otherwise numpy takes the
vectorised field (:func:`field_array`) at all stage states of a phase at once. The
closed-form stick phases, the saltation matrices and the section's projection are a few
small matrices per event and stay in numpy.
"""

from __future__ import annotations

import math

import numpy as np

from drill_sim.periodic.saltation import saltation_matrix
from drill_sim.simulate import dop853_coefficients as _d8
from drill_sim.simulate import rk

#: Runge-Kutta tableaus (c, a, b) applied to the variational equation, per method name
_TABLEAUS = {
    "DOP853": tuple(np.ascontiguousarray(x, float) for x in (
        _d8.C[:_d8.N_STAGES], _d8.A[:_d8.N_STAGES, :_d8.N_STAGES], _d8.B)),
    "RK45": (np.array(rk._DP5_C), np.array([row + [0.0] * (6 - len(row))
                                             for row in rk._DP5_A]), np.array(rk._DP5_B)),
}
#: relative step of the central differences of the field (times the state scale): their
#: truncation error (~JAC_STEP^2) and round-off (~1e-16 / JAC_STEP) both stay near 1e-11
JAC_STEP = 1e-5
#: largest h |A| of a constant-Jacobian phase taken in one expm (accuracy is exact; this
#: only bounds the growth of round-off)
_EXPM_MAX = 50.0


def field_array(model, Y: np.ndarray, u, mode) -> np.ndarray:
    """The field dy/dt of ``mode`` (s_u, s_l, fixed) at the states ``Y`` (N x n) at once.

    The rig models give their accelerations for arrays of states
    (``model.accelerations(..., xp=numpy)``) and the kinematic rows are added here
    (theta_u' = omega_u, alpha' = omega_l - omega_u, lateral positions' = velocities);
    other models (the known test models) evaluate ``model.rhs`` on array columns."""
    Y = np.asarray(Y, float)
    cols = [Y[:, i] for i in range(Y.shape[1])]
    if not hasattr(model, "accelerations"):
        out = model.rhs(cols, u, mode.s_u, mode.s_l, mode.fixed)
        return np.stack([np.broadcast_to(np.asarray(c, float), (Y.shape[0],)) for c in out],
                        axis=1)
    a = model.accelerations(cols, u, mode.s_u, mode.s_l, mode.fixed, xp=np)
    # (u may be an array of the states' voltages: field_jacobian perturbs it)
    F = np.zeros_like(Y)
    wu, wl = Y[:, model.OMEGA_U], Y[:, model.OMEGA_L]
    F[:, model.THETA_U] = wu
    F[:, model.ALPHA] = wl - wu
    F[:, model.OMEGA_U] = a.domega_u
    F[:, model.OMEGA_L] = a.domega_l
    if model.has_lateral and not mode.fixed:
        F[:, model.X], F[:, model.Y] = Y[:, model.XDOT], Y[:, model.YDOT]
        F[:, model.XDOT], F[:, model.YDOT] = a.xddot, a.yddot
    return F


def field_jacobian(model, Y: np.ndarray, u: float, mode, with_u: bool = False) -> np.ndarray:
    """df/dx at the states ``Y`` (N x n): (N x n x n), or with ``with_u`` the extended
    (N x (n+1) x (n+1)) of (f, u' = 0) in (x, u) (last row zero). All the perturbed
    states go through one call of the field (its cost is per call, not per state)."""
    Y = np.asarray(Y, float)
    N, n = Y.shape
    m = n + 1 if with_u else n
    steps = [JAC_STEP * s for s in model.state_scale()]
    if with_u:
        steps.append(JAC_STEP * max(1.0, abs(u)))
    ks = (1.0, -1.0)
    big = np.tile(Y, (len(steps) * len(ks), 1))
    uu = np.full(big.shape[0], float(u))
    row = 0
    for j, h in enumerate(steps):
        for k in ks:
            if j < n:
                big[row:row + N, j] += k * h
            else:
                uu[row:row + N] += k * h
            row += N
    F = field_array(model, big, uu, mode).reshape(len(steps), len(ks), N, n)
    A = np.zeros((N, m, m))
    D = (F[:, 0] - F[:, 1]) / (2.0 * np.array(steps)[:, None, None])
    A[:, :n, :len(steps)] = np.transpose(D, (1, 2, 0))
    return A


def _extend(f: np.ndarray, with_u: bool) -> np.ndarray:
    return np.concatenate([f, [0.0]]) if with_u else f


def _gradient(fun, y: np.ndarray, u: float, scale: np.ndarray, with_u: bool) -> np.ndarray:
    """Gradient of a scalar fun(y, u) by fourth-order central differences."""
    n = y.size
    g = np.zeros(n + 1 if with_u else n)
    for j in range(g.size):
        h = JAC_STEP * (scale[j] if j < n else max(1.0, abs(u)))
        vals = []
        for k in (2, 1, -1, -2):
            yk, uk = y.copy(), u
            if j < n:
                yk[j] += k * h
            else:
                uk = u + k * h
            vals.append(float(fun(yk.tolist(), uk)))
        g[j] = (-vals[0] + 8 * vals[1] - 8 * vals[2] + vals[3]) / (12 * h)
    return g


def _switch_surface(model, contact_index: int, mode, y: np.ndarray, u: float,
                    with_u: bool) -> np.ndarray:
    """grad h of the event that ended a contact's part of ``mode``: its speed reaching 0
    (a slipping contact), or its holding torque reaching a stick bound (a stuck one; the
    lower disc's holding torque depends on the upper disc's mode and the lateral
    constraints)."""
    n = y.size
    old = mode.s_u if contact_index == 0 else mode.s_l
    if old != 0:
        g = np.zeros(n + 1 if with_u else n)
        g[model.OMEGA_U if contact_index == 0 else model.OMEGA_L] = 1.0
        return g
    if contact_index == 0:
        def holding(yy, uu):
            return model.upper_holding_torque(yy[model.ALPHA], uu)
    else:
        def holding(yy, uu):
            return model.lower_holding_torque(yy, uu, mode.s_u, mode.fixed)
    return _gradient(holding, y, u, model.state_scale(), with_u)


def _rk_steps(A: np.ndarray, h: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Transition matrices (m x k x k) of explicit RK steps of Phi' = A(t) Phi, with the
    stage Jacobians A (m x s x k x k) and step sizes h (m)."""
    m, s, k, _ = A.shape
    eye = np.broadcast_to(np.eye(k), (m, k, k))
    K = []
    H = h[:, None, None]
    for i in range(s):
        G = eye.copy()
        for j in range(i):
            if a[i, j] != 0.0:
                G = G + (H * a[i, j]) * K[j]
        K.append(np.einsum("mab,mbc->mac", A[:, i], G))
    R = eye.copy()
    for i in range(s):
        if b[i] != 0.0:
            R = R + (H * b[i]) * K[i]
    return R


def sensitivity(flow, run, with_u: bool = False, section: bool = False) -> np.ndarray:
    """d x(end) / d (x0[, u]) of a dense flow run (``Flow.run`` / ``Flow.to_section``
    with ``dense=True``): n x n, or n x (n+1) with ``with_u`` (last column d/du).
    ``section``: the run stopped on the lower disc's stick onset (its return time
    depends on x0, see the module doc)."""
    sim = run.simulator
    model = flow.model
    n = model.n
    u = flow.u
    k = n + 1 if with_u else n
    if not sim.steps.records and sim.segments:
        raise ValueError("the run kept no dense output: run the flow with dense=True")
    t0, h, y0, Q, seg = sim.steps.arrays()
    # rows without Runge-Kutta stages: closed-form phases and phases at rest
    constant = ~Q.reshape(Q.shape[0], -1).any(axis=1)
    constant[list(sim.steps.closed_form())] = True
    segs = sim.segments
    first = np.searchsorted(seg, np.arange(len(segs) + 1))   # rows of segment i: first[i:i+2]
    tableau = _TABLEAUS[flow.method]
    Phi = np.eye(k)
    for si, sg in enumerate(segs):
        lo, hi = int(first[si]), int(first[si + 1])
        if hi == lo:
            continue
        if si > 0:
            Phi = _saltation(sim, segs[si - 1], sg, y0[lo], u, with_u) @ Phi
        rows = (t0[lo:hi], h[lo:hi], y0[lo:hi], Q[lo:hi], constant[lo:hi])
        Phi = _phase_transition(model, sim, sg, rows, u, with_u, tableau, Phi)
    if section and segs:
        last = segs[-1].mode
        y = np.asarray(sim.y, float)
        fm = _extend(field_array(model, y[None], u, last)[0], with_u)
        g = np.zeros(k)
        g[model.OMEGA_L] = 1.0
        den = float(g @ fm)
        if den != 0.0:
            Phi = (np.eye(k) - np.outer(fm, g) / den) @ Phi
    return Phi[:n]


def _phase_transition(model, sim, seg, rows, u, with_u, tableau, Phi) -> np.ndarray:
    """Phi carried over one phase of constant mode by its kept steps (``rows``: t0, h, y0,
    Q and whether each is a constant-Jacobian step), in runs of steps of one kind."""
    t0, h, y0, Q, constant = rows
    m = t0.size
    j = 0
    while j < m:
        e = j + 1
        while e < m and constant[e] == constant[j]:
            e += 1
        if constant[j]:
            Phi = _constant_steps(model, seg, t0[j:e], h[j:e], y0[j:e], u, with_u) @ Phi
        else:
            Phi = _rk_transition(model, sim, seg, (t0[j:e], h[j:e], y0[j:e], Q[j:e]), u,
                                 with_u, tableau, Phi)
        j = e
    return Phi


def _rk_transition(model, sim, seg, rows, u, with_u, tableau, Phi) -> np.ndarray:
    """Phi carried over Runge-Kutta steps of one phase: explicit RK steps of the variational
    equation with the stage states from the steps' dense output at their stage times (a
    step cut short by the phase's end event over the part inside the phase). On the
    compiled kernel when the run was integrated there, else in numpy."""
    c_st, a_st, b_st = tableau
    t0, h, y0, Q = rows
    field = sim.compiled_field() if seg.voltage.kind == "constant" else None
    if field is not None:
        kern, mid, P, lid, L = field
        Phi = np.array(Phi, float)
        mode = seg.mode
        kern.variational_steps(mid, P, lid, L, mode.s_u, mode.s_l, mode.fixed, float(u), t0, h,
                               y0, Q, seg.t1, model.state_scale(), with_u, JAC_STEP, c_st,
                               a_st, b_st, Phi)
        return Phi
    tau = np.minimum(h, seg.t1 - t0)
    keep = tau > 0.0
    t0, tau = t0[keep], tau[keep]
    if not t0.size:
        return Phi
    k = Phi.shape[0]
    s = len(c_st)
    times = np.minimum((t0[:, None] + c_st[None, :] * tau[:, None]).ravel(), seg.t1)
    Y = sim.sample(times)[0]
    A = field_jacobian(model, Y, u, seg.mode, with_u).reshape(t0.size, s, k, k)
    for R in _rk_steps(A, tau, a_st, b_st):
        Phi = R @ Phi
    return Phi


def _constant_steps(model, seg, t0, h, y0, u, with_u) -> np.ndarray:
    """Transition over closed-form or resting steps: A is constant along each (the stick
    phase is linear), Phi = expm(A tau)."""
    import scipy.linalg  # only for closed-form phases: keep scipy off start-up

    k = model.n + 1 if with_u else model.n
    out = np.eye(k)
    for t0j, hj, y0j in zip(t0.tolist(), h.tolist(), y0):
        tau = min(hj, seg.t1 - t0j)
        if tau <= 0.0:
            continue
        A = field_jacobian(model, np.asarray(y0j, float)[None], u, seg.mode, with_u)[0]
        pieces = max(1, math.ceil(tau * np.abs(A).sum(axis=1).max() / _EXPM_MAX))
        E = scipy.linalg.expm(A * (tau / pieces))
        out = np.linalg.matrix_power(E, pieces) @ out
    return out


def _saltation(sim, before, after, y_after, u, with_u) -> np.ndarray:
    """Saltation matrices of the contacts whose mode changed between two phases
    (``y_after``: the state right after the event)."""
    model = sim.model
    k = model.n + 1 if with_u else model.n
    if before.mode == after.mode:
        return np.eye(k)
    y = np.asarray(y_after, float)
    S = np.eye(k)
    m0 = before.mode
    changes = [(1, before.mode.s_l, after.mode.s_l), (0, before.mode.s_u, after.mode.s_u)]
    for ci, old, new in changes:
        if old == new:
            continue
        # the mode with only this contact switched (the other as before the event)
        m1 = type(m0)(new if ci == 0 else m0.s_u, new if ci == 1 else m0.s_l, m0.fixed,
                      m0.held)
        fm = _extend(field_array(model, y[None], u, m0)[0], with_u)
        fp = _extend(field_array(model, y[None], u, m1)[0], with_u)
        g = _switch_surface(model, ci, m0, y, u, with_u)
        try:
            S = saltation_matrix(fm, fp, g) @ S
        except ValueError:
            pass                 # grazing: no transversal crossing, the field is continuous
        m0 = m1
    return S
