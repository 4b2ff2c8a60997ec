"""Claims about identification.estimation: from records of the virtual rig (quantised encoders,
noisy LVDTs) the staged least squares of section 3.3.2 / 4.1 recovers the parameters it
frees with R^2 (3.22) near 1; bad names, short, non-exciting or incomplete data are
refused naming the problem; a fit from a start far away says it did not converge.

Records here are short (10 s) and starts close, so every fit takes about a second; the
full-length recovery of all stages is bench/estimation_recipe.py."""

import json

import numpy as np
import pytest
import yaml

from drill_sim.cli import main
from drill_sim.identification.estimation import (
    EstimationError,
    Record,
    fit,
    make_problem,
    r_squared,
    read_record_csv,
    record_from_columns,
    validate,
)
from drill_sim.identification.excitation import quasi_random, validation, write_excitation
from drill_sim.identification.stages import carry_over, simulate_upper, stage_parameters
from drill_sim.io.tables import sensor_table, write_csv
from drill_sim.measure.sensors import SensorConfig
from drill_sim.model.models import make_model
from drill_sim.model.parameters import load_parameters
from drill_sim.simulate.simulator import simulate

DISCONNECTED = 1e-9   # k_theta of a string that transmits no torque: the upper part alone


def virtual_record(params, excitation, duration, rate=1000.0):
    """What the rig's sensors record for the excitation (drill-sim simulate --sensors)."""
    model = make_model(params)
    result = simulate(model, duration, excitation.schedule)
    cols = sensor_table(result.sample_rate(rate), model.has_lateral,
                        SensorConfig.from_parameters(params))
    return cols


def relative_errors(result, true):
    return {n: result.values[n] / getattr(true, n) - 1 for n in result.problem.free}


@pytest.fixture(scope="module")
def true_torsional():
    return load_parameters("torsional")


@pytest.fixture(scope="module")
def true_full():
    return load_parameters("full")


@pytest.fixture(scope="module")
def upper_cols(true_torsional):
    return virtual_record(true_torsional.replace(k_theta=DISCONNECTED), quasi_random(10, 1), 10)


@pytest.fixture(scope="module")
def bearing_params(true_torsional):
    return stage_parameters("bearing", true_torsional)


@pytest.fixture(scope="module")
def lower_cols(bearing_params):
    return virtual_record(bearing_params, quasi_random(10, 2), 10)


@pytest.fixture(scope="module")
def brake_cols(true_torsional):
    return virtual_record(true_torsional, quasi_random(10, 3), 10)


def upper_start(true):
    return true.replace(k_m=true.k_m * 1.05, T_su=true.T_su * 0.95, dT_su=0.0,
                        b_u=true.b_u * 1.05, db_u=0.0)


# ------------------------------------------------------------------------- R^2 (3.22)
def test_r_squared_is_one_minus_the_error_over_the_spread_of_the_measurement():
    measured = np.array([1.0, 2.0, 3.0, 4.0])
    assert r_squared(measured, measured) == 1.0
    # sum of squared errors 1, spread about the mean 5
    assert r_squared(measured, [1.0, 2.0, 3.0, 5.0]) == pytest.approx(0.8)
    # the mean of the measurement scores 0
    assert r_squared(measured, np.full(4, 2.5)) == pytest.approx(0.0)


# ------------------------------------------------------------- the upper part alone
def test_closed_form_upper_part_matches_the_simulator_with_the_string_disconnected(
        true_torsional):
    p = true_torsional.replace(k_theta=DISCONNECTED)
    q = quasi_random(20, 5)
    t = np.arange(0, 20, 0.01)
    tr = simulate(make_model(p), 20, q.schedule, rtol=1e-9).sample(t)
    theta = simulate_upper(p, q.t, q.u, t)
    assert np.abs(theta - tr["theta_u"]).max() < 1e-5
    assert tr.stick_upper.any()  # the comparison includes stick phases


def test_upper_disc_below_its_static_friction_stays_stuck(true_torsional):
    p = true_torsional
    u = 0.9 * (p.T_su + p.dT_su) / p.k_m   # k_m u inside the stick interval (3.26)
    theta = simulate_upper(p, [0.0], [u], np.linspace(0, 5, 50))
    assert np.all(theta == 0.0)
    theta = simulate_upper(p, [0.0], [1.2 * (p.T_su + p.dT_su) / p.k_m], np.linspace(0, 5, 50))
    assert theta[-1] > 0


