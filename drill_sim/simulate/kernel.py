"""The compiled simulation kernel (numba): phases of constant mode and the events between.

:func:`phase` integrates the rig's equations (:mod:`drill_sim.model.equations`, compiled
here from that one source) in one stick/slip mode with the embedded Runge-Kutta pairs of
:mod:`drill_sim.simulate.rk` (the same tableaux, error norms, step-size control and dense
output), and locates the mode's events on each accepted step's interpolant exactly as
the simulator's Python step loop does:

* a slipping disc's speed reaching 0, also when it dips through 0 and back within one
  step (turning point of the interpolant);
* a stuck disc's holding torque leaving its stick interval (tested at the step's ends
  and middle, located on the interpolant);

to ``event_tol`` seconds, returned on the far side of the crossing. :func:`run_phase`
runs one phase and returns to Python at its end: an event, the end time, a step kept past
the end time for a streaming caller, or a full step buffer.

:func:`run_events` runs the loop of :meth:`Simulator.advance
<drill_sim.simulate.simulator.Simulator.advance>` itself: phase after phase (the
torsional model's closed-form stick phase, :func:`stick_phase_event`, where it applies),
each event handled as ``Simulator._handle`` and ``_resolve`` do (the speed set to 0, the
contacts' modes decided from their holding torques, the events and segments reported),
until the end time or a stop event. The simulator uses it for runs that keep their dense
output; it keeps perturbations, schedule steps, user events, holds, streaming and the
step budget, and turns the kernel's reports into its event and segment records.

The voltage is piecewise constant, u(t) = us[i] for ts[i] <= t < ts[i+1] (a constant is
one piece). Lower friction laws enter as a law id and a parameter array
(``FrictionLaw.kernel_id``, ``kernel_parameters``).

Compiled code is cached on disk (:mod:`drill_sim.simulate.backend` chooses the folder and
decides when the kernel is used); this module imports numba and is imported only
through that module.
"""

from __future__ import annotations

import cmath
import math

import numba
import numpy as np

from drill_sim.model import equations as _eq
from drill_sim.simulate import dop853_coefficients as _d8
from drill_sim.simulate import events, rk, roots

# error_model "numpy": a division by zero gives inf/nan as in numpy instead of raising,
# which spares the compiled code a branch at every division (some 10 % of a step)
njit = numba.njit(cache=True, nogil=True, error_model="numpy")

# the equations, compiled from their one source (calls between them go to compiled code)
_ns = dict(vars(_eq))
for _name in _eq.FUNCTIONS:
    _fn = getattr(_eq, _name)
    _ns[_name] = njit(type(_fn)(_fn.__code__, _ns, _name, _fn.__defaults__))
lower_magnitude = _ns["lower_magnitude"]
upper_acc = _ns["upper_acc"]
torsional_acc = _ns["torsional_acc"]
full_acc = _ns["full_acc"]

# ------------------------------------------------------------------ tableaux (rk.py)
DP5, DOP853 = 0, 1                       # method ids
_DP5_S = 6
_DP5_C = np.array(rk._DP5_C)
_DP5_A = np.zeros((7, 7))
for _i, _row in enumerate(rk._DP5_A):
    _DP5_A[_i, :len(_row)] = _row
_DP5_B = np.array(rk._DP5_B)
_DP5_E = np.array(rk._DP5_E)
_DP5_P = np.array(rk.DP5_P, dtype=float)
_D8_S = _d8.N_STAGES
_D8_C = np.array(_d8.C, dtype=float)
_D8_A = np.array(_d8.A, dtype=float)
_D8_B = np.array(_d8.B, dtype=float)
_D8_E5 = np.array(_d8.E5, dtype=float)
_D8_E3 = np.array(_d8.E3, dtype=float)
_D8_D = np.array(_d8.D, dtype=float)
_D8_BASIS = np.array(rk.DOP853_BASIS, dtype=float)
#: stage rows a step needs (DOP853 with its three extra dense-output stages)
N_STAGE_ROWS = _d8.N_STAGES_EXTENDED
#: dense-output degree per method
DEGREE = (4, 7)
#: (error_order, safety, min_factor, max_factor, beta) per method, as rk.METHODS
_CONTROL = np.array([[m.error_order, m.safety, m.min_factor, m.max_factor, m.beta]
                     for m in (rk.DP5, rk.DOP853)], dtype=float)

# phase() statuses
END, EVENT, AHEAD, FULL, REST, UNDERFLOW = range(6)
# event checks per contact
NO_CHECK, SPEED, STICK = 0, 1, 2
_G_SPEED, _G_SLOPE, _G_STICK = 0, 1, 2
_brent_step = njit(roots.brent_step)
_clip_step = njit(rk.clip_step)
_stick_or_slip = njit(events.stick_or_slip)
_switch_kind = njit(events.switch_kind)


# ------------------------------------------------------------------ model
@njit
def voltage_at(t, ts, us):
    """Piecewise-constant voltage: us[i] for ts[i] <= t < ts[i+1] (the last value holds)."""
    i = np.searchsorted(ts, t, side="right") - 1
    if i < 0:
        i = 0
    return us[i]


@njit
def rhs(mid, P, lid, L, y, u, s_u, s_l, fixed, out):
    """dy/dt of model ``mid`` (0 torsional (4.1), 1 full (5.1)) in mode (s_u, s_l, fixed)
    into ``out``."""
    if mid == 0:
        T = 0.0
        if s_l != 0:
            T = s_l * lower_magnitude(lid, L, s_l * y[3])
        dwu, dwl, _, _ = torsional_acc(P, y[1], y[2], y[3], u, s_u, s_l, T)
        out[0] = y[2]
        out[1] = y[3] - y[2]
        out[2] = dwu
        out[3] = dwl
        return
    T = 0.0
    if s_l != 0:
        T = s_l * lower_magnitude(lid, L, s_l * y[5])
    dwu, dwl, xdd, ydd, _, _ = full_acc(P, y[1], y[2], y[3], y[4], y[5], y[6], y[7], u,
                                        s_u, s_l, fixed, T)
    out[0] = y[4]
    out[1] = y[5] - y[4]
    out[4] = dwu
    out[5] = dwl
    if fixed:
        out[2] = 0.0
        out[3] = 0.0
        out[6] = 0.0
        out[7] = 0.0
    else:
        out[2] = y[6]
        out[3] = y[7]
        out[6] = xdd
        out[7] = ydd


