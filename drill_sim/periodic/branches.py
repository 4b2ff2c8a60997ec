"""Branches of periodic orbits of the rig and their bifurcations (sections 4.2.2, 5.2.2).

A branch is continued by pseudo-arclength (:mod:`drill_sim.continuation`) in the voltage
``u`` or in any :class:`~drill_sim.model.parameters.RigParameters` field (the model is rebuilt
with ``dataclasses.replace(params, **{name: value})``; the voltage is then fixed at
``u``). Each point is a shooting solution (:mod:`drill_sim.periodic.shooting`): the stick-onset
section for stick-slip orbits, fixed-period shooting with a phase condition for orbits
without stick.

Along a branch (each *signature*, i.e. event sequence, separately):

* **fold**: turning point in p (the tangent's p-component changes sign; a multiplier
  passes +1), located by the secant method;
* **period doubling**: det(M + I) changes sign (a real multiplier passes -1); the doubled
  branch is started on twice the period from x_pd + h v (v the eigenvector of the
  multiplier -1), on the hyperplane orthogonal to the old branch
  (:func:`drill_sim.continuation.switch_branch`), and followed up to its own period
  doubling, where the next level starts (``max_doublings`` levels: the cascade
  p4 -> p5 -> p6 ... of figure 5.9);
* **Neimark-Sacker**: a complex pair of multipliers crosses the unit circle
  (the bialternate product prod_{i<j} (lambda_i lambda_j - 1) of the nontrivial
  multipliers changes sign, and the located pair is complex with modulus 1);
* **grazing**: the event sequence changes (min omega_l of an orbit without stick reaches
  0, or the stick phase of a stick-slip orbit shrinks to nothing); the point is located
  by bisection of the step, the branch is restarted with the other section from the
  grazing orbit, and if the new branch turns back in p it is a **discontinuous fold**
  (figure 4.9: D and E), where the multipliers jump instead of passing +1
  (docs/periodic-orbits.md).

The test functions of fold, period doubling and Neimark-Sacker points and what each
records are declared once, with the other types, in :mod:`drill_sim.continuation.bifurcation_types`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from drill_sim.continuation import bifurcation_types
from drill_sim.continuation.engine import (
    BranchSwitchError,
    ContinuationSettings,
    ConvergenceError,
    EvaluationError,
    continue_branch,
    newton,
    null_vector,
    switch_branch,
)
from drill_sim.continuation.results import Bifurcation, Branch, BranchPoint
from drill_sim.model.models import make_model
from drill_sim.model.parameters import RigParameters
from drill_sim.periodic.retrace import Known, RetraceCheck, branch_signatures, signature
from drill_sim.periodic.shooting import (
    DEFAULT_JACOBIAN,
    SHOOTING_RTOL,
    Flow,
    PeriodicOrbit,
    ShootingError,
    describe,
    make_problem,
    orbit_profile,
)

__all__ = ["OrbitGuess", "PeriodicResult", "PeriodicSettings", "ShootingError",
           "continue_periodic", "orbit_from_hopf", "orbit_from_simulation"]


@dataclass
class OrbitGuess:
    """A starting guess of a periodic branch at parameter value ``p``.

    ``state``: full model state on (or near) the orbit; ``period`` in s; ``origin``:
    "hopf" | "simulation" | "period_doubling". ``tangent`` (full state order): the
    direction in which the branch leaves a branch point (the critical eigenvector at a
    Hopf or period-doubling point); ``base``: that branch point's state."""

    p: float
    state: np.ndarray
    period: float
    origin: str
    tangent: np.ndarray | None = None
    base: np.ndarray | None = None
    section: str | None = None      #: "stick_onset" | "period"; None: decided from a run
    returns: int = 1                #: stick onsets per period (stick phases of the orbit)


@dataclass
class PeriodicSettings:
    """Continuation of periodic branches (arclength in state-scaled units + p)."""

    ds: float = 0.05
    ds_max: float = 0.5
    ds_min: float = 1e-5
    max_points: int = 300          #: per signature segment
    max_segments: int = 4          #: grazing switches followed per start direction
    rtol: float = SHOOTING_RTOL
    p_scale: float | None = None   #: weight of p in the arclength (default: 1 for u)
    period_scale: float = 1.0      #: weight of the period (s)
    locate: bool = True            #: locate fold / PD / NS points by the secant method
    double_period: bool = True     #: switch onto doubled branches at PD points
    max_doublings: int = 2         #: depth of the cascade followed (doubled branches)
    #: period doublings per branch at which to switch (None: every one; the others are
    #: still located and listed): 1 follows the cascade from each branch's first PD
    doublings_per_branch: int | None = None
    #: a doubled branch ends at its own period doubling (where the next level starts)
    #: instead of going on, unstable, to the end of the range
    doubled_to_doubling: bool = True
    hopf_end: float = 1e-4         #: rad/s: an orbit this small has shrunk onto a Hopf point
    easy: int = 4                  #: corrector iterations after which the step grows
    max_iter: int = 7              #: corrector iterations per attempt
    #: end a branch whose period grows by this fraction while p stays within
    #: ``homoclinic_window`` * max(1, |p|) (an orbit approaching a homoclinic orbit:
    #: the period grows without bound, p winds ever closer to one value); None: never
    homoclinic_growth: float | None = 0.2
    homoclinic_window: float = 2e-4
    #: end a segment before it repeats orbits already found (:mod:`drill_sim.periodic.retrace`)
    stop_on_repeat: bool = True
    #: shooting Jacobians: "variational" (one run per Newton step) or "fd"
    #: (:mod:`drill_sim.periodic.shooting`)
    jacobian: str = DEFAULT_JACOBIAN


