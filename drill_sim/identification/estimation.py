"""Parameter estimation from records: nonlinear least squares (thesis section 3.3).

The model is simulated with the measured voltage and its output compared with the
measured signals; ``scipy.optimize.least_squares`` minimises the performance index
(3.21) with each signal weighted by the inverse of its measured variance (so that for
one signal it is (3.27), (3.32) or (3.35) up to a constant). Parameters are scaled by
their start values and bounded by physical positivity. The quality of a fit is the
R^2 criterion (3.22) per signal; standard errors come from the Jacobian at the optimum,
cov = s^2 (J^T J)^-1 with s^2 the residual variance (nominal: they assume white,
independent errors, which quantisation and model error are not).

Which experiment, model, signal and parameters: :mod:`drill_sim.identification.stages`.

A fit that ends on the iteration limit, with a parameter on a bound, with parameters
that the data cannot tell apart, or with an R^2 below ``r2_min`` is reported as not
converged (``FitResult.converged`` False with the reasons); ``drill-sim estimate``
then writes no parameter file.

The staged recipe from the command line (records of the virtual rig; a real rig's
records, CSV or bags, take the place of the ``simulate`` lines)::

    drill-sim excitation --kind quasi-random --duration 60 --seed 1 --output q.csv
    drill-sim excitation --kind validation --duration 60 --seed 2 --output v.csv
    # 1. upper disc alone (string cut: no torque through it)
    drill-sim simulate --config torsional --set k_theta=1e-9 --schedule q.csv \
        --duration 60 --sensors --rate 1000 --output upper.csv
    drill-sim estimate --csv upper.csv --config torsional --stage upper \
        --set k_m=4.0 --set T_su=0.42 --set dT_su=0 --set b_u=2.2 --set db_u=0 \
        --output upper.yaml
    # 2. string connected, lower disc fixed laterally, brake off (bearings only)
    drill-sim simulate --config torsional --set friction_law=coulomb_viscous \
        --set T_sl=0.0171 --set b_l=0.0092 --schedule q.csv --duration 60 --sensors \
        --rate 1000 --output lower.csv
    drill-sim estimate --csv lower.csv --config torsional --carry upper.yaml --stage lower \
        --set k_theta=0.0801 --set J_A=0.0371 --set T_sla=0.02 --set b_la=0.008 \
        --output lower.yaml
    # 3. brake applied (section 4.1), validated on the second signal
    drill-sim estimate --csv brake.csv --config torsional --carry lower.yaml \
        --stage friction --validate brake_v.csv --output friction.yaml --plot fit.png
    # 4. lower disc released (full model)
    drill-sim estimate --csv lateral.csv --config full --carry friction.yaml \
        --stage lateral --output full_fitted.yaml --json lateral.json

``bench/estimation_recipe.py`` runs the same four stages in-process and prints the
recovered against the true values, R^2 and the time of each stage.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drill_sim.identification.excitation import excitation_order
from drill_sim.identification.stages import (
    FITTABLE,
    LAW_NAMES,
    STAGES,
    TYPICAL,
    UPPER_NAMES,
    EstimationError,
    Stage,
    allowed_names,
    lower_bound,
    signals_for,
    simulate_upper,
    stage_parameters,
)
from drill_sim.measure.sensors import LVDT_CUTOFF_HZ
from drill_sim.model.inputs import InputError, VoltageSchedule
from drill_sim.model.parameters import ParameterError, RigParameters

MIN_DURATION_S = 2.0          # shortest record worth fitting (a few upper time constants)
MIN_SAMPLES_PER_PARAMETER = 20
MIN_EXCITATION_ORDER = 2      # a constant voltage (order 1) excites nothing
DEFAULT_FIT_RATE_HZ = 100.0   # residuals are compared at this rate (the record is decimated)
DEFAULT_RTOL = 1e-8           # simulator tolerance inside the fit (smooth finite differences)
# R^2 (3.22) below which a fit is not accepted, per signal; the thesis reached 0.9991 to
# 1.0000 on the angles and 0.9653 on r with the real rig
DEFAULT_R2_MIN = {"theta_u": 0.999, "theta_l": 0.999, "r": 0.95}
DEFAULT_MAX_ITERATIONS = 60  # least-squares evaluations per horizon (Jacobians not counted)
HORIZON_START_S = 10.0        # first fitting horizon; doubled until the whole record
MAX_RESTARTS = 3
CONDITION_MAX = 1e10          # of the scaled J^T J: beyond it parameters are not identifiable
CORRELATION_MAX = 0.9999      # |correlation| of two estimates beyond which they may not be
RELATIVE_STD_CORRELATED = 1e-3  # ... told apart, if either's std error exceeds this share
RELATIVE_STD_MAX = 0.25       # std error / scale beyond which a parameter is not determined
_PENALTY = 1e3                # residual of an unusable parameter set (per sample)


# ----------------------------------------------------------------------- records
@dataclass
class Record:
    """A measured run: what the rig's sensors read, SI units.

    t (s), u (V), theta_u, theta_l (rad, encoder angles), x0, y0 (m, LVDTs in the fixed
    frame; None if not recorded), omega_u, omega_l (rad/s; None if not recorded).
    """

    t: np.ndarray
    u: np.ndarray
    theta_u: np.ndarray | None = None
    theta_l: np.ndarray | None = None
    x0: np.ndarray | None = None
    y0: np.ndarray | None = None
    omega_u: np.ndarray | None = None
    omega_l: np.ndarray | None = None
    source: str = "<record>"

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    @property
    def rate_hz(self) -> float:
        return (self.t.size - 1) / self.duration if self.duration > 0 else 0.0

    def has(self, signal: str) -> bool:
        if signal == "r":
            return self.x0 is not None and self.y0 is not None
        return getattr(self, signal) is not None


def record_from_columns(cols: dict, source: str) -> Record:
    """A :class:`Record` from CSV columns (``drill-sim simulate --sensors`` layout)."""
    for name in ("t", "u"):
        if name not in cols:
            raise EstimationError(f"{source}: no column {name!r} (columns: "
                                  f"{', '.join(cols) or 'none'})")

    def col(name):
        return np.asarray(cols[name], dtype=float) if name in cols else None

    return Record(t=col("t"), u=col("u"), theta_u=col("theta_u"), theta_l=col("theta_l"),
                  x0=col("x0"), y0=col("y0"), omega_u=col("omega_u"),
                  omega_l=col("omega_l"), source=source)


def read_record_csv(path: str | Path) -> Record:
    from drill_sim.io.tables import read_csv

    try:
        cols = read_csv(path)
    except (OSError, StopIteration) as exc:
        raise EstimationError(f"record {str(path)!r}: cannot read "
                              f"({getattr(exc, 'strerror', None) or 'empty file'})") from None
    except ValueError as exc:
        raise EstimationError(f"record {str(path)!r}: not a numeric CSV ({exc})") from None
    return record_from_columns(cols, str(path))


def read_record_bag(path: str | Path, namespace: str = "") -> Record:
    """A record from a rosbag2 folder written by drill-rig (drill_sim.io.bags)."""
    try:
        from drill_sim.io.bags import BagError, read_record
    except ImportError as exc:
        raise EstimationError(f"--bag {str(path)!r}: bag support is not available "
                              f"(drill_sim.io.bags: {exc}); export the record as CSV") from None
    try:
        rec = read_record(path, namespace=namespace)
    except BagError as exc:
        raise EstimationError(f"bag {str(path)!r}: {exc}") from None

    def arr(name):
        v = getattr(rec, name, None)
        return None if v is None else np.asarray(v, dtype=float)

    if arr("t") is None or arr("u") is None:
        raise EstimationError(f"bag {str(path)!r} has no voltage command: the fit needs "
                              "the input u")
    return Record(t=arr("t"), u=arr("u"), theta_u=arr("theta_u"), theta_l=arr("theta_l"),
                  x0=arr("x0"), y0=arr("y0"), omega_u=arr("omega_u"), omega_l=arr("omega_l"),
                  source=str(path))


def check_record(rec: Record, signals, n_free: int) -> None:
    """Refuse records the fit cannot use: missing or non-finite signals, too short,
    not persistently exciting (section 3.3.1), or a signal that never changes."""
    t = rec.t
    if t.ndim != 1 or rec.u.shape != t.shape:
        raise EstimationError(f"{rec.source}: t and u must be columns of one length")
    for name in ("t", "u") + tuple(signals):
        if not rec.has(name):
            topic = "x0 and y0 (LVDTs)" if name == "r" else repr(name)
            raise EstimationError(f"{rec.source}: the fit compares {name} but the record has "
                                  f"no {topic}")
        values = [rec.x0, rec.y0] if name == "r" else [getattr(rec, name)]
        for v in values:
            if v.shape != t.shape:
                raise EstimationError(f"{rec.source}: column {name!r} has {v.size} values, "
                                      f"t has {t.size}")
            bad = np.flatnonzero(~np.isfinite(v))
            if bad.size:
                k = int(bad[0])
                raise EstimationError(f"{rec.source}: {name} at row {k + 1} (t = {t[k]!r} s) "
                                      f"is {v[k]!r}, not a finite number")
    if t.size >= 2:
        back = np.flatnonzero(np.diff(t) <= 0)
        if back.size:
            k = int(back[0]) + 1
            raise EstimationError(f"{rec.source}: time is not increasing at row {k + 1}: "
                                  f"t = {t[k]!r} s after {t[k - 1]!r} s")
    need = max(MIN_SAMPLES_PER_PARAMETER * n_free, 50)
    if t.size < need or rec.duration < MIN_DURATION_S:
        raise EstimationError(f"{rec.source}: record too short for the fit: {t.size} samples "
                              f"over {rec.duration:.3g} s; {n_free} free parameter(s) need at "
                              f"least {need} samples over {MIN_DURATION_S:g} s")
    order = excitation_order(t, rec.u)
    if order < MIN_EXCITATION_ORDER:
        what = "zero" if order == 0 else f"constant at {rec.u[0]:g} V"
        raise EstimationError(f"{rec.source}: the voltage is not persistently exciting (order "
                              f"{order}, {what}): a fit needs a varying input such as "
                              "drill-sim excitation --kind quasi-random (figure 3.13a)")
    for name in signals:
        v = np.hypot(rec.x0, rec.y0) if name == "r" else getattr(rec, name)
        if np.ptp(v) == 0:
            raise EstimationError(f"{rec.source}: {name} never changes in the record "
                                  f"(constant {v[0]!r}): nothing to fit")


def r_squared(measured, simulated) -> float:
    """The R^2 criterion (3.22): 1 - sum (y_hat - y)^2 / sum (y_hat - mean y_hat)^2."""
    measured = np.asarray(measured, dtype=float)
    simulated = np.asarray(simulated, dtype=float)
    spread = np.sum((measured - measured.mean()) ** 2)
    if spread == 0:
        return float("nan")
    return float(1.0 - np.sum((measured - simulated) ** 2) / spread)


# -------------------------------------------------------------------- the problem
@dataclass(frozen=True)
class Problem:
    """What to fit: stage (or None), model of the experiment, signals, free names."""

    stage: Stage | None
    model: str
    signals: tuple[str, ...]
    free: tuple[str, ...]
    start: RigParameters


def _split(names) -> list[str]:
    if names is None:
        return []
    if isinstance(names, str):
        names = names.split(",")
    return [n.strip() for n in names if n.strip()]


def make_problem(start: RigParameters, stage: str | None = None, free=None,
                 fix=None) -> Problem:
    """Validate the free and fixed names for a stage (or the config's model).

    Unknown names list the valid ones; a name twice, or both free and fixed, or one
    that does not enter the stage's model is an error.
    """
    free_l, fix_l = _split(free), _split(fix)
    for what, names in (("--free", free_l), ("--fix", fix_l)):
        for n in names:
            if n not in FITTABLE:
                raise EstimationError(f"{what}: unknown parameter {n!r} (parameters that can "
                                      f"be fitted: {', '.join(FITTABLE)})")
        seen = set()
        for n in names:
            if n in seen:
                raise EstimationError(f"{what}: parameter {n!r} is given twice")
            seen.add(n)
    both = [n for n in free_l if n in fix_l]
    if both:
        raise EstimationError(f"parameter {both[0]!r} is both free (--free) and fixed (--fix)")
    if stage is not None:
        if stage not in STAGES:
            raise EstimationError(f"unknown stage {stage!r} (stages: {', '.join(STAGES)})")
        st = STAGES[stage]
        model = st.model
        if model in ("torsional", "bearing") and start.model != "torsional":
            raise EstimationError(f"stage {stage!r} fits the torsional model (lower disc "
                                  f"laterally fixed): the start config has model "
                                  f"{start.model!r}; use a torsional config")
        if model == "full" and start.model != "full":
            raise EstimationError(f"stage 'lateral' fits the full model (3.17): the start "
                                  f"config has model {start.model!r}; use a full config "
                                  "(e.g. --config full --carry FITTED_FRICTION.yaml)")
        allowed = allowed_names(model, start.friction_law)
        # the friction stage frees the parameters of the config's lower law
        default = LAW_NAMES[start.friction_law] if stage == "friction" else st.default_free
        names = free_l or [n for n in default if n not in fix_l]
        signals = st.signals
    else:
        if not free_l:
            raise EstimationError("nothing to fit: give --free NAME,... or --stage "
                                  "upper|lower|friction|lateral")
        st = None
        model = start.model
        allowed = allowed_names(model, start.friction_law)
        names = free_l
        signals = signals_for(names, model)
    where = f"stage {stage!r}" if stage else f"the {model} model"
    for n in names:
        if n not in allowed:
            raise EstimationError(f"parameter {n!r} does not enter {where} (friction_law "
                                  f"{start.friction_law!r}); it can fit: {', '.join(allowed)}")
    if not names:
        raise EstimationError(f"nothing left to fit in {where}: every parameter is fixed")
    if model == "upper" and set(UPPER_NAMES) <= set(names):
        raise EstimationError("J_u, k_m and all of T_su, dT_su, b_u, db_u cannot be free "
                              "together: the upper part alone (3.10) depends on them only "
                              "through their ratios to k_m; fix J_u (known from (3.24))")
    if st is not None and st.tie_J_C and "J_C" in names:
        st = Stage(st.name, st.reference, st.model, st.signals, st.default_free, False)
    return Problem(st, model, tuple(signals), tuple(names), start)


# ---------------------------------------------------------------- simulated signals
@dataclass
class _Data:
    """The record at the fit rate, with the measured signals to compare."""

    t: np.ndarray
    schedule: VoltageSchedule
    measured: dict
    y0: dict
    rate_hz: float


def _truncate(rec: Record, t_end: float) -> Record:
    """The record up to ``t_end`` (s)."""
    n = int(np.searchsorted(rec.t, t_end, side="right"))

    def cut(v):
        return None if v is None else v[:n]

    return Record(t=rec.t[:n], u=rec.u[:n], theta_u=cut(rec.theta_u), theta_l=cut(rec.theta_l),
                  x0=cut(rec.x0), y0=cut(rec.y0), omega_u=cut(rec.omega_u),
                  omega_l=cut(rec.omega_l), source=rec.source)


def _prepare(rec: Record, problem: Problem, fit_rate: float) -> _Data:
    from drill_sim.measure.sensors import co_rotating

    step = max(int(round(rec.rate_hz / fit_rate)), 1) if fit_rate > 0 else 1
    idx = np.arange(0, rec.t.size, step)
    t = rec.t[idx]
    change = np.flatnonzero(np.r_[True, np.diff(rec.u) != 0])
    schedule = VoltageSchedule(rec.t[change], rec.u[change])
    measured = {}
    for s in problem.signals:
        if s == "r":
            measured[s] = _filtered_radius(rec.x0[idx], rec.y0[idx], rec.rate_hz / step)
        else:
            measured[s] = getattr(rec, s)[idx]
    th_u = rec.theta_u[0] if rec.theta_u is not None else 0.0
    th_l = rec.theta_l[0] if rec.theta_l is not None else th_u
    # the run starts from rest (as the rig's experiments and drill-sim simulate do): the
    # filtered velocity columns lag and are not a usable initial speed
    init = {"theta_u": th_u, "alpha": th_l - th_u, "omega_u": 0.0, "omega_l": 0.0}
    if rec.x0 is not None and rec.y0 is not None:
        x, y = co_rotating(rec.x0[0], rec.y0[0], th_u)
        init.update(x=float(x), y=float(y))
    return _Data(t, schedule, measured, init, rec.rate_hz / step)


def _filtered_radius(x0, y0, rate_hz: float) -> np.ndarray:
    """r from LVDT x0, y0 after the off-line 5 Hz zero-phase low-pass (section 3.1)."""
    from drill_sim.measure.signals import zero_phase_lowpass

    if rate_hz <= 2 * LVDT_CUTOFF_HZ or x0.size <= 15:
        return np.hypot(x0, y0)
    return np.hypot(zero_phase_lowpass(x0, rate_hz, LVDT_CUTOFF_HZ),
                    zero_phase_lowpass(y0, rate_hz, LVDT_CUTOFF_HZ))


def _simulate_levels(model, schedule: VoltageSchedule, t0: float, t1: float, y0, rtol: float):
    """The run of :func:`drill_sim.simulate.simulator.simulate` under a schedule, driven one
    constant level at a time (as the ROS plant drives it).

    Same phases and events; each phase sees a constant voltage, so the right-hand
    side does not look the level up in the schedule at every call (a look-up per call
    would dominate the run).
    """
    from drill_sim.model.inputs import Voltage
    from drill_sim.simulate.simulator import SimulationResult, Simulator

    limit = model.params.voltage_limit
    sim = Simulator(model, y0=y0, t0=t0, rtol=rtol)
    inside = (schedule.t > t0) & (schedule.t < t1)
    times = np.append(schedule.t[inside], t1)
    level = Voltage.make(float(schedule(t0)), limit)
    levels = [Voltage.make(float(u), limit) for u in schedule.u[inside]]
    for i, t_next in enumerate(times):
        sim.advance(float(t_next), level)
        if i < len(levels):
            level = levels[i]
            sim.voltage_step(level)
    return SimulationResult(model, sim, t0, t1)


def simulate_signals(params: RigParameters, problem: Problem, data: _Data,
                     rtol: float = DEFAULT_RTOL) -> dict:
    """The model's signals at the record's fit times for ``params`` (SI units)."""
    from drill_sim.measure.sensors import fixed_frame
    from drill_sim.model.models import make_model

    t = data.t
    if problem.model == "upper":
        return {"theta_u": simulate_upper(params, data.schedule.t, data.schedule.u, t,
                                          data.y0["theta_u"], data.y0["omega_u"])}
    p = stage_parameters(problem.model, params)
    model = make_model(p)
    y0 = model.rest_state()
    for i, name in enumerate(model.state_names):
        if name in data.y0:
            y0[i] = data.y0[name]
    if model.has_lateral and p.lateral_fixed:
        y0[list(model.LATERAL)] = 0.0
    result = _simulate_levels(model, data.schedule, t[0], t[-1], y0, rtol)
    # the states only: the fit compares angles and r, not the torques a Trajectory adds
    Y = result.simulator.sample(t)[0]
    theta_u = Y[:, model.THETA_U]
    out = {"theta_u": theta_u, "theta_l": theta_u + Y[:, model.ALPHA]}
    if "r" in problem.signals:
        x0, y0_ = fixed_frame(Y[:, model.X], Y[:, model.Y], theta_u)
        out["r"] = _filtered_radius(x0, y0_, data.rate_hz)
    return out


# ------------------------------------------------------------------------- fitting
@dataclass
class FitResult:
    """Outcome of one fit. ``parameters`` is the fitted RigParameters (the start with the
    free values replaced); ``values``/``std_errors`` per free name (SI); ``r2`` per
    signal (3.22); ``cost`` the weighted index (3.21) sum_s sum_k (e/sigma_s)^2;
    ``index`` the unweighted index per signal ((3.27), (3.32), (3.35), rad^2 or m^2)."""

    problem: Problem
    parameters: RigParameters
    values: dict
    std_errors: dict
    start_values: dict
    r2: dict
    cost: float
    index: dict
    converged: bool
    reasons: list
    status: int
    message: str
    nfev: int
    n_samples: int
    elapsed_s: float
    correlation: list
    times: dict = field(default_factory=dict)
    validation_r2: dict = field(default_factory=dict)
    data: _Data | None = None
    simulated: dict = field(default_factory=dict)

    def report(self) -> dict:
        """The JSON report: parameters, r2, cost, convergence, stage, sizes, times."""
        st = self.problem.stage
        return {
            "stage": st.name if st else None,
            "reference": st.reference if st else None,
            "model": self.problem.model,
            "signals": list(self.problem.signals),
            "parameters": {n: {"value": self.values[n], "std_error": self.std_errors[n],
                               "start": self.start_values[n]} for n in self.problem.free},
            "r2": dict(self.r2),
            "validation_r2": dict(self.validation_r2),
            "cost": self.cost,
            "index": dict(self.index),
            "converged": self.converged,
            "reasons": list(self.reasons),
            "status": self.status,
            "message": self.message,
            "nfev": self.nfev,
            "n_samples": self.n_samples,
            "elapsed_s": self.elapsed_s,
            "times_s": dict(self.times),
            "correlation": self.correlation,
        }


def _apply(problem: Problem, values: dict) -> RigParameters:
    start = problem.start
    changes = dict(values)
    if problem.stage is not None and problem.stage.tie_J_C:
        J_A = start.J_C + start.m_r * start.e ** 2     # fixed by the previous stage (3.23)
        e = changes.get("e", start.e)
        m_r = changes.get("m_r", start.m_r)
        changes["J_C"] = J_A - m_r * e ** 2
    return start.replace(**changes)


class _Residuals:
    """The weighted residual (simulated - measured) / std(measured) of ``problem`` on the
    data ``d`` as a function of the scaled free parameters x = p / scale, the penalty
    ``_PENALTY`` per sample where a parameter set is unusable; ``counters`` sums the
    simulation time, the evaluations and the failures over all instances."""

    def __init__(self, problem: Problem, d: _Data, scale: np.ndarray, rtol: float,
                 counters: dict):
        self.problem, self.d, self.scale, self.rtol = problem, d, scale, rtol
        self.counters = counters
        self.sigma = {s: float(np.std(d.measured[s])) for s in problem.signals}
        self.size = sum(d.measured[s].size for s in problem.signals)

    def __call__(self, x) -> np.ndarray:
        problem, d, counters = self.problem, self.d, self.counters
        values = dict(zip(problem.free, (x * self.scale).tolist()))
        t0 = time.perf_counter()
        try:
            params = _apply(problem, values)
            sim = simulate_signals(params, problem, d, self.rtol)
        except (ParameterError, InputError, ArithmeticError, ValueError) as exc:
            counters["failed"] += 1
            counters["last_failure"] = str(exc)
            return np.full(self.size, _PENALTY)
        finally:
            counters["simulate_s"] += time.perf_counter() - t0
            counters["evaluations"] += 1
        res = np.concatenate([(sim[s] - d.measured[s]) / self.sigma[s]
                              for s in problem.signals])
        return np.where(np.isfinite(res), res, _PENALTY)


def _scaling(names, p0: np.ndarray):
    """Scales (|start|, or a typical value for a start of 0) and the scaled bounds:
    positive parameters above 1/1000 of their start, the friction levels and damping
    >= 0, the asymmetries dT_su, db_u signed."""
    scale = np.array([abs(v) if v != 0 else TYPICAL.get(n, 1.0) for n, v in zip(names, p0)])
    lower = np.array([lower_bound(n) for n in names])
    upper = np.full(len(names), np.inf)
    return scale, lower, upper


def _horizons(t: np.ndarray) -> list[float]:
    """Fitting horizons (s) before the whole record: 10 s, 20 s, ... while shorter than
    the record by more than a quarter of the horizon."""
    horizons = []
    h = HORIZON_START_S
    while t[0] + h < t[-1] - 0.25 * h:
        horizons.append(h)
        h *= 2.0
    return horizons


def _least_squares(record: Record, problem: Problem, data: _Data, fit_rate: float, x0, scale,
                   bounds, rtol: float, max_iterations: int, counters: dict):
    """The optimum (scipy's OptimizeResult) on ``data`` (the whole record at ``fit_rate``)
    and the evaluations it took there: growing horizons first, then restarts while they
    lower the cost."""
    from scipy.optimize import least_squares

    def solve(d: _Data, x_start, budget: int):
        return least_squares(_Residuals(problem, d, scale, rtol, counters), x_start,
                             bounds=bounds, method="trf", x_scale=1.0, diff_step=1e-4,
                             ftol=1e-10, xtol=1e-8, gtol=1e-10, max_nfev=budget)

    # growing horizons: the simulation-error cost of a long record is rugged far from the
    # optimum (stick-slip shifts accumulate), so fit the first 10 s, then 20 s, ... and
    # start each from the last
    for h in _horizons(record.t):
        part = _prepare(_truncate(record, record.t[0] + h), problem, fit_rate)
        x0 = solve(part, x0, max_iterations).x
    sol = solve(data, x0, max_iterations)
    nfev = int(sol.nfev)
    # a trust region that shrank in a narrow valley ends on xtol early: restart from
    # there while that still lowers the cost
    for _ in range(MAX_RESTARTS):
        if sol.status not in (2, 3, 4) or nfev >= max_iterations:
            break
        again = solve(data, sol.x, max_iterations - nfev)
        nfev += int(again.nfev)
        improved = again.cost < sol.cost * (1 - 1e-6)
        if again.cost <= sol.cost:
            sol = again
        if not improved:
            break
    return sol, nfev


@dataclass
class _Statistics:
    """Standard errors s^2 (J^T J)^-1 at the optimum, from the scaled Jacobian back to SI:
    covariance, standard errors, correlation, condition number of the scaled J^T J."""

    cov: np.ndarray
    std: np.ndarray
    corr: np.ndarray
    cond: float


def _statistics(jac: np.ndarray, cost: float, n_res: int, scale: np.ndarray) -> _Statistics:
    dof = max(n_res - scale.size, 1)
    s2 = cost / dof
    _, sv, Vt = np.linalg.svd(jac, full_matrices=False)
    cond = float((sv[0] / sv[-1]) ** 2) if sv[-1] > 0 else math.inf
    inv = (Vt.T / np.where(sv > 0, sv, np.inf) ** 2) @ Vt
    cov = s2 * inv * np.outer(scale, scale)
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(std, std)
    return _Statistics(cov, std, corr, cond)


def _identifiability(names, stats: _Statistics, scale: np.ndarray) -> list[str]:
    """Reasons the data do not determine the parameters: strongly correlated pairs that
    are also poorly determined (a well determined pair may be correlated: k_theta and J_A
    are, at 1e-5 relative error), an ill-conditioned J^T J, large standard errors."""
    reasons = []
    corr = stats.corr
    rel_std = stats.std / scale
    off = np.abs(np.nan_to_num(corr, nan=1.0) - np.eye(len(names)))
    pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))
             if off[i, j] > CORRELATION_MAX
             and max(rel_std[i], rel_std[j]) > RELATIVE_STD_CORRELATED]
    if stats.cond > CONDITION_MAX or pairs:
        i, j = max(pairs, key=lambda ij: off[ij]) if pairs else \
            np.unravel_index(np.argmax(off), off.shape)
        pair = f"{names[i]} and {names[j]} (correlation {corr[i, j]:.6f})" if i != j \
            else names[i]
        reasons.append(f"the data cannot tell the parameters apart: {pair}, condition "
                       f"number of J^T J {stats.cond:.3g}; fix one of them (--fix)")
    loose = [n for n, r in zip(names, rel_std) if not r <= RELATIVE_STD_MAX]
    if loose:
        reasons.append("the data do not determine " + ", ".join(
            f"{n} (std error {s:.3g}, {100 * r:.0f} % of its scale)"
            for n, s, r in zip(names, stats.std.tolist(), rel_std) if n in loose))
    return reasons


def _solver_reasons(sol, names, values: dict, max_iterations: int) -> list[str]:
    """Reasons from the solver's end: the iteration limit, a failure, bounds reached."""
    reasons = []
    if sol.status == 0:
        reasons.append(f"the iteration limit ({max_iterations} evaluations) was reached "
                       f"before convergence")
    elif sol.status < 0:
        reasons.append(f"least_squares failed: {sol.message}")
    on_bound = [n for n, a in zip(names, sol.active_mask) if a != 0]
    if on_bound:
        reasons.append(f"parameter(s) {', '.join(on_bound)} ended on a bound "
                       f"({', '.join(f'{n} = {values[n]:.4g}' for n in on_bound)})")
    return reasons


def fit(record: Record, start: RigParameters, stage: str | None = None, free=None, fix=None,
        fit_rate: float = DEFAULT_FIT_RATE_HZ, rtol: float = DEFAULT_RTOL,
        r2_min: float | None = None, max_iterations: int = DEFAULT_MAX_ITERATIONS,
        problem: Problem | None = None) -> FitResult:
    """Nonlinear least squares of the stage's model against ``record`` (section 3.3.1).

    Free parameters are scaled by their start values (x = p / |p_start|) and bounded
    by physical positivity; the residual is (simulated - measured) / std(measured) per
    signal, at ``fit_rate`` Hz. ``r2_min``: the R^2 every signal must reach (default
    :data:`DEFAULT_R2_MIN` per signal). Returns a :class:`FitResult`; check ``converged``.
    """
    t_begin = time.perf_counter()
    problem = problem or make_problem(start, stage, free, fix)
    check_record(record, problem.signals, len(problem.free))
    data = _prepare(record, problem, fit_rate)
    names = problem.free
    p0 = np.array([getattr(start, n) for n in names], dtype=float)
    scale, lower, upper = _scaling(names, p0)
    x0 = np.clip(p0 / scale, lower, upper)
    counters = {"simulate_s": 0.0, "evaluations": 0, "failed": 0}

    t_fit = time.perf_counter()
    sol, nfev = _least_squares(record, problem, data, fit_rate, x0, scale, (lower, upper),
                               rtol, max_iterations, counters)
    n_res = sum(data.measured[s].size for s in problem.signals)
    fit_s = time.perf_counter() - t_fit
    values = dict(zip(names, (sol.x * scale).tolist()))
    reasons = []
    try:
        fitted = _apply(problem, values)
    except ParameterError as exc:
        fitted = start
        reasons.append(f"the optimum is not a valid parameter set ({exc})")
    sim = simulate_signals(fitted, problem, data, rtol)
    r2 = {s: r_squared(data.measured[s], sim[s]) for s in problem.signals}
    index = {s: float(np.sum((sim[s] - data.measured[s]) ** 2)) for s in problem.signals}
    cost = float(np.sum(sol.fun ** 2))
    stats = _statistics(sol.jac, cost, n_res, scale)
    reasons += _solver_reasons(sol, names, values, max_iterations)
    reasons += _identifiability(names, stats, scale)
    for s in problem.signals:
        need = DEFAULT_R2_MIN[s] if r2_min is None else r2_min
        if not r2[s] >= need:
            reasons.append(f"R^2 of {s} = {r2[s]:.6f} is below {need:g}")
    if counters["failed"] and cost >= _PENALTY ** 2:
        reasons.append(f"every simulation failed: {counters.get('last_failure')}")
    return FitResult(
        problem=problem, parameters=fitted, values=values,
        std_errors=dict(zip(names, stats.std.tolist())),
        start_values=dict(zip(names, p0.tolist())), r2=r2, cost=cost, index=index,
        converged=not reasons, reasons=reasons, status=int(sol.status), message=sol.message,
        nfev=nfev, n_samples=int(data.t.size), elapsed_s=time.perf_counter() - t_begin,
        correlation=[[None if not np.isfinite(c) else round(float(c), 6) for c in row]
                     for row in stats.corr],
        times={"fit_s": fit_s, "simulate_s": counters["simulate_s"],
               "simulations": counters["evaluations"]},
        data=data, simulated=sim)


def validate(result: FitResult, record: Record, fit_rate: float = DEFAULT_FIT_RATE_HZ,
             rtol: float = DEFAULT_RTOL) -> dict:
    """R^2 (3.22) of the fitted model on a second record (the validation signal)."""
    problem = result.problem
    check_record(record, problem.signals, 1)
    data = _prepare(record, problem, fit_rate)
    sim = simulate_signals(result.parameters, problem, data, rtol)
    r2 = {s: r_squared(data.measured[s], sim[s]) for s in problem.signals}
    result.validation_r2 = r2
    return r2


# -------------------------------------------------------------------------- plot
def plot_fit(result: FitResult, path: str | Path) -> None:
    """Measured and simulated signals and their error (figures 3.15, 4.2, 5.1)."""
    from drill_sim.io.plotting import _pyplot

    plt = _pyplot()
    signals = result.problem.signals
    fig, axes = plt.subplots(2 * len(signals), 1, figsize=(9, 3.2 * len(signals)),
                             sharex=True, squeeze=False)
    t = result.data.t
    units = {"theta_u": "rad", "theta_l": "rad", "r": "m"}
    labels = {"theta_u": r"\theta_u", "theta_l": r"\theta_l", "r": "r"}
    for i, s in enumerate(signals):
        ax, ax_e = axes[2 * i, 0], axes[2 * i + 1, 0]
        ax.plot(t, result.data.measured[s], color="k", lw=1.0, label="measured")
        ax.plot(t, result.simulated[s], color="0.5", lw=1.0, ls="--", label="simulated")
        ax.set_ylabel(f"${labels[s]}$ [{units[s]}]")
        # a fixed corner: "best" tests every one of the record's samples for overlap, some
        # 0.1 s per axes of a 60-s record at 1 kHz
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)
        ax.set_title(f"$R^2_{{{labels[s]}}}$ = {result.r2[s]:.4f}", fontsize=9)
        ax_e.plot(t, result.data.measured[s] - result.simulated[s], color="k", lw=0.8)
        ax_e.set_ylabel(f"error [{units[s]}]")
    axes[-1, 0].set_xlabel("t [s]")
    st = result.problem.stage
    fig.suptitle(f"{'stage ' + st.name if st else result.problem.model}: "
                 f"{', '.join(result.problem.free)}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = ["Record", "record_from_columns", "read_record_csv", "read_record_bag",
           "check_record", "r_squared", "Problem", "make_problem", "simulate_signals",
           "FitResult", "fit", "validate", "plot_fit", "EstimationError"]