def test_upper_stage_recovers_k_m_and_the_upper_friction_curve(upper_cols, true_torsional):
    rec = record_from_columns(upper_cols, "upper.csv")
    result = fit(rec, upper_start(true_torsional), stage="upper")
    err = relative_errors(result, true_torsional)
    assert result.converged, result.reasons
    assert abs(err["k_m"]) < 0.01
    for n in ("T_su", "b_u"):
        assert abs(err[n]) < 0.01, (n, err[n])
    for n in ("dT_su", "db_u"):   # the small asymmetries of (3.26)
        assert abs(err[n]) < 0.05, (n, err[n])
    assert result.r2["theta_u"] >= 0.999
    assert result.problem.signals == ("theta_u",)
    # J_u is known (3.24): the fitted parameter set keeps it
    assert result.parameters.J_u == true_torsional.J_u


def test_standard_errors_shrink_with_a_longer_record(true_torsional, upper_cols):
    start = upper_start(true_torsional)
    short = fit(record_from_columns({k: v[:4001] for k, v in upper_cols.items()}, "4 s"),
                start, stage="upper")
    full = fit(record_from_columns(upper_cols, "10 s"), start, stage="upper")
    for n in ("k_m", "T_su", "b_u"):
        assert 0 < full.std_errors[n] < short.std_errors[n], n
        # and the estimate lies within a few standard errors of the other
        assert abs(full.values[n] - short.values[n]) < 20 * short.std_errors[n] + 1e-12


# ---------------------------------------------------------------- the lower stages
def test_lower_stage_recovers_string_stiffness_inertia_and_bearing_friction(
        lower_cols, true_torsional):
    t = true_torsional
    start = t.replace(k_theta=t.k_theta * 1.05, J_A=t.J_A * 0.95, T_sla=t.T_sla * 1.1,
                      b_la=t.b_la * 0.9)
    result = fit(record_from_columns(lower_cols, "lower.csv"), start, stage="lower")
    err = relative_errors(result, t)
    assert result.converged, result.reasons
    assert abs(err["k_theta"]) < 0.01 and abs(err["J_A"]) < 0.01
    assert abs(err["T_sla"]) < 0.05 and abs(err["b_la"]) < 0.05
    assert result.r2["theta_l"] >= 0.999 and result.r2["theta_u"] >= 0.999
    # the fitted file keeps the brake friction of the start: only the bearings were fitted
    assert result.parameters.friction_law == "stribeck"
    assert result.parameters.T_sl == t.T_sl


def test_friction_stage_recovers_the_stribeck_curve_and_validates_on_a_second_signal(
        brake_cols, true_torsional):
    t = true_torsional
    start = t.replace(T_sl=t.T_sl * 1.05, T_cl=t.T_cl * 0.95, omega_sl=t.omega_sl * 1.05,
                      delta_sl=t.delta_sl * 0.95, b_l=t.b_l * 1.05)
    result = fit(record_from_columns(brake_cols, "brake.csv"), start, stage="friction")
    err = relative_errors(result, t)
    assert result.converged, result.reasons
    assert set(err) == {"T_sl", "T_cl", "omega_sl", "delta_sl", "b_l"}
    assert max(abs(v) for v in err.values()) < 0.05, err
    assert result.r2["theta_l"] >= 0.999
    second = record_from_columns(virtual_record(t, validation(10, 0), 10), "validation.csv")
    r2 = validate(result, second)
    assert r2["theta_l"] >= 0.999
    assert result.report()["validation_r2"] == r2


def test_lateral_stage_recovers_unbalance_and_lateral_stiffness_with_J_C_from_3_23(true_full):
    t = true_full
    rec = record_from_columns(virtual_record(t, quasi_random(10, 4), 10), "lateral.csv")
    start = t.replace(e=t.e * 1.05, k_lat=t.k_lat * 0.97)
    start = start.replace(J_C=t.J_C + t.m_r * t.e ** 2 - t.m_r * start.e ** 2)
    result = fit(rec, start, stage="lateral", free="e,k_lat")
    err = relative_errors(result, t)
    assert result.converged, result.reasons
    assert abs(err["e"]) < 0.01 and abs(err["k_lat"]) < 0.01
    assert result.r2["r"] >= 0.99
    p = result.parameters
    # J_A = J_C + m_r e^2 is what the lower stage measured; (3.23) keeps it
    assert p.J_C + p.m_r * p.e ** 2 == pytest.approx(t.J_C + t.m_r * t.e ** 2, rel=1e-12)


def test_carry_over_starts_the_lateral_stage_from_the_torsional_estimates(true_torsional,
                                                                          true_full):
    fitted = true_torsional.replace(k_m=4.5, k_theta=0.08, J_A=0.042, T_sl=0.3)
    start = carry_over(fitted, true_full, "lateral")
    assert start.model == "full"
    assert (start.k_m, start.k_theta, start.T_sl) == (4.5, 0.08, 0.3)
    assert start.J_C + start.m_r * start.e ** 2 == pytest.approx(0.042)
    # before the lower stage only the upper part is known: the string keeps its start
    template = true_torsional.replace(k_theta=0.09)
    lower = carry_over(fitted, template, "lower")
    assert (lower.k_m, lower.k_theta, lower.T_sl) == (4.5, 0.09, true_torsional.T_sl)


