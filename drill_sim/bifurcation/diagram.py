"""The bifurcation diagram: equilibrium and periodic branches, bifurcation points, markers.

:func:`compute_diagram` assembles

1. the equilibrium branches over the parameter (:mod:`drill_sim.equilibria.branches`):
   the stuck rig (4.14)/(5.5) as branch e1, the rotating equilibria split at their Hopf
   points and folds into e2, e3, ... (figures 4.7, 5.3), Hopf points classified by the
   first Lyapunov coefficient;
2. the periodic branches (:mod:`drill_sim.periodic.branches`, shooting + pseudo-arclength)
   started from every Hopf point and from orbits the simulator settles on where no
   stable equilibrium exists, with their folds, period doublings, Neimark-Sacker points,
   grazings and discontinuous folds; a branch ends before it repeats orbits already found
   (:mod:`drill_sim.periodic.retrace`), and a segment found to retrace a kept one is dropped;
3. the analytic markers (:mod:`drill_sim.equilibria.markers`).

Labels follow figures 4.9 and 5.6: Hopf points B, C, F, G, ...; the other points of the
friction- and coupling-induced branches D, E, H, ... in order of the parameter;
periodic branches p1, p2, ... in the order found.

``drill-sim bifurcation`` (:mod:`drill_sim.cli.bifurcation`) writes :meth:`Diagram.to_dict`
as JSON and the plot of :mod:`drill_sim.bifurcation.plot`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from drill_sim.continuation import bifurcation_types
from drill_sim.continuation.results import Bifurcation, Branch, BranchPoint
from drill_sim.equilibria.branches import (
    BranchError,
    EquilibriumAnalysis,
    check_parameter,
    parameter_branches,
    voltage_branches,
)
from drill_sim.equilibria.markers import markers
from drill_sim.equilibria.points import equilibrium_set
from drill_sim.model.parameters import ParameterError, RigParameters, parse_override
from drill_sim.periodic.retrace import runs_onto

HOPF_LETTERS = "BCFGJKNOQRTU"
OTHER_LETTERS = "DEHILMPSVWXYZ"
#: periodic folds this close to a Hopf point (relative to the range) are the double
#: multiplier 1 of the vanishing orbit there, not folds
HOPF_FOLD_GAP = 1e-5


class DiagramError(ValueError):
    """The diagram cannot be computed as asked; the message says what and where."""


@dataclass
class Diagram:
    """A bifurcation diagram over ``parameter`` (u in V, or a parameter at voltage ``u``)."""

    parameter: str
    p_range: tuple[float, float]
    model: str
    u: float | None = None
    branches: list[Branch] = field(default_factory=list)
    bifurcations: list[Bifurcation] = field(default_factory=list)
    markers: dict = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)
    settings: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"parameter": self.parameter, "range": list(self.p_range),
                "model": self.model, "voltage": self.u,
                "branches": [b.to_dict() for b in self.branches],
                "bifurcations": [b.to_dict() for b in self.bifurcations],
                "markers": self.markers, "messages": list(self.messages),
                "settings": self.settings}

    def hopf_points(self) -> list[Bifurcation]:
        return [b for b in self.bifurcations if b.type == "hopf"]

    def of_type(self, kind: str) -> list[Bifurcation]:
        return [b for b in self.bifurcations if b.type == kind]


# ------------------------------------------------------------------ equilibrium branches
def _equilibrium_part(analysis: EquilibriumAnalysis, params: RigParameters, parameter: str,
                      u_fixed: float | None) -> tuple[list[Branch], list[Bifurcation], list]:
    """Branch objects split at the events, the equilibrium bifurcations, and the Hopf
    events (for starting periodic branches)."""
    branches: list[Branch] = []
    bifs: list[Bifurcation] = []
    hopf_starts = []
    if analysis.stuck is not None:
        lo, hi = analysis.stuck
        pts = []
        for v in np.linspace(lo, hi, 21):
            prm = params if parameter == "u" else dataclasses.replace(params, **{parameter: v})
            u = v if parameter == "u" else u_fixed
            rest = equilibrium_set(prm, u)
            state = np.zeros(8 if prm.model == "full" else 4)
            state[1] = 0.5 * (rest.alpha_min + rest.alpha_max)   # middle of the set (4.14)
            pts.append(BranchPoint(p=float(v), state=state, stable=True, omega_l_max=0.0,
                                   omega_l_min=0.0))
        branches.append(Branch("equilibrium", parameter, pts, label="e1", origin="analytic",
                               end="u_Ep (4.7): the set shrinks to one point"
                               if parameter == "u" and hi == params.u_Ep
                               else "edge of the stuck rig's set (4.14)"))
    for curve, events in zip(analysis.curves, analysis.events, strict=True):
        sv = curve.s
        # cut the curve (in its own sample order) at the samples nearest to each event
        cut = sorted({int(np.argmin(np.abs(sv - e.s))) for e in events} - {0, len(sv) - 1})
        bounds = [0] + cut + [len(sv) - 1]
        first = len(branches)
        seg_ends = []
        stable = curve.stable
        for i0, i1 in zip(bounds[:-1], bounds[1:], strict=True):
            sel = np.arange(i0, i1 + 1)
            if sel.size < 2:
                continue
            seg_ends.append(float(sv[i1]))
            pts = [BranchPoint(p=float(curve.p[i]), state=curve.states[i],
                               stable=bool(stable[i]),
                               omega_l_max=float(curve.omega[i]),
                               omega_l_min=float(curve.omega[i]), r_max=float(curve.r[i]),
                               r_min=float(curve.r[i]), eigenvalues=curve.eigenvalues[i])
                   for i in sel]
            # the interior decides the stability of a segment (its ends are critical)
            mid = pts[len(pts) // 2].stable
            branches.append(Branch("equilibrium", parameter, pts,
                                   label=f"e{len(branches) + 1}", origin="analytic",
                                   end="stable" if mid else "unstable"))
        for e in events:
            # index of the segment that ends at the event
            k = int(np.argmin(np.abs(np.array(seg_ends) - e.s)))
            bi = first + k if first + k < len(branches) else None
            if e.type == "hopf":
                h = e.hopf
                bifs.append(Bifurcation("hopf", e.p, subtype=h.subtype, branch=bi,
                                        parameter=parameter, state=e.state,
                                        data={"omega": h.omega, "period": h.period,
                                              "l1": h.l1, "omega_eq": e.omega_eq,
                                              "kind": "equilibrium",
                                              "eigenvector": [[float(z.real), float(z.imag)]
                                                              for z in h.q]}))
                hopf_starts.append((e, bifs[-1]))
            else:
                # a fold, or any other registered type found on an equilibrium curve:
                # its recorded fields (a "subtype" among them) go to the JSON as they are
                extra = dict(e.data)
                bifs.append(Bifurcation(e.type, e.p,
                                        subtype=extra.pop("subtype", "equilibrium"),
                                        branch=bi, parameter=parameter, state=e.state,
                                        data={"omega_eq": e.omega_eq, "kind": "equilibrium",
                                              **extra}))
    return branches, bifs, hopf_starts


# ------------------------------------------------------------------ periodic branches
def _profile(b: Branch) -> np.ndarray:
    cols = [b.array("p"), b.array("omega_l_max"), b.array("omega_l_min"), b.array("period")]
    return np.stack(cols, axis=1)


def _covered(new: Branch, kept: list[Branch], span: float, tol: float = 2e-3) -> np.ndarray:
    """Which points of ``new`` lie on a kept periodic branch (distance to its polyline in
    (p/span, omega_l max, omega_l min, period) relative units below ``tol``)."""
    P = _profile(new)
    out = np.zeros(len(P), bool)
    if not kept or not len(P):
        return out
    wscale = max(1.0, float(np.nanmax(np.abs(P[:, 1]))))
    sc = np.array([max(span, 1e-12), wscale, wscale, max(1.0, float(np.nanmax(P[:, 3])))])
    Pn = np.nan_to_num(P / sc)
    for b in kept:
        Q = np.nan_to_num(_profile(b) / sc)
        if len(Q) < 2:
            continue
        A, B = Q[:-1], Q[1:]
        d = B - A
        L = np.maximum(np.sum(d * d, axis=1), 1e-300)
        t = np.clip(np.einsum("ijk,jk->ij", Pn[:, None, :] - A[None], d) / L, 0.0, 1.0)
        near = A[None] + t[..., None] * d[None]
        dist = np.sqrt(np.min(np.sum((Pn[:, None, :] - near) ** 2, axis=2), axis=1))
        out |= dist < tol
    return out


#: integrator rtol of the full model's shooting runs in the diagram (see below)
FULL_RTOL = 1e-8


def default_periodic_settings(model: str = "torsional"):
    """The diagram's continuation settings: 400 points per segment, three segments (B ->
    D -> E -> C of figure 4.9), the period-doubling cascade followed two levels deep
    (period 4), each doubled branch up to its own doubling.

    For the full model the cascade is followed from the first period doubling of each
    branch only (p4 folds back and forth through four PDs between 8.74 and 8.84 V; the
    later ones are located and listed, not switched onto), the step grows after up to 5
    corrector iterations (of at most 8), so one segment covers the cascade and its folds,
    and the shooting runs use rtol ``FULL_RTOL`` (1e-8), which locates the same period
    doublings as 1e-10 to 1e-7 V in less time (docs/performance.md;
    ``bench/bench_full_periodic.py`` compares the settings). The torsional diagram keeps
    the default steps: with longer ones its p2 has so few points that the orbit simulated
    at 0.93 V is no longer recognised as lying on it and is continued again."""
    from drill_sim.periodic.branches import PeriodicSettings

    longer = ({"easy": 5, "max_iter": 8, "doublings_per_branch": 1, "rtol": FULL_RTOL}
              if model == "full" else {})
    return PeriodicSettings(max_points=400, max_segments=3, max_doublings=2,
                            doubled_to_doubling=True, **longer)


@dataclass
class PeriodicJob:
    """One start of periodic branches: a Hopf point or a simulated orbit.

    ``kind`` "hopf" (``hopf``: (state, q, omega, period, omega_eq) of the Hopf point at
    ``p``) or "simulation" (the orbit the simulator settles on from rest at ``p``)."""

    kind: str
    p: float
    text: str
    hopf: tuple | None = None


@dataclass
class JobResult:
    """What one job gave: the continuation result, or why it stopped before (``skipped``:
    the start lies on a branch of an earlier job; ``error``: shooting failed), the guess
    of a simulation start, and the job's wall and CPU seconds and flow runs."""

    result: object = None
    guess: object = None
    skipped: str = ""
    error: str = ""
    no_start: str = ""
    seconds: float = 0.0
    cpu: float = 0.0
    runs: int = 0
    given: int = 0           #: how many branches of earlier jobs the job knew


