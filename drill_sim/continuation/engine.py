"""Pseudo-arclength continuation of F(X) = 0, X = (x, p), F: R^(N+1) -> R^N.

Generic: the equilibria and the periodic orbits (shooting) of the rig both use it. A
*problem* is an object with

* ``evaluate(X) -> (F, info)``: the residual (length N) and anything the problem wants
  to keep about that evaluation (e.g. the simulated run); may raise
  :class:`EvaluationError` when F is not defined at X (a run that leaves the section);
* ``jacobian(X, F, info) -> J``: the N x (N+1) Jacobian at X (the last column is dF/dp);
* optionally ``point_data(X, J, info) -> dict`` (e.g. Floquet multipliers of the point),
  ``tests(X, J, info, data) -> dict[str, float]`` (test functions whose zeros are
  bifurcations; located along the branch by the secant method on the arclength) and
  ``admissible(X, info, data) -> str | None`` (a reason why a converged point does not
  belong to the branch, e.g. its event sequence changed: the step is then shortened and
  the boundary located by bisection, see :class:`ContinuationResult.boundary`), and
  ``is_boundary(point, reason) -> bool``: whether that located point really ends the
  branch (False: the corrector jumped onto a neighbouring branch; go on with short steps);
  ``max_step(point) -> float``: a cap on the next step (e.g. a fraction of the orbit's
  size, so that a branch shrinking onto a Hopf point is not stepped over);
  ``stop_reason(points) -> str | None``: a reason to end the branch after the point just
  accepted (e.g. a periodic orbit approaching a homoclinic orbit); the stop is then
  "end: <reason>";
  ``retrace(points, new) -> (reason, keep) | None``: asked before a converged point
  ``new`` joins ``points`` (empty for the first point): a reason to end the branch there
  because ``new`` repeats solutions already found (e.g. a periodic branch running onto a
  known one); ``new`` is kept as the last point if ``keep``, the stop is "end: <reason>",
  and no test function is evaluated between the last point and ``new``.

Method (Keller's pseudo-arclength; Allgower & Georg, *Numerical Continuation Methods*,
ch. 2; Dankowicz & Schilder, *Recipes for Continuation*, ch. 10): at a converged point
X_k with unit tangent t_k (null vector of J, oriented as the previous one), predict
X_k + ds t_k and correct with Newton on [F(X); t_k . (X - X_k) - ds] = 0; a chord Newton
(the Jacobian of the last point) first, one Jacobian refresh if it stalls, then halve ds.
The step grows when the corrector needs few iterations. All of this in scaled unknowns
X / scale, so that states in rad/s, lateral positions in m and the voltage in V weigh
alike in the arclength.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


class EvaluationError(RuntimeError):
    """F is not defined at this X (e.g. the run never reaches the Poincare section)."""


class ConvergenceError(RuntimeError):
    """Newton's method did not converge; ``iteration``, ``residual`` and ``X`` say where."""

    def __init__(self, message: str, iteration: int = 0, residual: float = math.nan,
                 X: np.ndarray | None = None):
        super().__init__(message)
        self.iteration = iteration
        self.residual = residual
        self.X = X


@dataclass
class ContinuationSettings:
    """Step control and tolerances (in scaled unknowns, see :func:`continue_branch`)."""

    ds: float = 0.02            #: first step
    ds_min: float = 1e-6        #: give up (or locate a boundary) below this step
    ds_max: float = 0.2         #: largest step
    max_points: int = 200       #: points per branch
    tol: float = 1e-8           #: Newton: scaled update norm
    ftol: float = 1e-7          #: Newton: residual norm (in the residual's own units)
    max_iter: int = 7           #: Newton iterations per attempt
    grow: float = 1.5           #: step growth after an easy correction
    easy: int = 4               #: corrector iterations that count as easy
    locate_tol: float = 1e-6    #: arclength accuracy of located test-function zeros
    max_angle: float = 0.5      #: rad: largest turn of the tangent accepted in one step
    refresh: float = 0.3        #: recompute J once when the residual falls slower than this
    #: names of test functions whose first located zero ends the branch (stop "zero: NAME")
    stop_at: tuple = ()
    #: locate the zeros of the test functions and the folds; False: trace the branch only
    #: (the equilibrium curves: their events are located on the traced curve afterwards)
    locate: bool = True