@dataclass
class PeriodicResult:
    """Branches and bifurcations of one continuation run; ``Bifurcation.branch`` indexes
    ``branches``; ``messages`` say why each segment ended and what was skipped."""

    branches: list[Branch] = field(default_factory=list)
    bifurcations: list[Bifurcation] = field(default_factory=list)
    messages: list[str] = field(default_factory=list)
    switched: dict = field(default_factory=dict)   #: branch index -> PD switches done
    #: the branches found before (:class:`~drill_sim.periodic.retrace.Known`)
    known: list = field(default_factory=list, repr=False)
    #: branches of an earlier direction from the same start orbit
    shared_start: set = field(default_factory=set, repr=False)


# ---------------------------------------------------------------------- the system
class _System:
    """The flow at each parameter value, models cached (rebuilt for p != 'u')."""

    def __init__(self, params: RigParameters, parameter: str, u: float | None, rtol: float):
        if parameter != "u":
            if parameter not in {f.name for f in dataclasses.fields(RigParameters)}:
                raise ValueError(f"unknown parameter {parameter!r}: not a RigParameters "
                                 "field and not 'u'")
            if u is None or not math.isfinite(float(u)):
                raise ValueError(f"continuation in {parameter!r} needs a fixed voltage u "
                                 f"(got {u!r})")
        self.params, self.parameter, self.rtol = params, parameter, rtol
        self.u = None if u is None else float(u)
        self._model = make_model(params) if parameter == "u" else None
        self._cache: dict = {}

    def __call__(self, p: float) -> Flow:
        p = float(p)
        flow = self._cache.get(p)
        if flow is None:
            if len(self._cache) > 64:
                self._cache.clear()
            if self.parameter == "u":
                flow = Flow(self._model, p, rtol=self.rtol)
            else:
                params = dataclasses.replace(self.params, **{self.parameter: p})
                flow = Flow(make_model(params), self.u, rtol=self.rtol)
            self._cache[p] = flow
        return flow

    def model(self, p):
        return self(p).model


def _check_p(p, what="p"):
    if not (isinstance(p, (int, float, np.floating)) and math.isfinite(float(p))):
        raise ValueError(f"{what} must be a finite number, got {p!r}")
    return float(p)


# ---------------------------------------------------------------------- starts
def orbit_from_hopf(params: RigParameters, p: float, eq_state, eigvec, omega: float, *,
                    parameter: str = "u", u: float | None = None,
                    amplitude: float | None = None) -> OrbitGuess:
    """Small orbit born at a Hopf point (docs/periodic-orbits.md): eq + a Re(v e^{i phi})
    with the phase chosen so that omega_l is at its maximum, period 2 pi / omega.

    ``eigvec``: complex critical eigenvector in the model's full state order; ``omega``:
    imaginary part of the crossing pair (rad/s); ``amplitude``: of omega_l (rad/s),
    default 2 % of |omega_l| at the equilibrium (at least 1e-3 rad/s)."""
    p = _check_p(p)
    omega = _check_p(omega, "omega")
    if omega == 0:
        raise ValueError("omega of a Hopf point must be nonzero")
    sys = _System(params, parameter, u, SHOOTING_RTOL)
    m = sys.model(p)
    eq = np.asarray(eq_state, float)
    v = np.asarray(eigvec, complex)
    if eq.shape != (m.n,) or v.shape != (m.n,):
        raise ValueError(f"eq_state and eigvec must have the model's {m.n} entries "
                         f"{m.state_names}")
    wl = v[m.OMEGA_L]
    if abs(wl) == 0:
        raise ValueError("the critical eigenvector has no omega_l component")
    v = v * (abs(wl) / wl)                # omega_l entry real and positive
    re = v.real.copy()
    re[m.THETA_U] = 0.0
    a = amplitude if amplitude is not None else max(0.02 * abs(eq[m.OMEGA_L]), 1e-3)
    a = _check_p(a, "amplitude")
    state = eq + (a / re[m.OMEGA_L]) * re
    return OrbitGuess(p, state, 2 * math.pi / abs(omega), "hopf", tangent=re, base=eq,
                      section="period")


