"""Sweep planning, step classification, CSV round trip and the experiment plot (pure)."""

import math

import numpy as np
import pytest

from drill_sim.continuation.results import Branch, BranchPoint
from drill_sim.experiment.sweep import (
    CSV_COLUMNS,
    LOW_VOLTAGE,
    RECORD,
    RECORD_LOW,
    Perturbation,
    StepResult,
    SweepError,
    classify_step,
    parse_directions,
    parse_perturbations,
    parse_voltages,
    plan_sweep,
    plot_experiment,
    read_results_csv,
    simulate_plan,
    split_plan,
    voltage_range,
    write_results_csv,
)
from drill_sim.simulate.simulator import simulate


def test_range_includes_the_stop_voltage_and_rejects_bad_steps():
    assert voltage_range(0, 5, 0.5) == [0.5 * k for k in range(11)]
    assert voltage_range(0.1, 0.3, 0.1) == [0.1, 0.2, 0.3]
    for bad in ((0, 5, 0), (0, 5, -1), (5, 0, 1), (0, float("nan"), 1)):
        with pytest.raises(SweepError):
            voltage_range(*bad)


def test_voltage_list_and_directions_name_the_bad_value():
    assert parse_voltages("0.1, 1,5") == [0.1, 1.0, 5.0]
    with pytest.raises(SweepError, match="'abc'"):
        parse_voltages("1,abc")
    with pytest.raises(SweepError, match="nan"):
        parse_voltages("1,nan")
    with pytest.raises(SweepError, match="sideways"):
        parse_directions("up,sideways")


def test_up_runs_ascending_then_down_descending_with_the_thesis_windows():
    plan = plan_sweep([3, 0.5, 5], ("up", "down"), settle=20, first_settle=40)
    assert [(s.voltage, s.direction) for s in plan.steps] == [
        (0.5, "up"), (3, "up"), (5, "up"), (5, "down"), (3, "down"), (0.5, "down")]
    # 100 s below LOW_VOLTAGE, 50 s above (section 4.3.1)
    assert [s.record for s in plan.steps] == [RECORD_LOW, RECORD, RECORD] * 1 + \
        [RECORD, RECORD, RECORD_LOW]
    assert 0.5 < LOW_VOLTAGE < 3
    assert [s.settle for s in plan.steps] == [40, 20, 20, 40, 20, 20]
    assert plan.duration == pytest.approx(2 * (40 + 20 + 20 + 100 + 50 + 50))


def test_perturbation_parses_and_rejects_nonsense():
    assert Perturbation.parse("hold:0.5") == Perturbation("hold", 0.5)
    assert Perturbation.parse("kick:-5") == Perturbation("kick", -5.0)
    assert Perturbation.parse("none") is None
    for bad in ("push:1", "hold", "hold:-1", "kick:inf", "hold:x"):
        with pytest.raises(SweepError):
            Perturbation.parse(bad)


def test_two_plants_take_one_direction_each_keeping_the_history():
    plan = plan_sweep(voltage_range(0, 5, 1), ("up", "down"))
    a, b = split_plan(plan, 2)
    assert (a.namespace, b.namespace) == ("/rig1", "/rig2")
    assert [s.voltage for s in a.steps] == [0, 1, 2, 3, 4, 5]
    assert {s.direction for s in a.steps} == {"up"}
    assert [s.voltage for s in b.steps] == [5, 4, 3, 2, 1, 0]
    # together they record every step of the plan exactly once
    assert sorted(s.index for p in (a, b) for s in p.recorded) == list(range(12))


def test_chunks_start_with_a_lead_in_on_the_branch_they_continue():
    plan = plan_sweep(voltage_range(0, 5, 1), ("down",))
    chunks = split_plan(plan, 2)
    assert [s.voltage for s in chunks[0].steps] == [5, 4, 3]
    second = chunks[1]
    # lead-in: 5 V (steady rotation above fold E), then 3 V, settled, not recorded
    assert [(s.voltage, s.lead_in) for s in second.steps[:2]] == [(5, True), (3, True)]
    assert [s.voltage for s in second.recorded] == [2, 1, 0]
    assert sorted(s.index for p in chunks for s in p.recorded) == list(range(6))
    with pytest.raises(SweepError):
        split_plan(plan, 0)


def test_fewer_plants_than_directions_run_them_in_turn():
    (only,) = split_plan(plan_sweep([1, 2], ("up", "down")), 1)
    assert [s.direction for s in only.steps] == ["up", "up", "down", "down"]


def _steady(torsional, u, t_settle=40.0, t_record=50.0):
    tr = simulate(torsional, t_settle + t_record, u).sample_rate(200)
    tail = tr.t >= t_settle
    return tr.t[tail], tr["omega_l"][tail]