def _job_precheck(job: PeriodicJob, guess, kept: list[Branch], span: float) -> str:
    """Why ``job`` need not run given the branches ``kept`` so far ('' if it must)."""
    if job.kind == "hopf":
        state, q, omega, period, omega_eq = job.hopf
        ev = _HopfAt(job.p, period, omega_eq)
        if _reached(kept, ev, span) is not None:
            return (f"the periodic branch born at the {job.text} was reached from another "
                    "start already: not started again")
        return ""
    if guess is not None and _guess_on(kept, guess, span):
        return f"the orbit simulated at {job.text} lies on a branch already found"
    return ""


@dataclass
class _HopfAt:
    """The parts of a Hopf event :func:`_reached` looks at."""

    p: float
    period: float
    omega_eq: float

    @property
    def hopf(self):
        return self


def run_periodic_job(params, parameter, p_range, u, settings, job: PeriodicJob,
                     kept: list[Branch]) -> JobResult:
    """Run one start (in this process or a worker): skipped if the branches ``kept`` of
    the jobs before it already cover it (a prefix of what the serial run would know, so
    a skip here is a skip there too)."""
    import time

    from drill_sim.periodic.branches import (
        ShootingError,
        continue_periodic,
        orbit_from_simulation,
    )
    from drill_sim.periodic.shooting import Flow

    t0, c0, n0 = time.perf_counter(), time.process_time(), Flow.total_runs()
    out = JobResult(given=len(kept))
    span = p_range[1] - p_range[0]
    out.skipped = _job_precheck(job, None, kept, span)
    if not out.skipped:
        try:
            if job.kind == "hopf":
                out.result = _from_hopf(params, parameter, p_range, u, settings, job, kept)
                guess = None
            else:
                try:
                    guess = out.guess = orbit_from_simulation(params, job.p,
                                                              parameter=parameter, u=u)
                except ShootingError as exc:
                    out.no_start = str(exc)
                    guess = None
                if guess is not None:
                    out.skipped = _job_precheck(job, guess, kept, span)
            if guess is not None and not out.skipped:
                out.result = continue_periodic(params, guess, parameter=parameter,
                                               p_range=p_range, u=u, settings=settings,
                                               known=kept)
        except ShootingError as exc:
            out.error = str(exc)
    out.seconds = time.perf_counter() - t0
    out.cpu = time.process_time() - c0
    out.runs = Flow.total_runs() - n0
    return out