def orbit_from_simulation(params: RigParameters, p: float, *, parameter: str = "u",
                          u: float | None = None, y0=None,
                          duration: float | None = None) -> OrbitGuess:
    """A periodic steady state found by simulating from ``y0`` (default: rest) for
    ``duration`` seconds (default 300 s) at p: the state at the last stick onset of a
    stick-slip orbit, or at the last upward crossing of the mean of omega_l. A stick-slip
    orbit that repeats only after k stick onsets (k <= 4: two stick phases per period,
    or a period-doubled orbit) is returned with ``returns`` = k.

    Raises ShootingError if the run ends on an equilibrium or does not repeat."""
    p = _check_p(p)
    sys = _System(params, parameter, u, 1e-9)
    flow = sys(p)
    m = flow.model
    duration = 300.0 if duration is None else _check_p(duration, "duration")
    if duration <= 0:
        raise ValueError(f"duration {duration!r} s must be positive")
    y = m.rest_state() if y0 is None else np.asarray(y0, float)
    where = f"{parameter} = {p!r}" + (f" (u = {u!r} V)" if parameter != "u" else " V")
    try:
        run = flow.run(y, duration)
    except EvaluationError as exc:
        raise ShootingError(f"simulation for a start orbit failed at {where}: {exc}") from exc
    y = run.y
    stick_times = [t for t, k in run.events if k == "stick_lower"]
    sc = m.state_scale()
    keep = np.array([i for i in range(m.n) if i != m.THETA_U])
    if len(stick_times) >= 3:
        try:
            first = flow.to_section(y, 1, duration)
        except EvaluationError as exc:
            raise ShootingError(f"no stick-slip steady state at {where}: {exc}") from exc
        start = first.y
        for k in (1, 2, 3, 4):
            nxt = flow.to_section(start, k, 4 * duration)
            d = np.max(np.abs((nxt.y - start)[keep] / sc[keep]))
            if d < 1e-3 * max(1.0, np.max(np.abs(start[keep] / sc[keep]))):
                start[m.THETA_U] = 0.0
                return OrbitGuess(p, start, nxt.T, "simulation", section="stick_onset",
                                  returns=k)
        raise ShootingError(f"the stick-slip motion at {where} does not repeat within four "
                            f"stick onsets after {duration:.4g} s (state distance {d:.3g}): "
                            "no periodic steady state (chaotic or still transient?)")
    # no stick: look at a window of omega_l
    window = min(duration, 60.0)
    prof_run = flow.run(y, window, dense=True)
    t = np.linspace(0.0, window, 20001)
    Y, _ = prof_run.simulator.sample(t)
    w = Y[:, m.OMEGA_L]
    amp = float(w.max() - w.min())
    if amp < 1e-6 * max(1.0, abs(w.mean())):
        raise ShootingError(f"the run at {where} settles on an equilibrium (omega_l = "
                            f"{w.mean():.6g} rad/s, amplitude {amp:.3g} rad/s): no periodic "
                            "orbit to start from")
    level = 0.5 * (w.max() + w.min())
    up = np.flatnonzero((w[:-1] < level) & (w[1:] >= level))
    if up.size < 3:
        raise ShootingError(f"omega_l at {where} does not oscillate regularly in the last "
                            f"{window:.3g} s: no periodic steady state")
    periods = np.diff(t[up])
    for k in (1, 2, 3, 4):
        if up.size > 2 * k:
            Tk = t[up[-1]] - t[up[-1 - k]]
            d = np.max(np.abs((Y[up[-1]] - Y[up[-1 - k]])[keep] / sc[keep]))
            if d < 1e-2 * max(1.0, np.max(np.abs(Y[up[-1]][keep] / sc[keep]))):
                state = Y[up[-1]].copy()
                state[m.THETA_U] = 0.0
                return OrbitGuess(p, state, float(Tk), "simulation", section="period")
    raise ShootingError(f"the oscillation at {where} does not repeat (periods between "
                        f"{periods.min():.4g} and {periods.max():.4g} s): no periodic "
                        "steady state")


# ---------------------------------------------------------------------- branch ends
def homoclinic_approach(p, period, growth: float = 0.2, window: float = 2e-4,
                        min_points: int = 6) -> str | None:
    """Whether the end of a branch (its parameter values ``p`` and periods ``period`` in
    s, in branch order) approaches a homoclinic orbit: over the last points whose p lie
    within ``window`` * max(1, |p_last|) of the last one (at least ``min_points`` of
    them) the period grew by more than ``growth`` (a fraction of its smallest value
    there). Near a homoclinic orbit the period grows without bound while p converges
    (around a saddle-focus in ever tighter folds, Shil'nikov's wiggles; Kuznetsov,
    *Elements of Applied Bifurcation Theory*, ch. 6): each further point costs a longer
    run and adds nothing to the diagram. Returns the reason (with the p window and the
    period growth) or None."""
    p = np.asarray(p, float)
    T = np.asarray(period, float)
    if p.shape != T.shape or p.ndim != 1:
        raise ValueError(f"p and period must be 1-D arrays of one length, got shapes "
                         f"{p.shape} and {T.shape}")
    if p.size < min_points:
        return None
    outside = np.flatnonzero(np.abs(p - p[-1]) > window * max(1.0, abs(p[-1])))
    k = int(outside[-1]) + 1 if outside.size else 0     # the window: the last run inside
    if p.size - k < min_points:
        return None
    Tw = T[k:]
    T0 = float(Tw.min())
    if not (T0 > 0 and Tw[-1] > (1.0 + growth) * T0 and Tw[-1] >= Tw.max()):
        return None
    return (f"homoclinic approach: the period grows from {T0:.6g} s to {Tw[-1]:.6g} s over "
            f"the last {p.size - k} points while p stays within [{p[k:].min():.7g}, "
            f"{p[k:].max():.7g}] (the orbit nears a homoclinic orbit)")