@njit
def holding(which, mid, P, y, u, s_u, fixed):
    """Holding torque of a stuck disc: ``which`` 0 upper, 1 lower (N m)."""
    if which == 0:
        return upper_acc(P, y[1], 0.0, u, 0)[1]
    if mid == 0:
        return torsional_acc(P, y[1], y[2], y[3], u, s_u, 0, 0.0)[3]
    return full_acc(P, y[1], y[2], y[3], y[4], y[5], y[6], y[7], u, s_u, 0, fixed, 0.0)[5]


# ------------------------------------------------------------------ Runge-Kutta
@njit
def _step(meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, t, y, h, rtol, atol, K, ytmp,
          y_new):
    """One step from (t, y) with K[0] = f(t, y): fills K's stages and y_new, returns the
    error norm (rk._generate_step)."""
    n = y.size
    if meth == DP5:
        A, B, C, ns = _DP5_A, _DP5_B, _DP5_C, _DP5_S
    else:
        A, B, C, ns = _D8_A, _D8_B, _D8_C, _D8_S
    for s in range(1, ns):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                a = A[s, j]
                if a != 0.0:
                    acc += a * K[j, i]
            ytmp[i] = y[i] + h * acc
        ts_ = t + C[s] * h
        rhs(mid, P, lid, L, ytmp, voltage_at(ts_, ts, us), s_u, s_l, fixed, K[s])
    for i in range(n):
        acc = 0.0
        for j in range(ns):
            b = B[j]
            if b != 0.0:
                acc += b * K[j, i]
        y_new[i] = y[i] + h * acc
    rhs(mid, P, lid, L, y_new, voltage_at(t + h, ts, us), s_u, s_l, fixed, K[ns])
    if meth == DP5:
        acc = 0.0
        for i in range(n):
            e = 0.0
            for j in range(ns + 1):
                c = _DP5_E[j]
                if c != 0.0:
                    e += c * K[j, i]
            z = h * e / (atol[i] + rtol * max(abs(y[i]), abs(y_new[i])))
            acc += z * z
        return math.sqrt(acc / n)
    a5 = 0.0
    a3 = 0.0
    for i in range(n):
        sc = atol[i] + rtol * max(abs(y[i]), abs(y_new[i]))
        e5 = 0.0
        e3 = 0.0
        for j in range(ns + 1):
            c5 = _D8_E5[j]
            if c5 != 0.0:
                e5 += c5 * K[j, i]
            c3 = _D8_E3[j]
            if c3 != 0.0:
                e3 += c3 * K[j, i]
        z5 = e5 / sc
        z3 = e3 / sc
        a5 += z5 * z5
        a3 += z3 * z3
    if a5 == 0.0 and a3 == 0.0:
        return 0.0
    return abs(h) * a5 / math.sqrt((a5 + 0.01 * a3) * n)


@njit
def dense(meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, t0, y0, h, K, y1, Q, ytmp):
    """Dense-output coefficients Q (n x d) of an accepted step:
    y(t0 + s h) = y0 + Q @ [s, ..., s^d] (rk's _dense_dp5, _dense_dop853)."""
    n = y0.size
    if meth == DP5:
        for i in range(n):
            for j in range(4):
                acc = 0.0
                for k in range(7):
                    acc += K[k, i] * _DP5_P[k, j]
                Q[i, j] = h * acc
        return 0
    for s in range(_D8_S + 1, N_STAGE_ROWS):
        for i in range(n):
            acc = 0.0
            for j in range(s):
                a = _D8_A[s, j]
                if a != 0.0:
                    acc += a * K[j, i]
            ytmp[i] = y0[i] + h * acc
        tt = t0 + _D8_C[s] * h
        rhs(mid, P, lid, L, ytmp, voltage_at(tt, ts, us), s_u, s_l, fixed, K[s])
    F = np.empty(7)
    for i in range(n):
        dy = y1[i] - y0[i]
        f0, f1 = K[0, i], K[_D8_S, i]
        F[0] = dy
        F[1] = h * f0 - dy
        F[2] = 2.0 * dy - h * (f1 + f0)
        for r in range(4):
            acc = 0.0
            for k in range(N_STAGE_ROWS):
                acc += _D8_D[r, k] * K[k, i]
            F[3 + r] = h * acc
        for j in range(7):
            acc = 0.0
            for r in range(7):
                acc += F[r] * _D8_BASIS[r, j]
            Q[i, j] = acc
    return N_STAGE_ROWS - _D8_S - 1


@njit
def component(Q, y0, i, x):
    """Dense output of state entry i at step fraction x (Horner)."""
    acc = 0.0
    for j in range(Q.shape[1] - 1, -1, -1):
        acc = (acc + Q[i, j]) * x
    return y0[i] + acc


@njit
def evaluate(Q, y0, x, out):
    for i in range(y0.size):
        out[i] = component(Q, y0, i, x)


@njit
def _accepted_factor(meth, err, err_old):
    order, safety, fmin, fmax, beta = (_CONTROL[meth, 0], _CONTROL[meth, 1], _CONTROL[meth, 2],
                                       _CONTROL[meth, 3], _CONTROL[meth, 4])
    if err <= 0.0:
        return fmax
    fac = err ** (1.0 / (order + 1) - 0.75 * beta) / err_old ** beta
    return min(fmax, max(fmin, safety / fac))


@njit
def _rejected_factor(meth, err):
    order, safety, fmin, beta = (_CONTROL[meth, 0], _CONTROL[meth, 1], _CONTROL[meth, 2],
                                 _CONTROL[meth, 4])
    if not math.isfinite(err):
        return fmin
    return min(1.0, max(fmin, safety * err ** (-(1.0 / (order + 1) - 0.75 * beta))))