def _from_hopf(params, parameter, p_range, u, settings, job: PeriodicJob, known=()):
    """The periodic branch born at a Hopf point, started at the default amplitude of
    :func:`~drill_sim.periodic.branches.orbit_from_hopf` and, if shooting does not
    converge there (the full model's F: 2 % of omega_l is too far from the small
    orbits), at 1/10 and 1/100 of it."""
    from drill_sim.periodic.branches import ShootingError, continue_periodic, orbit_from_hopf

    state, q, omega, _, omega_eq = job.hopf
    a0 = max(0.02 * abs(omega_eq), 1e-3)
    for k, amplitude in enumerate((None, 0.1 * a0, 0.01 * a0)):
        guess = orbit_from_hopf(params, job.p, state, q, omega, parameter=parameter, u=u,
                                amplitude=amplitude)
        try:
            return continue_periodic(params, guess, parameter=parameter, p_range=p_range,
                                     u=u, settings=settings, known=known)
        except ShootingError:
            if k == 2:
                raise
    return None


def _pool_context(mp):
    """fork (workers start at once, with this process's modules and loaded kernel) from a
    single-threaded process; forkserver from one with other threads (a ROS node's, a
    test runner's): a fork copies only the calling thread, and an object another
    thread was changing at that moment can crash the worker (seen: a segfault in the
    worker's garbage collector, in a pytest process that had run ROS nodes)."""
    import threading

    return mp.get_context("fork" if threading.active_count() == 1 else "forkserver")