#: how the reason of a branch start that lies on a known branch begins
KNOWN_START = "known start"

#: reason of a doubled-branch point that is the old orbit run twice; relative gap below
#: which the state at T / 2 counts as back at the start (Newton's tolerance is ~1e-8;
#: the doubled orbit next to its PD point is ~sqrt(du) away)
HALF_PERIOD = "closes after half its period"
HALF_GAP_TOL = 1e-6


class _Wrapped:
    """A shooting problem with the branch's point data and test functions."""

    def __init__(self, problem, settings: PeriodicSettings | None = None,
                 doubled: bool = False, check: RetraceCheck | None = None):
        self.p = problem
        self.stick = problem.stick
        self.hopf_amplitude = None
        self.settings = settings or PeriodicSettings()
        #: a period-doubled branch: a point that closes after half its period is the
        #: undoubled orbit run twice (the corrector fell back onto the old branch)
        self.doubled = doubled
        #: the repeat checks of :mod:`drill_sim.periodic.retrace` (None: none)
        self.check = check

    def retrace(self, points, new):
        """End the branch before a point that repeats orbits already found
        (:class:`~drill_sim.periodic.retrace.RetraceCheck`): at a period-doubling
        junction, back onto itself, onto a known branch; a first point on a known branch
        is not continued. The point's profile is kept for its branch point."""
        if self.check is None:
            return None
        prof = new.data.get("profile")
        if prof is None:
            prof = new.data["profile"] = _profile_of(self.p, new.X, new.info)
        T = self.p.period_of(new.X, new.info)
        sig = signature(new.p, T, prof.omega_l_max, prof.omega_l_min, prof.r_max,
                        prof.r_min, new.data.get("multipliers", ()), self.check.p_span)
        if not points:
            reason = self.check.start(sig)
            if reason:
                return f"{KNOWN_START}: {reason}", False
        else:
            found = self.check.check(sig, prof.half_shift, prof.half_distance,
                                     depth=1 if self.doubled else 0)
            if found:
                return found
        self.check.accept(sig, prof.half_shift, prof.half_distance)
        return None

    def stop_reason(self, points) -> str | None:
        """End the branch where its orbits approach a homoclinic orbit
        (:func:`homoclinic_approach`)."""
        s = self.settings
        if s.homoclinic_growth is None:
            return None
        tail = points[-64:]
        return homoclinic_approach([pt.p for pt in tail],
                                   [self.p.period_of(pt.X, pt.info) for pt in tail],
                                   s.homoclinic_growth, s.homoclinic_window)

    def evaluate(self, X):
        return self.p.evaluate(X)

    def jacobian(self, X, F, info):
        return self.p.jacobian(X, F, info)

    def update_jacobian(self, J):
        return self.p.update_jacobian(J) if hasattr(self.p, "update_jacobian") else J

    def point_data(self, X, J, info):
        mu, nontriv = self.p.multipliers(J)
        return {"multipliers": mu, "nontrivial": nontriv,
                "consistent": bool(getattr(self.p, "consistent", True))}

    def tests(self, X, J, info, data):
        """The test functions of the registered periodic bifurcation types
        (:mod:`drill_sim.continuation.bifurcation_types`)."""
        return bifurcation_types.periodic_tests(self.p, X, J, info, data)

    def max_step(self, point) -> float:
        """Steps of at most the omega_l amplitude: an orbit shrinking onto a Hopf
        point is followed down to the threshold instead of stepped over."""
        amp = point.data.get("amplitude")
        if self.stick or amp is None:
            return math.inf
        return max(amp, 1e-4)

    def is_boundary(self, point, reason) -> bool:
        """A signature change of an orbit without stick is a grazing only if the orbit
        really touches omega_l = 0; otherwise the corrector jumped to another branch."""
        if reason.startswith(HALF_PERIOD):
            return False
        if self.stick or not reason.startswith("event sequence"):
            return True
        prof = orbit_profile(self.p.flow_at(point.p), self.p.state_of(point.X),
                             self.p.period_of(point.X, point.info), samples=4001)
        low = min(abs(prof.omega_l_min), abs(prof.omega_l_max))
        return low < 1e-3 * max(1.0, prof.amplitude)

    def admissible(self, X, info, data):
        reason = self.p.admissible(X, info, data)
        if reason is None and not self.stick:
            # an orbit without stick that shrinks onto its equilibrium: a Hopf point
            prof = data["profile"] = _profile_of(self.p, X, info)
            amp = data["amplitude"] = prof.amplitude
            if self.hopf_amplitude is None:
                self.hopf_amplitude = min(1e-3, 0.5 * amp)
            elif amp < self.hopf_amplitude:
                reason = f"hopf: omega_l amplitude {amp:.3g} rad/s"
            elif self.doubled and prof.half_gap < HALF_GAP_TOL:
                reason = (f"{HALF_PERIOD} (gap {prof.half_gap:.2g}): the undoubled orbit "
                          "run twice")
        if reason is None:
            self.p.accept(X, info)
        return reason


