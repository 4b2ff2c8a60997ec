"""Equilibrium branches over a parameter, their stability, Hopf points and folds.

**Voltage as parameter.** At a rotating equilibrium the first equation of (4.5)/(5.3)
gives u explicitly, u(omega) = (T_fu(omega) + T_fl(omega) + whirl torque(omega)) / k_m,
so a branch is the curve (u(omega), omega) sampled in omega; folds are the zeros of
du/domega, and several equilibria at one voltage (figure 5.16) fall out by themselves.

**Any other parameter** p (a name of :class:`RigParameters`, as for ``--set``) at a fixed
voltage: the scalar residual g(omega, p) = k_m u - T_fu - T_fl - whirl torque (5.3) is
traced in the (omega, p) plane by pseudo-arclength continuation, with the engine of the
periodic branches (:func:`drill_sim.continuation.continue_branch`).

Along either curve the eigenvalues of the linearisation (2.9) (:mod:`.stability`)
give the stability; a change of the number of unstable eigenvalues is bisected down to the
event, a Hopf point is then located to ~1e-9 in the curve parameter (Brent on the real part
of the critical pair) and classified by its first Lyapunov coefficient (:mod:`.hopf`).
The stuck rig (4.14), (4.27), (5.5) is its own branch for u_En <= u <= u_Ep.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drill_sim.continuation.engine import ContinuationSettings, ConvergenceError, continue_branch
from drill_sim.equilibria.hopf import HopfData, lyapunov_coefficient
from drill_sim.equilibria.points import equilibria, whirl_denominator, whirl_torque
from drill_sim.equilibria.stability import (
    critical_pair_real_part,
    jacobian,
    pad_theta,
    reduced_indices,
    spectrum,
    vector_field,
)
from drill_sim.model.friction import lower_friction, upper_friction
from drill_sim.model.models import make_model
from drill_sim.model.parameters import (
    PARAMETER_NAMES,
    PARAMETERS,
    ParameterError,
    RigParameters,
)
from drill_sim.simulate.roots import brent_root

#: parameters that are not numbers (law names, lists, flags, seeds) or not in the
#: equilibrium equations, and cannot be continued
NOT_CONTINUABLE = {n for n, info in PARAMETERS.items() if info.kind != "float"} | {
    "voltage_limit", "encoder_counts_upper", "encoder_counts_lower", "lvdt_noise_std",
    "brake_force_noise_std", "r_brake", "T_sla", "b_la"}


def continuable_parameters() -> tuple[str, ...]:
    """Names accepted as continuation parameter: ``u`` and the numeric model parameters."""
    return ("u",) + tuple(n for n in PARAMETER_NAMES if n not in NOT_CONTINUABLE)


class BranchError(ValueError):
    """An equilibrium analysis cannot be done as asked (message says what and where)."""


# ----------------------------------------------------------------- closed forms (vectorised)
def voltage_of_speed(params: RigParameters, omega) -> np.ndarray:
    """u(omega): first equation of (4.5)/(4.9)/(5.3) solved for u_c, V."""
    up, lo = upper_friction(params), lower_friction(params)
    w = np.asarray(omega, float)
    return (up.slip_torque(w) + lo.slip_torque(w) + whirl_torque(params, w)) / params.k_m


def dvoltage_dspeed(params: RigParameters, omega) -> np.ndarray:
    """du/domega along the equilibrium curve (zero at a fold), V s/rad."""
    up, lo = upper_friction(params), lower_friction(params)
    w = np.asarray(omega, float)
    s = np.where(w >= 0, 1, -1)
    d_up = np.where(s > 0, up.slope_of(1), up.slope_of(-1))
    d_whirl = 0.0 * w
    if params.model == "full" and not params.lateral_fixed:
        M, k, b = params.m_r_eff + params.m_t, params.k_lat, params.b_lat
        eps = params.m_r_eff * params.e_eff
        D = whirl_denominator(params, w)
        dD = 4 * M * M * w ** 3 + 2 * b * b * w - 4 * k * M * w
        d_whirl = b * eps ** 2 * (5 * w ** 4 * D - w ** 5 * dD) / D ** 2
    return (d_up + lo.slope(w) + d_whirl) / params.k_m


def equilibrium_states(params: RigParameters, omega) -> np.ndarray:
    """States (N, n) of the rotating equilibria with speeds ``omega``: alpha_eq (4.5)/(5.2),
    x_eq, y_eq (5.2), theta_u = 0."""
    w = np.atleast_1d(np.asarray(omega, float))
    lo = lower_friction(params)
    W = whirl_torque(params, w)
    alpha = -(lo.slip_torque(w) + W) / params.k_theta
    if params.model != "full":
        return np.stack([0 * w, alpha, w, w], axis=1)
    x = y = 0 * w
    if not params.lateral_fixed:
        M, k, b = params.m_r_eff + params.m_t, params.k_lat, params.b_lat
        eps = params.m_r_eff * params.e_eff
        D = whirl_denominator(params, w)
        w2 = w * w
        c, s = np.cos(alpha), np.sin(alpha)
        x = (eps * w2 * (k - M * w2) * c + b * eps * w * w2 * s) / D
        y = (eps * w2 * (k - M * w2) * s - b * eps * w * w2 * c) / D
    return np.stack([0 * w, alpha, x, y, w, w, 0 * w, 0 * w], axis=1)


def _residual(params: RigParameters, u: float, omega: float) -> float:
    return float(params.k_m * u - voltage_of_speed(params, omega) * params.k_m)


# ------------------------------------------------------------------------- curve samples
@dataclass
class EquilibriumCurve:
    """One connected curve of rotating equilibria (one sign of omega), sampled."""

    parameter: str
    sign: int
    p: np.ndarray            #: parameter values (N,)
    omega: np.ndarray        #: omega_eq (N,), rad/s
    states: np.ndarray       #: (N, n) model states
    eigenvalues: np.ndarray  #: (N, m) of the reduced Jacobian
    u: np.ndarray            #: voltage at each point (N,), V
    r: np.ndarray            #: whirl radius (N,), m
    s: np.ndarray | None = None  #: curve coordinate (omega for u; index for arclength)

    @property
    def stable(self) -> np.ndarray:
        return np.all(self.eigenvalues.real < 0, axis=1)


@dataclass
class CurveEvent:
    """A bifurcation of equilibria found on a curve at curve coordinate ``s``."""

    type: str                #: "hopf" | "fold" | another registered type
    s: float
    p: float
    omega_eq: float
    state: np.ndarray
    eigenvalues: np.ndarray
    hopf: HopfData | None = None
    data: dict = field(default_factory=dict)


class _Curve:
    """A curve parameterised by s with ``point(s) -> (p, omega, params)``; samples.
    ``points``: the same for an array of s at once (p and omega arrays), where the curve
    has a closed form."""

    def __init__(self, parameter: str, sign: int,
                 point: Callable[[float], tuple[float, float, RigParameters]],
                 s: np.ndarray, u_fixed: float | None, points: Callable | None = None):
        self.parameter, self.sign, self.point, self.s, self.u_fixed = (
            parameter, sign, point, np.asarray(s, float), u_fixed)
        self.points = points

    def evaluate(self, s_values) -> EquilibriumCurve:
        s_arr = np.atleast_1d(np.asarray(s_values, float))
        if self.points is not None:
            p, w, params = self.points(s_arr)
            rows = None
        else:
            rows = [self.point(float(s)) for s in s_arr]
            p = np.array([r[0] for r in rows])
            w = np.array([r[1] for r in rows])
            params = rows[0][2]
        states, eig, uu, rr = [], [], [], []
        same = self.parameter == "u"
        if same:
            model = make_model(params)
            X = equilibrium_states(params, w)
            spec = spectrum(model, X, p, self.sign)
            X, eig, uu = X, spec.eigenvalues, p
        else:
            for (_pv, wv, prm) in rows:
                model = make_model(prm)
                Xi = equilibrium_states(prm, [wv])
                eig.append(spectrum(model, Xi, self.u_fixed, self.sign).eigenvalues[0])
                states.append(Xi[0])
            X, eig, uu = np.array(states), np.array(eig), np.full(p.shape, self.u_fixed)
        if X.shape[1] == 8:
            rr = np.hypot(X[:, 2], X[:, 3])
        else:
            rr = np.zeros(len(p))
        return EquilibriumCurve(self.parameter, self.sign, p, w, X, np.asarray(eig), uu, rr,
                                s_arr)


def _signature(eigenvalues: np.ndarray) -> np.ndarray:
    """(N, 2): number of unstable real and unstable non-real eigenvalues."""
    ev = np.atleast_2d(eigenvalues)
    tol = 1e-9 * np.maximum(1.0, np.max(np.abs(ev), axis=1, keepdims=True))
    real = np.abs(ev.imag) <= tol
    return np.stack([np.sum((ev.real > 0) & real, axis=1),
                     np.sum((ev.real > 0) & ~real, axis=1)], axis=1)


def _hopf_test(curve: _Curve, s: float) -> float:
    c = curve.evaluate([s])
    return float(critical_pair_real_part(c.eigenvalues)[0])


def _classify_hopf(curve: _Curve, s: float) -> CurveEvent:
    c = curve.evaluate([s])
    p, w = float(c.p[0]), float(c.omega[0])
    _, _, prm = curve.point(s)
    model = make_model(prm)
    u = float(c.u[0])
    X0 = c.states[0]
    idx = reduced_indices(model)

    # SI coordinates: scaling the lateral states up would amplify rounding in the third
    # differences (checked: l1 then drifts with the step, unscaled it converges)
    def f(Z):
        full = np.tile(X0, (len(Z), 1))
        full[:, idx] = X0[idx] + Z
        return vector_field(model, full, u, curve.sign)[:, idx]

    A = jacobian(model, X0[None, :], u, curve.sign)[0]
    data = lyapunov_coefficient(f, np.zeros(len(idx)), A)
    hopf = HopfData(data.omega, pad_theta(model, data.q), pad_theta(model, data.p), data.l1,
                    data.subtype)
    return CurveEvent("hopf", s, p, w, X0, c.eigenvalues[0], hopf,
                      {"omega": data.omega, "period": data.period, "l1": data.l1})


def find_events(curve: _Curve, samples: EquilibriumCurve,
                fold_test: Callable[[float], float] | None = None,
                s_tol: float = 1e-11, tests=()) -> list[CurveEvent]:
    """Hopf points and folds between consecutive samples of ``curve``.

    Intervals whose ends have different numbers of unstable real/non-real eigenvalues are
    bisected until each holds one change; a change of the non-real count by 2 is a Hopf
    point (refined by Brent on the critical pair's real part and verified: |Re| tiny,
    Im > 0), a change of the real count by 1 a fold (refined on ``fold_test``, the curve's
    turning-point function, when given). A real pair turning into a complex pair in the
    right half-plane changes the counts by (-2, +2): no bifurcation.

    ``tests``: further bifurcation types with a test on equilibrium curves (objects with
    ``name``, ``curve_test`` and ``record`` as :class:`drill_sim.continuation.bifurcation_types.
    BifurcationType`; the diagram passes the registered ones), located by Brent.
    """
    sig = _signature(samples.eigenvalues)
    s = curve.s
    events: list[CurveEvent] = []
    stack = [(s[i], s[i + 1], sig[i], sig[i + 1]) for i in range(len(s) - 1)
             if np.any(sig[i] != sig[i + 1])]
    if fold_test is not None:
        F = np.array([fold_test(x) for x in s])
        for i in np.flatnonzero(np.sign(F[:-1]) * np.sign(F[1:]) < 0):
            sf = brent_root(fold_test, s[i], s[i + 1], xtol=s_tol)
            c = curve.evaluate([sf])
            events.append(CurveEvent("fold", sf, float(c.p[0]), float(c.omega[0]),
                                     c.states[0], c.eigenvalues[0]))
    for kind in tests:
        events += _registered_zeros(curve, samples, kind, s_tol)
    guard = 0
    while stack and guard < 10000:
        guard += 1
        a, b, sa, sb = stack.pop()
        d_real, d_cplx = int(sb[0] - sa[0]), int(sb[1] - sa[1])
        single_hopf = d_real == 0 and abs(d_cplx) == 2
        single_fold = abs(d_real) == 1 and d_cplx == 0
        collision = d_real == -d_cplx and abs(d_real) == 2
        if collision and b - a < 1e-6 * max(1.0, abs(a)):
            continue
        if single_hopf:
            ga, gb = _hopf_test(curve, a), _hopf_test(curve, b)
            if np.isfinite(ga) and np.isfinite(gb) and ga * gb < 0:
                sh = brent_root(lambda x: _hopf_test(curve, x), a, b, xtol=s_tol)
                ev = curve.evaluate([sh]).eigenvalues[0]
                crit = ev[np.argmin(np.abs(ev.real) + (np.abs(ev.imag) < 1e-9) * 1e9)]
                if abs(crit.real) < 1e-6 * max(1.0, abs(crit.imag)) and crit.imag != 0:
                    events.append(_classify_hopf(curve, sh))
                    continue
        if single_fold and fold_test is not None:
            continue  # located above from the turning-point function
        if b - a <= s_tol * max(1.0, abs(a)):
            if single_fold:
                c = curve.evaluate([0.5 * (a + b)])
                events.append(CurveEvent("fold", 0.5 * (a + b), float(c.p[0]),
                                         float(c.omega[0]), c.states[0], c.eigenvalues[0]))
            continue
        m = 0.5 * (a + b)
        sm = _signature(curve.evaluate([m]).eigenvalues)[0]
        if np.any(sm != sa):
            stack.append((a, m, sa, sm))
        if np.any(sm != sb):
            stack.append((m, b, sm, sb))
    events.sort(key=lambda e: e.s)
    return events


def _registered_zeros(curve: _Curve, samples: EquilibriumCurve, kind,
                      s_tol: float) -> list[CurveEvent]:
    """Zeros of a registered type's curve test between consecutive samples, located by
    Brent on the curve coordinate and recorded as the type says (``kind.record``; a
    message or None drops the zero)."""
    def g(x):
        return float(np.asarray(kind.curve_test(curve.evaluate([x])), float)[0])

    values = np.asarray(kind.curve_test(samples), float)
    out = []
    for i in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        s = brent_root(g, curve.s[i], curve.s[i + 1], xtol=s_tol)
        c = curve.evaluate([s])
        where = f"{curve.parameter} = {float(c.p[0]):.6g}"
        fields = {} if kind.record is None else kind.record(c, where)
        if isinstance(fields, dict):
            out.append(CurveEvent(kind.name, s, float(c.p[0]), float(c.omega[0]),
                                  c.states[0], c.eigenvalues[0], data=dict(fields)))
    return out


# ----------------------------------------------------------------- voltage: u(omega) curves
def _speed_grid(params: RigParameters, sign: int, u_lo: float, u_hi: float,
                n: int) -> np.ndarray:
    """|omega| samples covering voltages up to max(|u_lo|, |u_hi|) on the ``sign`` side."""
    up = upper_friction(params)
    u_far = u_hi if sign > 0 else u_lo
    w_max = max(abs(params.k_m * u_far) - abs(up.offset(sign)), 0.0) / up.slope_of(sign)
    w_max = w_max * 1.02 + 1e-3
    base = np.unique(np.concatenate([np.geomspace(1e-9, min(1e-2, w_max), 60),
                                     np.linspace(min(1e-2, w_max), w_max, n)]))
    # refine where u changes fast so no voltage step exceeds (u_hi - u_lo) / n
    uu = voltage_of_speed(params, sign * base)
    du = np.abs(np.diff(uu))
    limit = max(u_hi - u_lo, 1e-6) / n
    extra = [np.linspace(base[i], base[i + 1], int(math.ceil(du[i] / limit)) + 1)[1:-1]
             for i in np.flatnonzero(du > limit)]
    if extra:
        base = np.unique(np.concatenate([base] + extra))
    return sign * base


def _u_curve(params: RigParameters, sign: int, omega: np.ndarray) -> _Curve:
    # No continuation engine here: at an equilibrium u is explicit in omega (first
    # equation of (4.5)/(5.3)), so every sample (u(omega), omega) lies exactly on the
    # branch with nothing to correct, folds are the zeros of du/domega, and several
    # equilibria at one voltage (figure 5.16) come out without any branch switching.
    def point(s):
        return float(voltage_of_speed(params, s)), float(s), params

    def points(s):
        return voltage_of_speed(params, s), np.array(s, float), params
    return _Curve("u", sign, point, omega, None, points)


@dataclass
class EquilibriumAnalysis:
    """Sampled curves and located events of one equilibrium analysis."""

    parameter: str
    curves: list[EquilibriumCurve]
    events: list[list[CurveEvent]]      #: per curve
    stuck: tuple[float, float] | None   #: parameter interval of the stuck rig (u only)
    messages: list[str] = field(default_factory=list)


def _clip_to_range(curve: _Curve, samples: EquilibriumCurve, a: float, b: float,
                   events: list[CurveEvent]) -> tuple[list[np.ndarray], list[CurveEvent]]:
    """Pieces of the sampled curve inside a <= p <= b, with exact end points added."""
    s, p = curve.s, samples.p
    inside = (p >= a) & (p <= b)
    pieces, cur = [], []
    for i in range(len(s)):
        if i > 0 and inside[i] != inside[i - 1]:
            edge = a if (p[i] < a or p[i - 1] < a) else b
            se = brent_root(lambda x, e=edge: curve.point(x)[0] - e, s[i - 1], s[i], xtol=1e-14)
            cur.append(se)
            if not inside[i]:
                pieces.append(np.array(cur))
                cur = []
        if inside[i]:
            cur.append(s[i])
    if cur:
        pieces.append(np.array(cur))
    pieces = [np.unique(np.concatenate([pc, [e.s for e in events
                                             if min(pc) <= e.s <= max(pc)]]))
              for pc in pieces if len(pc) >= 2]
    if curve.sign < 0:      # keep the sample order: from the stick range outwards
        pieces = [pc[::-1] for pc in pieces]
    kept = [e for e in events if a <= e.p <= b]
    return pieces, kept


def voltage_branches(params: RigParameters, u_range: tuple[float, float],
                     n: int = 1500, tests=()) -> EquilibriumAnalysis:
    """All equilibrium branches for u in ``u_range`` (V), with their Hopf points and folds
    (and the zeros of the curve tests of the bifurcation types ``tests``, see
    :func:`find_events`)."""
    a, b = sorted(map(float, u_range))
    curves, events, msgs = [], [], []
    for sign in (1, -1):
        if sign > 0 and b <= params.u_Ep:
            continue
        if sign < 0 and a >= params.u_En:
            continue
        omega = _speed_grid(params, sign, a, b, n)
        curve = _u_curve(params, sign, omega)
        samples = curve.evaluate(omega)
        evs = find_events(curve, samples,
                          fold_test=lambda x: float(dvoltage_dspeed(params, x)), tests=tests)
        pieces, kept = _clip_to_range(curve, samples, a, b, evs)
        for pc in pieces:
            curves.append(_u_curve(params, sign, pc).evaluate(pc))
            events.append([e for e in kept if min(pc) <= e.s <= max(pc)])
    lo, hi = max(a, params.u_En), min(b, params.u_Ep)
    stuck = (lo, hi) if lo <= hi else None
    if not curves and stuck is None:
        raise BranchError(f"no equilibrium in u = [{a:g}, {b:g}] V")  # pragma: no cover
    return EquilibriumAnalysis("u", curves, events, stuck, msgs)


# ------------------------------------------------------- any parameter: arclength tracing
def _with(params: RigParameters, name: str, value: float) -> RigParameters:
    try:
        return params.replace(**{name: float(value)})
    except ParameterError as exc:
        raise BranchError(f"parameter {name} = {value:g}: {exc}") from None


def _raw(params: RigParameters, name: str, value: float) -> RigParameters:
    """Copy with one value changed, unvalidated (inside a range whose ends were checked)."""
    return dataclasses.replace(params, **{name: float(value)})


def check_parameter(params: RigParameters, name: str) -> None:
    """Refuse a continuation parameter that does not exist or is not numeric."""
    if name not in continuable_parameters():
        raise BranchError(f"unknown continuation parameter {name!r} (valid: "
                          f"{', '.join(continuable_parameters())})")


class _FixedVoltageProblem:
    """The equilibria at fixed voltage ``u`` as a continuation problem
    (:mod:`drill_sim.continuation`): unknowns X = (omega, p), residual
    F = g(omega, p) / k_m (V) with g the first equation of (4.5)/(5.3), Jacobian by
    central differences; the branch ends after the point where omega changes sign
    (the rig stops turning that way: the stuck rig takes over)."""

    def __init__(self, params: RigParameters, name: str, u: float, span: float,
                 sign: int):
        self.params, self.name, self.u, self.span, self.sign = params, name, u, span, sign

    def g(self, w: float, pv: float) -> float:
        # inner evaluations: the range's ends were validated by the caller
        return _residual(_raw(self.params, self.name, pv), self.u, w) / self.params.k_m

    def grad(self, w: float, pv: float) -> np.ndarray:
        hw = 1e-7 * max(1.0, abs(w))
        hp = 1e-7 * max(self.span, abs(pv), 1e-9)
        return np.array([(self.g(w + hw, pv) - self.g(w - hw, pv)) / (2 * hw),
                         (self.g(w, pv + hp) - self.g(w, pv - hp)) / (2 * hp)])

    def evaluate(self, X):
        return np.array([self.g(X[0], X[1])]), None

    def jacobian(self, X, F, info):
        return self.grad(X[0], X[1])[None, :]

    def stop_reason(self, points) -> str | None:
        if points[-1].X[0] * self.sign <= 0:
            return "omega_eq changes sign: the rig no longer turns this way"
        return None


def _trace_settings(step: float, max_points: int) -> ContinuationSettings:
    """Fixed steps of ``step`` (scaled arclength, the range = 1), halved up to seven
    times where the corrector fails; tight Newton tolerances (the closed-form residual
    has no noise), no tangent-angle limit, no located zeros (the events are located on
    the traced curve by :func:`find_events`)."""
    return ContinuationSettings(ds=step, ds_max=step, ds_min=step / 128,
                                max_points=max_points + 1, tol=1e-11, ftol=1e-12,
                                max_iter=12, max_angle=math.pi, locate_tol=1e-12,
                                locate=False)


def _trace(problem: _FixedVoltageProblem, w0: float, p0: float, p_range, scale,
           settings: ContinuationSettings) -> tuple[np.ndarray, str]:
    """Points (omega, p) (N, 2) of the branch through the equilibrium (w0, p0) at an end
    of ``p_range``, continued into the range; and the engine's stop reason."""
    direction = 1.0 if p0 <= p_range[0] else -1.0
    try:
        res = continue_branch(problem, np.array([w0, p0]), scale=scale,
                              direction=direction, p_range=p_range, settings=settings)
    except ConvergenceError as exc:     # the start itself (not refined: none to trace)
        return np.array([[w0, p0]]), f"no convergence: {exc}"
    return np.array([pt.X for pt in res.points]), res.stop


