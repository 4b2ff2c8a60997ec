"""Bifurcation experiments as in sections 4.3.1 and 5.3.1: plan a voltage sweep, reduce
each step's record to a few numbers, write them to CSV, plot the experimental diagram.

The protocol of the thesis: a constant voltage is applied, the rig is left until the
transients have died out (the *settle* window), then the last 50 s of omega_l (and r)
are recorded, 100 s at low voltage. An equilibrium is reported by its mean ('x' in
figure 4.17), a limit cycle by the means of its local maxima and minima and its period
('o'). Hysteresis is found by stepping the voltage up along the stick-slip branch (it
vanishes at fold E) and down along the equilibrium branch (vibration appears at Hopf C),
without going back to rest between steps; a brief hold of the lower disc, or a velocity
kick, at the start of a step moves the rig between coexisting attractors (figure 4.18).

Low-voltage threshold (:data:`LOW_VOLTAGE`): below 1.0 V the torsional stick-slip
period of table 4.1 grows from 6.7 s (1 V) to 10.7 s (0.5 V) and 18 s (0.3 V), so a 50 s
window would hold only two or three cycles there; it gets :data:`RECORD_LOW` = 100 s.

Pure: no ROS. ``drill_rig.nodes.experiment`` drives plants with a :class:`SweepPlan`; the bag
analysis reduces recorded steps with :func:`classify_step`; both write
:func:`write_results_csv`.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np

from drill_sim.measure.steady_state import CLASSES, classify

#: record window of the thesis (s), and the longer one below LOW_VOLTAGE
RECORD = 50.0
RECORD_LOW = 100.0
#: |u| below which a step records RECORD_LOW (V): long stick-slip periods, see above
LOW_VOLTAGE = 1.0
#: default settle time per step (s): the transient after a voltage step of a few tenths
#: of a volt has died out well within this on the torsional model (period ~5-10 s)
SETTLE = 30.0
#: settle time of the first step of a sweep (s): it starts from rest, or jumps there
FIRST_SETTLE = 60.0
DIRECTIONS = ("up", "down")
PERTURBATIONS = ("hold", "kick")

#: the CSV columns, in order (the issue asks for at least the first seven)
CSV_COLUMNS = ("voltage", "direction", "class", "omega_l_mean", "omega_l_max_mean",
               "omega_l_min_mean", "period", "n_cycles", "r_mean", "r_max_mean",
               "r_min_mean", "namespace", "step", "t_start", "t_end", "perturbation")


class SweepError(ValueError):
    """A bad sweep specification (the message names the offending value)."""


def _finite(name: str, value, positive: bool = False, nonneg: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SweepError(f"{name} = {value!r}: not a number") from None
    if not math.isfinite(v):
        raise SweepError(f"{name} = {value!r}: must be finite")
    if positive and not v > 0:
        raise SweepError(f"{name} = {value!r}: must be > 0")
    if nonneg and v < 0:
        raise SweepError(f"{name} = {value!r}: must be >= 0")
    return v


@dataclass(frozen=True)
class Perturbation:
    """Applied at the start of a step's settle window: ``hold`` the lower disc for
    ``value`` s (drives the rig towards stick-slip), or ``kick`` omega_l by ``value``
    rad/s (towards the equilibrium branch, figure 4.18)."""

    kind: str
    value: float

    def __post_init__(self):
        if self.kind not in PERTURBATIONS:
            raise SweepError(f"perturbation {self.kind!r}: must be one of {PERTURBATIONS}")
        _finite(f"{self.kind} value", self.value)
        if self.kind == "hold" and not self.value > 0:
            raise SweepError(f"hold duration = {self.value!r} s: must be > 0")

    @staticmethod
    def parse(text: str) -> Perturbation | None:
        """``"hold:0.5"`` (s), ``"kick:5"`` (rad/s), or ``"none"``/``""`` -> None."""
        text = (text or "").strip()
        if text in ("", "none"):
            return None
        kind, sep, value = text.partition(":")
        if not sep:
            raise SweepError(f"perturbation {text!r}: expected hold:SECONDS or kick:RAD_PER_S")
        return Perturbation(kind.strip(), _finite(f"perturbation {text!r}", value))

    def __str__(self) -> str:
        return f"{self.kind}:{self.value:g}"


def parse_perturbations(text: str) -> dict[str, Perturbation | None]:
    """Perturbation per direction: ``"hold:0.5"`` (every step of every direction),
    ``"up=hold:0.5"`` (only the up sweep), ``"up=hold:0.5,down=kick:4"``, ``"none"``.
    Returns {"up": ..., "down": ...} with None where there is none."""
    text = (text or "").strip()
    out: dict[str, Perturbation | None] = {d: None for d in DIRECTIONS}
    if "=" not in text:
        p = Perturbation.parse(text)
        return {d: p for d in DIRECTIONS}
    for part in text.split(","):
        d, sep, spec = part.partition("=")
        d = d.strip()
        if not sep or d not in DIRECTIONS:
            raise SweepError(f"perturbation {part!r}: expected DIRECTION=KIND:VALUE with "
                             f"DIRECTION one of {DIRECTIONS}")
        out[d] = Perturbation.parse(spec)
    return out


@dataclass(frozen=True)
class SweepStep:
    """One constant-voltage step: settle, then record (s). ``lead_in`` steps are only
    settled (not recorded): they bring a plant onto the branch a chunk continues."""

    voltage: float
    direction: str
    settle: float
    record: float
    perturbation: Perturbation | None = None
    lead_in: bool = False
    index: int = 0  #: position in the whole sweep (same across a split)

    @property
    def duration(self) -> float:
        return self.settle + (0.0 if self.lead_in else self.record)


@dataclass(frozen=True)
class SweepPlan:
    """An ordered list of steps, run on one plant without going back to rest."""

    steps: tuple[SweepStep, ...]
    namespace: str = ""

    @property
    def duration(self) -> float:
        """Simulated time the plan takes (s)."""
        return float(sum(s.duration for s in self.steps))

    @property
    def recorded(self) -> tuple[SweepStep, ...]:
        return tuple(s for s in self.steps if not s.lead_in)


def parse_voltages(text: str) -> list[float]:
    """``"0.1,1,5"`` -> [0.1, 1.0, 5.0] (V); each must be finite."""
    parts = [p.strip() for p in str(text).split(",")]
    if not parts or any(p == "" for p in parts):
        raise SweepError(f"voltages {text!r}: expected a comma-separated list V1,V2,...")
    return [_finite("voltage", p) for p in parts]


def voltage_range(start: float, stop: float, step: float) -> list[float]:
    """start, start+step, ... up to and including stop (within step/1000), V.
    The order is ascending; the sweep direction decides the order it is run in."""
    a = _finite("range start", start)
    b = _finite("range stop", stop)
    h = _finite("range step", step, positive=True)
    if b < a:
        raise SweepError(f"range {a:g} {b:g} {h:g}: stop must be >= start")
    n = int(math.floor((b - a) / h + 1e-3))
    if n > 10000:
        raise SweepError(f"range {a:g} {b:g} {h:g}: {n + 1} voltages, more than 10000")
    return [round(a + k * h, 12) for k in range(n + 1)]


def parse_directions(text: str) -> tuple[str, ...]:
    """``"up,down"`` -> ("up", "down")."""
    dirs = tuple(d.strip() for d in str(text).split(","))
    for d in dirs:
        if d not in DIRECTIONS:
            raise SweepError(f"direction {d!r}: must be one of {DIRECTIONS}")
    if len(set(dirs)) != len(dirs):
        raise SweepError(f"directions {text!r}: each direction at most once")
    return dirs


def record_window(voltage: float, record: float | None = None,
                  record_low: float | None = None) -> float:
    """The record window for a step (s): RECORD, or RECORD_LOW below LOW_VOLTAGE
    (section 4.3.1: 'the last 50 and sometimes 100 seconds (mainly for low input
    voltages)'); ``record`` / ``record_low`` replace those two values when given
    (``record`` alone: the same window at every voltage)."""
    high = RECORD if record is None else _finite("record", record, positive=True)
    if record_low is not None:
        low = _finite("record_low", record_low, positive=True)
    else:
        low = RECORD_LOW if record is None else high
    return low if abs(voltage) < LOW_VOLTAGE else high


def plan_sweep(voltages, directions=("up", "down"), settle: float = SETTLE,
               record: float | None = None, first_settle: float | None = FIRST_SETTLE,
               perturbation: Perturbation | None = None,
               record_low: float | None = None) -> SweepPlan:
    """The steps of a sweep on one plant: for each direction the voltages in ascending
    ("up") or descending ("down") order, one after the other without a reset.

    ``record``/``record_low`` as in :func:`record_window` (None, None: the thesis's
    50 s / 100 s); ``perturbation``: a Perturbation for every step, or a dict direction
    -> Perturbation (:func:`parse_perturbations`); ``first_settle``
    is the settle time of the first step of each direction (it starts from rest or
    after a jump; None: ``settle``). A perturbation is applied at the start of a step,
    with its voltage."""
    vs = sorted({_finite("voltage", v) for v in voltages})
    if not vs:
        raise SweepError("no voltages to sweep")
    dirs = parse_directions(",".join(directions)) if not isinstance(directions, str) \
        else parse_directions(directions)
    settle = _finite("settle", settle, nonneg=True)
    first = settle if first_settle is None else _finite("first_settle", first_settle,
                                                          nonneg=True)
    per = perturbation if isinstance(perturbation, dict) else \
        {d: perturbation for d in DIRECTIONS}
    steps = []
    for d in dirs:
        order = vs if d == "up" else vs[::-1]
        for k, v in enumerate(order):
            steps.append(SweepStep(v, d, first if k == 0 else settle,
                                   record_window(v, record, record_low), per.get(d),
                                   index=len(steps)))
    return SweepPlan(tuple(steps))


def split_plan(plan: SweepPlan, n_plants: int, namespaces=None) -> list[SweepPlan]:
    """Split a sweep over ``n_plants`` plants so that hysteresis is kept.

    1. Each direction is a separate run: with two plants the up sweep runs on one and the
       down sweep on the other, in parallel (each keeps its own history, so the up sweep
       follows the stick-slip branch to fold E and the down sweep the equilibrium branch
       to Hopf C, exactly as one plant would).
    2. With more plants than directions, each direction's run is cut into contiguous
       chunks (the plants shared out as evenly as possible over the directions). A chunk
       after the first starts with two lead-in steps that are settled but not recorded:
       the sweep's first voltage (from rest that is the branch the sweep starts on, e.g.
       steady rotation above fold E for a down sweep from 5 V) and the voltage just before
       the chunk, so the chunk's first step is entered the way the single run enters it.

    Fewer plants than directions: the directions run one after the other on the plants
    in turn. Returns one plan per plant that has work (namespaces from ``namespaces``).
    """
    if not isinstance(n_plants, int) or n_plants < 1:
        raise SweepError(f"plants = {n_plants!r}: must be an integer >= 1")
    if namespaces is None:
        namespaces = default_namespaces(n_plants)
    namespaces = list(namespaces)
    if len(namespaces) != n_plants:
        raise SweepError(f"{len(namespaces)} namespaces for {n_plants} plants")
    runs: dict[str, list[SweepStep]] = {}
    for s in plan.steps:
        runs.setdefault(s.direction, []).append(s)
    dirs = list(runs)
    if n_plants <= len(dirs):
        groups: list[list[SweepStep]] = [[] for _ in range(n_plants)]
        for k, d in enumerate(dirs):
            groups[k % n_plants].extend(runs[d])
        return [SweepPlan(tuple(g), ns) for g, ns in zip(groups, namespaces) if g]
    # plants per direction, longer runs first get the spare plants
    share = [n_plants // len(dirs)] * len(dirs)
    for k in sorted(range(len(dirs)), key=lambda i: -len(runs[dirs[i]]))[:n_plants % len(dirs)]:
        share[k] += 1
    plans = []
    ns_iter = iter(namespaces)
    for d, n in zip(dirs, share):
        run = runs[d]
        n = min(n, len(run))
        bounds = np.linspace(0, len(run), n + 1).round().astype(int)
        for c in range(n):
            chunk = run[bounds[c]:bounds[c + 1]]
            if c > 0:
                first, prev = run[0], run[bounds[c] - 1]
                lead = [replace(first, lead_in=True, perturbation=None,
                                settle=max(first.settle, chunk[0].settle))]
                if prev.voltage != first.voltage:
                    lead.append(replace(prev, lead_in=True, perturbation=None))
                chunk = lead + [replace(chunk[0], settle=max(chunk[0].settle, SETTLE))] \
                    + chunk[1:]
            plans.append(SweepPlan(tuple(chunk), next(ns_iter)))
    return plans


def resume_plans(plans: list[SweepPlan], done: set[int]) -> list[SweepPlan]:
    """The plans without the steps already recorded (``done``: their indexes), for a
    rerun that picks up where a crash or Ctrl-C left off.

    A plant resumes at its first step not done; the steps before it are not recorded
    again, but, as for a chunk of :func:`split_plan`, it is brought onto its branch by two
    lead-in steps (settled, not recorded): the first voltage of that direction and the
    voltage just before the resumed one. A plan with nothing left is dropped. The
    resumed plant starts from rest, so on a branch that a sweep reaches only through
    its history (a hysteresis loop) the lead-ins are what keeps the resumed step on it.
    """
    out = []
    for plan in plans:
        steps = list(plan.steps)
        todo = [k for k, s in enumerate(steps) if not s.lead_in and s.index not in done]
        if not todo:
            continue
        j = todo[0]
        if j == 0 or all(s.index not in done for s in steps[:j] if not s.lead_in):
            out.append(plan)
            continue
        step = steps[j]
        same = [s for s in steps[:j] if s.direction == step.direction]
        lead = []
        if same:
            first, prev = same[0], same[-1]
            lead.append(replace(first, lead_in=True, perturbation=None,
                                settle=max(first.settle, step.settle)))
            if prev.voltage != first.voltage:
                lead.append(replace(prev, lead_in=True, perturbation=None))
        rest = [s for s in steps[j + 1:] if s.lead_in or s.index not in done]
        out.append(SweepPlan(tuple(lead + [replace(step, settle=max(step.settle, SETTLE))]
                                   + rest), plan.namespace))
    return out


def default_namespaces(n_plants: int) -> list[str]:
    """"/rig1", "/rig2", ... (one plant: "/rig1" too, so names never clash with a bare
    plant someone else runs)."""
    return [f"/rig{k + 1}" for k in range(n_plants)]


@dataclass
class StepResult:
    """The reduced record of one step (one row of the experiment CSV).

    voltage (V), direction ("up"/"down"), cls ("stuck"/"equilibrium"/"limit_cycle",
    the CSV's ``class`` column), omega_l_mean / omega_l_max_mean / omega_l_min_mean
    (rad/s), period (s, nan unless a limit cycle), n_cycles, r_mean / r_max_mean /
    r_min_mean (m, nan without a lateral signal), namespace of the plant, step index in
    the sweep, t_start / t_end of the record window (s, plant time), perturbation.
    """

    voltage: float
    direction: str
    cls: str
    omega_l_mean: float
    omega_l_max_mean: float
    omega_l_min_mean: float
    period: float = float("nan")
    n_cycles: int = 0
    r_mean: float = float("nan")
    r_max_mean: float = float("nan")
    r_min_mean: float = float("nan")
    namespace: str = ""
    step: int = -1
    t_start: float = float("nan")
    t_end: float = float("nan")
    perturbation: str = ""

    def __post_init__(self):
        if self.cls not in CLASSES:
            raise SweepError(f"class {self.cls!r}: must be one of {CLASSES}")
        if self.direction not in DIRECTIONS:
            raise SweepError(f"direction {self.direction!r}: must be one of {DIRECTIONS}")

    def row(self) -> dict:
        """The CSV row: the dataclass fields with ``cls`` named ``class``."""
        d = asdict(self)
        d["class"] = d.pop("cls")
        return {k: d[k] for k in CSV_COLUMNS}


def classify_step(voltage: float, direction: str, t, omega_l, r=None, **extra) -> StepResult:
    """Reduce one step's record (t in s, omega_l in rad/s, optional r in m) with
    :func:`drill_sim.measure.steady_state.classify` (section 4.3.1). ``extra``: namespace, step,
    perturbation, and classify's thresholds (stuck_speed, rel_amplitude, abs_amplitude).
    t_start/t_end are taken from t."""
    thresholds = {k: extra.pop(k) for k in ("stuck_speed", "rel_amplitude", "abs_amplitude")
                  if k in extra}
    unknown = set(extra) - {"namespace", "step", "perturbation"}
    if unknown:
        raise SweepError(f"classify_step: unknown argument(s) {sorted(unknown)}")
    ss = classify(t, omega_l, r, **thresholds)
    t = np.asarray(t, float)
    return StepResult(voltage=_finite("voltage", voltage), direction=direction, cls=ss.cls,
                      omega_l_mean=ss.mean, omega_l_max_mean=ss.max_mean,
                      omega_l_min_mean=ss.min_mean, period=ss.period, n_cycles=ss.n_cycles,
                      r_mean=ss.r_mean, r_max_mean=ss.r_max_mean, r_min_mean=ss.r_min_mean,
                      t_start=float(t[0]), t_end=float(t[-1]),
                      **{k: v if k != "perturbation" else str(v or "")
                         for k, v in extra.items()})


def _fmt(value) -> str:
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    return str(value)


def write_results_csv(path: str | Path, rows, quantity: str = "voltage") -> None:
    """Write StepResults as CSV with :data:`CSV_COLUMNS` (nan for missing numbers); the
    first column is named after the swept ``quantity`` (``voltage`` in V, ``setpoint``
    in rad/s for a closed-loop sweep)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow((quantity,) + CSV_COLUMNS[1:])
        for r in rows:
            d = r.row()
            w.writerow([_fmt(d[k]) for k in CSV_COLUMNS])


class ResultsCsv:
    """The results CSV written as the experiment goes: each row is appended (flushed and
    synced to disk) when its step ends, so a crash or Ctrl-C loses at most the step in
    progress. ``rows``: rows already in the file (a resumed run keeps them); a new file
    gets the header at once. OSError (from opening) if the path cannot be written."""

    def __init__(self, path: str | Path, rows=(), quantity: str = "voltage") -> None:
        self.path = Path(path)
        self.rows = {r.step: r for r in rows}
        self.quantity = quantity
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if not self.rows:
            write_results_csv(self.path, [], quantity)

    def add(self, rows) -> int:
        """Append the rows not written yet; how many were new."""
        new = [r for r in rows if r.step not in self.rows]
        if new:
            with self.path.open("a", newline="") as fh:
                w = csv.writer(fh)
                for r in new:
                    d = r.row()
                    w.writerow([_fmt(d[k]) for k in CSV_COLUMNS])
                    self.rows[r.step] = r
                fh.flush()
                os.fsync(fh.fileno())
        return len(new)

    def finish(self) -> list[StepResult]:
        """Rewrite the file with every row in step order; the rows."""
        rows = sorted(self.rows.values(), key=lambda r: r.step)
        write_results_csv(self.path, rows, self.quantity)
        return rows


_TYPES = {f.name: f.type for f in fields(StepResult)}


def read_results_csv(path: str | Path) -> list[StepResult]:
    """Read an experiment CSV back into StepResults. Needs at least the columns voltage,
    direction, class, omega_l_mean, omega_l_max_mean, omega_l_min_mean, period; errors
    name the file, line and bad value."""
    path = Path(path)
    required = CSV_COLUMNS[:7]
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames and reader.fieldnames[0] == "setpoint":   # a closed-loop sweep
            reader.fieldnames = ["voltage"] + list(reader.fieldnames[1:])
        header = reader.fieldnames or []
        missing = [c for c in required if c not in header]
        if missing:
            raise SweepError(f"{path}: missing column(s) {missing} (header {header})")
        out = []
        for line, rec in enumerate(reader, start=2):
            kw = {}
            for col, text in rec.items():
                if col is None or col not in CSV_COLUMNS:
                    continue
                name = "cls" if col == "class" else col
                typ = _TYPES[name]
                try:
                    if typ == "float":
                        kw[name] = float(text) if text not in ("", None) else float("nan")
                    elif typ == "int":
                        kw[name] = int(float(text)) if text not in ("", None) else 0
                    else:
                        kw[name] = text or ""
                except ValueError:
                    raise SweepError(f"{path}:{line}: {col} = {text!r} is not a number") \
                        from None
            try:
                out.append(StepResult(**kw))
            except SweepError as exc:
                raise SweepError(f"{path}:{line}: {exc}") from None
    return out


def simulate_plan(model, plan: SweepPlan, rate: float = 200.0, **classify_kw
                  ) -> list[StepResult]:
    """The model's answer to a sweep: run ``plan`` on ``model`` (drill_sim.simulate with
    a piecewise-constant VoltageSchedule and the steps' holds/kicks, from rest, no
    resets), sample the exact state at ``rate`` Hz and classify each recorded step as the
    experiment does. What a noise-free plant would give; the demo compares the ROS
    experiment with it."""
    from drill_sim.model.inputs import Hold, Kick, VoltageSchedule
    from drill_sim.simulate.simulator import simulate

    if not plan.steps:
        return []
    starts = np.concatenate(([0.0], np.cumsum([s.duration for s in plan.steps])[:-1]))
    sched = VoltageSchedule(starts, np.array([s.voltage for s in plan.steps]))
    perturb = []
    for t0, s in zip(starts, plan.steps):
        if s.perturbation is not None:
            p = s.perturbation
            perturb.append(Hold(t0, p.value) if p.kind == "hold" else Kick(t0, p.value))
    tr = simulate(model, plan.duration, sched, perturbations=perturb).sample_rate(rate)
    lateral = model.has_lateral and "x" in tr.state_names
    out = []
    for t0, s in zip(starts, plan.steps):
        if s.lead_in:
            continue
        a = t0 + s.settle
        win = (tr.t >= a) & (tr.t <= a + s.record)
        r = np.hypot(tr["x"][win], tr["y"][win]) if lateral else None
        out.append(classify_step(s.voltage, s.direction, tr.t[win], tr["omega_l"][win], r,
                                 namespace="model", step=s.index,
                                 perturbation=s.perturbation, **classify_kw))
    return out


@dataclass
class _Series:
    u: list = field(default_factory=list)
    y: list = field(default_factory=list)


def plot_experiment(rows, path: str | Path, diagram=None, branches=None, title: str = "",
                    variable: str = "omega_l", xlabel: str = "u [V]") -> None:
    """The experimental bifurcation diagram (figure 4.17): (a) omega_l against u, 'x' the
    mean of an equilibrium (or stuck) step, 'o' the means of the local maxima and minima
    of a limit cycle; (b) the period of the limit cycles. ``variable="r"`` plots r
    (figure 5.21) instead of omega_l; ``xlabel``: the swept quantity (a closed-loop
    sweep steps the speed set-point).

    ``diagram``: a ``drill_sim.bifurcation.diagram.Diagram``; the plot is then drawn by
    ``drill_sim.bifurcation.plot.plot_diagram`` with these rows overlaid. ``branches``:
    a list of ``drill_sim.continuation.results.Branch`` drawn under the points instead (stable
    solid, unstable dashed) -- the fallback when no diagram is computed.
    """
    rows = list(rows)
    if diagram is not None:
        from drill_sim.bifurcation.plot import plot_diagram

        plot_diagram(diagram, path, experiment_rows=rows)
        return
    from drill_sim.io.plotting import _pyplot

    plt = _pyplot()
    fig, (ax, axp) = plt.subplots(2, 1, figsize=(7.5, 7.5), sharex=True,
                                  gridspec_kw={"height_ratios": [2, 1]})
    unit = "rad/s" if variable == "omega_l" else "m"
    for b in branches or []:
        u = b.array("p")
        stable = np.array([pt.stable for pt in b.points], bool)
        keys = ("omega_l_max", "omega_l_min") if variable == "omega_l" else ("r_max", "r_min")
        for key in keys if b.kind == "periodic" else keys[:1]:
            y = b.array(key)
            for mask, ls in ((stable, "-"), (~stable, "--")):
                ym = np.where(mask, y, np.nan)
                ax.plot(u, ym, color="0.55", ls=ls, lw=1.2)
        if b.kind == "periodic":
            per = b.array("period")
            axp.plot(u, np.where(stable, per, np.nan), color="0.55", lw=1.2)
            axp.plot(u, np.where(~stable, per, np.nan), color="0.55", ls="--", lw=1.2)
    colors = {"up": "tab:red", "down": "tab:blue"}
    prefix = "omega_l" if variable == "omega_l" else "r"
    for d in DIRECTIONS:
        eq, lc_max, lc_min, per = _Series(), _Series(), _Series(), _Series()
        for r in rows:
            if r.direction != d:
                continue
            if r.cls == "limit_cycle":
                lc_max.u.append(r.voltage)
                lc_max.y.append(getattr(r, f"{prefix}_max_mean"))
                lc_min.u.append(r.voltage)
                lc_min.y.append(getattr(r, f"{prefix}_min_mean"))
                per.u.append(r.voltage)
                per.y.append(r.period)
            else:
                eq.u.append(r.voltage)
                eq.y.append(getattr(r, f"{prefix}_mean"))
        c = colors[d]
        off = -0.02 if d == "up" else 0.02   # V: keep up/down markers apart
        if eq.u:
            ax.plot(np.add(eq.u, off), eq.y, "x", color=c, ms=7, mew=1.5,
                    label=f"{d}: equilibrium / stuck (mean)")
        if lc_max.u:
            ax.plot(np.add(lc_max.u, off), lc_max.y, "o", mfc="none", color=c, ms=6,
                    label=f"{d}: limit cycle (mean max / min)")
            ax.plot(np.add(lc_min.u, off), lc_min.y, "o", mfc="none", color=c, ms=6)
            axp.plot(np.add(per.u, off), per.y, "o", mfc="none", color=c, ms=6, label=d)
    if branches:
        ax.plot([], [], color="0.55", label="model: stable")
        ax.plot([], [], color="0.55", ls="--", label="model: unstable")
    ax.set_ylabel(f"{'ω_l' if variable == 'omega_l' else 'r'} [{unit}]")
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    ax.set_title(title or "experimental bifurcation diagram (figure 4.17)", fontsize=10)
    axp.set_xlabel(xlabel)
    axp.set_ylabel("period T [s]")
    axp.grid(alpha=0.3)
    if axp.lines:
        axp.legend(fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


__all__ = ["RECORD", "RECORD_LOW", "LOW_VOLTAGE", "SETTLE", "FIRST_SETTLE", "CSV_COLUMNS",
           "SweepError", "Perturbation", "parse_perturbations", "SweepStep", "SweepPlan",
           "parse_voltages", "voltage_range", "parse_directions", "record_window",
           "plan_sweep", "split_plan", "default_namespaces", "StepResult", "classify_step",
           "simulate_plan", "write_results_csv", "read_results_csv", "plot_experiment",
           "ResultsCsv", "resume_plans"]
