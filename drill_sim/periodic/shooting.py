"""Periodic orbits of the event-aware flow by shooting (thesis section 2.2.2).

The flow is the simulator's (:class:`drill_sim.simulate.simulator.Simulator`, exact stick phases)
at a constant voltage, run at a tight tolerance (``SHOOTING_RTOL``; :mod:`drill_sim.periodic.flow`).
Two formulations:

* **Stick-onset section** (stick-slip orbits, docs/periodic-orbits.md): the Poincare section is the
  instant the lower disc sticks (omega_l reaches 0 and the holding torque lies in
  [-T_sl, T_sl]). There omega_l = 0 and theta_u is cyclic, so the return map P acts on the
  n - 2 remaining coordinates z; the orbit is a fixed point of P^k (k = ``returns``; the
  first return, k = 1, is a minimal period by construction). The run stops exactly at the
  event (``Simulator.stop_events``). Unknowns X = (z, p), residual P^k(z) - z.
* **Fixed-period shooting with a phase condition** (orbits without stick: those born at
  Hopf points, the coupling-induced orbits of the full model): unknowns X = (x, T, p) with
  x the state without theta_u, residual [phi_T(x) - x, f_ref . (x - x_ref)], the
  orthogonality condition (2.21) taken about a reference point (the previous orbit), which
  gives the bordered Newton system (2.22).

Jacobians come by default from the variational equations with saltation matrices along
the evaluated run (:mod:`drill_sim.periodic.variational`; the voltage as an extra state),
so a Newton step costs the one run it evaluates; ``jacobian="fd"`` selects forward
finite differences of the event-aware flow instead (the thesis's sensitivity method,
2.2.2: n + 1 more runs, each checked to pass through the same event sequence). For a
parameter other than the voltage the parameter column is a finite difference in both.
Single shooting suffices here: the largest multipliers on the rig's branches are of order
10-100 (bench/bench_shooting.py prints them), so phi_T - I loses at most two of the ~10
digits the runs carry; multiple shooting is not needed at these growth rates.

The problems below plug into :func:`drill_sim.continuation.continue_branch`;
:func:`find_periodic_orbit` solves one orbit at a fixed parameter.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from drill_sim.continuation.engine import (
    ContinuationSettings,
    ConvergenceError,
    EvaluationError,
    newton,
)
from drill_sim.model.models import RigModel
from drill_sim.periodic import multiple_shooting as ms
from drill_sim.periodic.flow import (
    FD_STEP,
    SHOOTING_RTOL,
    Flow,
    Run,
    ShootingError,
    analysis_voltage,
    free_indices,
)
from drill_sim.periodic.orbit import OrbitProfile, PeriodicOrbit, check_converged, orbit_profile
from drill_sim.periodic.variational import sensitivity

# the flow and orbit types are defined in .flow and .orbit (so that multiple shooting and
# the monodromy need not import this module) and are part of this module's interface
__all__ = ["DEFAULT_JACOBIAN", "FD_STEP", "JACOBIANS", "SHOOTING_RTOL", "Flow", "OrbitProfile",
           "PeriodProblem",
           "PeriodicOrbit", "Run", "ShootingError", "StickOnsetProblem", "analysis_voltage",
           "check_converged", "describe", "find_periodic_orbit", "free_indices",
           "make_problem", "orbit_profile"]


#: how the shooting problems get their Jacobians: "variational" (one run with dense
#: output, :mod:`drill_sim.periodic.variational`) or "fd" (finite differences)
JACOBIANS = ("variational", "fd")
DEFAULT_JACOBIAN = "variational"


def _fd_steps(model: RigModel, values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    sc = model.state_scale()[idx]
    return FD_STEP * np.maximum(sc, np.abs(values))


def _state_columns(run_from: Callable[[np.ndarray], object], z: np.ndarray, h: np.ndarray,
                   residual: np.ndarray, idx: np.ndarray, signature) -> tuple[np.ndarray, bool]:
    """Forward differences of ``run_from(z).y[idx] - z`` in each coordinate of z (steps
    h): the columns (residual.size x z.size), and whether every perturbed run kept the
    event sequence ``signature``. Near a grazing a full step may change the sequence: then
    a step 100 times smaller is tried."""
    cols = np.empty((residual.size, z.size))
    consistent = True
    for j in range(z.size):
        for shrink in (1.0, 1e-2):
            zj = z.copy()
            zj[j] += h[j] * shrink
            run = run_from(zj)
            if run.signature == signature:
                break
        consistent &= run.signature == signature
        cols[:, j] = (run.y[idx] - zj - residual) / (h[j] * shrink)
    return cols, consistent


# ---------------------------------------------------------------------- problems
class _Base:
    """Common part: the flow at parameter p, the state template, finite differences."""

    stick = False

    def __init__(self, flow_at: Callable[[float], Flow], template: np.ndarray,
                 parameter: str = "u", jacobian: str = DEFAULT_JACOBIAN):
        if jacobian not in JACOBIANS:
            raise ValueError(f"jacobian {jacobian!r}: choose one of {', '.join(JACOBIANS)}")
        self.flow_at = flow_at
        self.parameter = parameter
        self.template = np.array(template, float)
        self.signature: tuple | None = None
        self.jacobian_method = jacobian
        self.consistent = True

    @property
    def variational(self) -> bool:
        return self.jacobian_method == "variational"

    def _sensitivity(self, flow: Flow, run: Run, again, section: bool) -> np.ndarray:
        """d x_end / d (x0, u) of ``run`` by the variational equations (n x (n+1); the
        u column only for the voltage), rerun with dense output if it has none."""
        if not run.simulator.keep_dense:
            run = again()
        self.consistent = True
        return sensitivity(flow, run, with_u=self.parameter == "u", section=section)

    def model(self, p) -> RigModel:
        return self.flow_at(p).model

    def lift(self, x, p) -> np.ndarray:
        y = self.template.copy()
        y[self.idx] = x
        return y

    def admissible(self, X, info, data) -> str | None:
        """A point belongs to the branch if its run has the branch's event sequence."""
        if self.signature is not None and info.signature != self.signature:
            return (f"event sequence changed from {list(self.signature)} to "
                    f"{list(info.signature)}")
        return None

    def fd_step_p(self, p) -> float:
        return FD_STEP * max(1.0, abs(p))