@njit
def initial_step(mid, P, lid, L, s_u, s_l, fixed, ts, us, t, y, f, rtol, atol, max_step,
                 error_order, ytmp, f1):
    """Starting step size (rk.initial_step)."""
    n = y.size
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol[i] + abs(y[i]) * rtol
        d0 += (y[i] / sc) ** 2
        d1 += (f[i] / sc) ** 2
    d0 = math.sqrt(d0 / n)
    d1 = math.sqrt(d1 / n)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, max_step)
    for i in range(n):
        ytmp[i] = y[i] + h0 * f[i]
    rhs(mid, P, lid, L, ytmp, voltage_at(t + h0, ts, us), s_u, s_l, fixed, f1)
    d2 = 0.0
    for i in range(n):
        sc = atol[i] + abs(y[i]) * rtol
        d2 += ((f1[i] - f[i]) / sc) ** 2
    d2 = math.sqrt(d2 / n) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / (error_order + 1))
    return min(100 * h0, h1, max_step)


# ------------------------------------------------------------------ event location
@njit
def _g(code, t, ctx):
    """The event functions located on a step's interpolant: code _G_SPEED s*omega,
    _G_SLOPE d(omega)/dx, _G_STICK sign*(bound - holding torque)."""
    t0, h, y0, Q, idx, sg, bound, which, mid, P, s_u, fixed, ts, us, ytmp = ctx
    x = (t - t0) / h
    if code == _G_SPEED:
        return sg * component(Q, y0, idx, x)
    if code == _G_SLOPE:
        acc = 0.0
        for j in range(Q.shape[1] - 1, -1, -1):
            acc = acc * x + (j + 1) * Q[idx, j]
        return acc
    evaluate(Q, y0, x, ytmp)
    return sg * (bound - holding(which, mid, P, ytmp, voltage_at(t, ts, us), s_u, fixed))


@njit
def brent(code, ctx, a, b, xtol, fa, fb, maxiter=200):
    """Brent's root of _g(code) in [a, b] (roots.brent_root); f(a), f(b) of opposite sign.
    (Not generic over the event function: a compiled function passed as an argument
    makes numba refuse to cache its callers, see _brent_stick.)"""
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    c, fc = a, fa
    d = e = b - a
    for _ in range(maxiter):
        done, a, b, c, fa, fb, fc, d, e = _brent_step(a, b, c, fa, fb, fc, d, e, xtol)
        if done:
            return b
        fb = _g(code, b, ctx)
    return b


@njit
def _root(code, ctx, a, b, at_end, xtol):
    """First time in (a, b] where g <= 0, on the far side of the crossing
    (Simulator._root)."""
    if at_end:
        return b
    ga = _g(code, a, ctx)
    if ga <= 0:
        return a
    gb = _g(code, b, ctx)
    if gb > 0:
        return b
    r = brent(code, ctx, a, b, xtol, ga, gb)
    step = xtol
    while _g(code, r, ctx) > 0 and r < b:
        r = min(b, r + step)
        step *= 2.0
    return r


@njit
def _find_event(meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, chk, sgn, spd, lo, hi,
                t0, y0, f0, h, y1, f1, K, Q, have_Q, ytmp, event_tol):
    """Earliest event in the accepted step [t0, t0 + h] (Simulator._find_event):
    (found, t, contact, check kind, detail, have_Q, extra RHS calls)."""
    t1 = t0 + h
    best_t = np.inf
    best_c = -1
    best_kind = 0
    best_detail = 0
    n_rhs = 0
    for c in range(2):
        kind = chk[c]
        if kind == NO_CHECK:
            continue
        if kind == SPEED:
            idx, s = spd[c], sgn[c]
            g0, g1 = s * y0[idx], s * y1[idx]
            ctx = (t0, h, y0, Q, idx, float(s), 0.0, c, mid, P, s_u, fixed, ts, us, ytmp)
            if g0 > 0 and g1 <= 0:
                if not have_Q:
                    n_rhs += dense(meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, t0, y0, h,
                                   K, y1, Q, ytmp)
                    have_Q = True
                tr = _root(_G_SPEED, ctx, t0, t1, g1 == 0, event_tol)
            elif (g0 > 0 and g1 > 0 and s * f0[idx] < 0 and s * f1[idx] > 0
                  and min(g0, g1) < 2.0 * h * max(-s * f0[idx], s * f1[idx])):
                # a turning point inside the step, close enough to zero to dip through
                if not have_Q:
                    n_rhs += dense(meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, t0, y0, h,
                                   K, y1, Q, ytmp)
                    have_Q = True
                fa = _g(_G_SLOPE, t0, ctx)
                fb = _g(_G_SLOPE, t1, ctx)
                if fa != 0.0 and fb != 0.0 and (fa > 0) == (fb > 0):
                    continue
                tm = brent(_G_SLOPE, ctx, t0, t1, event_tol, fa, fb)
                if s * component(Q, y0, idx, (tm - t0) / h) > 0:
                    continue
                tr = _root(_G_SPEED, ctx, t0, tm, False, event_tol)
            else:
                continue
            if tr < best_t:
                best_t, best_c, best_kind, best_detail = tr, c, SPEED, 0
            continue
        # STICK: the holding torque at both ends and the middle (cubic Hermite)
        T0 = holding(c, mid, P, y0, voltage_at(t0, ts, us), s_u, fixed)
        T1 = holding(c, mid, P, y1, voltage_at(t1, ts, us), s_u, fixed)
        x = 0.5
        h00 = 2 * x ** 3 - 3 * x * x + 1
        h10 = x ** 3 - 2 * x * x + x
        h01 = -2 * x ** 3 + 3 * x * x
        h11 = x ** 3 - x * x
        for i in range(y0.size):
            ytmp[i] = h00 * y0[i] + h10 * h * f0[i] + h01 * y1[i] + h11 * h * f1[i]
        Tm = holding(c, mid, P, ytmp, voltage_at(t0 + 0.5 * h, ts, us), s_u, fixed)
        cand_t = np.inf
        cand_detail = 0
        for k in range(2):
            bound = hi[c] if k == 0 else lo[c]
            sign = 1 if k == 0 else -1
            ga, gm, gb = sign * (bound - T0), sign * (bound - Tm), sign * (bound - T1)
            if gm < 0 and ga >= 0:
                a, b = t0, t0 + 0.5 * h
            elif gb < 0 and gm >= 0:
                a, b = t0 + 0.5 * h, t1
            else:
                continue
            if not have_Q:
                n_rhs += dense(meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, t0, y0, h, K,
                               y1, Q, ytmp)
                have_Q = True
            ctx = (t0, h, y0, Q, 0, float(sign), bound, c, mid, P, s_u, fixed, ts, us, ytmp)
            tr = _root(_G_STICK, ctx, a, b, False, event_tol)
            if tr < cand_t:
                cand_t, cand_detail = tr, sign
        if cand_t < best_t:
            best_t, best_c, best_kind, best_detail = cand_t, c, STICK, cand_detail
    return best_c >= 0, best_t, best_c, best_kind, best_detail, have_Q, n_rhs