def _starts(params: RigParameters, name: str, a: float, b: float, u: float) -> list:
    """(omega, p) of every rotating equilibrium at the ends of the range."""
    return [(eq.omega, pv) for pv in (a, b) for eq in equilibria(_with(params, name, pv), u)]


def _stuck_interval(params: RigParameters, name: str, a: float, b: float,
                    u: float) -> tuple[float, float] | None:
    """The p-interval (on a 201-point grid) where u_En <= u <= u_Ep: the rig rests."""
    grid = np.linspace(a, b, 201)
    rest = np.array([q.u_En <= u <= q.u_Ep for q in (_raw(params, name, v) for v in grid)])
    return (float(grid[rest][0]), float(grid[rest][-1])) if rest.any() else None


def _curve_events(params, name, u, problem, pts, tests) -> tuple[EquilibriumCurve,
                                                                 list[CurveEvent]]:
    """The sampled curve through the traced points and its Hopf points and folds (the
    samples refined at the events)."""
    curve = _arclength_curve(params, name, u, problem.sign, pts, problem.g, problem.grad)
    samples = curve.evaluate(curve.s)

    def fold_test(x):
        pv, wv, _ = curve.point(x)
        return float(problem.grad(wv, pv)[0])
    evs = find_events(curve, samples, fold_test=fold_test, s_tol=1e-10, tests=tests)
    if evs:
        samples = curve.evaluate(np.unique(np.concatenate([curve.s, [e.s for e in evs]])))
    return samples, evs


