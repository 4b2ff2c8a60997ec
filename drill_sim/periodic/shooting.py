"""Periodic orbits of the event-aware flow by shooting (thesis section 2.2.2).

The flow is the simulator's (:class:`drill_sim.simulate.simulator.Simulator`, exact stick phases)
at a constant voltage, run at a tight tolerance (``SHOOTING_RTOL``). Two formulations:

* **Stick-onset section** (stick-slip orbits, methods-notes): the Poincare section is the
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

Jacobians are forward finite differences of the event-aware flow (the thesis's sensitivity
method, 2.2.2); the perturbed runs are checked to pass through the same event sequence.
Single shooting suffices here: the largest multipliers on the rig's branches are of order
10-100 (bench/bench_shooting.py prints them), so phi_T - I loses at most two of the ~10
digits the runs carry; multiple shooting is not needed at these growth rates.

The problems below plug into :func:`drill_sim.continuation.continue_branch`;
:func:`find_periodic_orbit` solves one orbit at a fixed parameter.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from drill_sim.continuation import (
    ContinuationSettings,
    ConvergenceError,
    EvaluationError,
    newton,
)
from drill_sim.model.inputs import Voltage
from drill_sim.model.models import RigModel
from drill_sim.simulate.simulator import SimulationError, Simulator

#: tolerance of the shooting runs: finite differences with steps ~1e-6 then carry ~4 digits
SHOOTING_RTOL = 1e-10
#: relative finite-difference step (times the model's state scale)
FD_STEP = 1e-6


class ShootingError(RuntimeError):
    """A periodic orbit could not be computed; the message says at which parameter value,
    in which iteration, with which residual, and what failed."""


def analysis_voltage(u: float) -> Voltage:
    """Constant voltage without the amplifier's saturation: the bifurcation analysis
    studies the model (4.1)/(5.1) itself, e.g. up to 12 V (figure 5.6)."""
    return Voltage("constant", constant=float(u), limit=math.inf)


@dataclass
class Run:
    """One run of the flow from ``y0``: final state, elapsed time (s), events (t, kind)
    relative to the start, and the simulator (dense output when asked for)."""

    y0: np.ndarray
    y: np.ndarray
    T: float
    events: tuple
    simulator: Simulator

    @property
    def signature(self) -> tuple:
        """The event kinds in order: the orbit's mode sequence."""
        return tuple(kind for _, kind in self.events)


class Flow:
    """The event-aware flow of ``model`` at the constant voltage ``u`` (V)."""

    _all_runs = 0        #: runs of every Flow in this process (see :meth:`total_runs`)

    @classmethod
    def total_runs(cls) -> int:
        """Flow runs (run / to_section calls) of all flows in this process so far."""
        return cls._all_runs

    def __init__(self, model: RigModel, u: float, rtol: float = SHOOTING_RTOL,
                 method: str = "DOP853", max_step: float = 1.0):
        self.model = model
        self.u = float(u)
        self.voltage = analysis_voltage(u)
        self.rtol = rtol
        self.method = method
        self.max_step = max_step
        self.n_runs = 0

    def simulator(self, y0, dense: bool = False) -> Simulator:
        return Simulator(self.model, y0=np.asarray(y0, float), rtol=self.rtol,
                         keep_dense=dense, method=self.method, max_step=self.max_step)

    def _finish(self, sim, y0, t0=0.0) -> Run:
        ev = tuple((e.t - t0, e.kind) for e in sim.events
                   if e.kind.startswith(("stick_", "slip_", "reverse_")))
        return Run(np.asarray(y0, float), sim.y.copy(), sim.t - t0, ev, sim)

    def run(self, y0, T: float, dense: bool = False) -> Run:
        """Flow over the fixed time T (s)."""
        self.n_runs += 1
        Flow._all_runs += 1
        sim = self.simulator(y0, dense)
        try:
            sim.advance(float(T), self.voltage)
        except SimulationError as exc:
            raise EvaluationError(f"simulation failed at u = {self.u!r} V: {exc}") from exc
        return self._finish(sim, y0)

    def to_section(self, y0, returns: int = 1, t_max: float = 100.0,
                   dense: bool = False, kind: str = "stick_lower") -> Run:
        """Flow until the ``returns``-th event ``kind`` (default: the lower disc sticks).

        Raises EvaluationError if it does not happen within t_max seconds."""
        self.n_runs += 1
        Flow._all_runs += 1
        sim = self.simulator(y0, dense)
        sim.stop_events = frozenset({kind})
        count = 0
        try:
            while count < returns:
                ev = sim.advance(float(t_max), self.voltage)
                if ev is None:
                    raise EvaluationError(
                        f"the orbit from {np.round(np.asarray(y0), 6).tolist()} does not reach "
                        f"the section ({kind} number {count + 1}) within {t_max:.4g} s at "
                        f"u = {self.u!r} V")
                count += 1
        except SimulationError as exc:
            raise EvaluationError(f"simulation failed at u = {self.u!r} V: {exc}") from exc
        return self._finish(sim, y0)

    def field(self, y) -> np.ndarray:
        """dy/dt at y in the mode the simulator picks there (stick decided from the
        holding torques when a speed is exactly 0)."""
        sim = self.simulator(y)
        sim.advance(sim.t, self.voltage)           # resolves the mode, integrates nothing
        m = sim.mode
        return np.array(self.model.rhs(np.asarray(y, float).tolist(), self.u, m.s_u, m.s_l,
                                       m.fixed))