def _run_jobs(run, jobs: list[PeriodicJob], merge, workers: int, progress=None) -> None:
    """Run ``run(job, kept_prefix)`` for every job and ``merge(i, result)`` them in job
    order, so the diagram does not depend on which job finishes first.

    ``workers`` > 1: a process pool; each job is given the branches merged so far (the
    jobs before it that are done), and its result is checked again at its merge against
    all jobs before it (``merge`` does that: a job that ran onto, or started on, a branch
    of an earlier job it was not given is computed again knowing it, since its branches
    end there, :mod:`drill_sim.periodic.retrace`), so the diagram is the serial one
    whatever the order the jobs start in. They start with the Hopf points of the highest
    parameter value (the coupling-induced branches of the full model with their folds
    and cascades are the longest jobs; starting them first balances the pool), then the
    simulated orbits. With one worker the jobs run here, one after the other, each
    knowing all jobs before it. ``progress(job, result)`` is called as each job ends."""
    progress = progress or (lambda job, result: None)
    if workers <= 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs):
            r = run(job, merge.kept())
            progress(job, r)
            merge(i, r)
        return
    import concurrent.futures as cf
    import multiprocessing as mp

    results: dict[int, JobResult] = {}
    pending: dict = {}
    order = sorted(range(len(jobs)), key=lambda i: (jobs[i].kind != "hopf", -jobs[i].p))
    nxt = merged = 0
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=_pool_context(mp)) as pool:
        while merged < len(jobs):
            while nxt < len(jobs) and len(pending) < workers:
                i = order[nxt]
                # the merged jobs all come before job i (it is not merged yet)
                pending[pool.submit(run, jobs[i], merge.kept())] = i
                nxt += 1
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for f in done:
                i = pending.pop(f)
                results[i] = f.result()
                progress(jobs[i], results[i])
            while merged in results:
                merge(merged, results.pop(merged))
                merged += 1