def _profile_of(problem, X, info):
    """The orbit's profile (one dense run of a period): its omega_l amplitude decides
    whether it has shrunk onto a Hopf point, and the branch point reuses it."""
    flow = problem.flow_at(float(X[-1]))
    return orbit_profile(flow, problem.state_of(X), problem.period_of(X, info),
                         idx=problem.idx, run=info)


def _branch_point(problem, pt) -> tuple[BranchPoint, PeriodicOrbit]:
    orbit = describe(problem, pt.X, pt.J, pt.info, profile=pt.data.get("profile"))
    prof = orbit.profile
    bp = BranchPoint(p=orbit.p, state=orbit.state, stable=orbit.stable,
                     omega_l_max=prof.omega_l_max, omega_l_min=prof.omega_l_min,
                     r_max=prof.r_max, r_min=prof.r_min, period=orbit.period,
                     multipliers=orbit.multipliers, stick=prof.stick)
    return bp, orbit


def _scale(problem, model, settings: PeriodicSettings, p0: float):
    """Weights of the unknowns in the arclength: the model's state scales, the period
    in s, and p (1 V for u; 10 % of |p| for another parameter unless set)."""
    sc = model.state_scale()[problem.idx]
    if settings.p_scale:
        ps = settings.p_scale
    elif problem.p_name == "u":
        ps = 1.0
    else:
        ps = max(1e-9, 0.1 * abs(p0))
    if problem.stick:
        return np.concatenate([sc, [ps]])
    return np.concatenate([sc, [settings.period_scale, ps]])


# ---------------------------------------------------------------------- continuation
def continue_periodic(params: RigParameters, start: OrbitGuess, *, parameter: str = "u",
                      p_range=(0.0, 5.0), u: float | None = None, directions=(+1, -1),
                      settings: PeriodicSettings | None = None,
                      known=()) -> PeriodicResult:
    """Continue the periodic branch through ``start`` in ``parameter`` over ``p_range``.

    From a Hopf or period-doubling start the branch leaves along ``start.tangent`` (one
    direction); from a simulated orbit in each of ``directions`` (+1: increasing p).
    At a grazing the branch is restarted with the other section (up to
    ``settings.max_segments`` segments), a new :class:`Branch` per segment. Raises
    ShootingError if the first orbit cannot be computed; later failures end the branch
    with the reason in ``Branch.end`` and ``messages``.

    Each segment ends before orbits already found are computed again
    (:mod:`drill_sim.periodic.retrace`, ``settings.stop_on_repeat``): at a
    period-doubling junction with a branch of half its period, where it comes back onto
    itself, or where it runs onto one of ``known`` (branches found before, e.g. by other
    starts of a diagram) or onto a branch of this continuation; a segment (a grazing
    restart, a doubled branch) whose first orbit lies on one of them is not continued."""
    settings = settings or PeriodicSettings()
    lo, hi = (_check_p(v, "p_range") for v in p_range)
    if not lo < hi:
        raise ValueError(f"p_range {p_range!r} must be increasing")
    sys = _System(params, parameter, u, settings.rtol)
    out = PeriodicResult()
    _check_p(start.p)
    if start.origin in ("hopf", "period_doubling"):
        directions = (+1,)
    out.known = [Known(b.label or f"a branch found before ({i})",
                       branch_signatures(b, hi - lo))
                 for i, b in enumerate(known) if b.kind == "periodic" and b.points]
    for d in directions:
        # the other direction's branches leave the same start orbit
        out.shared_start = set(range(len(out.branches)))
        _follow(sys, start, d, (lo, hi), settings, out, depth=0)
    return out


def _retrace_check(out: PeriodicResult, p_span: float, predecessor: int | None,
                   settings: PeriodicSettings) -> RetraceCheck | None:
    """The repeat checks of one segment: against the branches known before the
    continuation and its own earlier branches (``predecessor``: the branch it restarts
    from, and the other direction's branches, which a start may lie on)."""
    if not settings.stop_on_repeat:
        return None
    own = [Known(f"branch {i} of this continuation", branch_signatures(b, p_span),
                 predecessor=(i == predecessor or i in out.shared_start))
           for i, b in enumerate(out.branches) if b.points]
    return RetraceCheck(list(out.known) + own, p_span)


def _where(sys, p):
    if sys.parameter == "u":
        return f"u = {p:.6g} V"
    return f"{sys.parameter} = {p:.6g} (u = {sys.u} V)"


def _decide_section(sys, guess: OrbitGuess):
    if guess.section:
        return guess.section, np.asarray(guess.state, float)
    flow = sys(guess.p)
    try:
        run = flow.to_section(guess.state, 1, 2.0 * guess.period + 5.0)
        return "stick_onset", run.y
    except EvaluationError:
        return "period", np.asarray(guess.state, float)