# ------------------------------------------------------------------------ bad input
def test_unknown_twice_fixed_and_free_or_foreign_names_are_refused(true_torsional):
    with pytest.raises(EstimationError, match="unknown parameter 'k_mm'.*k_m, T_su"):
        make_problem(true_torsional, "upper", "k_mm")
    with pytest.raises(EstimationError, match="'k_m' is given twice"):
        make_problem(true_torsional, None, "k_m,T_su,k_m")
    with pytest.raises(EstimationError, match="'J_A' is both free .* and fixed"):
        make_problem(true_torsional, "lower", "J_A,k_theta", fix="J_A")
    with pytest.raises(EstimationError, match="'k_theta' does not enter stage 'upper'"):
        make_problem(true_torsional, "upper", "k_m,k_theta")
    with pytest.raises(EstimationError, match="cannot be free together"):
        make_problem(true_torsional, "upper", "J_u,k_m,T_su,dT_su,b_u,db_u")
    with pytest.raises(EstimationError, match="full model"):
        make_problem(true_torsional, "lateral")
    with pytest.raises(EstimationError, match="nothing to fit"):
        make_problem(true_torsional, None, None)
    # --fix takes a parameter out of the stage's default set
    assert make_problem(true_torsional, "lower", fix="J_A").free == ("k_theta", "T_sla", "b_la")


def test_too_short_non_exciting_or_incomplete_records_are_refused(upper_cols, true_torsional):
    start = upper_start(true_torsional)
    short = record_from_columns({k: v[:500] for k, v in upper_cols.items()}, "short.csv")
    with pytest.raises(EstimationError, match="short.csv: record too short.*0.499 s"):
        fit(short, start, stage="upper")
    t = np.arange(0, 10, 0.001)
    constant = Record(t=t, u=np.full(t.size, 3.0), theta_u=0.5 * t, theta_l=0.4 * t,
                      source="constant.csv")
    with pytest.raises(EstimationError, match="not persistently exciting.*constant at 3 V"):
        fit(constant, start, stage="upper")
    no_lvdt = record_from_columns(upper_cols, "torsional.csv")
    with pytest.raises(EstimationError, match="compares r but the record has no x0 and y0"):
        fit(no_lvdt, load_parameters("full"), stage="lateral", free="k_lat")
    cols = dict(upper_cols)
    cols["theta_u"] = cols["theta_u"].copy()
    cols["theta_u"][1234] = np.nan
    with pytest.raises(EstimationError, match="theta_u at row 1235 .* not a finite number"):
        fit(record_from_columns(cols, "nan.csv"), start, stage="upper")
    with pytest.raises(EstimationError, match="no column 'u'"):
        record_from_columns({"t": t}, "no_u.csv")


def test_a_start_far_from_the_optimum_reports_that_it_did_not_converge(brake_cols,
                                                                      true_torsional):
    t = true_torsional
    # a Stribeck velocity 20 times too small ends in a local minimum (friction almost
    # Coulomb) whose R^2 is 0.9994: good by the thesis's standard, not for a virtual rig
    far = t.replace(omega_sl=t.omega_sl / 20)
    result = fit(record_from_columns(brake_cols, "brake.csv"), far, stage="friction",
                 free="omega_sl,T_sl", r2_min=0.9999)
    assert not result.converged
    assert any("R^2 of theta_l" in r for r in result.reasons), result.reasons
    # the iteration limit is a reason too
    capped = fit(record_from_columns(brake_cols, "brake.csv"), far, stage="friction",
                 free="omega_sl,T_sl", max_iterations=3)
    assert not capped.converged
    assert any("iteration limit" in r for r in capped.reasons), capped.reasons


def test_parameters_the_record_cannot_tell_apart_are_reported(true_torsional):
    # (3.10) is unchanged when J_u, k_m and the friction (3.26) are scaled together; with
    # db_u = 0 held fixed, freeing the other five leaves exactly that direction flat
    true = true_torsional.replace(k_theta=DISCONNECTED, db_u=0.0)
    rec = record_from_columns(virtual_record(true, quasi_random(8, 6), 8), "symmetric.csv")
    result = fit(rec, true.replace(k_m=true.k_m * 1.02), stage="upper",
                 free="J_u,k_m,T_su,dT_su,b_u")
    assert not result.converged
    assert any("cannot tell the parameters apart" in r for r in result.reasons), result.reasons