def _periodic_part(params, parameter, p_range, u, hopf_starts, eq_branches, settings,
                   simulate, messages, strict=False, starts=(), workers=1, timings=None,
                   progress=None):
    import functools

    # three segments follow B -> D -> E -> C of figure 4.9; more would retrace them
    settings = settings or default_periodic_settings(params.model)
    span = p_range[1] - p_range[0]
    kept: list[Branch] = []
    bifs: list[Bifurcation] = []

    def where(p):
        return f"u = {p:.6g} V" if parameter == "u" else f"{parameter} = {p:.6g} (u = {u} V)"

    def absorb(result, origin_text):
        index = {}
        for i, b in enumerate(result.branches):
            if len(b.points) < 2:
                continue
            cov = _covered(b, kept, span)
            if cov.mean() >= 0.8:
                messages.append(f"periodic branch from {origin_text}: segment {i} "
                                f"({len(b.points)} points) retraces a branch already found")
                continue
            # drop a covered head or tail (keep one covered point to join the branches)
            lo, hi = 0, len(b.points)
            while lo < hi - 2 and cov[lo + 1]:
                lo += 1
            while hi > lo + 2 and cov[hi - 2]:
                hi -= 1
            if (lo, hi) != (0, len(b.points)):
                b.points = b.points[lo:hi]
            index[i] = len(kept)
            kept.append(b)
        for bf in result.bifurcations:
            bf.parameter = parameter
            bf.data.setdefault("kind", "periodic")
            bf.branch = index.get(bf.branch) if bf.branch is not None else None
            if bf.branch is None:
                bf.branch = _nearest_branch(kept, bf.p)
            if isinstance(bf.data.get("branches"), list):
                bf.data["branches"] = [index.get(j) for j in bf.data["branches"]]
            bifs.append(bf)
        messages.extend(f"{origin_text}: {m}" for m in result.messages)
        _merge_two_directions(kept, list(index.values()), bifs)

    def failed(text, exc):
        msg = f"periodic branch from the {text} not computed: {exc}"
        if strict:
            raise DiagramError(msg) from None
        messages.append(msg)

    jobs = []
    for event, hopf_bif in hopf_starts:
        text = f"Hopf point {hopf_bif.label or ''} at {where(event.p)}".replace("  ", " ")
        jobs.append(PeriodicJob("hopf", event.p, text,
                                (event.state, event.hopf.q, event.hopf.omega,
                                 event.hopf.period, event.omega_eq)))
    sim_at = list(starts) + (_simulation_starts(eq_branches, p_range) if simulate else [])
    jobs += [PeriodicJob("simulation", p_sim, where(p_sim)) for p_sim in sim_at]

    def merge(i, r: JobResult):
        job = jobs[i]
        label = f"the {job.text}" if job.kind == "hopf" else \
            f"the orbit simulated at {job.text}"
        n_before = len(kept)
        skipped = r.skipped or _job_precheck(job, r.guess, kept, span)
        if (not skipped and r.result is not None and r.given < len(kept)
                and runs_onto(r.result.branches, kept[r.given:], span)):
            # run beside jobs before it, it ran onto (or started on) one of their branches
            # it did not know: computed again knowing them, as the serial run does
            r = run(job, list(kept))
            skipped = r.skipped
        if job.kind == "simulation" and r.no_start:
            messages.append(f"no periodic start from a simulation at {job.text}: "
                            f"{r.no_start}")
        elif skipped:
            messages.append(skipped)
        elif r.error:
            failed(job.text if job.kind == "hopf" else f"orbit simulated at {job.text}",
                   r.error)
        elif r.result is not None:
            absorb(r.result, label)
        if timings is not None:
            timings.append({"start": label, "seconds": round(r.seconds, 3),
                            "cpu": round(r.cpu, 3), "runs": r.runs,
                            "branches": len(kept) - n_before,
                            "points": sum(len(b.points) for b in kept[n_before:]),
                            "outcome": ("skipped" if skipped else "failed" if r.error
                                        else "no start" if r.no_start else "computed")})

    merge.kept = lambda: list(kept)
    run = functools.partial(run_periodic_job, params, parameter, p_range, u, settings)
    _run_jobs(run, jobs, merge, workers, progress)
    return kept, bifs


def _merge_two_directions(kept: list[Branch], new: list[int], bifs) -> None:
    """A simulated start is continued both ways: two branches leaving the same orbit.
    Join them into one (the decreasing-p part reversed in front)."""
    sims = [i for i in new if kept[i].origin == "simulation"]
    if len(sims) != 2:
        return
    i, j = sims
    a, b = kept[i], kept[j]
    if np.max(np.abs(np.asarray(a.points[0].state) - np.asarray(b.points[0].state))) > 1e-9:
        return
    if a.points[-1].p > b.points[-1].p:
        a, b = b, a
    joined = Branch("periodic", a.parameter, a.points[::-1] + b.points[1:], origin="simulation",
                    end=f"{a.end} / {b.end}")
    keep, drop = min(i, j), max(i, j)
    kept[keep] = joined
    del kept[drop]
    for bf in bifs:
        if bf.branch in (i, j):
            bf.branch = keep
        elif bf.branch is not None and bf.branch > drop:
            bf.branch -= 1


def _nearest_branch(kept: list[Branch], p: float) -> int | None:
    """The kept periodic branch with a point nearest to parameter value p."""
    best, best_d = None, math.inf
    for i, b in enumerate(kept):
        d = float(np.min(np.abs(b.array("p") - p))) if b.points else math.inf
        if d < best_d:
            best, best_d = i, d
    return best