@dataclass
class ContinuationPoint:
    X: np.ndarray               #: unknowns (unscaled), p last
    tangent: np.ndarray         #: unit tangent in scaled unknowns, oriented along the run
    J: np.ndarray               #: Jacobian (unscaled) at X
    info: object = None         #: the problem's evaluation record at X
    data: dict = field(default_factory=dict)
    tests: dict = field(default_factory=dict)

    @property
    def p(self) -> float:
        return float(self.X[-1])


@dataclass
class LocatedZero:
    """A zero of test function ``name`` between points ``index - 1`` and ``index``."""

    name: str
    index: int
    point: ContinuationPoint


@dataclass
class ContinuationResult:
    points: list[ContinuationPoint]
    zeros: list[LocatedZero]
    stop: str                   #: why it stopped: "range", "max_points", "boundary: ...", ...
    #: with stop "boundary: ...": the last admissible point found by bisection of the step
    #: towards the first inadmissible one, and that inadmissible point's reason and X
    boundary: ContinuationPoint | None = None
    boundary_reason: str = ""
    beyond: np.ndarray | None = None


def null_vector(A: np.ndarray, guess: np.ndarray | None = None) -> np.ndarray:
    """Unit vector spanning the null space of the N x (N+1) matrix A, oriented along
    ``guess`` (if given)."""
    N = A.shape[0]
    if guess is not None:
        M = np.vstack([A, guess])
        rhs = np.zeros(N + 1)
        rhs[-1] = 1.0
        try:
            t = np.linalg.solve(M, rhs)
            if np.all(np.isfinite(t)):
                return t / np.linalg.norm(t)
        except np.linalg.LinAlgError:
            pass
    t = np.linalg.svd(A)[2][-1]
    if guess is not None and t @ guess < 0:
        t = -t
    return t


def newton(problem, X0: np.ndarray, row: np.ndarray, target: float, scale: np.ndarray,
           settings: ContinuationSettings, J: np.ndarray | None = None,
           start_converged: bool = False):
    """Solve F(X) = 0, row . (X / scale) = target by (chord) Newton from X0.

    ``J``: a Jacobian to start with (chord iterations with Broyden updates); recomputed
    once if the residual falls slower than ``settings.refresh`` per iteration.
    ``start_converged``: accept X0 as it is if it already satisfies the tolerances.
    Returns (X, F, info, iterations). Raises ConvergenceError."""
    X = np.array(X0, float)
    refreshed = J is None
    F, info = problem.evaluate(X)
    if (np.linalg.norm(F) < settings.ftol and abs(row @ (X / scale) - target) < settings.tol
            and start_converged):
        return X, F, info, 0            # already a solution (e.g. from another formulation)
    if J is None:
        J = problem.jacobian(X, F, info)
    elif hasattr(problem, "update_jacobian"):
        J = problem.update_jacobian(J)     # rows that are exact (e.g. a moved phase condition)
    last = math.inf
    for it in range(1, settings.max_iter + 1):
        A = np.vstack([J * scale, row])
        r = np.concatenate([F, [row @ (X / scale) - target]])
        try:
            dx = -np.linalg.solve(A, r)
        except np.linalg.LinAlgError as exc:
            raise ConvergenceError(f"singular Newton matrix at iteration {it}", it,
                                   float(np.linalg.norm(F)), X) from exc
        X = X + dx * scale
        F_old = F
        F, info = problem.evaluate(X)
        res = float(np.linalg.norm(F))
        if not math.isfinite(res):
            raise ConvergenceError(f"residual not finite at iteration {it}", it, res, X)
        step = float(np.linalg.norm(dx))
        if res < settings.ftol and (step < settings.tol or
                                    (res < 1e-2 * settings.ftol and step < 1e2 * settings.tol)):
            return X, F, info, it       # (the second: at the noise level of the runs)
        # Broyden's update of the chord Jacobian along the step (scaled unknowns)
        Js = J * scale
        Js = Js + np.outer(F - F_old - Js @ dx, dx) / float(dx @ dx)
        J = Js / scale
        if hasattr(problem, "update_jacobian"):
            J = problem.update_jacobian(J)
        if res > settings.refresh * last and it > 1:
            if refreshed:
                if it >= 3 and res > last:
                    raise ConvergenceError(f"residual grows ({last:.3g} -> {res:.3g}) at "
                                           f"iteration {it}", it, res, X)
            else:
                J = problem.jacobian(X, F, info)
                refreshed = True
        last = res
    raise ConvergenceError(f"no convergence in {settings.max_iter} iterations "
                           f"(residual {last:.3g})", settings.max_iter, last, X)