class StickOnsetProblem(_Base):
    """Fixed point of the stick-onset return map: X = (z, p), F = P^k(z; p) - z."""

    stick = True

    def __init__(self, flow_at, template, period: float, returns: int = 1, parameter="u",
                 jacobian: str = DEFAULT_JACOBIAN):
        super().__init__(flow_at, template, parameter, jacobian)
        self.returns = int(returns)
        self.period = float(period)
        self.idx = None

    def setup(self, model: RigModel):
        self.idx = free_indices(model, stick=True)
        self.template[model.OMEGA_L] = 0.0
        self.template[model.THETA_U] = 0.0
        return self

    def unknowns(self, state, period, p) -> np.ndarray:
        return np.concatenate([np.asarray(state, float)[self.idx], [p]])

    def t_max(self) -> float:
        return 2.5 * self.period + 5.0

    def evaluate(self, X):
        z, p = X[:-1], float(X[-1])
        run = self.flow_at(p).to_section(self.lift(z, p), self.returns, self.t_max(),
                                         dense=self.variational)
        return run.y[self.idx] - z, run

    def jacobian(self, X, F, info):
        z, p = X[:-1], float(X[-1])
        flow = self.flow_at(p)
        N = z.size
        J = np.empty((N, N + 1))
        if self.variational:
            S = self._sensitivity(flow, info, lambda: flow.to_section(
                self.lift(z, p), self.returns, self.t_max(), dense=True), section=True)
            J[:, :N] = S[np.ix_(self.idx, self.idx)] - np.eye(N)
            if self.parameter == "u":
                J[:, N] = S[self.idx, -1]
            else:
                hp = self.fd_step_p(p)
                run = self.flow_at(p + hp).to_section(self.lift(z, p + hp), self.returns,
                                                      self.t_max())
                J[:, N] = (run.y[self.idx] - z - F) / hp
            return J
        h = _fd_steps(flow.model, z, self.idx)
        J[:, :N], self.consistent = _state_columns(
            lambda zj: flow.to_section(self.lift(zj, p), self.returns, self.t_max()),
            z, h, F, self.idx, info.signature)
        hp = self.fd_step_p(p)
        run = self.flow_at(p + hp).to_section(self.lift(z, p + hp), self.returns, self.t_max())
        self.consistent &= run.signature == info.signature
        J[:, N] = (run.y[self.idx] - z - F) / hp
        return J

    def period_of(self, X, info) -> float:
        return float(info.T)

    def state_of(self, X) -> np.ndarray:
        return self.lift(X[:-1], X[-1])

    def section_map_jacobian(self, J) -> np.ndarray:
        """DP^k (n-2 square): the Jacobian of the return map."""
        return J[:, :-1] + np.eye(J.shape[0])

    def multipliers(self, J) -> tuple[np.ndarray, np.ndarray]:
        """(all multipliers of the orbit in the reduced state: 1 and eig(DP)),
        (the nontrivial ones: eig(DP))."""
        mu = np.linalg.eigvals(self.section_map_jacobian(J))
        return np.concatenate([[1.0 + 0j], mu]), mu

    def accept(self, X, info):
        self.period = float(info.T)
        self.signature = info.signature


