"""Periodic orbits of the event-aware flow by multiple shooting (thesis section 2.2.2).

Single shooting (:mod:`drill_sim.periodic.shooting`) solves phi_T(x) = x with one run over the whole
period. For a strongly unstable orbit (largest Floquet multiplier G >> 1) that is
ill-conditioned twice over: phi_T - I has a condition number of order G, and a
finite-difference column with step h ends a distance h G away from the orbit, so with
G ~ 1e6 and h ~ 1e-6 the "linearisation" is taken over an O(1) excursion. Multiple
shooting cuts the period into N segments; each run only grows by about G^(1/N).

Unknowns and residual (the protocol of :class:`drill_sim.periodic.shooting.PeriodProblem` and
:class:`~drill_sim.periodic.shooting.StickOnsetProblem`, so :func:`drill_sim.continuation.newton`
and :func:`~drill_sim.continuation.continue_branch` drive it unchanged; p, the parameter
under continuation, is always last):

* **section "period"** (orbits without stick, or stick-slip orbits shot from slip
  points): X = (x_0, ..., x_{N-1}, T, p), x_i the state without theta_u (the
  entries :func:`~drill_sim.periodic.shooting.free_indices` keeps), and
  F = [phi(x_0, s_0 T) - x_1, ..., phi(x_{N-1}, s_{N-1} T) - x_0, f_ref . (x_0 - x_ref)]
  with the orthogonality condition (2.21) about a reference point (the previous orbit),
  the multiple-shooting form of the bordered system (2.22). The fractions s_i (sum 1) are
  i/N, moved where a node would fall into a stick phase of the lower disc or next to an
  event (a stuck state has no freedom in omega_l: its continuity row would be zero),
  and then kept fixed.
* **section "stick_onset"** (stick-slip orbits): node 0 is the stick onset on the n - 2
  section coordinates (omega_l = 0 and theta_u dropped, as in StickOnsetProblem);
  segment 0 runs through the stick phase to its end (an event) and a fixed dt_0 beyond,
  so node 1 stays in slip however long the stick phase becomes along a branch; nodes
  2..N-1 follow at fixed times dt_i, and the last segment runs to the next stick onset
  (event times, not unknowns). X = (z_0, x_1, ..., x_{N-1}, p); the period is the sum
  of the segment times.

The Jacobian is block-bordered: segment i contributes D_i = d phi / d x_i (forward
differences of the event-aware flow, each segment independently, the perturbed runs
checked to keep that segment's event sequence), -I for the next node, s_i f(end_i) for
T and d phi / d p. Newton solves the whole bordered matrix (not a condensed one:
condensing it to one block multiplies the D_i back into the single-shooting matrix).
The monodromy matrix is the product D_{N-1} ... D_0 (the Jacobian of the section map
for "stick_onset"); its eigenvalues are the Floquet multipliers.

Where it pays off: only for strongly unstable orbits (largest multiplier above about
``MULTIPLIER_THRESHOLD``; ``segments_for`` picks N). For stable and mildly unstable
orbits single shooting is as accurate and about half the cost, and its Newton matrix is
often better conditioned (the -I blocks); the torsional rig's branches reach a largest
multiplier of about 13 (p3 near 2.9 V), so single shooting suffices there
(bench/bench_multiple_shooting.py prints both).

:func:`find_periodic_orbit_multiple` mirrors :func:`.shooting.find_periodic_orbit`
and returns a :class:`MultipleShootingOrbit`, a :class:`~drill_sim.periodic.shooting.PeriodicOrbit`
with the nodes and segment Jacobians added.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from drill_sim.continuation.engine import (
    ContinuationSettings,
    ConvergenceError,
    EvaluationError,
    newton,
)
from drill_sim.model.models import RigModel
from drill_sim.periodic.floquet import Monodromy
from drill_sim.periodic.flow import FD_STEP, SHOOTING_RTOL, Flow, Run, ShootingError, free_indices
from drill_sim.periodic.orbit import OrbitProfile, PeriodicOrbit, check_converged, orbit_profile
from drill_sim.simulate.simulator import SimulationError

__all__ = ["MultiRun", "MultipleShootingOrbit", "MultipleShootingProblem", "ShootingError",
           "ShootingInputError", "find_periodic_orbit_multiple", "hopf_nodes",
           "MULTIPLIER_THRESHOLD", "newton_condition", "node_times", "segments_for"]

#: nodes keep at least this fraction of the period away from any event
EVENT_MARGIN = 0.02


class ShootingInputError(ShootingError, ValueError):
    """A bad argument (segment count, guess, period): a ShootingError and a ValueError."""


#: multiple shooting pays off above this largest multiplier (single shooting has then lost
#: about log10 of it in digits, and its finite-difference columns span that growth)
MULTIPLIER_THRESHOLD = 1e3


def segments_for(largest_multiplier: float, growth: float = 10.0,
                 max_segments: int = 64) -> int:
    """Segments N so that each one grows perturbations by at most ``growth``:
    N = ceil(log(|mu_max|) / log(growth)), at least 2, at most ``max_segments``."""
    g = abs(float(largest_multiplier))
    if not math.isfinite(g):
        return max_segments
    if g <= growth:
        return 2
    return int(min(max_segments, max(2, math.ceil(math.log(g) / math.log(growth) - 1e-12))))


def newton_condition(J) -> float:
    """2-norm condition number of the Newton matrix at fixed parameter: J without its
    last (d/dp) column, square for both single and multiple shooting."""
    J = np.asarray(J, float)
    return float(np.linalg.cond(J[:, :-1]))


@dataclass
class MultiRun:
    """One evaluation: the segment runs, their total time (s) and event sequences."""

    runs: list[Run]

    @property
    def T(self) -> float:
        return float(sum(r.T for r in self.runs))

    @property
    def y(self) -> np.ndarray:
        """End state of the last segment (the orbit's return to node 0)."""
        return self.runs[-1].y

    @property
    def segment_signatures(self) -> tuple:
        return tuple(r.signature for r in self.runs)

    @property
    def signature(self) -> tuple:
        """The whole orbit's event kinds in order (the segments' concatenated)."""
        return tuple(k for r in self.runs for k in r.signature)

    @property
    def events(self) -> tuple:
        out, t0 = [], 0.0
        for r in self.runs:
            out.extend((t0 + t, k) for t, k in r.events)
            t0 += r.T
        return tuple(out)


def _check_segments(segments) -> int:
    if isinstance(segments, bool) or not isinstance(segments, (int, np.integer)) \
            or segments < 2:
        raise ShootingInputError(f"segments must be an integer >= 2 (multiple shooting), got "
                         f"{segments!r}; use shooting.find_periodic_orbit for one")
    return int(segments)


def node_times(run: Run, segments: int, start_stuck: bool = False) -> np.ndarray:
    """Start times (s, from 0) of ``segments`` segments over the run ``run`` of one
    period: i T / N, each moved to the nearest time that lies in a slip phase of the
    lower disc and at least EVENT_MARGIN T away from every event. Node 0 stays at 0
    (``start_stuck``: it is a stick onset, allowed to be stuck)."""
    T = float(run.T)
    margin = EVENT_MARGIN * T
    ev = np.array([t for t, _ in run.events], float)
    stuck = []                         # lower-disc stick intervals
    t_stick = 0.0 if start_stuck else None
    for t, kind in run.events:
        if kind == "stick_lower":
            t_stick = t
        elif kind == "slip_lower" and t_stick is not None:
            stuck.append((t_stick, t))
            t_stick = None
    if t_stick is not None:
        stuck.append((t_stick, T))
    grid = np.linspace(0.0, T, 4001)
    good = np.ones(grid.size, bool)
    for a, b in stuck:
        good &= ~((grid >= a - margin) & (grid <= b + margin))
    if ev.size:
        good &= np.min(np.abs(grid[:, None] - ev[None, :]), axis=1) >= margin
    good &= (grid >= margin) & (grid <= T - margin)
    times = [0.0]
    for i in range(1, segments):
        cand = grid[good & (grid > times[-1] + margin)]
        if cand.size == 0:
            raise ShootingError(f"cannot place {segments} multiple-shooting nodes in slip "
                                f"phases of this orbit (period {T:.6g} s, events "
                                f"{[k for _, k in run.events]}): use fewer segments")
        times.append(float(cand[np.argmin(np.abs(cand - i * T / segments))]))
    return np.array(times)


class MultipleShootingProblem:
    """Multiple shooting of one periodic orbit of the flows ``flow_at(p)`` (see the
    module doc). ``template``: a full model state (theta_u and fixed entries are taken
    from it); ``section``: "period" or "stick_onset"."""

    def __init__(self, flow_at, template, period: float, segments: int = 4,
                 section: str = "period", parameter: str = "u"):
        if section not in ("period", "stick_onset"):
            raise ValueError(f"unknown section {section!r} (choose 'stick_onset' or 'period')")
        self.flow_at = flow_at
        self.template = np.array(template, float)
        self.period = float(period)
        self.segments = _check_segments(segments)
        self.section = section
        self.stick = section == "stick_onset"
        self.parameter = parameter
        self.fractions = None           # "period": s_i, sum 1
        #: "stick_onset": dt_0 (s after the end of the stick phase), dt_1 .. dt_{N-2} (s)
        self.durations = None
        self.signature = None           # accepted per-segment event sequences
        self.x_ref = self.f_ref = None
        self.consistent = True
        self.n_evaluations = 0          # evaluate() calls (Newton: one per iteration + 1)
        self.last_residual = math.nan   # |F| of the last evaluation that succeeded

    # ------------------------------------------------------------ layout
    def setup(self, model: RigModel):
        # idx: node 0's unknowns, as the single-shooting problems' idx (the section's
        # coordinates for "stick_onset"); idx_slip: the other nodes' (slip states)
        self.idx_slip = free_indices(model, stick=False)
        self.idx = free_indices(model, stick=True) if self.stick else self.idx_slip
        self.template[model.THETA_U] = 0.0
        if self.stick:
            self.template[model.OMEGA_L] = 0.0
        self._omega_l = model.OMEGA_L
        self._full_scale = model.state_scale()
        self._scale = self._full_scale[self.idx_slip]
        n0, n = self.idx.size, self.idx_slip.size
        self.sizes = [n0] + [n] * (self.segments - 1)
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        # residual rows: segment i's continuity gap (the size of node i + 1), in order
        rsizes = self.sizes[1:] + self.sizes[:1]
        self.row_offsets = np.concatenate([[0], np.cumsum(rsizes)]).astype(int)
        return self

    @property
    def n_states(self) -> int:
        return int(self.offsets[-1])

    def node_index(self, i: int) -> np.ndarray:
        """Model-state indices of node i's unknowns."""
        return self.idx if i == 0 else self.idx_slip

    def nodes(self, X) -> list[np.ndarray]:
        return [X[self.offsets[i]:self.offsets[i + 1]] for i in range(self.segments)]

    def lift(self, x, p, i: int = 0) -> np.ndarray:
        y = self.template.copy()
        y[self.node_index(i)] = x
        return y

    def state_of(self, X) -> np.ndarray:
        return self.lift(self.nodes(X)[0], float(X[-1]), 0)

    def period_of(self, X, info) -> float:
        return float(info.T) if self.stick else float(X[-2])

    def segment_time(self, i: int, T: float) -> float | None:
        """Duration of segment i (s) for "period"; for "stick_onset" the fixed time after
        the stick phase (segment 0) or the segment's duration, None for the last segment
        (it ends at the next stick onset)."""
        if self.stick:
            return None if i == self.segments - 1 else float(self.durations[i])
        return float(self.fractions[i] * T)

    def t_max(self) -> float:
        return 2.5 * self.period + 5.0

    # ------------------------------------------------------------ unknowns
    def mesh(self, state, period: float, p: float):
        """Node times and states from one dense run of the guess ``state`` over
        ``period`` (for "stick_onset", from the state to the next stick onset; the state
        itself must be a stick onset)."""
        flow = self.flow_at(p)
        y0 = np.array(state, float)
        if self.stick:
            run = flow.to_section(self.lift(y0[self.idx], p), 1, self.t_max(), dense=True)
        else:
            run = flow.run(y0, period, dense=True)
            if y0[self._omega_l] == 0.0 and run.events and run.events[0][1] == "slip_lower":
                raise ShootingError(
                    f"the start {np.round(y0, 6).tolist()} lies in a stick phase of the "
                    "lower disc (omega_l = 0, stuck): a stuck node has no freedom in "
                    "omega_l; start in a slip phase or use the stick_onset section")
        t = node_times(run, self.segments, start_stuck=self.stick)
        Y, _ = run.simulator.sample(t)
        ends = np.append(t[1:], run.T)
        if self.stick:
            slip = [te for te, kind in run.events if kind == "slip_lower"]
            if not slip or slip[0] >= t[1]:
                raise ShootingError(f"the stick phase from the stick onset does not end "
                                    f"before node 1 ({t[1]:.6g} s; events "
                                    f"{list(run.signature)})")
            self.durations = np.diff(t)
            self.durations[0] = t[1] - slip[0]
            self.period = float(run.T)
        else:
            self.fractions = (ends - t) / run.T
        return t, Y

    def unknowns(self, state, period, p, states=None) -> np.ndarray:
        """X from a guess: ``states`` (segments x n full states, node i at time
        i T / N, or at :attr:`fractions` if set) or, if None, the nodes of one run of
        ``state`` (:meth:`mesh`)."""
        if states is None:
            _, Y = self.mesh(state, period, p)
        else:
            Y = np.asarray(states, float)
            if self.stick:
                raise ValueError("node states are taken from a run for the stick-onset "
                                 "section; pass one state (a stick onset)")
            if self.fractions is None:
                self.fractions = np.full(self.segments, 1.0 / self.segments)
        parts = [Y[i][self.node_index(i)] for i in range(self.segments)]
        tail = [p] if self.stick else [period, p]
        return np.concatenate(parts + [np.asarray(tail, float)])

    # ------------------------------------------------------------ residual
    def set_reference(self, x, p):
        """Phase condition about node 0 at x (state-scaled normal, as PeriodProblem)."""
        f = self.flow_at(p).field(self.lift(x, p))[self.idx_slip] / self._scale
        self.x_ref = np.array(x, float)
        self.f_ref = f / max(np.linalg.norm(f), 1e-300) / self._scale

    def _segment(self, flow, i, x, T, p) -> Run:
        """Run segment i from node state x. "stick_onset": segment 0 runs through the
        stick phase to its end (an event, so node 1 stays in slip however long the stick
        phase becomes along a branch) and dt_0 beyond; the last one to the next onset."""
        dt = self.segment_time(i, T)
        y0 = self.lift(x, p, i)
        try:
            if dt is None:
                return flow.to_section(y0, 1, self.t_max())
            if self.stick and i == 0:
                return self._through_stick(flow, y0, dt)
            return flow.run(y0, dt)
        except EvaluationError as exc:
            raise EvaluationError(f"segment {i} of {self.segments}: {exc}") from exc

    def _through_stick(self, flow, y0, dt: float) -> Run:
        """From a stick onset to the end of the stick phase and dt (s) beyond, in one
        simulator (a restart at the slip onset would have to re-decide stick or slip
        exactly at the threshold, which makes the map discontinuous)."""
        flow.n_runs += 1
        sim = flow.simulator(y0)
        sim.stop_events = frozenset({"slip_lower"})
        try:
            if sim.advance(self.t_max(), flow.voltage) is None:
                raise EvaluationError(
                    f"the stick phase from {np.round(y0, 6).tolist()} does not end within "
                    f"{self.t_max():.4g} s at u = {flow.u!r} V")
            sim.stop_events = frozenset()
            sim.advance(sim.t + dt, flow.voltage)
        except SimulationError as exc:
            raise EvaluationError(f"simulation failed at u = {flow.u!r} V: {exc}") from exc
        ev = tuple((e.t, e.kind) for e in sim.events
                   if e.kind.startswith(("stick_", "slip_", "reverse_")))
        return Run(np.asarray(y0, float), sim.y.copy(), sim.t, ev, sim)

    def _gap(self, i, run, nodes) -> np.ndarray:
        j = (i + 1) % self.segments
        return run.y[self.node_index(j)] - nodes[j]

    def evaluate(self, X):
        self.n_evaluations += 1
        p = float(X[-1])
        T = self.period if self.stick else float(X[-2])
        if not T > 0:
            raise EvaluationError(f"period {T!r} s is not positive")
        nodes = self.nodes(X)
        if not self.stick and self.x_ref is None:
            self.set_reference(nodes[0], p)
        flow = self.flow_at(p)
        runs = [self._segment(flow, i, nodes[i], T, p) for i in range(self.segments)]
        F = [self._gap(i, r, nodes) for i, r in enumerate(runs)]
        if not self.stick:
            F.append([self.f_ref @ (nodes[0] - self.x_ref)])
        F = np.concatenate(F)
        self.last_residual = float(np.linalg.norm(F))
        return F, MultiRun(runs)

    def segment_residuals(self, X, F) -> np.ndarray:
        """|continuity gap| of each segment (the residual's blocks)."""
        return np.array([np.linalg.norm(F[self._rows(i)]) for i in range(self.segments)])

    # ------------------------------------------------------------ Jacobian
    def _rows(self, i) -> slice:
        """Residual rows of segment i."""
        return slice(self.row_offsets[i], self.row_offsets[i + 1])

    def _cols(self, i) -> slice:
        return slice(self.offsets[i], self.offsets[i + 1])

    def segment_jacobian(self, flow, i, x, T, p, base: Run):
        """D_i = d phi_i / d x_i on the nodes' coordinates by forward differences; and
        whether every perturbed run kept the segment's event sequence."""
        idx_i, idx_j = self.node_index(i), self.node_index((i + 1) % self.segments)
        sc = flow.model.state_scale()[idx_i]
        h = FD_STEP * np.maximum(sc, np.abs(x))
        D = np.empty((idx_j.size, idx_i.size))
        ok = True
        for k in range(idx_i.size):
            for shrink in (1.0, 1e-2):     # near a grazing a smaller step may keep it
                xk = x.copy()
                xk[k] += h[k] * shrink
                run = self._segment(flow, i, xk, T, p)
                if run.signature == base.signature:
                    break
            ok &= run.signature == base.signature
            D[:, k] = (run.y[idx_j] - base.y[idx_j]) / (h[k] * shrink)
        return D, ok

    def jacobian(self, X, F, info):
        p = float(X[-1])
        T = self.period if self.stick else float(X[-2])
        flow = self.flow_at(p)
        nodes = self.nodes(X)
        N = self.n_states
        J = np.zeros((F.size, X.size))
        hp = FD_STEP * max(1.0, abs(p))
        flow_p = self.flow_at(p + hp)
        self.consistent = True
        for i, base in enumerate(info.runs):
            rows = self._rows(i)
            idx_j = self.node_index((i + 1) % self.segments)
            D, ok = self.segment_jacobian(flow, i, nodes[i], T, p, base)
            self.consistent &= ok
            J[rows, self._cols(i)] += D
            J[rows, self._cols((i + 1) % self.segments)] -= np.eye(idx_j.size)
            if not self.stick:
                J[rows, N] = self.fractions[i] * flow.field(base.y)[idx_j]
            run = self._segment(flow_p, i, nodes[i], T, p + hp)
            self.consistent &= run.signature == base.signature
            J[rows, -1] = (run.y[idx_j] - base.y[idx_j]) / hp
        if not self.stick:
            J[N, :self.sizes[0]] = self.f_ref
        return J

    def update_jacobian(self, J):
        """The phase-condition row of J for the current reference."""
        if self.stick:
            return J
        J = J.copy()
        N = self.n_states
        J[N, :] = 0.0
        J[N, :self.sizes[0]] = self.f_ref
        return J

    def segment_jacobians(self, J) -> list[np.ndarray]:
        """The blocks D_0 .. D_{N-1} of J."""
        return [J[self._rows(i), self._cols(i)] for i in range(self.segments)]

    def monodromy(self, J) -> np.ndarray:
        """Product D_{N-1} ... D_0: the monodromy matrix ("period") or the Jacobian of
        the stick-onset return map ("stick_onset", n - 2 square)."""
        M = None
        for D in self.segment_jacobians(J):
            M = D if M is None else D @ M
        return M

    def section_map_jacobian(self, J) -> np.ndarray:
        return self.monodromy(J)

    def multipliers(self, J) -> tuple[np.ndarray, np.ndarray]:
        """(all multipliers, the nontrivial ones), as the single-shooting problems:
        "period" drops the one closest to 1, "stick_onset" adds the 1 of the flow."""
        mu = np.linalg.eigvals(self.monodromy(J))
        if self.stick:
            return np.concatenate([[1.0 + 0j], mu]), mu
        k = int(np.argmin(np.abs(mu - 1.0)))
        return mu, np.delete(mu, k)

    def floquet(self, X, J) -> Monodromy:
        """The monodromy as :class:`drill_sim.periodic.floquet.Monodromy` (multipliers largest
        first, with |M f - f| / |f| as the accuracy of the trivial multiplier)."""
        p = float(X[-1])
        state = self.state_of(X)
        M = self.monodromy(J)
        mu = np.linalg.eigvals(M)
        mu = mu[np.argsort(-np.abs(mu))]
        idx = self.idx
        f = self.flow_at(p).field(state)[idx]
        err = (math.nan if self.stick else
               float(np.linalg.norm(M @ f - f) / max(np.linalg.norm(f), 1e-300)))
        T = self.period if self.stick else float(X[-2])
        return Monodromy(M, mu, idx, state, T, f, err, bool(self.consistent),
                         "" if self.consistent else "a perturbed run changed its segment's "
                         "event sequence (orbit near a grazing)")

    # ------------------------------------------------------------ branch protocol
    def admissible(self, X, info, data) -> str | None:
        if self.signature is not None and info.segment_signatures != self.signature:
            i = next(k for k, (a, b) in enumerate(zip(self.signature,
                                                      info.segment_signatures)) if a != b)
            return (f"event sequence of segment {i} changed from {list(self.signature[i])} "
                    f"to {list(info.segment_signatures[i])}")
        return None

    def accept(self, X, info):
        if self.stick:
            self.period = float(info.T)
        else:
            self.set_reference(self.nodes(X)[0], float(X[-1]))
        self.signature = info.segment_signatures

    def unknown_scale(self, p_scale: float = 1.0, period_scale: float = 1.0) -> np.ndarray:
        """Weights of the unknowns for continuation: the model's state scales of every
        node, the period (s, "period" only) and p."""
        parts = [self._full_scale[self.node_index(i)] for i in range(self.segments)]
        tail = [p_scale] if self.stick else [period_scale, p_scale]
        return np.concatenate(parts + [np.asarray(tail, float)])

    def embed(self, v, state: bool = False) -> np.ndarray:
        """A vector in the layout of the single-shooting problem of the same section
        ((x, T, p) or (z, p): e.g. a branch tangent handed over at a grazing switch) in
        this problem's layout: node 0 gets x, the other nodes 0, T and p are copied.
        ``state``: v is a direction in the model's full state (T and p components 0)."""
        v = np.asarray(v, float)
        tail = 1 if self.stick else 2
        if state:
            v = np.concatenate([v[self.idx], np.zeros(tail)])
        if v.size != self.idx.size + tail:
            raise ValueError(f"vector of length {v.size}: expected {self.idx.size + tail} "
                             f"(single-shooting layout) or {self.template.size} (a state)")
        out = np.zeros(self.n_states + tail)
        out[:self.sizes[0]] = v[:self.idx.size]
        out[self.n_states:] = v[self.idx.size:]
        return out

    # ------------------------------------------------------------ the orbit
    def describe(self, X, J, info, iterations: int = 0) -> MultipleShootingOrbit:
        """The orbit at a converged X (the counterpart of :func:`.shooting.describe`,
        which would measure the orbit on one run over the whole period)."""
        return describe_multiple(self, X, J, info, None, iterations)

    def profile(self, X, info) -> OrbitProfile:
        """Extremes over the orbit from dense runs of each segment (a single run over the
        period would leave a strongly unstable orbit), and the minimal-period check:
        ``sub_period`` = k > 1 if the orbit is back at node 0 already at T / k."""
        p = float(X[-1])
        T = self.period_of(X, info)
        flow = self.flow_at(p)
        nodes = self.nodes(X)
        starts = np.concatenate([[0.0], np.cumsum([r.T for r in info.runs])[:-1]])
        profs = [orbit_profile(flow, self.lift(nodes[i], p, i), r.T)
                 for i, r in enumerate(info.runs)]
        y0 = self.lift(nodes[0], p, 0)
        ids = self.idx_slip
        size = max(float(np.linalg.norm((self.lift(x, p, i)[ids] - y0[ids])
                                        / self._scale)) for i, x in enumerate(nodes))
        size = size or 1.0
        sub = 1
        for k in range(6, 1, -1):
            tk = T / k
            i = int(np.searchsorted(starts, tk, side="right") - 1)
            y = flow.run(self.lift(nodes[i], p, i), tk - starts[i]).y
            if np.linalg.norm((y[ids] - y0[ids]) / self._scale) < 1e-4 * size:
                sub = k
                break
        wmax = max(q.omega_l_max for q in profs)
        wmin = min(q.omega_l_min for q in profs)
        stick_t = float(sum(q.stick_duration for q in profs))
        return OrbitProfile(wmax, wmin, max(q.r_max for q in profs),
                            min(q.r_min for q in profs), any(q.stick for q in profs),
                            stick_t, wmax - wmin, sub)


@dataclass
class MultipleShootingOrbit(PeriodicOrbit):
    """A :class:`~drill_sim.periodic.shooting.PeriodicOrbit` found by multiple shooting, with the
    nodes (full states), their times (s from node 0), the segment Jacobians D_i and the
    per-segment continuity gaps at the solution."""

    segments: int = 0
    nodes: np.ndarray | None = field(default=None, repr=False)
    node_times: np.ndarray | None = field(default=None, repr=False)
    segment_jacobians: list | None = field(default=None, repr=False)
    segment_residuals: np.ndarray | None = field(default=None, repr=False)
    monodromy: Monodromy | None = field(default=None, repr=False)


def describe_multiple(problem: MultipleShootingProblem, X, J, info, F=None,
                      iterations: int = 0) -> MultipleShootingOrbit:
    """The orbit at a converged point X of ``problem``."""
    if F is None or info is None:
        F, info = problem.evaluate(X)
    p = float(X[-1])
    mu, nontriv = problem.multipliers(J)
    nodes = problem.nodes(X)
    times = np.concatenate([[0.0], np.cumsum([r.T for r in info.runs])[:-1]])
    return MultipleShootingOrbit(
        p, problem.state_of(X), problem.period_of(X, info), problem.section, mu, nontriv,
        bool(np.all(np.abs(nontriv) < 1.0)), problem.profile(X, info), info.signature,
        iterations, float(np.linalg.norm(F)), bool(problem.consistent), J,
        segments=problem.segments,
        nodes=np.array([problem.lift(x, p, i) for i, x in enumerate(nodes)]),
        node_times=times, segment_jacobians=problem.segment_jacobians(J),
        segment_residuals=problem.segment_residuals(X, F), monodromy=problem.floquet(X, J))


def hopf_nodes(eq_state, eigvec, omega: float, amplitude: float, segments: int,
               omega_l: int) -> np.ndarray:
    """Node states on the small orbit born at a Hopf point: eq + c Re(v e^{i omega t_i})
    at t_i = i T / N, T = 2 pi / omega, with v scaled so that omega_l's entry is real
    and positive and c so that omega_l's amplitude is ``amplitude`` (rad/s); node 0 is
    the guess of :func:`drill_sim.periodic.branches.orbit_from_hopf`."""
    segments = _check_segments(segments)
    v = np.asarray(eigvec, complex)
    wl = v[omega_l]
    if abs(wl) == 0:
        raise ValueError("the critical eigenvector has no omega_l component")
    v = v * (abs(wl) / wl)
    c = amplitude / abs(wl)
    phase = np.exp(1j * 2 * math.pi * np.arange(segments) / segments)
    return np.asarray(eq_state, float)[None, :] + c * (v[None, :] * phase[:, None]).real


def _where(u) -> str:
    return f"u = {u!r} V"


def find_periodic_orbit_multiple(model: RigModel, u: float, state, period: float | None
                                 = None, *, segments: int = 4, section: str = "auto",
                                 rtol: float = SHOOTING_RTOL, max_iter: int = 12,
                                 tol: float = 1e-9, ftol: float = 1e-7,
                                 check_minimal: bool = True) -> MultipleShootingOrbit:
    """Refine a guess of a periodic orbit at voltage ``u`` (V) by multiple shooting with
    ``segments`` segments (the counterpart of :func:`.shooting.find_periodic_orbit`).

    ``state``: one full state (the nodes are taken from a run of it over ``period``; for
    "stick_onset", a run to the next stick onset) or a (segments, n) array of node
    states at t = i period / segments (e.g. :func:`hopf_nodes`: for a strongly unstable
    orbit one run of the guess diverges). ``section``: "period", "stick_onset" or
    "auto" (stick onset if the lower disc sticks within 1.2 guessed periods of one
    state). Raises ShootingError naming the voltage, the iteration, the residual and the
    segment that failed; ShootingInputError (also a ValueError) for bad arguments."""
    segments = _check_segments(segments)
    if not (isinstance(u, (int, float, np.floating)) and math.isfinite(float(u))):
        raise ShootingInputError(f"voltage u must be a finite number, got {u!r}")
    state = np.asarray(state, float)
    if state.shape not in ((model.n,), (segments, model.n)):
        raise ShootingInputError(f"state must have shape ({model.n},) or ({segments}, {model.n}) "
                         f"(model states {model.state_names}), got {state.shape}")
    if not np.all(np.isfinite(state)):
        bad = np.argwhere(~np.isfinite(state))[0]
        raise ShootingInputError(f"state is not finite: entry {model.state_names[bad[-1]]} = "
                         f"{float(state[tuple(bad)])!r}")
    if period is not None and not (math.isfinite(float(period)) and period > 0):
        raise ShootingInputError(f"period must be a positive number of seconds, got {period!r}")
    if section not in ("auto", "period", "stick_onset"):
        raise ShootingInputError(f"unknown section {section!r} (choose 'auto', 'period' or "
                         "'stick_onset')")
    flow = Flow(model, u, rtol=rtol)

    def flow_at(p):
        return flow if p == flow.u else Flow(model, p, rtol=rtol)

    where = _where(u)
    nodes = state if state.ndim == 2 else None
    start = state if nodes is None else state[0]
    if section == "auto":
        section = "period"
        if nodes is None:
            try:
                run = flow.to_section(start, 1, 1.2 * period if period else 100.0)
                start, section = run.y, "stick_onset"
            except EvaluationError:
                pass
    elif section == "stick_onset" and start[model.OMEGA_L] != 0.0:
        try:
            start = flow.to_section(start, 1, 2.0 * period + 5.0 if period else 100.0).y
        except EvaluationError as exc:
            raise ShootingError(f"multiple shooting at {where}: {exc}") from exc
    if section == "period" and period is None:
        raise ShootingError(f"multiple shooting at {where}: the period section needs a "
                            "period guess")
    if section == "stick_onset" and nodes is not None:
        raise ShootingError(f"multiple shooting at {where}: the stick-onset section takes "
                            "one state (a stick onset), not node states")
    prob = MultipleShootingProblem(flow_at, start, period or 50.0, segments, section)
    prob.setup(model)
    try:
        X0 = prob.unknowns(start, period, u, states=nodes)
    except EvaluationError as exc:
        raise ShootingError(f"multiple shooting ({section} section) failed at {where} "
                            f"while placing the nodes: {exc}") from exc
    settings = ContinuationSettings(max_iter=max_iter, tol=tol, ftol=ftol)
    row = np.eye(X0.size)[-1]
    try:
        X, F, info, it = newton(prob, X0, row, row @ X0, np.ones(X0.size), settings)
    except ConvergenceError as exc:
        seg = ""
        if exc.X is not None:
            try:
                Fx, _ = prob.evaluate(exc.X)
                gaps = prob.segment_residuals(exc.X, Fx)
                k = int(np.argmax(gaps))
                seg = f"; largest continuity gap {gaps[k]:.3g} at segment {k} of {segments}"
            except EvaluationError as exc2:
                seg = f"; {exc2}"
        raise ShootingError(f"multiple shooting ({section} section, {segments} segments) did "
                            f"not converge at {where}: {exc}; iteration {exc.iteration}, "
                            f"residual {exc.residual:.3g}{seg}; period guess {period}") \
            from exc
    except EvaluationError as exc:
        raise ShootingError(f"multiple shooting ({section} section, {segments} segments) "
                            f"failed at {where} in iteration {prob.n_evaluations - 1}: {exc} "
                            f"(residual before: {prob.last_residual:.3g}); period guess "
                            f"{period}") from exc
    J = prob.jacobian(X, F, info)
    orbit = describe_multiple(prob, X, J, info, F, it)
    return check_converged(orbit, section, where, check_minimal, "multiple shooting")