def _follow(sys, guess: OrbitGuess, direction, p_range, settings, out: PeriodicResult,
            depth: int):
    section, state = _decide_section(sys, guess)
    seg_start = guess
    tangent_full = guess.tangent
    pending = None                     # (p_g, approach, branch index) of the last grazing
    for _segment in range(settings.max_segments):
        model = sys.model(seg_start.p)
        prob = make_problem(model, sys, state, seg_start.period, section, sys.parameter,
                            returns=seg_start.returns if section == "stick_onset" else 1,
                            jacobian=settings.jacobian)
        prob.p_name = sys.parameter
        wrapped = _Wrapped(prob, settings, doubled=depth > 0,
                           check=_retrace_check(out, p_range[1] - p_range[0],
                                                None if pending is None else pending[2],
                                                settings))
        scale = _scale(prob, model, settings, seg_start.p)
        X0 = prob.unknowns(state, seg_start.period, seg_start.p)
        cs = ContinuationSettings(ds=settings.ds, ds_max=settings.ds_max,
                                  ds_min=settings.ds_min, max_points=settings.max_points,
                                  easy=settings.easy, max_iter=settings.max_iter)
        if depth > 0 and settings.doubled_to_doubling:
            cs.stop_at = ("period_doubling",)
        tangent = None
        if tangent_full is not None:
            t = np.asarray(tangent_full, float)
            if t.size == model.n:
                t = np.concatenate([t[prob.idx], np.zeros(X0.size - prob.idx.size)])
            tangent = t / scale
            tangent /= np.linalg.norm(tangent)
        where = _where(sys, seg_start.p)
        try:
            res = continue_branch(wrapped, X0, scale=scale, direction=direction,
                                  tangent=tangent, p_range=p_range, settings=cs)
        except ConvergenceError as exc:
            msg = (f"shooting ({section} section) did not converge at {where}: {exc}; "
                   f"iteration {exc.iteration}, residual {exc.residual:.3g}")
            if not out.branches:
                raise ShootingError(msg) from exc
            out.messages.append(msg)
            return
        except EvaluationError as exc:
            msg = f"shooting ({section} section) failed at {where}: {exc}"
            if not out.branches:
                raise ShootingError(msg) from exc
            out.messages.append(msg)
            return
        if not res.points:
            out.messages.append(f"segment from {where} ({section} section) not continued: "
                                f"{res.stop}")
            if pending is not None:
                # restarted at a grazing onto a known branch: it turns back in p there if
                # the known branch lies on the side the segment came from
                p_g, approach, bj = pending
                if (seg_start.p - p_g) * approach < 0:
                    out.bifurcations.append(Bifurcation(
                        "discontinuous_fold", p_g, branch=bj, parameter=sys.parameter,
                        state=out.bifurcations[-1].state,
                        data={"period": out.bifurcations[-1].data.get("period"),
                              "branches": [bj]}))
            return
        branch = Branch("periodic", sys.parameter, origin=seg_start.origin, end=res.stop)
        pts = res.points
        if len(pts) > 2 and not pts[-1].data.get("consistent", True):
            pts = pts[:-1]          # at the grazing itself the finite differences straddle it
        orbits = []
        for pt in pts:
            bp, orbit = _branch_point(prob, pt)
            branch.points.append(bp)
            orbits.append(orbit)
        if orbits and orbits[0].profile.sub_period > 1:
            out.messages.append(f"the first orbit at {where} closes after T/"
                                f"{orbits[0].profile.sub_period}: not a minimal period; "
                                "branch dropped")
            return
        bi = len(out.branches)
        out.branches.append(branch)
        out.messages.append(f"branch {bi} ({section} section, {len(branch.points)} points, "
                            f"{_where(sys, branch.points[0].p)} to "
                            f"{_where(sys, branch.points[-1].p)}): {res.stop}")
        if pending is not None:
            p_g, approach, bj = pending
            k = min(len(branch.points) - 1, 5)
            if (branch.points[k].p - p_g) * approach < 0:
                out.bifurcations.append(Bifurcation(
                    "discontinuous_fold", p_g, branch=bj, parameter=sys.parameter,
                    state=out.bifurcations[-1].state,
                    data={"period": out.bifurcations[-1].data.get("period"),
                          "branches": [bj, bi]}))
        for z in res.zeros:
            _record_zero(sys, prob, z, bi, out, settings, direction, p_range, depth)
        if res.stop.startswith("boundary: hopf"):
            branch.end = "hopf: the orbit shrinks onto an equilibrium"
            return
        if not (res.stop.startswith("boundary") or res.stop.startswith("no convergence")):
            return
        last = res.points[-1]
        if not _near_grazing(prob, last):
            out.messages.append(f"branch {bi} ends at {_where(sys, last.p)} away from a "
                                f"grazing: {res.stop}")
            return
        if len(res.points) > 1:
            approach = float(np.sign(last.p - res.points[-2].p)) or 1.0
        else:
            approach = float(np.sign(last.tangent[-1])) or 1.0
        switched = _switch(sys, prob, last, res, section, approach, settings, out, bi,
                           p_range)
        if switched is None:
            return
        section, state, seg_start, direction, tangent_full = switched
        pending = (last.p, approach, bi)
    out.messages.append(f"stopped after {settings.max_segments} segments")


def _near_grazing(prob, point) -> bool:
    """Monitor of a grazing: min omega_l ~ 0 for an orbit without stick, a stick phase
    shrunk below 1 % of the period for a stick-slip orbit."""
    flow = prob.flow_at(point.p)
    T = prob.period_of(point.X, point.info)
    prof = orbit_profile(flow, prob.state_of(point.X), T, samples=4001)
    if prob.stick:
        return prof.stick_duration < 0.01 * T
    return min(abs(prof.omega_l_min), abs(prof.omega_l_max)) < 1e-3 * max(1.0, prof.amplitude)