def parameter_branches(params: RigParameters, name: str, p_range: tuple[float, float],
                       u: float, *, ds: float | None = None, max_points: int = 400,
                       tests=()) -> EquilibriumAnalysis:
    """Equilibrium branches over parameter ``name`` in ``p_range`` at fixed voltage ``u``:
    pseudo-arclength continuation (:func:`drill_sim.continuation.continue_branch`) of
    g(omega, p) = 0 (module doc) from every equilibrium at the range's ends, with
    stability, Hopf points and folds in p. ``ds``: the step in arclength scaled so that
    the range is 1 (default 0.01), ``max_points``: steps per branch; ``tests``: as for
    :func:`find_events`."""
    check_parameter(params, name)
    a, b = sorted(map(float, p_range))
    _with(params, name, a)
    _with(params, name, b)
    span = b - a
    w_scale = max(1.0, abs(u) * params.k_m / upper_friction(params).slope_of(1))
    scale = np.array([w_scale, max(span, 1e-12)])
    settings = _trace_settings(ds if ds is not None else 0.01, max_points)
    curves, events, msgs = [], [], []
    seen: list[np.ndarray] = []
    for w0, p0 in _starts(params, name, a, b, u):
        if any(np.min(np.sum(np.abs(tr - [w0, p0]) / scale, axis=1)) < 1e-6
               for tr in seen):   # reached already
            continue
        problem = _FixedVoltageProblem(params, name, u, span, 1 if w0 > 0 else -1)
        pts, stop = _trace(problem, w0, p0, (a, b), scale, settings)
        if stop.startswith("no convergence"):
            msgs.append(f"equilibrium continuation in {name} stopped at {name} = "
                        f"{pts[-1, 1]:.6g}: corrector did not converge")
        seen.append(pts)
        pts = pts[(pts[:, 1] >= a - 1e-12) & (pts[:, 1] <= b + 1e-12)]
        if len(pts) < 2:
            continue
        samples, evs = _curve_events(params, name, u, problem, pts, tests)
        curves.append(samples)
        events.append(evs)
    stuck = _stuck_interval(params, name, a, b, u)
    if not curves and stuck is None:
        raise BranchError(f"no equilibrium at u = {u:g} V for {name} in [{a:g}, {b:g}]")
    if not curves:
        msgs.append(f"no rotating equilibrium at u = {u:g} V for {name} in [{a:g}, {b:g}]: "
                    "the rig rests (4.14)")
    return EquilibriumAnalysis(name, curves, events, stuck, msgs)


def _arclength_curve(params, name, u, sign, pts, g, grad) -> _Curve:
    """Curve through traced points: s = index; between points, the chord point corrected
    onto g = 0 along the chord's normal."""
    def point(s):
        i = int(min(max(math.floor(s), 0), len(pts) - 2))
        t = s - i
        z0, z1 = pts[i], pts[i + 1]
        z = z0 + t * (z1 - z0)
        if 0 < t < 1:
            d = z1 - z0
            nrm = np.array([-d[1], d[0]])
            for _ in range(20):
                gr = grad(*z)
                step = -g(*z) / float(np.dot(gr, nrm))
                z = z + step * nrm
                if abs(step) * np.linalg.norm(nrm) < 1e-13 * max(1.0, np.linalg.norm(z)):
                    break
        return float(z[1]), float(z[0]), _raw(params, name, z[1])
    return _Curve(name, sign, point, np.arange(len(pts), dtype=float), u)