# ------------------------------------------------------------------ the phase loop
@njit
def _store(bt0, bh, by0, bQ, r, t, h, y, Q):
    """Row r of the dense output: step start t, size h, start state y, coefficients Q (0
    for a closed-form phase or one at rest); returns the next row."""
    bt0[r] = t
    bh[r] = h
    by0[r] = y
    bQ[r] = Q
    return r + 1


@njit
def phase(meth, mid, P, lid, L, s_u, s_l, fixed, chk, sgn, spd, lo, hi, ts, us,
          t, y, f, have_f, h, h_prev, fresh, err_old, t_end, rtol, atol, max_step, event_tol,
          lookahead, can_rest, store, n_from, bt0, bh, by0, bQ, K, Q, ytmp, y_new, y_out):
    """Integrate from (t, y) in mode (s_u, s_l, fixed) until t_end or the first event
    (Simulator._phase). ``y`` and ``f`` (f(t, y) if ``have_f``) are updated in place;
    accepted steps go to the rows n_from, n_from + 1, ... of the buffers bt0, bh, by0, bQ
    when ``store`` (n_stored: the row after the last one written).

    Returns (status, n_stored, t, h, h_next, err_old, n_steps, n_rejected, n_rhs, t_event,
    event contact, event kind, event detail):

    * END: t = t_end, y the state there;
    * EVENT: the state just past the event is in y_out (t = t_event); h is the step
      size in use, err_old unchanged;
    * AHEAD (``lookahead``): the step from (t, y) of size h reaching past t_end is kept:
      y_new, K[stage n_s] = f there, Q its dense output, y_out the state at t_end,
      h_next the next step size, err_old max(its error, 1e-4); an event after t_end in
      it is returned too (else t_event = inf);
    * FULL: the step buffer is full; call again from (t, y, f) with have_f, not fresh;
    * REST: f(t, y) = 0 under a constant voltage (``can_rest``): nothing moves;
    * UNDERFLOW: the step size fell below 1e-14 t (or is no number).
    """
    n = y.size
    n_steps = 0
    n_rej = 0
    n_rhs = 0
    n_stored = n_from
    ns = _DP5_S if meth == DP5 else _D8_S
    f_new = K[ns]
    if not have_f:
        rhs(mid, P, lid, L, y, voltage_at(t, ts, us), s_u, s_l, fixed, f)
        n_rhs += 1
    if can_rest:
        moving = False
        for i in range(n):
            if f[i] != 0.0:
                moving = True
        if not moving:
            return (REST, n_stored, t, h, h, err_old, 0, 0, n_rhs, 0.0, -1, 0, 0)
    if fresh or h_prev == 0.0:
        h0 = initial_step(mid, P, lid, L, s_u, s_l, fixed, ts, us, t, y, f, rtol, atol,
                          max_step, _CONTROL[meth, 0], ytmp, y_new)
        n_rhs += 1
        h = min(h_prev, h0) if h_prev != 0.0 else h0
    else:
        h = h_prev
    always = chk[0] == STICK or chk[1] == STICK
    err = 0.0
    while True:
        if store and n_stored >= bt0.size:
            return (FULL, n_stored, t, h, h, err_old, n_steps, n_rej, n_rhs, 0.0, -1, 0, 0)
        remaining = t_end - t
        if remaining <= 0:
            break
        h, last = _clip_step(h, remaining, max_step, lookahead)
        if not last and not h >= 1e-14 * max(1.0, abs(t)):
            # a step that cannot move t (or no number: a state too large to step)
            return (UNDERFLOW, n_stored, t, h, h, err_old, n_steps, n_rej, n_rhs, 0.0,
                    -1, 0, 0)
        for i in range(n):
            K[0, i] = f[i]
        err = _step(meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, t, y, h, rtol, atol, K,
                    ytmp, y_new)
        n_rhs += ns
        if not err <= 1.0:
            n_rej += 1
            h *= _rejected_factor(meth, err)
            if not h >= 1e-14 * max(1.0, abs(t)):
                return (UNDERFLOW, n_stored, t, h, h, err_old, n_steps, n_rej, n_rhs, 0.0,
                        -1, 0, 0)
            continue
        n_steps += 1
        look = always
        for c in range(2):
            if chk[c] == SPEED:
                idx, sg = spd[c], sgn[c]
                if sg * y_new[idx] <= 0 or (sg * f[idx] < 0 and sg * f_new[idx] > 0):
                    look = True
        have_Q = False
        found = False
        t_ev, ev_c, ev_kind, ev_detail = 0.0, -1, 0, 0
        if look:
            found, t_ev, ev_c, ev_kind, ev_detail, have_Q, extra = _find_event(
                meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, chk, sgn, spd, lo, hi,
                t, y, f, h, y_new, f_new, K, Q, have_Q, ytmp, event_tol)
            n_rhs += extra
        if lookahead and t + h > t_end and (not found or t_ev > t_end):
            if not have_Q:
                n_rhs += dense(meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, t, y, h, K,
                               y_new, Q, ytmp)
            evaluate(Q, y, (t_end - t) / h, y_out)
            h_next = h * _accepted_factor(meth, err, err_old)
            return (AHEAD, n_stored, t, h, h_next, max(err, 1e-4), n_steps, n_rej, n_rhs,
                    t_ev if found else np.inf, ev_c, ev_kind, ev_detail)
        if found:
            if t_ev > t:
                if not have_Q:
                    n_rhs += dense(meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, t, y, h,
                                   K, y_new, Q, ytmp)
                if store:
                    n_stored = _store(bt0, bh, by0, bQ, n_stored, t, h, y, Q)
                evaluate(Q, y, (t_ev - t) / h, y_out)
            else:
                y_out[:] = y
            return (EVENT, n_stored, t_ev, h, h, err_old, n_steps, n_rej, n_rhs, t_ev,
                    ev_c, ev_kind, ev_detail)
        if store:
            if not have_Q:
                n_rhs += dense(meth, mid, P, lid, L, s_u, s_l, fixed, ts, us, t, y, h, K,
                               y_new, Q, ytmp)
            n_stored = _store(bt0, bh, by0, bQ, n_stored, t, h, y, Q)
        t = t_end if last else t + h
        y[:] = y_new
        f[:] = f_new
        h *= _accepted_factor(meth, err, err_old)
        err_old = max(err, 1e-4)
    return (END, n_stored, t, h, h, err_old, n_steps, n_rej, n_rhs, 0.0, -1, 0, 0)