def test_steps_are_classed_as_in_figure_4_17(torsional):
    """Below u_Ep the discs stay stuck; at 1 V stick-slip with a period of a few
    seconds and minima at 0; at 5 V, above fold E, steady rotation."""
    stuck = classify_step(0.1, "up", *_steady(torsional, 0.1, 5, 20))
    assert stuck.cls == "stuck" and abs(stuck.omega_l_mean) < 1e-3
    lc = classify_step(1.0, "up", *_steady(torsional, 1.0), namespace="/rig1", step=3)
    assert lc.cls == "limit_cycle"
    assert 5 < lc.period < 8 and lc.n_cycles >= 5
    assert abs(lc.omega_l_min_mean) < 0.05 < lc.omega_l_mean < lc.omega_l_max_mean
    assert (lc.namespace, lc.step) == ("/rig1", 3)
    eq = classify_step(5.0, "down", *_steady(torsional, 5.0))
    assert eq.cls == "equilibrium" and math.isnan(eq.period)
    assert eq.omega_l_mean == pytest.approx(8.8, abs=0.3)  # measured 8.8272 rad/s (4.3.1)
    with pytest.raises(SweepError, match="bogus"):
        classify_step(1.0, "up", [0, 1, 2], [0, 0, 0], bogus=1)


def test_results_round_trip_through_csv_and_bad_files_are_named(tmp_path):
    rows = [StepResult(0.1, "up", "stuck", 0.0, 0.0, 0.0, namespace="/rig1", step=0),
            StepResult(1.0, "up", "limit_cycle", 1.6, 5.9, 0.0, 6.65, 6, step=1,
                       perturbation="hold:0.5"),
            StepResult(5.0, "down", "equilibrium", 8.8, 8.8, 8.8, r_mean=1e-3)]
    path = tmp_path / "exp.csv"
    write_results_csv(path, rows)
    header = path.read_text().splitlines()[0].split(",")
    assert tuple(header) == CSV_COLUMNS
    back = read_results_csv(path)
    assert [(r.voltage, r.direction, r.cls, r.period, r.n_cycles, r.perturbation)
            for r in back][:2] == [(0.1, "up", "stuck", back[0].period, 0, ""),
                                   (1.0, "up", "limit_cycle", 6.65, 6, "hold:0.5")]
    assert math.isnan(back[0].period) and back[2].r_mean == 1e-3
    bad = tmp_path / "bad.csv"
    bad.write_text("voltage,direction,class,omega_l_mean,omega_l_max_mean,"
                   "omega_l_min_mean,period\n1.0,up,limit_cycle,x,1,0,5\n")
    with pytest.raises(SweepError, match=r"bad.csv:2: omega_l_mean = 'x'"):
        read_results_csv(bad)
    bad.write_text("voltage,direction\n1,up\n")
    with pytest.raises(SweepError, match="missing column"):
        read_results_csv(bad)
    with pytest.raises(SweepError, match="wobble"):
        StepResult(1.0, "up", "wobble", 0, 0, 0)


def test_plot_writes_a_png_with_model_branches(tmp_path):
    rows = [StepResult(1.0, "up", "limit_cycle", 1.6, 5.9, 0.0, 6.65, 6),
            StepResult(3.0, "down", "equilibrium", 5.2, 5.2, 5.2)]
    eq = Branch("equilibrium", "u", [BranchPoint(u, np.zeros(4), u > 1.7, 1.7 * u, 1.7 * u)
                                     for u in np.linspace(0.2, 5, 20)])
    path = tmp_path / "fig.png"
    plot_experiment(rows, path, branches=[eq])
    assert path.stat().st_size > 10_000


def test_shorter_windows_keep_the_longer_one_at_low_voltage():
    plan = plan_sweep([0.5, 2.0], ("up",), settle=10, record=30, record_low=60)
    assert [s.record for s in plan.steps] == [60, 30]
    assert [s.record for s in plan_sweep([0.5, 2.0], ("up",), record=30).steps] == [30, 30]


def test_perturbation_per_direction():
    per = parse_perturbations("up=hold:0.5")
    assert per == {"up": Perturbation("hold", 0.5), "down": None}
    plan = plan_sweep([1, 2], ("up", "down"), perturbation=per)
    assert [str(s.perturbation or "") for s in plan.steps] == ["hold:0.5"] * 2 + [""] * 2
    with pytest.raises(SweepError, match="sideways"):
        parse_perturbations("sideways=hold:1")


def test_model_sweep_shows_the_hysteresis_of_figure_4_17(torsional):
    """Up with a brief hold per step: stick-slip persists to 3.75 V (fold E at 3.835 V);
    down from steady rotation: the equilibrium persists to 2 V and stick-slip returns
    below Hopf C (1.6865 V)."""
    plan = plan_sweep([1.5, 2.0, 2.5, 3.0, 3.75, 4.0], ("up", "down"), settle=10, record=25,
                      first_settle=20, perturbation=parse_perturbations("up=hold:0.5"))
    rows = [r for p in split_plan(plan, 2) for r in simulate_plan(torsional, p)]
    got = {(r.direction, r.voltage): r.cls for r in rows if r.voltage not in (2.5, 3.0)}
    assert got == {("up", 1.5): "limit_cycle", ("up", 2.0): "limit_cycle",
                   ("up", 3.75): "limit_cycle", ("up", 4.0): "equilibrium",
                   ("down", 4.0): "equilibrium", ("down", 3.75): "equilibrium",
                   ("down", 2.0): "equilibrium", ("down", 1.5): "limit_cycle"}