# ----------------------------------------------------------------------------- CLI
def test_cli_round_trip_writes_a_loadable_yaml_in_the_config_layout_and_the_report(
        tmp_path, upper_cols, capsys):
    csv = tmp_path / "upper.csv"
    write_csv(csv, upper_cols)
    out, report, plot = tmp_path / "fit.yaml", tmp_path / "fit.json", tmp_path / "fit.png"
    code = main(["estimate", "--csv", str(csv), "--config", "torsional", "--stage", "upper",
                 "--set", "k_m=4.5", "--set", "dT_su=0", "--output", str(out),
                 "--json", str(report), "--plot", str(plot)])
    assert code == 0, capsys.readouterr().err
    fitted = load_parameters(out)
    assert fitted.k_m == pytest.approx(4.3228, rel=0.01)
    shipped = yaml.safe_load(open("config/torsional.yaml"))["/**"]["ros__parameters"]
    written = yaml.safe_load(out.read_text())["/**"]["ros__parameters"]
    assert set(written) == set(shipped)
    doc = json.loads(report.read_text())
    assert {"parameters", "r2", "cost", "converged", "stage", "n_samples",
            "elapsed_s"} <= set(doc)
    assert set(doc["parameters"]["k_m"]) >= {"value", "std_error"}
    assert doc["stage"] == "upper" and doc["converged"] is True
    assert doc["r2"]["theta_u"] > 0.999
    assert plot.stat().st_size > 10000
    assert read_record_csv(csv).t.size == upper_cols["t"].size


def test_cli_writes_no_yaml_when_the_fit_did_not_converge(tmp_path, brake_cols, capsys):
    csv = tmp_path / "brake.csv"
    write_csv(csv, brake_cols)
    out, report = tmp_path / "fit.yaml", tmp_path / "fit.json"
    code = main(["estimate", "--csv", str(csv), "--config", "torsional", "--stage", "friction",
                 "--free", "omega_sl,T_sl", "--set", "omega_sl=0.07151", "--r2-min", "0.9999",
                 "--output", str(out), "--json", str(report)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("drill-sim: error: the fit did not converge") and err.count("\n") == 1
    assert not out.exists()
    assert json.loads(report.read_text())["converged"] is False


def test_cli_refuses_bad_names_and_data_in_one_line(tmp_path, upper_cols, capsys):
    csv = tmp_path / "upper.csv"
    write_csv(csv, upper_cols)
    out = tmp_path / "fit.yaml"
    base = ["estimate", "--csv", str(csv), "--config", "torsional", "--output", str(out)]
    for extra, expected in (
            (["--free", "k_m,nope"], "unknown parameter 'nope'"),
            (["--stage", "upper", "--free", "k_m", "--fix", "k_m"], "both free"),
            (["--stage", "upper", "--r2-min", "2"], "--r2-min '2' must lie in (0, 1]"),
    ):
        assert main(base + extra) == 2
        err = capsys.readouterr().err
        assert err.startswith("drill-sim: error: ") and expected in err and err.count("\n") == 1
    sched = tmp_path / "const.csv"
    write_excitation(sched, quasi_random(10, 0))
    assert main(["estimate", "--csv", str(tmp_path / "missing.csv"), "--config", "torsional",
                 "--stage", "upper", "--output", str(out)]) == 2
    assert "cannot read" in capsys.readouterr().err
    assert not out.exists()


# ---------------------------------------------------------------------------- bags
def test_a_bag_from_the_recorder_fits_like_its_csv_and_one_without_the_voltage_is_refused(
        tmp_path, upper_cols, capsys):
    bag_io = pytest.importorskip("drill_sim.io.bags")
    every = slice(None, None, 5)   # 200 Hz keeps the bag small
    rec = bag_io.RigRecord(t=upper_cols["t"][every], u=upper_cols["u"][every],
                           theta_u=upper_cols["theta_u"][every],
                           theta_l=upper_cols["theta_l"][every])
    bag = tmp_path / "upper_bag"
    bag_io.write_record(bag, rec)
    out = tmp_path / "fit.yaml"
    args = ["estimate", "--bag", str(bag), "--config", "torsional", "--stage", "upper",
            "--set", "k_m=4.5", "--output", str(out)]
    assert main(args) == 0, capsys.readouterr().err
    assert load_parameters(out).k_m == pytest.approx(4.3228, rel=0.01)
    # a bag with the encoders but no voltage command cannot be fitted
    bare = tmp_path / "no_voltage"
    with bag_io.BagWriter(bare) as w:
        w.add_topic("/joint_states", "sensor_msgs/msg/JointState")
    assert main(args[:2] + [str(bare)] + args[3:]) == 2
    err = capsys.readouterr().err
    assert err.startswith("drill-sim: error: bag ") and "missing topic" in err
    assert err.count("\n") == 1