# ------------------------------------------------------------------ packed entry point
#: entries of the integer array of run_phase (inputs, then outputs), then those only
#: run_events uses
(I_METH, I_MID, I_LID, I_SU, I_SL, I_FIXED, I_CHK, _, I_SGN, _, I_SPD, _, I_HAVE_F, I_FRESH,
 I_LOOKAHEAD, I_CAN_REST, I_STORE, I_STORE_FROM, I_STATUS, I_STORED, I_STEPS, I_REJECTED,
 I_RHS, I_EV_C, I_EV_KIND, I_EV_DETAIL,
 I_CLOSED, I_CONSTANT, I_STOP_MASK, I_SAME, I_RESUME, I_SEG_CONT, I_SEG_BASE, I_N_EV, I_N_SEG,
 I_N_CF, I_STOP_EV) = range(37)
N_INT = 37
#: entries of the float array of run_phase (inputs, then outputs)
#: (F_T_START: run_events' time at its phase's start)
(F_T, F_H_PREV, F_ERR_OLD, F_T_END, F_RTOL, F_MAX_STEP, F_EVENT_TOL, F_LO, _, F_HI, _, F_T_OUT,
 F_H, F_H_NEXT, F_ERR_OLD_OUT, F_T_EV, F_T_START) = range(17)
N_FLOAT = 17
#: rows of the work array W of run_phase (W_START: run_events' state at its phase's start)
W_Y, W_F, W_TMP, W_NEW, W_OUT, W_START = range(6)
N_WORK = 6


@njit
def run_phase(ip, fp, P, L, ts, us, atol, W, K, Q, bth, by0, bQ):
    """:func:`phase` with its scalars packed into ``ip`` (int64) and ``fp`` (float64) and
    its state vectors into the rows of ``W`` (few arguments: a call from Python costs
    less); the outputs go to the output entries of ``ip`` and ``fp``."""
    (status, n_stored, t, h, h_next, err_old, n_steps, n_rej, n_rhs, t_ev, ev_c, ev_kind,
     ev_detail) = phase(
        ip[I_METH], ip[I_MID], P, ip[I_LID], L, ip[I_SU], ip[I_SL], ip[I_FIXED] != 0,
        ip[I_CHK:I_CHK + 2], ip[I_SGN:I_SGN + 2], ip[I_SPD:I_SPD + 2], fp[F_LO:F_LO + 2],
        fp[F_HI:F_HI + 2], ts, us, fp[F_T], W[W_Y], W[W_F], ip[I_HAVE_F] != 0, 0.0,
        fp[F_H_PREV], ip[I_FRESH] != 0, fp[F_ERR_OLD], fp[F_T_END], fp[F_RTOL], atol,
        fp[F_MAX_STEP], fp[F_EVENT_TOL], ip[I_LOOKAHEAD] != 0, ip[I_CAN_REST] != 0,
        ip[I_STORE] != 0, ip[I_STORE_FROM], bth[0], bth[1], by0, bQ, K, Q, W[W_TMP], W[W_NEW],
        W[W_OUT])
    ip[I_STATUS], ip[I_STORED], ip[I_STEPS], ip[I_REJECTED], ip[I_RHS] = (
        status, n_stored, n_steps, n_rej, n_rhs)
    ip[I_EV_C], ip[I_EV_KIND], ip[I_EV_DETAIL] = ev_c, ev_kind, ev_detail
    fp[F_T_OUT], fp[F_H], fp[F_H_NEXT], fp[F_ERR_OLD_OUT], fp[F_T_EV] = (
        t, h, h_next, err_old, t_ev)
    return status


# ------------------------------------------------------------------ phases and events
#: run_events() statuses besides END, FULL and UNDERFLOW; its event codes are
#: 3 * contact (0 upper, 1 lower) + events.switch_kind
STOPPED, ENDLESS, OUT_FULL = 6, 7, 8


@njit
def _decide(c, mid, P, y, u, signs, fixed, lo, hi, current):
    """Mode of contact c whose speed is exactly 0 (Simulator._decide)."""
    return _stick_or_slip(holding(c, mid, P, y, u, signs[0], fixed), lo[c], hi[c], current)


@njit
def _record(ev_f, ev_i, n_ev, t, code, detail):
    ev_f[n_ev, 0] = t
    ev_f[n_ev, 1] = detail
    ev_i[n_ev] = code
    return n_ev + 1