def _point(problem, X, F, info, J, tangent_guess, scale):
    if J is None:
        J = problem.jacobian(X, F, info)
    t = null_vector(J * scale, tangent_guess)
    data = problem.point_data(X, J, info) if hasattr(problem, "point_data") else {}
    pt = ContinuationPoint(X, t, J, info, data)
    if hasattr(problem, "tests"):
        pt.tests = dict(problem.tests(X, J, info, data))
    return pt


def continue_branch(problem, X0: np.ndarray, *, scale=None, direction: float = 1.0,
                    tangent=None, constraint=None, p_range=(-math.inf, math.inf),
                    settings: ContinuationSettings | None = None,
                    first: ContinuationPoint | None = None) -> ContinuationResult:
    """Continue the solution branch of ``problem`` through X0 (see the module doc).

    ``constraint`` (scaled, length N+1) fixes the first point: row . (X - X0) = 0; by
    default p is fixed (row = e_p). ``tangent`` (scaled): the initial direction, e.g. the
    critical eigenvector at a Hopf point (then X0 is the predicted point and the
    constraint defaults to that tangent); otherwise the null vector of J with positive
    p-component times ``direction``. ``p_range``: stop when p leaves it (the last point
    is placed on the bound). ``first``: an already converged first point.
    """
    settings = settings or ContinuationSettings()
    X0 = np.asarray(X0, float)
    n1 = X0.size
    scale = np.ones(n1) if scale is None else np.asarray(scale, float)
    lo, hi = p_range
    if first is None:
        if constraint is None:
            constraint = (np.asarray(tangent, float) if tangent is not None
                          else np.eye(n1)[-1])
        row = np.asarray(constraint, float)
        X, F, info, _ = newton(problem, X0, row, row @ (X0 / scale), scale, settings,
                               start_converged=True)
        guess = None
        if tangent is not None:
            guess = np.asarray(tangent, float) * direction
        first = _point(problem, X, F, info, None, guess, scale)
        if tangent is None and first.tangent[-1] * direction < 0:
            first.tangent = -first.tangent
        reason = problem.admissible(X, info, first.data) if hasattr(problem, "admissible") \
            else None
        if reason:
            return ContinuationResult([first], [], f"boundary: {reason}", None, reason, X)
    if hasattr(problem, "retrace"):
        again = problem.retrace([], first)
        if again:
            return ContinuationResult([first] if again[1] else [], [], f"end: {again[0]}")
    points = [first]
    zeros: list[LocatedZero] = []
    ds = settings.ds
    ds_cap = settings.ds_max
    jumps = 0
    while True:
        if len(points) >= settings.max_points:
            return ContinuationResult(points, zeros, "max_points")
        prev = points[-1]
        if not lo <= prev.p <= hi:
            return ContinuationResult(points, zeros, "range")
        if hasattr(problem, "max_step"):
            ds = min(ds, problem.max_step(prev))
        try:
            new = _step(problem, prev, ds, scale, settings)
        except (ConvergenceError, EvaluationError) as exc:
            ds *= 0.5
            if ds < settings.ds_min:
                return ContinuationResult(points, zeros, f"no convergence: {exc}")
            continue
        reason = (problem.admissible(new.X, new.info, new.data)
                  if hasattr(problem, "admissible") else None)
        if reason:
            # the boundary: bisect between prev (admissible) and the new point
            last, beyond = _bisect_boundary(problem, prev, ds, scale, settings)
            if (hasattr(problem, "is_boundary") and jumps < 6
                    and not problem.is_boundary(last, reason)):
                # not a boundary of the branch but a jump onto a neighbouring one: go on
                # from the last admissible point with much shorter steps
                jumps += 1
                if last is not prev:
                    points.append(last)
                    _detect(problem, points, zeros, scale, settings)
                ds = ds_cap = max(settings.ds_min, 0.1 * ds)
                continue
            return ContinuationResult(points + ([last] if last is not prev else []), zeros,
                                      f"boundary: {reason}", last, reason,
                                      new.X if beyond is None else beyond)
        angle = math.acos(max(-1.0, min(1.0, float(new.tangent @ prev.tangent))))
        if angle > settings.max_angle and ds > 4 * settings.ds_min:
            ds *= 0.5
            continue
        # bounds of p: place the last point on the bound
        if not lo <= new.p <= hi:
            bound = hi if new.p > hi else lo
            try:
                last = _locate(problem, prev, ds, scale, settings,
                               lambda pt, b=bound: pt.p - b)
                new = last
            except (ConvergenceError, EvaluationError):
                pass
            points.append(new)
            _detect(problem, points, zeros, scale, settings)
            hit = [z.name for z in zeros if z.name in settings.stop_at]
            # a zero that ends the branch, found on the last step to the bound, ends it
            return ContinuationResult(points, zeros, f"zero: {hit[0]}" if hit else "range")
        again = problem.retrace(points, new) if hasattr(problem, "retrace") else None
        if again:
            if again[1]:
                points.append(new)
            return ContinuationResult(points, zeros, f"end: {again[0]}")
        points.append(new)
        _detect(problem, points, zeros, scale, settings)
        hit = [z.name for z in zeros if z.name in settings.stop_at]
        if hit:
            return ContinuationResult(points, zeros, f"zero: {hit[0]}")
        end = problem.stop_reason(points) if hasattr(problem, "stop_reason") else None
        if end:
            return ContinuationResult(points, zeros, f"end: {end}")
        ds_cap = min(settings.ds_max, 1.25 * ds_cap)
        iters = new.data.get("_iterations", 3)
        if iters <= settings.easy:
            ds = min(ds_cap, ds * settings.grow)
        elif iters >= settings.max_iter - 1:
            ds = max(settings.ds_min, 0.7 * ds)