def _record_zero(sys, prob, z, bi, out, settings, direction, p_range, depth):
    """Record a located zero of a test function as the bifurcation its registered type
    says (:func:`drill_sim.continuation.bifurcation_types.record_fields`); at a period doubling,
    switch onto the doubled branch."""
    pt = z.point
    fields = bifurcation_types.record_fields(z.name, pt, _where(sys, pt.p))
    if isinstance(fields, str):
        out.messages.append(fields)
        return
    if fields is None:
        return
    data = {"period": prob.period_of(pt.X, pt.info), **fields}
    subtype = data.pop("subtype", None)
    out.bifurcations.append(Bifurcation(z.name, pt.p, subtype=subtype, branch=bi,
                                        parameter=sys.parameter,
                                        state=prob.state_of(pt.X), data=data))
    if z.name == "period_doubling":
        _maybe_double(sys, prob, pt, data["period"], bi, out, settings, p_range, depth)


def _maybe_double(sys, prob, pt, T, bi, out, settings, p_range, depth):
    """Switch at this period doubling if the cascade is followed this deep and the
    branch has not used its switches (``doublings_per_branch``)."""
    if not (settings.double_period and depth < settings.max_doublings):
        return
    done = out.switched.get(bi, 0)
    if settings.doublings_per_branch is None or done < settings.doublings_per_branch:
        out.switched[bi] = done + 1
        _double(sys, prob, pt, T, out, settings, p_range, depth)
    else:
        out.messages.append(f"period doubling at {_where(sys, pt.p)}: located, not "
                            f"switched (doublings_per_branch = "
                            f"{settings.doublings_per_branch})")


def _double(sys, prob, pt, T, out, settings, p_range, depth):
    """Switch onto the period-doubled branch at a located PD point and follow it.

    The doubled orbit solves the fixed-period problem on 2T, where the old orbit (run
    twice) is a solution too: the two branches cross at the PD point. Its first point is
    found by :func:`drill_sim.continuation.switch_branch`: from x_pd + h v (v the
    eigenvector of the multiplier -1 of the monodromy matrix, period 2T) on the
    hyperplane through that predictor orthogonal to the old branch's tangent and to the
    phase shift along the old orbit, so Newton cannot fall back onto the old branch; a
    point that already closes after half its period (the old orbit) is refused and the
    next step h tried."""
    if prob.stick:
        _follow_doubled_stick(sys, pt, out)
        return
    model = sys.model(pt.p)
    n = prob.idx.size
    w, V = np.linalg.eig(prob.monodromy(pt.J))
    k = int(np.argmin(np.abs(w + 1.0)))
    v = np.real(V[:, k])
    x_pd = np.array(pt.X[:-2], float)
    base = prob.state_of(pt.X)
    doubled = make_problem(model, sys, base, 2 * T, "period", sys.parameter,
                           jacobian=settings.jacobian)
    doubled.p_name = sys.parameter
    doubled.set_reference(x_pd, pt.p)
    scale = _scale(doubled, model, settings, pt.p)
    X2 = np.concatenate([x_pd, [2 * T, pt.p]])
    t_old = np.array(pt.tangent, float)          # old branch, scaled (x, T, p)
    t_old[n] *= 2.0                              # ... on twice the period
    t_old /= np.linalg.norm(t_old)
    direction = np.concatenate([v / scale[:n], [0.0, 0.0]])
    phase = np.concatenate([doubled.f_ref * scale[:n], [0.0, 0.0]])   # f, scaled

    def not_old(cand):
        # the old orbit closes after half the period: |phi_{T2/2}(x) - x| ~ Newton's tol
        x, T2, p = cand.X[:-2], float(cand.X[-2]), float(cand.X[-1])
        half = sys(p).run(doubled.lift(x, p), 0.5 * T2)
        gap = np.linalg.norm((half.y[prob.idx] - x) / scale[:n])
        return gap > 1e-5 * max(1.0, float(np.linalg.norm(x / scale[:n])))

    cs = ContinuationSettings(max_iter=10)
    where = _where(sys, pt.p)
    try:
        first = switch_branch(doubled, X2, t_old, direction, scale=scale, exclude=(phase,),
                              accept=not_old, settings=cs)
    except BranchSwitchError as exc:
        out.messages.append(f"switching onto the doubled branch at {where} failed: {exc}")
        return
    state1 = doubled.state_of(first.X)
    guess = OrbitGuess(first.p, state1, float(first.X[-2]), "period_doubling",
                       tangent=first.tangent * scale, base=base, section="period")
    out.messages.append(f"period doubling at {where}: switched onto the doubled branch "
                        f"(period {guess.period:.6g} s) at {_where(sys, first.p)}")
    n_before = len(out.branches)
    try:
        _follow(sys, guess, +1, p_range, settings, out, depth + 1)
    except ShootingError as exc:
        out.messages.append(f"the doubled branch from {where} failed: {exc}")
    for b in out.branches[n_before:]:
        b.origin = "period_doubling"


def _follow_doubled_stick(sys, pt, out):
    out.messages.append(f"period doubling of a stick-slip orbit at {_where(sys, pt.p)}: "
                        "doubled branch on the stick-onset section with two returns is not "
                        "followed")