@njit
def run_events(ip, fp, P, L, ts, us, atol, W, K, Q, bth, by0, bQ, bseg, ev_f, ev_i, seg_f,
               seg_i, cf_i):
    """Simulator.advance's loop of phases and events, compiled: :func:`phase` (or the
    torsional model's closed-form stick phase, :func:`stick_phase_event`) in the current
    mode, then the event's handling (Simulator._handle: the speed set to 0, the contacts'
    modes decided from their holding torques, the events recorded), until t_end.

    For a run that keeps its dense output, without user events, holds or step budget
    (the simulator decides). The state, mode, step size and counters are in ``ip``,
    ``fp`` and ``W`` as for :func:`run_phase` (W_Y the state, F_T the time, I_SU/I_SL the
    modes); ``I_CLOSED``: closed-form stick phases allowed; ``I_CONSTANT``: the voltage
    is constant; ``I_STOP_MASK``: event codes (bits) that end the run; ``I_SEG_CONT``:
    the first phase continues the caller's last segment, whose index is ``I_SEG_BASE``
    (the index of the caller's last segment in any case, -1 if none; on return the
    index of the last one).

    Written: steps into rows ``I_STORE_FROM``... of bth, by0, bQ and their segment into
    bseg (I_STORED: the row after the last); events (t, detail) and codes into ev_f, ev_i
    (I_N_EV); segments (t0, t1), (s_u, s_l) into seg_f, seg_i (I_N_SEG; entry 0 is the
    continued one if I_SEG_CONT); closed-form rows (row, s_u) into cf_i (I_N_CF).
    Returns END (t_end reached), STOPPED (event I_STOP_EV ended the run), ENDLESS (more
    than 50 phases within 1e-9 s), FULL (no row left: call again with new rows; I_RESUME
    set if inside a phase), OUT_FULL (the event or segment arrays are nearly full: call
    again) or UNDERFLOW (F_T_OUT: where; the time and state back at its phase's start)."""
    meth, mid, lid = ip[I_METH], ip[I_MID], ip[I_LID]
    fixed = ip[I_FIXED] != 0
    signs = ip[I_SU:I_SL + 1]
    chk, sgn, spd = ip[I_CHK:I_CHK + 2], ip[I_SGN:I_SGN + 2], ip[I_SPD:I_SPD + 2]
    lo, hi = fp[F_LO:F_LO + 2], fp[F_HI:F_HI + 2]
    t_end, rtol, max_step, event_tol = fp[F_T_END], fp[F_RTOL], fp[F_MAX_STEP], fp[F_EVENT_TOL]
    y, f = W[W_Y], W[W_F]
    closed, constant, stop_mask = ip[I_CLOSED] != 0, ip[I_CONSTANT] != 0, ip[I_STOP_MASK]
    n_rows = bth.shape[1]
    n_stored = ip[I_STORE_FROM]
    n_ev = n_seg = n_cf = 0
    n_steps = n_rej = n_rhs = 0
    t, h_prev, err_old, fresh = fp[F_T], fp[F_H_PREV], fp[F_ERR_OLD], ip[I_FRESH] != 0
    same = ip[I_SAME]
    seg = ip[I_SEG_BASE]
    resume = ip[I_RESUME] != 0
    if resume or ip[I_SEG_CONT] != 0:
        seg_f[0, 0], seg_f[0, 1] = t, t
        seg_i[0, 0], seg_i[0, 1] = signs[0], signs[1]
        n_seg = 1
    status = END
    while t < t_end:
        if n_ev > ev_i.size - 4 or n_seg > seg_i.shape[0] - 2 or n_cf > cf_i.shape[0] - 2:
            status = OUT_FULL
            break
        t_before = t
        u = voltage_at(t, ts, us)
        if not resume:
            if n_stored >= n_rows:
                status = FULL
                break
            # a new segment unless the mode is that of the last one (Simulator._open_segment)
            if n_seg == 0 or seg_i[n_seg - 1, 0] != signs[0] or seg_i[n_seg - 1, 1] != signs[1]:
                seg += 1
                seg_f[n_seg, 0], seg_f[n_seg, 1] = t, t
                seg_i[n_seg, 0], seg_i[n_seg, 1] = signs[0], signs[1]
                n_seg += 1
                fresh = True
            W[W_START] = y
            fp[F_T_START] = t
        ev_c, ev_kind, ev_detail = -1, 0, 0
        done = False
        if closed and not resume and signs[1] == 0 and signs[0] != 0:
            cstat, tau, which, detail, alpha, omega_u = stick_phase_event(
                P, u, signs[0], y[1], y[2], t_end - t, lo[1], hi[1], event_tol)
            if cstat >= 0:
                n_steps += 1
                span = tau if cstat == 1 else t_end - t
                bseg[n_stored] = seg
                cf_i[n_cf, 0], cf_i[n_cf, 1] = n_stored, signs[0]
                n_cf += 1
                n_stored = _store(bth[0], bth[1], by0, bQ, n_stored, t, span, y, 0.0)
                y[0] = y[0] - (alpha - y[1])
                y[1], y[2], y[3] = alpha, omega_u, 0.0
                if cstat == 1:
                    t = t + tau
                    ev_c, ev_kind, ev_detail = (0, SPEED, 0) if which == 0 else (1, STICK, detail)
                else:
                    t = t_end
                seg_f[n_seg - 1, 1] = t
                done = True
        if not done:
            if not resume:
                for c in range(2):
                    sgn[c] = signs[c]
                    chk[c] = SPEED if signs[c] != 0 else STICK
            # (no control flow inside the call's arguments: numba cannot compile that)
            fresh_now = fresh and not resume
            can_rest = constant and not resume
            (pstat, stored, t_k, h, h_next, err_k, ns_k, nr_k, nf_k, t_ev, ev_c, ev_kind,
             ev_detail) = phase(
                meth, mid, P, lid, L, signs[0], signs[1], fixed, chk, sgn, spd, lo, hi, ts, us,
                t, y, f, resume, 0.0, h_prev, fresh_now, err_old, t_end, rtol, atol, max_step,
                event_tol, False, can_rest, True, n_stored, bth[0], bth[1], by0, bQ, K, Q,
                W[W_TMP], W[W_NEW], W[W_OUT])
            for r in range(n_stored, stored):
                bseg[r] = seg
            n_stored = stored
            n_steps += ns_k
            n_rej += nr_k
            n_rhs += nf_k
            resume = False
            if pstat == FULL:
                t, h_prev, err_old = t_k, h, err_k
                fresh = False
                resume = True
                status = FULL
                break
            if pstat == UNDERFLOW:
                # back to the phase's start (also when it was handed back full before)
                fp[F_T_OUT] = t_k
                t = fp[F_T_START]
                y[:] = W[W_START]
                status = UNDERFLOW
                break
            if pstat == REST:
                # at rest under a constant voltage: nothing changes until t_end
                bseg[n_stored] = seg
                n_stored = _store(bth[0], bth[1], by0, bQ, n_stored, t, t_end - t, y, 0.0)
                t = t_end
                seg_f[n_seg - 1, 1] = t
                continue
            fresh = False
            h_prev, err_old = h, err_k
            if pstat == EVENT:
                t = t_ev
                y[:] = W[W_OUT]
            else:
                t = t_k
            seg_f[n_seg - 1, 1] = t
        if ev_c < 0:
            continue
        # the event (Simulator._handle): the speed is 0, the modes are decided again
        fresh = True
        u = voltage_at(t, ts, us)
        y[spd[ev_c]] = 0.0
        first = n_ev
        forced = ev_detail
        if ev_kind == SPEED:
            forced = _decide(ev_c, mid, P, y, u, signs, fixed, lo, hi, 0)
        code = 3 * ev_c + _switch_kind(signs[ev_c], forced)
        n_ev = _record(ev_f, ev_i, n_ev, t, code, float(forced))
        for c in range(2):       # Simulator._resolve with the event's contact forced
            if c == ev_c:
                signs[c] = forced
                continue
            w = y[spd[c]]
            if w != 0.0:
                signs[c] = 1 if w > 0 else -1
                continue
            old = signs[c]
            new = _decide(c, mid, P, y, u, signs, fixed, lo, hi, old)
            if new != old:
                n_ev = _record(ev_f, ev_i, n_ev, t, 3 * c + _switch_kind(old, new), float(new))
            signs[c] = new
        stop = -1
        for e in range(first, n_ev):
            if stop < 0 and (stop_mask >> ev_i[e]) & 1:
                stop = e
        if stop >= 0:
            ip[I_STOP_EV] = stop
            status = STOPPED
            break
        same = same + 1 if t - t_before <= 1e-9 else 0
        if same > 50:
            status = ENDLESS
            break
    fp[F_T], fp[F_H_PREV], fp[F_ERR_OLD] = t, h_prev, err_old
    ip[I_FRESH], ip[I_RESUME], ip[I_SAME] = 1 if fresh else 0, 1 if resume else 0, same
    ip[I_STATUS], ip[I_STORED], ip[I_STEPS], ip[I_REJECTED], ip[I_RHS] = (
        status, n_stored, n_steps, n_rej, n_rhs)
    ip[I_N_EV], ip[I_N_SEG], ip[I_N_CF], ip[I_SEG_BASE] = n_ev, n_seg, n_cf, seg
    return status