def step_from(problem, prev: ContinuationPoint, ds: float, scale,
              settings: ContinuationSettings) -> ContinuationPoint:
    """One predictor-corrector step of arclength ds (scaled) from a converged point."""
    return _step(problem, prev, ds, scale, settings)


def _step(problem, prev: ContinuationPoint, ds: float, scale, settings) -> ContinuationPoint:
    Xs = prev.X / scale
    pred = (Xs + ds * prev.tangent) * scale
    target = prev.tangent @ Xs + ds
    X, F, info, it = newton(problem, pred, prev.tangent, target, scale, settings, J=prev.J)
    pt = _point(problem, X, F, info, None, prev.tangent, scale)
    pt.data["_iterations"] = it
    return pt


def _bisect_boundary(problem, prev, ds, scale, settings):
    """Bisect the arclength step between the admissible ``prev`` and an inadmissible
    point ``ds`` ahead: returns the last admissible point and the first inadmissible X."""
    a, b = 0.0, ds
    last, beyond = prev, None
    while b - a > settings.locate_tol:
        m = 0.5 * (a + b)
        try:
            pt = _step(problem, prev, m, scale, settings)
        except (ConvergenceError, EvaluationError):
            b = m
            continue
        if problem.admissible(pt.X, pt.info, pt.data):
            b, beyond = m, pt.X
        else:
            a, last = m, pt
    return last, beyond


def _locate(problem, prev, ds, scale, settings, g):
    """Secant iteration on the arclength s in (0, ds] for g(point(s)) = 0."""
    s0, g0 = 0.0, g(prev)
    s1 = ds
    pt1 = _step(problem, prev, s1, scale, settings)
    g1 = g(pt1)
    best = pt1
    for _ in range(12):
        if g1 == g0:
            break
        s2 = s1 - g1 * (s1 - s0) / (g1 - g0)
        if not (min(0.0, ds) < s2 < max(ds, 0.0) * 1.5 + 1e-15):
            s2 = 0.5 * (s0 + s1)
        pt2 = _step(problem, prev, s2, scale, settings)
        g2 = g(pt2)
        s0, g0, s1, g1 = s1, g1, s2, g2
        best = pt2
        if abs(s1 - s0) < settings.locate_tol or g2 == 0:
            break
    return best