class PeriodProblem(_Base):
    """Fixed-period shooting with the phase condition (2.21): X = (x, T, p),
    F = [phi_T(x; p) - x, f_ref . (x - x_ref)]."""

    def __init__(self, flow_at, template, parameter="u", jacobian: str = DEFAULT_JACOBIAN):
        super().__init__(flow_at, template, parameter, jacobian)
        self.idx = None
        self.x_ref = None
        self.f_ref = None

    def setup(self, model: RigModel):
        self.idx = free_indices(model, stick=False)
        self.template[model.THETA_U] = 0.0
        self._scale = model.state_scale()[self.idx]
        return self

    def unknowns(self, state, period, p) -> np.ndarray:
        return np.concatenate([np.asarray(state, float)[self.idx], [period, p]])

    def set_reference(self, x, p):
        """Phase condition about x: the hyperplane through x normal to the flow there
        (in state-scaled coordinates)."""
        f = self.flow_at(p).field(self.lift(x, p))[self.idx] / self._scale
        self.x_ref = np.array(x, float)
        self.f_ref = f / max(np.linalg.norm(f), 1e-300) / self._scale

    def evaluate(self, X):
        x, T, p = X[:-2], float(X[-2]), float(X[-1])
        if not T > 0:
            raise EvaluationError(f"period {T!r} s is not positive")
        if self.x_ref is None:
            self.set_reference(x, p)
        run = self.flow_at(p).run(self.lift(x, p), T, dense=self.variational)
        F = np.concatenate([run.y[self.idx] - x, [self.f_ref @ (x - self.x_ref)]])
        return F, run

    def jacobian(self, X, F, info):
        x, T, p = X[:-2], float(X[-2]), float(X[-1])
        flow = self.flow_at(p)
        n = x.size
        J = np.zeros((n + 1, n + 2))
        if self.variational:
            S = self._sensitivity(flow, info, lambda: flow.run(self.lift(x, p), T,
                                                               dense=True), section=False)
            J[:n, :n] = S[np.ix_(self.idx, self.idx)] - np.eye(n)
            J[:n, n] = flow.field(info.y)[self.idx]
            if self.parameter == "u":
                J[:n, n + 1] = S[self.idx, -1]
            else:
                hp = self.fd_step_p(p)
                run = self.flow_at(p + hp).run(self.lift(x, p + hp), T)
                J[:n, n + 1] = (run.y[self.idx] - x - F[:n]) / hp
            J[n, :n] = self.f_ref
            return J
        h = _fd_steps(flow.model, x, self.idx)
        J[:n, :n], self.consistent = _state_columns(
            lambda xj: flow.run(self.lift(xj, p), T), x, h, F[:n], self.idx, info.signature)
        J[:n, n] = flow.field(info.y)[self.idx]
        hp = self.fd_step_p(p)
        run = self.flow_at(p + hp).run(self.lift(x, p + hp), T)
        self.consistent &= run.signature == info.signature
        J[:n, n + 1] = (run.y[self.idx] - x - F[:n]) / hp
        J[n, :n] = self.f_ref
        return J

    def update_jacobian(self, J):
        """The phase-condition row of J for the current reference."""
        J = J.copy()
        n = J.shape[0] - 1
        J[n, :n] = self.f_ref
        J[n, n:] = 0.0
        return J

    def period_of(self, X, info) -> float:
        return float(X[-2])

    def state_of(self, X) -> np.ndarray:
        return self.lift(X[:-2], X[-1])

    def monodromy(self, J) -> np.ndarray:
        n = J.shape[0] - 1
        return J[:n, :n] + np.eye(n)

    def multipliers(self, J) -> tuple[np.ndarray, np.ndarray]:
        """(eig of the monodromy matrix, the same without the trivial multiplier: the
        one closest to 1)."""
        mu = np.linalg.eigvals(self.monodromy(J))
        k = int(np.argmin(np.abs(mu - 1.0)))
        return mu, np.delete(mu, k)

    def accept(self, X, info):
        self.set_reference(X[:-2], float(X[-1]))
        self.signature = info.signature