def free_indices(model: RigModel, stick: bool) -> np.ndarray:
    """State entries that are unknowns: all but theta_u (cyclic), omega_l on the
    stick-onset section (it is 0 there), and the lateral states when they are locked."""
    drop = {model.THETA_U}
    if stick:
        drop.add(model.OMEGA_L)
    if model.has_lateral and model.params.lateral_fixed:
        drop.update(model.LATERAL)
    drop.update(getattr(model, "frozen", ()))   # states a model declares constant
    return np.array([i for i in range(model.n) if i not in drop], int)


def _fd_steps(model: RigModel, values: np.ndarray, idx: np.ndarray) -> np.ndarray:
    sc = model.state_scale()[idx]
    return FD_STEP * np.maximum(sc, np.abs(values))


# ---------------------------------------------------------------------- problems
class _Base:
    """Common part: the flow at parameter p, the state template, finite differences."""

    stick = False

    def __init__(self, flow_at: Callable[[float], Flow], template: np.ndarray,
                 parameter: str = "u"):
        self.flow_at = flow_at
        self.parameter = parameter
        self.template = np.array(template, float)
        self.signature: tuple | None = None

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

    def __init__(self, flow_at, template, period: float, returns: int = 1, parameter="u"):
        super().__init__(flow_at, template, parameter)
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
        run = self.flow_at(p).to_section(self.lift(z, p), self.returns, self.t_max())
        return run.y[self.idx] - z, run

    def jacobian(self, X, F, info):
        z, p = X[:-1], float(X[-1])
        flow = self.flow_at(p)
        N = z.size
        J = np.empty((N, N + 1))
        h = _fd_steps(flow.model, z, self.idx)
        self.consistent = True
        for j in range(N):
            for shrink in (1.0, 1e-2):         # near a grazing: a smaller step may keep
                zj = z.copy()                   # the event sequence
                zj[j] += h[j] * shrink
                run = flow.to_section(self.lift(zj, p), self.returns, self.t_max())
                if run.signature == info.signature:
                    break
            self.consistent &= run.signature == info.signature
            J[:, j] = (run.y[self.idx] - zj - F) / (h[j] * shrink)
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

    def __init__(self, flow_at, template, parameter="u"):
        super().__init__(flow_at, template, parameter)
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
        run = self.flow_at(p).run(self.lift(x, p), T)
        F = np.concatenate([run.y[self.idx] - x, [self.f_ref @ (x - self.x_ref)]])
        return F, run

    def jacobian(self, X, F, info):
        x, T, p = X[:-2], float(X[-2]), float(X[-1])
        flow = self.flow_at(p)
        n = x.size
        J = np.zeros((n + 1, n + 2))
        h = _fd_steps(flow.model, x, self.idx)
        self.consistent = True
        for j in range(n):
            for shrink in (1.0, 1e-2):         # near a grazing: a smaller step may keep
                xj = x.copy()                   # the event sequence
                xj[j] += h[j] * shrink
                run = flow.run(self.lift(xj, p), T)
                if run.signature == info.signature:
                    break
            self.consistent &= run.signature == info.signature
            J[:n, j] = (run.y[self.idx] - xj - F[:n]) / (h[j] * shrink)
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
@dataclass
class OrbitProfile:
    """Extremes of one period of an orbit, sampled on the dense output."""

    omega_l_max: float
    omega_l_min: float
    r_max: float
    r_min: float
    stick: bool
    stick_duration: float       #: s, total lower-disc stick time in one period
    amplitude: float            #: (max - min) of omega_l, rad/s
    sub_period: int             #: k > 1 if the orbit already closes after T / k
    #: scaled distance (reduced coordinates) between the state at T / 2 and y0, relative
    #: to the orbit's size; NaN without ``idx``. ~0: a period-T/2 orbit run twice
    half_gap: float = math.nan