# ------------------------------------------------------------------ closed-form stick phase
@njit
def _g_stick(code, tau, ctx):
    """The stick phase's event functions of tau (stick_phase.py): code 0 s_u omega_u,
    1 hi + k alpha (release at the upper bound), 2 -k alpha - lo (lower bound)."""
    l1, l2, a1, a2, alpha_star, k, lo, hi, s_u = ctx
    e1, e2 = cmath.exp(l1 * tau), cmath.exp(l2 * tau)
    if code == 0:
        return s_u * -(l1 * a1 * e1 + l2 * a2 * e2).real
    alpha = alpha_star + (a1 * e1 + a2 * e2).real
    if code == 1:
        return hi + k * alpha
    return -k * alpha - lo


@njit
def _brent_stick(code, ctx, a, b, xtol, fa, fb, maxiter=200):
    """brent() on _g_stick(code)."""
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    c, fc = a, fa
    d = e = b - a
    for _ in range(maxiter):
        done, a, b, c, fa, fb, fc, d, e = _brent_step(a, b, c, fa, fb, fc, d, e, xtol)
        if done:
            return b
        fb = _g_stick(code, b, ctx)
    return b


@njit
def _extremum(is_complex, l1, l2, s1, s2):
    """tau where d/dtau (s1 e^{l1 tau} + s2 e^{l2 tau}) = 0, or -1 (stick_phase.extremum)."""
    if is_complex:
        return -1.0
    num, den = -(s2.real * l2.real), s1.real * l1.real
    if den == 0.0 or num / den <= 0.0:
        return -1.0
    return math.log(num / den) / (l1.real - l2.real)


@njit
def _first_crossing(code, ctx, span, split, xtol, is_complex, step):
    """First tau in (0, span] where _g_stick(code) changes from > 0 to <= 0, or -1
    (TorsionalStickPhase.first_crossing: monotone brackets, the extremum as a split)."""
    n = max(1, int(math.ceil(span / step))) if is_complex else 1
    use_split = 0.0 < split < span
    a = 0.0
    ga = _g_stick(code, a, ctx)
    i = 1
    while i <= n:
        b = span if i == n else i * (span / n)
        if use_split and a < split < b:
            b = split
            use_split = False
        else:
            if use_split and b == split:
                use_split = False
            i += 1
        gb = _g_stick(code, b, ctx)
        if ga > 0 >= gb:
            r = _brent_stick(code, ctx, a, b, xtol, ga, gb)
            dt = xtol
            while _g_stick(code, r, ctx) > 0 and r < b:
                r = min(b, r + dt)
                dt *= 2.0
            return r
        a, ga = b, gb
    return -1.0