# ---------------------------------------------------------------------- one orbit


def make_problem(model: RigModel, flow_at, state, period: float, section: str,
                 parameter: str = "u", returns: int = 1, jacobian: str = DEFAULT_JACOBIAN):
    """The shooting problem of ``section`` ("stick_onset" | "period"); ``jacobian``:
    "variational" (default) or "fd" (module doc)."""
    if section == "stick_onset":
        return StickOnsetProblem(flow_at, state, period, returns, parameter,
                                 jacobian).setup(model)
    if section == "period":
        return PeriodProblem(flow_at, state, parameter, jacobian).setup(model)
    raise ValueError(f"unknown section {section!r} (choose 'stick_onset' or 'period')")


def describe(problem, X, J, info, iterations: int = 0,
             profile: OrbitProfile | None = None) -> PeriodicOrbit:
    """The PeriodicOrbit at a converged point X of ``problem`` (``profile``: the orbit's
    :func:`orbit_profile` if already computed)."""
    p = float(X[-1])
    flow = problem.flow_at(p)
    state = problem.state_of(X)
    T = problem.period_of(X, info)
    prof = profile if profile is not None else orbit_profile(flow, state, T, idx=problem.idx)
    mu, nontriv = problem.multipliers(J)
    F = problem.evaluate(X)[0] if info is None else None
    res = float(np.linalg.norm(F)) if F is not None else math.nan
    return PeriodicOrbit(p, state, T, "stick_onset" if problem.stick else "period", mu,
                         nontriv, bool(np.all(np.abs(nontriv) < 1.0)), prof, info.signature,
                         iterations, res, bool(getattr(problem, "consistent", True)), J)