def _detect(problem, points, zeros, scale, settings):
    """Sign changes of the test functions (and of the tangent's p-component: a fold in
    p) between the last two points; locate each by the secant method."""
    if not settings.locate:
        return
    a, b = points[-2], points[-1]
    names = [("fold", lambda pt: float(pt.tangent[-1]))]
    for name in b.tests:
        if name in a.tests:
            names.append((name, lambda pt, k=name: float(pt.tests.get(k, math.nan))))
    ds = float(a.tangent @ ((b.X - a.X) / scale))
    for name, g in names:
        ga, gb = g(a), g(b)
        if not (math.isfinite(ga) and math.isfinite(gb)) or ga * gb > 0 or ga == 0:
            continue
        try:
            pt = _locate(problem, a, ds, scale, settings, g)
        except (ConvergenceError, EvaluationError):
            pt = b
        zeros.append(LocatedZero(name, len(points) - 1, pt))


class BranchSwitchError(RuntimeError):
    """No point of the new branch was found next to a branch point; the message lists
    the steps tried and what each gave."""


def switch_branch(problem, X_bp: np.ndarray, t_old: np.ndarray, direction: np.ndarray, *,
                  scale=None, steps=(1e-2, 3e-3, 3e-2, 1e-3, 1e-1, 3e-4),
                  exclude=(), accept=None,
                  settings: ContinuationSettings | None = None) -> ContinuationPoint:
    """The first point of a branch that crosses a known branch at the branch point X_bp
    (e.g. the doubled orbit at a period doubling; Keller's method, Allgower & Georg ch.
    8, AUTO's switch at PD points).

    ``t_old``: the old branch's unit tangent at X_bp, ``direction``: the new branch's
    direction (the critical null vector, e.g. the eigenvector of the multiplier -1
    extended by zeros), both in scaled unknowns X / scale. The new direction is made
    orthogonal to ``t_old`` and to the vectors ``exclude`` (e.g. a phase shift along the
    old orbit), t_new; then for each step h of ``steps`` Newton solves F(X) = 0 on the
    hyperplane t_new . (X - X_bp) = h (scaled) from the predictor X_bp + h t_new. The
    old branch meets that hyperplane only at a distance of order sqrt(h) from X_bp, so
    the corrector falls back onto it only when h is too large or too small for the
    nonlinearity: a converged point that ``accept(point)`` refuses (the caller's test
    that it is not on the old branch; without ``accept``: a component along t_old
    beyond 2 h) is dropped, and the next step is tried.

    Returns the converged point with its tangent oriented along t_new (pass it to
    :func:`continue_branch` as ``first``). Raises BranchSwitchError."""
    settings = settings or ContinuationSettings()
    X_bp = np.asarray(X_bp, float)
    scale = np.ones(X_bp.size) if scale is None else np.asarray(scale, float)
    basis = [np.asarray(t_old, float) / np.linalg.norm(t_old)]
    for e in exclude:
        e = np.asarray(e, float)
        for b in basis:
            e = e - (e @ b) * b
        if np.linalg.norm(e) > 1e-12:
            basis.append(e / np.linalg.norm(e))
    t = np.asarray(direction, float)
    for b in basis:
        t = t - (t @ b) * b
    if not np.linalg.norm(t) > 1e-12:
        raise BranchSwitchError("the new direction lies along the old branch: no branch "
                                "point to switch at")
    t = t / np.linalg.norm(t)
    base = X_bp / scale
    tried = []
    for h in steps:
        X0 = (base + h * t) * scale
        try:
            X, F, info, it = newton(problem, X0, t, t @ base + h, scale, settings)
        except (ConvergenceError, EvaluationError) as exc:
            tried.append(f"h = {h:g}: {exc}")
            continue
        pt = _point(problem, X, F, info, None, t, scale)
        pt.data["_iterations"] = it
        along_old = abs(float(basis[0] @ (X / scale - base)))
        if accept is None and along_old > 2 * h:
            tried.append(f"h = {h:g}: fell back onto the old branch ({along_old:.3g} along "
                         "it)")
            continue
        if accept is not None and not accept(pt):
            tried.append(f"h = {h:g}: the point found is refused (old branch)")
            continue
        return pt
    raise BranchSwitchError("no point of the new branch next to p = "
                            f"{X_bp[-1]:.8g}: " + "; ".join(tried))