def _simulation_starts(eq_branches: list[Branch], p_range) -> list[float]:
    """Parameter values inside every stretch where no equilibrium is stable: there the
    simulator must settle on an orbit (or worse) from rest."""
    a, b = p_range
    grid = np.linspace(a, b, 401)
    stable_any = np.zeros(grid.size, bool)
    exists = np.zeros(grid.size, bool)
    for br in eq_branches:
        p = br.array("p")
        st = np.array([pt.stable for pt in br.points])
        for i in range(len(p) - 1):
            lo, hi = sorted((p[i], p[i + 1]))
            inside = (grid >= lo) & (grid <= hi)
            exists |= inside
            if st[i] and st[i + 1]:
                stable_any |= inside
    bad = exists & ~stable_any
    starts = []
    i = 0
    while i < grid.size:
        if bad[i]:
            j = i
            while j + 1 < grid.size and bad[j + 1]:
                j += 1
            starts.append(float(0.5 * (grid[i] + grid[j])))
            i = j + 1
        else:
            i += 1
    return starts


def _guess_on(kept: list[Branch], guess, span: float) -> bool:
    """Whether a simulated orbit (p, period) lies on a kept branch: its period, linearly
    interpolated along the branch at the same p, within 1 %."""
    for b in kept:
        p, T = b.array("p"), b.array("period")
        for i in range(len(p) - 1):
            lo, hi = sorted((p[i], p[i + 1]))
            if not lo <= guess.p <= hi or not np.isfinite(T[i] + T[i + 1]):
                continue
            t = 0.0 if hi == lo else (guess.p - p[i]) / (p[i + 1] - p[i])
            if abs(T[i] + t * (T[i + 1] - T[i]) - guess.period) < 0.01 * guess.period:
                return True
    return False


def _reached(kept: list[Branch], event, span: float) -> str | None:
    """The label of a kept branch that already shrinks onto this Hopf point (same p, the
    Hopf period, an amplitude of a few % of omega_eq), else None."""
    T_h = event.hopf.period
    for b in kept:
        for pt in b.points:
            if (abs(pt.p - event.p) < 1e-3 * span and pt.period is not None
                    and abs(pt.period - T_h) < 2e-3 * T_h
                    and pt.omega_l_max - pt.omega_l_min < 0.05 * max(1.0, abs(event.omega_eq))):
                return b.label or "a branch"
    return None


def _discontinuous_folds(branches: list[Branch], bifs: list[Bifurcation], offset: int,
                         messages: list[str]) -> None:
    """A grazing where the branch turns back in p is a discontinuous fold (D, E of figure
    4.9): retype it if the periodic code did not already report one there."""
    for bf in list(bifs):
        if bf.type != "grazing" or bf.branch is None:
            continue
        if any(o.type == "discontinuous_fold" and abs(o.p - bf.p) < 1e-6 * max(1, abs(bf.p))
               for o in bifs):
            bifs.remove(bf)
            continue
        b = branches[bf.branch - offset] if 0 <= bf.branch - offset < len(branches) else None
        nxt = branches[bf.branch - offset + 1] if b is not None and \
            bf.branch - offset + 1 < len(branches) else None
        if b is None or nxt is None or len(b.points) < 2 or len(nxt.points) < 2:
            continue
        into = np.sign(b.points[-1].p - b.points[-2].p)
        out = np.sign(nxt.points[1].p - nxt.points[0].p)
        if abs(nxt.points[0].p - bf.p) < 1e-3 * max(1.0, abs(bf.p)) and into * out < 0:
            bf.type = "discontinuous_fold"
            bf.subtype = "grazing"


def _dedupe(bifs: list[Bifurcation], span: float, messages: list[str]) -> list[Bifurcation]:
    """Drop repeats (same type within 1e-5 of the range), periodic folds at a Hopf point
    (the vanishing orbit's double multiplier 1 there), grazings that are a discontinuous
    fold, and periodic turning points without a multiplier near +1 (a smooth fold has one;
    without it the turn is the nonsmooth one next to a grazing, reported as such)."""
    out: list[Bifurcation] = []
    tol = 1e-5 * max(span, 1e-12)
    hopf = [b.p for b in bifs if b.type == "hopf"]
    dfold = [b.p for b in bifs if b.type == "discontinuous_fold"]
    for b in sorted(bifs, key=lambda x: x.p):
        periodic_fold = b.type == "fold" and b.data.get("kind") == "periodic"
        if periodic_fold and any(abs(b.p - h) < HOPF_FOLD_GAP * max(span, 1e-12)
                                 for h in hopf):
            continue
        if periodic_fold and abs(float(b.data.get("multiplier", 1.0)) - 1.0) > 0.1:
            messages.append(f"turning point of a periodic branch at {b.parameter} = "
                            f"{b.p:.7g} without a multiplier at +1 (nearest "
                            f"{float(b.data.get('multiplier')):.3g}): not a smooth fold, "
                            "dropped")
            continue
        if b.type == "grazing" and any(abs(b.p - d) < tol for d in dfold):
            continue
        if any(o.type == b.type and abs(o.p - b.p) < tol for o in out):
            continue
        out.append(b)
    return out