def _switch(sys, prob, last, res, section, approach, settings, out, bi, p_range):
    """Restart with the other section from the grazing orbit at the end of a segment.

    Orbit without stick -> stick-slip: fixed-p shooting on the stick-onset section from
    the grazing orbit's touch point at p_g -+ dp (only stick-slip orbits solve it).
    Stick-slip -> without stick: the same orbit continued with fixed-period shooting
    through the grazing (that formulation holds both signatures); its first orbit without
    stick starts the new segment. Returns (section, state, guess, direction, tangent)."""
    p_g = last.p
    model = sys.model(p_g)
    flow = sys(p_g)
    state_g = prob.state_of(last.X)
    T_g = prob.period_of(last.X, last.info)
    prof = orbit_profile(flow, state_g, T_g)
    new_section = "period" if section == "stick_onset" else "stick_onset"
    data = {"period": T_g, "omega_l_min": prof.omega_l_min,
            "stick_duration": prof.stick_duration, "from": section, "to": new_section}
    out.bifurcations.append(Bifurcation("grazing", p_g, branch=bi, parameter=sys.parameter,
                                        state=state_g, data=data))
    run = flow.run(state_g, T_g, dense=True)
    t = np.linspace(0.0, T_g, 4001)
    Y, _ = run.simulator.sample(t)
    if new_section == "period":
        i = int(np.argmax(Y[:, model.OMEGA_L]))
        start = Y[i].copy()
        start[model.THETA_U] = 0.0
        # finite differences here: the run goes through the grazing, where the flow is
        # not differentiable; the differences straddle it like a secant, the
        # variational equations see one side only and Newton stalls
        through = make_problem(model, sys, start, T_g, "period", sys.parameter,
                               jacobian="fd")
        through.p_name = sys.parameter
        wrapped = _Wrapped(through)
        scale = _scale(through, model, settings, p_g)
        X0 = through.unknowns(start, T_g, p_g)
        cs = ContinuationSettings(ds=1e-3, ds_max=0.05, ds_min=settings.ds_min,
                                  max_points=40)
        try:
            r = continue_branch(wrapped, X0, scale=scale, direction=approach,
                                p_range=p_range, settings=cs)
        except (ConvergenceError, EvaluationError) as exc:
            out.messages.append(f"grazing at {_where(sys, p_g)}: the fixed-period section "
                                f"does not take over ({exc}); the branch ends there")
            return None
        if r.beyond is None or not r.stop.startswith("boundary"):
            out.messages.append(f"grazing at {_where(sys, p_g)}: no orbit without stick "
                                f"next to it ({r.stop}); the branch ends there")
            return None
        Xb = r.beyond
        p1 = float(Xb[-1])
        st = through.state_of(Xb)
        T1 = float(Xb[-2])
        # leave the grazing orbit along the new branch: its tangent at the first orbit
        # without stick, pointing away from the last orbit with stick
        d = (Xb - r.boundary.X) / scale
        Fb, info_b = through.evaluate(Xb)
        tb = null_vector(through.jacobian(Xb, Fb, info_b) * scale, d)
        out.messages.append(f"grazing at {_where(sys, p_g)}: continuing without stick "
                            f"(fixed-period section) from {_where(sys, p1)}")
        return "period", st, OrbitGuess(p1, st, T1, "grazing", section="period"), \
            1.0, tb * scale
    i = int(np.argmin(Y[:, model.OMEGA_L]))
    guess_state = Y[i].copy()
    guess_state[model.OMEGA_L] = 0.0
    guess_state[model.THETA_U] = 0.0
    dp = max(1e-6 * max(1.0, abs(p_g)), 20 * abs(last.X[-1] - res.points[-2].X[-1])
             if len(res.points) > 1 else 1e-4)
    dp = min(dp, 1e-3 * max(1.0, abs(p_g)))
    for sense in (-approach, approach):
        p1 = p_g + sense * dp
        if not p_range[0] <= p1 <= p_range[1]:
            continue
        newprob = make_problem(sys.model(p1), sys, guess_state, T_g, new_section,
                               sys.parameter, jacobian=settings.jacobian)
        X0 = newprob.unknowns(guess_state, T_g, p1)
        row = np.eye(X0.size)[-1]
        try:
            X, F, info, _ = newton(newprob, X0, row, row @ X0, np.ones(X0.size),
                                   ContinuationSettings(max_iter=10))
        except (ConvergenceError, EvaluationError):
            continue
        st = newprob.state_of(X)
        d = np.linalg.norm((st - guess_state)[newprob.idx] / model.state_scale()[newprob.idx])
        if d > 0.2 * max(1.0, np.linalg.norm(guess_state[newprob.idx])):
            continue
        T1 = newprob.period_of(X, info)
        out.messages.append(f"grazing at {_where(sys, p_g)}: continuing with the "
                            f"stick-onset section towards "
                            f"{'increasing' if sense > 0 else 'decreasing'} p")
        return new_section, st, OrbitGuess(p1, st, T1, "grazing", section=new_section), \
            sense, None
    out.messages.append(f"grazing at {_where(sys, p_g)}: no orbit with the {new_section} "
                        "section next to it; the branch ends there")
    return None