@njit
def stick_phase_event(P, u, s_u, alpha0, omega_u0, span, lo, hi, xtol):
    """First event of the torsional model's lower-stick phase, solved in closed form
    (drill_sim.simulate.stick_phase): (status, tau, which, detail, alpha, omega_u);
    status -1: repeated eigenvalue (no closed form), 0: no event within span, 1: ``which``
    0 the upper disc stops, 1 the holding torque reaches the bound ``detail`` (+1 upper,
    -1 lower); alpha and omega_u at tau (at span if status is 0)."""
    if s_u > 0:
        c, d = P[_eq.C_POS], P[_eq.D_POS]
    else:
        c, d = P[_eq.C_NEG], P[_eq.D_NEG]
    J, k = P[_eq.J_U], P[_eq.K_TH]
    alpha_star = (c - P[_eq.K_M] * u) / k
    disc = cmath.sqrt(complex((d / J) ** 2 - 4.0 * k / J, 0.0))
    l1, l2 = (-d / J + disc) / 2.0, (-d / J - disc) / 2.0
    if abs(l1 - l2) < 1e-9 * max(1.0, abs(l1)):
        return -1, 0.0, -1, 0, 0.0, 0.0
    da = alpha0 - alpha_star
    a1 = (omega_u0 + l2 * da) / (l2 - l1)
    a2 = da - a1
    is_complex = abs(disc.imag) > 0.0
    step = 0.25 * math.pi / abs(l1.imag) if is_complex else 1.0
    ctx = (l1, l2, a1, a2, alpha_star, k, lo, hi, float(s_u))
    best_tau, best_rank, best_which, best_detail = np.inf, 3, -1, 0
    tau = _first_crossing(0, ctx, span, _extremum(is_complex, l1, l2, -l1 * a1, -l2 * a2),
                          xtol, is_complex, step)
    if tau >= 0.0:
        best_tau, best_rank, best_which, best_detail = tau, 2, 0, 0
    split = _extremum(is_complex, l1, l2, a1, a2)
    for code in (1, 2):
        sign = 1 if code == 1 else -1
        rank = (1 + sign) // 2
        tau = _first_crossing(code, ctx, span, split, xtol, is_complex, step)
        if tau >= 0.0 and (tau < best_tau or (tau == best_tau and rank < best_rank)):
            best_tau, best_rank, best_which, best_detail = tau, rank, 1, sign
    status = 1
    if best_which < 0:
        status, best_tau, best_detail = 0, span, 0
    # the state there, as TorsionalStickPhase.state
    e1, e2 = cmath.exp(l1 * best_tau), cmath.exp(l2 * best_tau)
    alpha = alpha_star + (a1 * e1 + a2 * e2).real
    omega_u = -(l1 * a1 * e1 + l2 * a2 * e2).real
    return status, best_tau if status else 0.0, best_which, best_detail, alpha, omega_u


# ------------------------------------------------------------------ variational equations
@njit
def variational_steps(mid, P, lid, L, s_u, s_l, fixed, u, t0s, hs, y0s, Qs, t_end, scale,
                      with_u, jac_step, c, a, b, Phi):
    """Phi <- R_m ... R_1 Phi over the Runge-Kutta steps (rows t0s, hs, y0s, Qs) of one
    phase of mode (s_u, s_l, fixed) under the constant voltage u that ends at t_end
    (drill_sim.periodic.variational, the same computation as its numpy path).

    R_j is the explicit Runge-Kutta step (tableau c, a, b) of Phi' = A(x(t)) Phi over
    tau = min(h_j, t_end - t0_j), with the stage states read from the step's dense output
    at t0_j + c_i tau and A the field's Jacobian by central differences (relative step
    ``jac_step`` times ``scale``; with ``with_u`` also in u, the extended (n+1) system
    of (f, u' = 0)). Phi: k x k, k = n (+1 with_u), updated in place."""
    n = y0s.shape[1]
    k = Phi.shape[0]
    s = c.size
    X = np.empty(n)
    Fp = np.empty(n)
    Fm = np.empty(n)
    A = np.zeros((s, k, k))
    Kst = np.zeros((s, k, k))
    G = np.empty((k, k))
    R = np.empty((k, k))
    out = np.empty((k, k))
    hu = jac_step * max(1.0, abs(u))
    for j in range(t0s.size):
        tau = min(hs[j], t_end - t0s[j])
        if tau <= 0.0:
            continue
        for i in range(s):
            evaluate(Qs[j], y0s[j], c[i] * tau / hs[j], X)
            for col in range(n):
                x0 = X[col]
                hc = jac_step * scale[col]
                X[col] = x0 + hc
                rhs(mid, P, lid, L, X, u, s_u, s_l, fixed, Fp)
                X[col] = x0 - hc
                rhs(mid, P, lid, L, X, u, s_u, s_l, fixed, Fm)
                X[col] = x0
                for row in range(n):
                    A[i, row, col] = (Fp[row] - Fm[row]) / (2.0 * hc)
            if with_u:
                rhs(mid, P, lid, L, X, u + hu, s_u, s_l, fixed, Fp)
                rhs(mid, P, lid, L, X, u - hu, s_u, s_l, fixed, Fm)
                for row in range(n):
                    A[i, row, n] = (Fp[row] - Fm[row]) / (2.0 * hu)
        # K_i = A_i (I + tau sum_j a_ij K_j),  R = I + tau sum_i b_i K_i
        for i in range(s):
            for p in range(k):
                for q in range(k):
                    acc = 1.0 if p == q else 0.0
                    for jj in range(i):
                        aij = a[i, jj]
                        if aij != 0.0:
                            acc += tau * aij * Kst[jj, p, q]
                    G[p, q] = acc
            _matmul(A[i], G, Kst[i])
        for p in range(k):
            for q in range(k):
                acc = 1.0 if p == q else 0.0
                for i in range(s):
                    bi = b[i]
                    if bi != 0.0:
                        acc += tau * bi * Kst[i, p, q]
                R[p, q] = acc
        _matmul(R, Phi, out)
        Phi[:, :] = out


@njit
def _matmul(A, B, out):
    """out = A @ B of small square matrices, in loops (no BLAS call per step)."""
    k = A.shape[0]
    for p in range(k):
        for q in range(k):
            acc = 0.0
            for r in range(k):
                acc += A[p, r] * B[r, q]
            out[p, q] = acc


# ------------------------------------------------------------------ dense output
@njit
def dense_states(t0s, hs, y0s, Qs, rows, t, Y):
    """Y[i] = the dense output of step rows[i] at time t[i] (Simulator.sample: the rows'
    polynomials y0 + Q @ [x, ..., x^d], x = (t - t0) / h, by Horner)."""
    for i in range(t.size):
        j = rows[i]
        x = (t[i] - t0s[j]) / hs[j]
        for m in range(y0s.shape[1]):
            Y[i, m] = component(Qs[j], y0s[j], m, x)