def _label(bifs: list[Bifurcation], hopf_before: int = 0) -> None:
    """Letters as in figures 4.9/5.6: Hopf points B, C, F, G, ... (``hopf_before``: Hopf
    points below the range, so a partial diagram keeps the letters); discontinuous folds
    D, E, then smooth folds of periodic branches H, ...; the rest numbered (PD1, ...).
    Each type's rank and prefix are registered in
    :mod:`drill_sim.continuation.bifurcation_types`."""
    hopf = iter(HOPF_LETTERS[hopf_before:])
    other = iter(OTHER_LETTERS)
    counts: dict[str, int] = {}

    def rank(x):
        side = 0 if x.data.get("omega_eq", x.p) >= 0 else 1   # forward rotation first
        return (bifurcation_types.get(x.type).label_rank(x), side, abs(x.p))

    for b in sorted(bifs, key=rank):
        r = rank(b)[0]
        if r == 0:
            b.label = next(hopf, "")
        elif r in (1, 2):
            b.label = next(other, "")
        else:
            key = bifurcation_types.get(b.type).prefix
            counts[key] = counts.get(key, 0) + 1
            b.label = f"{key}{counts[key]}"


# ------------------------------------------------------------------ entry point
def compute_diagram(params: RigParameters, parameter: str = "u",
                    p_range: tuple[float, float] = (0.0, 5.0), *, u: float | None = None,
                    periodic: bool = True, simulate: bool = True, settings=None,
                    n_samples: int = 800, strict: bool = False,
                    starts: tuple[float, ...] = (), workers: int = 1,
                    progress=None) -> Diagram:
    """The bifurcation diagram over ``parameter`` in ``p_range`` (module doc).

    ``parameter``: "u" (motor voltage, V) or a :class:`RigParameters` name (``u`` then
    fixes the voltage). ``periodic=False`` gives the equilibrium part only (fast);
    ``simulate``: also start periodic branches from orbits simulated from rest where no
    equilibrium is stable; ``starts``: parameter values where to do so in any case;
    ``settings``: a
    :class:`drill_sim.periodic.branches.PeriodicSettings`. Raises :class:`DiagramError`
    for an unknown parameter, a bad range or a range without any equilibrium; failures
    of single periodic starts are reported in ``messages`` (``strict=True``: raised as
    :class:`DiagramError`, naming the start and where shooting failed).

    ``workers`` > 1 computes the periodic starts (Hopf points, simulated orbits) in a
    pool of that many processes; the result is the same as with one (merged in start
    order, see :func:`_run_jobs`). Each start's wall and CPU time, flow runs, branches
    and outcome are in ``settings["jobs"]``; ``progress(job, result)`` (a
    :class:`PeriodicJob` and its :class:`JobResult`) is called as each start ends.
    """
    try:
        a, b = (float(v) for v in p_range)
    except (TypeError, ValueError):
        raise DiagramError(f"range {p_range!r}: expected two numbers") from None
    if not (math.isfinite(a) and math.isfinite(b)) or not a < b:
        raise DiagramError(f"range [{a:g}, {b:g}]: need two finite numbers A < B")
    try:
        check_parameter(params, parameter)
    except BranchError as exc:
        raise DiagramError(str(exc)) from None
    if parameter != "u":
        if u is None or not math.isfinite(float(u)):
            raise DiagramError(f"continuation in {parameter!r} needs a fixed --voltage "
                               f"(got {u!r})")
        u = float(u)
    messages: list[str] = []
    try:
        tests = bifurcation_types.curve_tests()       # registered equilibrium types
        if parameter == "u":
            analysis = voltage_branches(params, (a, b), n=n_samples, tests=tests)
        else:
            analysis = parameter_branches(params, parameter, (a, b), u, tests=tests)
    except BranchError as exc:
        raise DiagramError(str(exc)) from None
    if not analysis.curves and analysis.stuck is None:
        raise DiagramError(f"no equilibrium for {parameter} in [{a:g}, {b:g}]")
    if parameter == "u" and not analysis.curves:
        messages.append(f"u in [{a:g}, {b:g}] V lies inside the stick range [u_En, u_Ep] = "
                        f"[{params.u_En:.6g}, {params.u_Ep:.6g}] V: only the resting rig")
    messages.extend(analysis.messages)
    branches, bifs, hopf_starts = _equilibrium_part(analysis, params, parameter, u)
    hopf_before = 0
    if parameter == "u" and a > params.u_Ep:
        # keep the letters of the whole diagram (e1 the resting rig, B the first Hopf point)
        below = voltage_branches(params, (params.u_Ep, a), n=n_samples)
        ev = [e for evs in below.events for e in evs if e.p < a]
        hopf_before = sum(e.type == "hopf" for e in ev)
        for i, br in enumerate(branches):
            br.label = f"e{i + 2 + len(ev)}"
    _label(bifs, hopf_before)
    n_eq = len(branches)
    timings: list[dict] = []
    settings = settings or default_periodic_settings(params.model)
    depth = settings.max_doublings if periodic and settings.double_period else 0
    if not (isinstance(workers, int) and workers >= 1):
        raise DiagramError(f"workers {workers!r}: need a whole number >= 1")
    if periodic:
        for v in starts:
            if not a <= float(v) <= b:
                raise DiagramError(f"start {v!r} lies outside the range [{a:g}, {b:g}]")
        per, pbifs = _periodic_part(params, parameter, (a, b), u, hopf_starts, branches,
                                    settings, simulate, messages, strict,
                                    tuple(float(v) for v in starts), workers, timings,
                                    progress)
        for i, br in enumerate(per):
            br.label = f"p{i + 1}"
        for bf in pbifs:
            if bf.branch is not None:
                bf.branch += n_eq
        _discontinuous_folds(per, pbifs, n_eq, messages)
        branches += per
        bifs += pbifs
    bifs = _dedupe(bifs, b - a, messages)
    _label(bifs, hopf_before)
    limit = params.voltage_limit
    if parameter == "u" and (b > limit or a < -limit):
        messages.append(f"the range goes beyond the amplifier's +-{limit:g} V: the diagram "
                        "is that of the model (4.1)/(5.1), not reachable on the rig")
    mk = markers(params).to_dict()
    return Diagram(parameter, (a, b), params.model, u, branches, bifs, mk, messages,
                   {"periodic": periodic, "simulate": simulate, "n_samples": n_samples,
                    "workers": workers, "jobs": timings, "max_doublings": depth})