def find_periodic_orbit(model: RigModel, u: float, state, period: float | None = None, *,
                        section: str = "auto", returns: int = 1, rtol: float = SHOOTING_RTOL,
                        max_iter: int = 12, tol: float = 1e-9,
                        check_minimal: bool = True, segments: int | str = 1,
                        jacobian: str = DEFAULT_JACOBIAN) -> PeriodicOrbit:
    """Refine a guess (``state``, ``period``) of a periodic orbit at voltage ``u`` (V).

    ``section``: "stick_onset" (the guess must be a stick onset of the lower disc, or any
    state from which the flow reaches one), "period" (fixed-period shooting with phase
    condition; needs ``period``) or "auto" (stick onset if the lower disc sticks within
    two guessed periods from ``state``). ``segments``: 1 = single shooting; N >= 2 =
    multiple shooting with N segments (:mod:`drill_sim.periodic.multiple_shooting`); "auto" =
    single shooting, and multiple shooting where it is ill-conditioned: where it does not
    converge (with 4 segments, the nodes taken from a run of the guess), or where the
    orbit's largest multiplier G exceeds MULTIPLIER_THRESHOLD (re-solved with
    segments_for(G) segments, for an accurate monodromy). ``jacobian``: "variational"
    (default) or "fd" for single shooting (multiple shooting uses finite differences).
    Raises
    ShootingError with the voltage, the iteration, the residual and what failed."""
    if segments != 1:
        kw = dict(section=section, rtol=rtol, max_iter=max_iter, tol=tol,
                  check_minimal=check_minimal)
        if segments != "auto":
            return ms.find_periodic_orbit_multiple(model, u, state, period,
                                                   segments=segments, **kw)
        try:
            orbit = find_periodic_orbit(model, u, state, period, section=section,
                                        returns=returns, rtol=rtol, max_iter=max_iter,
                                        tol=tol, check_minimal=check_minimal,
                                        jacobian=jacobian)
        except ShootingError as single:
            try:
                return ms.find_periodic_orbit_multiple(model, u, state, period, segments=4,
                                                       **kw)
            except ShootingError as multiple:
                raise ShootingError(f"{single}; multiple shooting (4 segments) did not help "
                                    f"either: {multiple}") from multiple
        G = float(np.max(np.abs(orbit.multipliers))) if orbit.multipliers.size else 0.0
        if G <= ms.MULTIPLIER_THRESHOLD:
            return orbit
        try:
            return ms.find_periodic_orbit_multiple(model, u, orbit.state, orbit.period,
                                                   segments=ms.segments_for(G), **kw)
        except ShootingError:
            return orbit
    state = np.asarray(state, float)
    flow = Flow(model, u, rtol=rtol)

    def flow_at(p):
        return flow if p == flow.u else Flow(model, p, rtol=rtol)

    where = f"u = {u!r} V"
    if section == "auto":
        horizon = 2.0 * period + 5.0 if period else 100.0
        try:
            run = flow.to_section(state, 1, horizon)
            state = run.y
            section = "stick_onset"
        except EvaluationError:
            section = "period"
            if period is None:
                raise ShootingError(f"shooting at {where}: the orbit has no stick phase "
                                    "and no period guess was given") from None
    if section == "period" and period is None:
        raise ShootingError(f"shooting at {where}: fixed-period shooting needs a period guess")
    prob = make_problem(model, flow_at, state, period or 0.0, section, returns=returns,
                        jacobian=jacobian)
    if section == "stick_onset" and period is None:
        prob.period = 50.0
    X0 = prob.unknowns(state, period or 0.0, u)
    settings = ContinuationSettings(max_iter=max_iter, tol=tol)
    scale = np.ones(X0.size)
    row = np.eye(X0.size)[-1]
    try:
        X, F, info, it = newton(prob, X0, row, row @ X0, scale, settings)
    except ConvergenceError as exc:
        raise ShootingError(f"shooting ({section} section) did not converge at {where}: "
                            f"{exc}; iteration {exc.iteration}, residual {exc.residual:.3g}; "
                            f"guess {np.round(state, 6).tolist()}, period {period}") from exc
    except EvaluationError as exc:
        raise ShootingError(f"shooting ({section} section) failed at {where}: {exc}") from exc
    J = prob.jacobian(X, F, info)
    orbit = describe(prob, X, J, info, it)
    orbit.residual = float(np.linalg.norm(F))
    return check_converged(orbit, section, where, check_minimal, "shooting")