def orbit_profile(flow: Flow, y0, T: float, samples: int = 2001,
                  idx: np.ndarray | None = None) -> OrbitProfile:
    """Run one period T from y0 with dense output and measure it; ``sub_period`` > 1
    when the orbit returns to y0 (reduced coordinates ``idx``) already at T / k."""
    run = flow.run(y0, T, dense=True)
    t = np.linspace(0.0, run.T, samples)
    Y, _ = run.simulator.sample(t)
    m = flow.model
    w = Y[:, m.OMEGA_L]
    if m.has_lateral:
        r = np.hypot(Y[:, m.X], Y[:, m.Y])
    else:
        r = np.zeros_like(w)
    stick_t = 0.0
    start = None
    for te, kind in run.events:
        if kind == "stick_lower":
            start = te
        elif kind == "slip_lower" and start is not None:
            stick_t += te - start
            start = None
    if start is not None:
        stick_t += run.T - start
    if run.events and run.events[0][1] == "slip_lower" and y0[m.OMEGA_L] == 0.0:
        stick_t += run.events[0][0]
    sub = 1
    half_gap = math.nan
    if idx is not None:
        sc = m.state_scale()[idx]
        d = np.linalg.norm((Y[:, idx] - np.asarray(y0)[idx]) / sc, axis=1)
        size = float(np.max(d)) or 1.0
        if samples % 2:
            half_gap = float(d[samples // 2]) / size       # t[samples // 2] = T / 2
        for k in range(6, 1, -1):
            i = int(round(samples / k))
            if i < samples - 1 and d[i - 3:i + 4].min() < 1e-4 * size:
                sub = k
                break
    stuck = bool(np.any(w == 0.0)) or stick_t > 0 or "stick_lower" in run.signature
    return OrbitProfile(float(w.max()), float(w.min()), float(r.max()), float(r.min()),
                        stuck, stick_t, float(w.max() - w.min()), sub, half_gap)


@dataclass
class PeriodicOrbit:
    """A converged periodic orbit at parameter value ``p``.

    ``state``: full state at the orbit's start (stick onset, or the shooting point);
    ``multipliers``: Floquet multipliers in the reduced state (theta_u left out), the
    trivial 1 included; ``nontrivial``: without it; ``stable``: all nontrivial inside the
    unit circle."""

    p: float
    state: np.ndarray
    period: float
    section: str                #: "stick_onset" | "period"
    multipliers: np.ndarray
    nontrivial: np.ndarray
    stable: bool
    profile: OrbitProfile
    signature: tuple
    iterations: int
    residual: float
    consistent: bool = True     #: the finite-difference runs kept the event sequence
    jacobian: np.ndarray | None = field(default=None, repr=False)


def make_problem(model: RigModel, flow_at, state, period: float, section: str,
                 parameter: str = "u", returns: int = 1):
    if section == "stick_onset":
        return StickOnsetProblem(flow_at, state, period, returns, parameter).setup(model)
    if section == "period":
        return PeriodProblem(flow_at, state, parameter).setup(model)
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
                        check_minimal: bool = True, segments: int | str = 1) -> PeriodicOrbit:
    """Refine a guess (``state``, ``period``) of a periodic orbit at voltage ``u`` (V).

    ``section``: "stick_onset" (the guess must be a stick onset of the lower disc, or any
    state from which the flow reaches one), "period" (fixed-period shooting with phase
    condition; needs ``period``) or "auto" (stick onset if the lower disc sticks within
    two guessed periods from ``state``). ``segments``: 1 = single shooting; N >= 2 =
    multiple shooting with N segments (:mod:`drill_sim.periodic.multiple_shooting`); "auto" =
    single shooting, and multiple shooting where it is ill-conditioned: where it does not
    converge (with 4 segments, the nodes taken from a run of the guess), or where the
    orbit's largest multiplier G exceeds MULTIPLIER_THRESHOLD (re-solved with
    segments_for(G) segments, for an accurate monodromy). Raises
    ShootingError with the voltage, the iteration, the residual and what failed."""
    if segments != 1:
        from drill_sim.periodic import multiple_shooting as ms

        kw = dict(section=section, rtol=rtol, max_iter=max_iter, tol=tol,
                  check_minimal=check_minimal)
        if segments != "auto":
            return ms.find_periodic_orbit_multiple(model, u, state, period,
                                                   segments=segments, **kw)
        try:
            orbit = find_periodic_orbit(model, u, state, period, section=section,
                                        returns=returns, rtol=rtol, max_iter=max_iter,
                                        tol=tol, check_minimal=check_minimal)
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
    prob = make_problem(model, flow_at, state, period or 0.0, section)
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


def check_converged(orbit: PeriodicOrbit, section: str, where: str, check_minimal: bool,
                    method: str) -> PeriodicOrbit:
    """The checks after Newton converged (single or multiple shooting): a minimal period
    (section 2.2.2) and, on the period section, an orbit rather than an equilibrium;
    ShootingError naming ``method`` and ``where`` otherwise."""
    if check_minimal and orbit.profile.sub_period > 1:
        raise ShootingError(f"{method} at {where} converged to an orbit of period "
                            f"{orbit.period:.6g} s that already closes after T/"
                            f"{orbit.profile.sub_period}: not a minimal period")
    if section == "period" and orbit.profile.amplitude < 1e-6:
        raise ShootingError(f"{method} at {where} converged to an equilibrium "
                            f"(omega_l amplitude {orbit.profile.amplitude:.3g} rad/s), "
                            "not a periodic orbit")
    return orbit