# ------------------------------------------------------------------ CLI
def parse_variant(text: str) -> dict:
    """``NAME=VALUE[,NAME=VALUE]`` -> overrides (validated names, YAML values)."""
    out = {}
    for item in text.split(","):
        try:
            name, value = parse_override(item.strip())
        except ParameterError as exc:
            raise DiagramError(f"--variant {text!r}: {exc}") from None
        out[name] = value
    return out


def summary(diagram: Diagram) -> list[str]:
    """Lines that say what was found (printed by the CLI)."""
    unit = " V" if diagram.parameter == "u" else ""
    lines = [f"{diagram.model} model, {diagram.parameter} in "
             f"[{diagram.p_range[0]:g}, {diagram.p_range[1]:g}]{unit}: "
             f"{sum(b.kind == 'equilibrium' for b in diagram.branches)} equilibrium and "
             f"{sum(b.kind == 'periodic' for b in diagram.branches)} periodic branches"]
    for bf in sorted(diagram.bifurcations, key=lambda x: x.p):
        extra = f" {bf.subtype}" if bf.subtype else ""
        lines.append(f"  {bf.label or '-':>4} {bf.type}{extra} at {diagram.parameter} = "
                     f"{bf.p:.7g}{unit}")
    m = diagram.markers
    keys = [k for k in ("u_Ep", "u_En", "d_min", "u_s1", "u_s2", "u_g1", "u_g2", "omega_c",
                        "r_c", "u_cc") if m.get(k) is not None]
    lines.append("  markers: " + ", ".join(f"{k} = {m[k]:.6g}" for k in keys))
    if diagram.settings.get("periodic"):
        depth = diagram.settings.get("max_doublings", 0)
        lines.append(f"  period-doubling cascades followed {depth} levels deep (up to period "
                     f"{2 ** depth} orbits; deeper doublings located, not switched onto)")
    for job in diagram.settings.get("jobs", []):
        lines.append(f"  start {job['start']}: {job['outcome']}, {job['branches']} branches, "
                     f"{job['points']} points, {job['runs']} flow runs, "
                     f"{job['seconds']:.1f} s wall, {job['cpu']:.1f} s CPU")
    return lines
