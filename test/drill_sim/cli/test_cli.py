"""Claims about the ``drill-sim`` command line: bad input is one line on stderr
``drill-sim: error: ...`` naming the problem, exit code 2, no traceback; good input
writes the CSV contract (s, V, rad, rad/s, m, N)."""

import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drill_sim.cli import main
from drill_sim.io.tables import read_csv
from drill_sim.model.parameters import config_dir

TORSIONAL = str(config_dir() / "torsional.yaml")
FULL = str(config_dir() / "full.yaml")
TRUE_STATE = ["t", "theta_u", "theta_l", "omega_u", "omega_l", "alpha"]
LATERAL = ["x", "y", "x0", "y0", "r"]


@pytest.fixture(autouse=True)
def in_tmp(tmp_path, monkeypatch):
    """Every command runs in an empty folder, so relative names are the test's own."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MPLBACKEND", "Agg")


def simulate_argv(*extra, config=TORSIONAL, duration="5", rate="50", output="run.csv"):
    return ["simulate", "--config", config, "--duration", duration, "--rate", rate,
            "--output", output, *extra]


def run_ok(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "Traceback" not in err
    return out, err


def run_error(capsys, argv) -> str:
    """Run and check the error contract; returns the single stderr line."""
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    line = err.rstrip("\n")
    assert line.startswith("drill-sim: error: "), line
    return line


def run_subprocess(args, cwd):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "drill_sim", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def subprocess_error(args, cwd) -> str:
    """Run drill-sim in its own process and check the error contract there: exit code 2,
    one stderr line starting ``drill-sim: error: ``, no traceback; returns stderr."""
    proc = run_subprocess(args, cwd)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("drill-sim: error: "), proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    return proc.stderr


def schedule(tmp_path, text, name="u.csv"):
    (tmp_path / name).write_text(text)
    return name


# ------------------------------------------------------------------ bad voltage
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "NaN", "1e999"])
def test_nan_or_inf_voltage_is_rejected_with_one_line_error(capsys, value):
    line = run_error(capsys, simulate_argv(f"--voltage={value}"))
    assert f"--voltage '{value}'" in line and "not a finite number" in line
    assert not os.path.exists("run.csv")


def test_negative_inf_voltage_after_a_space_is_taken_as_the_value(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "-inf"))
    assert "'-inf'" in line and "not a finite number" in line


def test_negative_voltage_in_exponent_notation_is_accepted(capsys):
    run_ok(capsys, simulate_argv("--voltage", "-1e-1", duration="1"))
    assert np.all(read_csv("run.csv")["u"] == -0.1)


def test_non_numeric_voltage_is_rejected_with_one_line_error(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "abc"))
    assert "'abc'" in line and "not a number" in line


def test_voltage_and_schedule_together_are_rejected(capsys, tmp_path):
    name = schedule(tmp_path, "t,u\n0,1\n")
    line = run_error(capsys, simulate_argv("--voltage", "1", "--schedule", name))
    assert "not allowed with" in line


def test_no_voltage_at_all_is_rejected(capsys):
    line = run_error(capsys, simulate_argv())
    assert "--voltage" in line and "--schedule" in line


# ------------------------------------------------------------------ bad schedule
def test_schedule_with_non_monotone_time_is_rejected_with_one_line_error(capsys, tmp_path):
    name = schedule(tmp_path, "t,u\n0,1\n2,2\n1.5,3\n")
    line = run_error(capsys, simulate_argv("--schedule", name))
    assert "u.csv" in line and "line 4" in line and "1.5" in line and "np.float64" not in line


def test_schedule_with_a_gap_at_the_start_is_rejected_with_one_line_error(capsys, tmp_path):
    name = schedule(tmp_path, "t,u\n1,2\n3,1\n")
    line = run_error(capsys, simulate_argv("--schedule", name))
    assert "gap" in line and "t = 1.0 s" in line
    assert not os.path.exists("run.csv")


def test_schedule_with_a_missing_value_is_rejected_with_one_line_error(capsys, tmp_path):
    name = schedule(tmp_path, "t,u\n0,1\n1,\n")
    line = run_error(capsys, simulate_argv("--schedule", name))
    assert "line 3" in line and "['1', '']" in line


def test_schedule_with_nan_is_rejected_with_one_line_error(capsys, tmp_path):
    name = schedule(tmp_path, "t,u\n0,1\n1,nan\n")
    line = run_error(capsys, simulate_argv("--schedule", name))
    assert "line 3" in line and "nan" in line


def test_nonexistent_schedule_is_rejected_with_one_line_error(capsys):
    line = run_error(capsys, simulate_argv("--schedule", "missing.csv"))
    assert "missing.csv" in line


# ------------------------------------------------------------------ bad parameters
def test_unknown_set_parameter_is_rejected_with_one_line_error(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "1", "--set", "unknown_param=1"))
    assert "unknown parameter 'unknown_param'" in line


def test_negative_inertia_from_set_is_rejected_naming_key_and_value(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "1", "--set", "J_u=-1"))
    assert "'J_u' = -1.0" in line and "> 0" in line


def test_set_without_equals_sign_is_rejected(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "1", "--set", "J_u"))
    assert "'J_u'" in line and "NAME=VALUE" in line


def test_set_with_malformed_yaml_value_is_one_line(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "1", "--set", "nn_T=[1, 2"))
    assert "nn_T=[1, 2" in line and "not valid YAML" in line


def test_set_with_a_string_for_a_number_is_rejected(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "1", "--set", "T_sl=low"))
    assert "'T_sl' = 'low'" in line


def test_coulomb_above_static_level_from_set_is_rejected(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "1", "--set", "T_cl=0.3"))
    assert "'T_cl' = 0.3" in line


def test_repeated_set_overrides_are_all_applied(capsys):
    run_ok(capsys, simulate_argv("--voltage", "7", "--set", "voltage_limit=6",
                                 "--set", "T_sl=0.25", duration="1"))
    assert np.all(read_csv("run.csv")["u"] == 6.0)


@pytest.mark.parametrize("text, fragment", [
    ("/**:\n  ros__parameters:\n    J_u: [0.4765\n", "malformed YAML at line"),
    ("/**:\n  ros__parameters:\n\tJ_u: 0.4765\n", "malformed YAML at line 3"),
    ("/**:\n  ros__parameters:\n    J_u: 0.4765\n   k_m: 4.3228\n", "malformed YAML at line 4"),
    ("J_u: 0.4765\nk_m: 4.3228\n", "one node section"),
])
def test_malformed_yaml_config_is_rejected_with_one_line_error(capsys, tmp_path, text,
                                                               fragment):
    (tmp_path / "bad.yaml").write_text(text)
    line = run_error(capsys, simulate_argv("--voltage", "1", config="bad.yaml"))
    assert "bad.yaml" in line and fragment in line


def test_nonexistent_config_is_rejected_with_one_line_error(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "1", config="nowhere.yaml"))
    assert "'nowhere.yaml' does not exist" in line


def test_missing_config_option_is_rejected(capsys):
    line = run_error(capsys, ["simulate", "--voltage", "1", "--duration", "1",
                              "--output", "run.csv"])
    assert "--config" in line


# ------------------------------------------------------------------ bad run options
@pytest.mark.parametrize("value", ["0", "-5", "nan", "soon"])
def test_non_positive_or_non_numeric_duration_is_rejected(capsys, value):
    line = run_error(capsys, simulate_argv("--voltage", "1", duration=value))
    assert f"--duration '{value}'" in line


@pytest.mark.parametrize("value", ["0", "-10", "inf"])
def test_non_positive_or_infinite_rate_is_rejected(capsys, value):
    line = run_error(capsys, simulate_argv("--voltage", "1", rate=value))
    assert f"--rate '{value}'" in line


def test_sensor_output_at_a_rate_below_the_velocity_filter_is_rejected_up_front(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "1", "--sensors", rate="50"))
    assert "--rate '50'" in line and "--sensors" in line and "63.66 Hz" in line


def test_output_into_a_nonexistent_folder_is_rejected_with_one_line_error(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "1", output="no/such/dir/run.csv"))
    assert "no/such/dir/run.csv" in line and "does not exist" in line


def test_plot_into_a_nonexistent_folder_is_rejected_before_simulating(capsys):
    line = run_error(capsys, simulate_argv("--voltage", "1", "--plot", "nodir/p.png"))
    assert "nodir/p.png" in line
    assert not os.path.exists("run.csv")


def test_output_onto_a_folder_is_a_one_line_error(capsys, tmp_path):
    (tmp_path / "adir").mkdir()
    line = run_error(capsys, simulate_argv("--voltage", "1", output="adir"))
    assert "adir" in line


def test_unknown_option_and_no_command_are_one_line_errors(capsys):
    assert "--bogus" in run_error(capsys, simulate_argv("--voltage", "1", "--bogus"))
    assert "command" in run_error(capsys, [])


# ------------------------------------------------------------------ saturation
def test_voltage_beyond_the_limit_is_saturated_and_reported(capsys):
    out, err = run_ok(capsys, simulate_argv("--voltage", "7"))
    assert err.count("\n") == 1
    assert err.startswith("drill-sim: warning: ") and "saturated" in err and "7 V" in err
    assert "+-5 V" in err
    u = read_csv("run.csv")["u"]
    assert u.size == 251 and np.all(u == 5.0)


def test_negative_voltage_beyond_the_limit_saturates_at_minus_the_limit(capsys):
    _, err = run_ok(capsys, simulate_argv("--voltage", "-7", duration="1"))
    assert "saturated" in err and "-7 V" in err
    assert np.all(read_csv("run.csv")["u"] == -5.0)


def test_schedule_beyond_the_limit_is_saturated_and_reported(capsys, tmp_path):
    name = schedule(tmp_path, "t,u\n0,1\n1,6\n2,-8\n3,2\n")
    _, err = run_ok(capsys, simulate_argv("--schedule", name))
    assert "saturated" in err and "2 value(s)" in err and "first 6 V at t = 1 s" in err
    cols = read_csv("run.csv")
    t, u = cols["t"], cols["u"]
    assert np.all(u[(t > 1.01) & (t < 1.99)] == 5.0)
    assert np.all(u[(t > 2.01) & (t < 2.99)] == -5.0)


def test_voltage_within_the_limit_gives_no_warning(capsys):
    _, err = run_ok(capsys, simulate_argv("--voltage", "5", duration="1"))
    assert err == ""


# ------------------------------------------------------------------ happy paths
def test_torsional_csv_has_header_and_the_required_columns(capsys):
    out, _ = run_ok(capsys, simulate_argv("--voltage", "3"))
    assert "wrote run.csv (251 rows" in out
    header = Path("run.csv").read_text().splitlines()[0].split(",")
    assert header[:7] == ["t", "u", *TRUE_STATE[1:]]
    assert not set(LATERAL) & set(header)
    cols = read_csv("run.csv")
    np.testing.assert_allclose(cols["t"], np.arange(251) / 50.0, atol=1e-12)
    np.testing.assert_allclose(cols["alpha"], cols["theta_l"] - cols["theta_u"], atol=1e-9)
    assert np.all(cols["u"] == 3.0)
    assert cols["omega_u"][-1] > 0


def test_full_csv_has_lateral_columns_brake_force_and_stick_flags(capsys):
    run_ok(capsys, simulate_argv("--voltage", "3", config=FULL, rate="100"))
    cols = read_csv("run.csv")
    for name in TRUE_STATE + LATERAL + ["u", "brake_force", "stick_upper", "stick_lower"]:
        assert name in cols, name
    np.testing.assert_allclose(cols["r"], np.hypot(cols["x"], cols["y"]), rtol=1e-9)
    np.testing.assert_allclose(cols["r"], np.hypot(cols["x0"], cols["y0"]), rtol=1e-6,
                               atol=1e-15)
    assert set(np.unique(cols["stick_upper"])) <= {0, 1}
    assert set(np.unique(cols["stick_lower"])) <= {0, 1}


def test_torsional_csv_has_brake_force_and_stick_flags(capsys):
    run_ok(capsys, simulate_argv("--voltage", "3"))
    cols = read_csv("run.csv")
    assert {"brake_force", "stick_upper", "stick_lower"} <= set(cols)
    assert cols["stick_lower"][0] == 1          # starts at rest, stuck


def test_sensor_csv_has_quantised_angles_and_true_state_columns(capsys):
    run_ok(capsys, simulate_argv("--voltage", "3", "--sensors", config=FULL, rate="100"))
    cols = read_csv("run.csv")
    for name in TRUE_STATE + LATERAL + ["brake_force", "stick_upper", "stick_lower"]:
        assert name in cols, name
    for name in TRUE_STATE[1:] + LATERAL + ["brake_force"]:
        assert f"{name}_true" in cols, name
    assert np.ptp(cols["theta_l"]) > 1.0                 # the disc turned
    for key, counts in (("theta_l", 40000.0), ("theta_u", 4000 * 3969 / 289)):
        steps = cols[key] / (2 * np.pi / counts)
        np.testing.assert_allclose(steps, np.round(steps), atol=1e-5, err_msg=key)
        err = cols[key] - cols[f"{key}_true"]
        assert np.all(err <= 1e-9) and np.all(err >= -2 * np.pi / counts - 1e-9)
    assert not np.array_equal(cols["x0"], cols["x0_true"])   # noisy LVDTs


def test_plot_writes_a_non_empty_png(capsys):
    out, _ = run_ok(capsys, simulate_argv("--voltage", "3", "--plot", "run.png"))
    data = Path("run.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 1000
    assert "run.png" in out


def test_schedule_run_follows_the_schedule(capsys, tmp_path):
    name = schedule(tmp_path, "t,u\n0,1\n2,3\n3.5,0.5\n")
    _, err = run_ok(capsys, simulate_argv("--schedule", name))
    assert err == ""
    cols = read_csv("run.csv")
    t, u = cols["t"], cols["u"]
    assert np.all(u[t < 1.99] == 1.0)
    assert np.all(u[(t > 2.01) & (t < 3.49)] == 3.0)
    assert np.all(u[t > 3.51] == 0.5)


@pytest.mark.parametrize("name", ["torsional", "full"])
def test_bare_config_name_means_the_shipped_file(capsys, name):
    run_ok(capsys, simulate_argv("--voltage", "2", config=name, duration="1"))
    assert ("x" in read_csv("run.csv")) == (name == "full")


def test_equilibrium_at_3_V_prints_omega_eq_about_5_17(capsys):
    out, err = run_ok(capsys, ["equilibrium", "--config", TORSIONAL, "--voltage", "3"])
    assert err == ""
    assert "u_Ep = 0.150851 V" in out
    omegas = [float(w) for w in re.findall(r"omega_eq = (\S+) rad/s", out)]
    assert len(omegas) == 1 and omegas[0] == pytest.approx(5.17, abs=0.005)


def test_equilibrium_beyond_the_limit_is_saturated_and_reported(capsys):
    out7, err = run_ok(capsys, ["equilibrium", "--config", "torsional", "--voltage", "7"])
    assert "saturated" in err and "7 V" in err
    out5, _ = run_ok(capsys, ["equilibrium", "--config", "torsional", "--voltage", "5"])
    assert out7 == out5


@pytest.mark.parametrize("value", ["nan", "x"])
def test_equilibrium_with_bad_voltage_is_one_line_error(capsys, value):
    line = run_error(capsys, ["equilibrium", "--config", "torsional", "--voltage", value])
    assert f"'{value}'" in line


def test_equilibrium_takes_set_overrides(capsys):
    run_error(capsys, ["equilibrium", "--config", "torsional", "--set", "bogus=1",
                       "--voltage", "3"])
    out, _ = run_ok(capsys, ["equilibrium", "--config", "torsional", "--set", "k_m=8.6456",
                             "--voltage", "1.5"])
    assert float(re.search(r"omega_eq = (\S+)", out).group(1)) == pytest.approx(5.17, abs=0.01)


# ------------------------------------------------------------------ perturbations
def test_hold_stops_the_lower_disc_for_its_duration(capsys):
    # at 3 V the lower disc slips from about 1 s to 4.9 s (stick-slip); hold it at 2.5 s
    run_ok(capsys, simulate_argv("--voltage", "3", "--hold", "2.5:0.5", rate="100"))
    cols = read_csv("run.csv")
    t, w = cols["t"], cols["omega_l"]
    assert w[(t > 1.5) & (t < 2.495)].min() > 1.0
    assert np.all(w[(t > 2.505) & (t < 2.995)] == 0.0)
    assert np.all(cols["stick_lower"][(t > 2.505) & (t < 2.995)] == 1)


def test_kick_changes_the_lower_speed_by_its_amount(capsys):
    run_ok(capsys, simulate_argv("--voltage", "3", "--kick", "3:1", rate="100"))
    cols = read_csv("run.csv")
    t, w = cols["t"], cols["omega_l"]
    before = w[np.searchsorted(t, 2.99)]
    after = w[np.searchsorted(t, 3.01)]
    assert after - before == pytest.approx(1.0, abs=0.25)


def test_release_and_fix_lateral_switch_the_lateral_flag(capsys):
    run_ok(capsys, simulate_argv("--voltage", "3", "--set", "lateral_fixed=true",
                                 "--release-lateral", "1", "--fix-lateral", "3",
                                 config=FULL, rate="100"))
    cols = read_csv("run.csv")
    t, fixed = cols["t"], cols["lateral_fixed"]
    assert np.all(fixed[t < 0.995] == 1)
    assert np.all(fixed[(t > 1.005) & (t < 2.995)] == 0)
    assert np.all(fixed[t > 3.005] == 1)
    assert np.all(cols["r"][fixed == 1] == 0.0)
    assert cols["r"][(t > 1.005) & (t < 2.995)].max() > 0


@pytest.mark.parametrize("option", ["--release-lateral", "--fix-lateral"])
def test_lateral_perturbation_on_the_torsional_model_is_one_line_error(capsys, option):
    line = run_error(capsys, simulate_argv("--voltage", "3", option, "1"))
    assert "full model" in line


@pytest.mark.parametrize("option, value, fragment", [
    ("--hold", "1", "--hold '1': expected T:VALUE"),
    ("--hold", "1:-0.5", "hold duration -0.5"),
    ("--hold", "1:x", "--hold 'x'"),
    ("--kick", "1:nan", "--kick 'nan' is not a finite number"),
    ("--kick", "9:1", "after the end of the run"),
    ("--kick", "-1:1", "time must be finite and >= 0.0"),
    ("--release-lateral", "soon", "--release-lateral 'soon'"),
])
def test_bad_perturbation_options_are_one_line_errors(capsys, option, value, fragment):
    line = run_error(capsys, simulate_argv("--voltage", "3", option, value, config=FULL))
    assert fragment in line


def test_init_sets_the_initial_state(capsys):
    run_ok(capsys, simulate_argv("--voltage", "3", "--init", "omega_l=2", duration="1"))
    cols = read_csv("run.csv")
    assert cols["omega_l"][0] == 2.0 and cols["stick_lower"][0] == 0


@pytest.mark.parametrize("value, fragment", [
    ("bogus=1", "unknown state 'bogus'"),
    ("omega_l", "--init 'omega_l': expected NAME=VALUE"),
    ("omega_l=fast", "--init omega_l 'fast' is not a number"),
    ("omega_l=inf", "not a finite number"),
])
def test_bad_init_is_one_line_error(capsys, value, fragment):
    line = run_error(capsys, simulate_argv("--voltage", "3", "--init", value))
    assert fragment in line


def test_reference_integrator_runs(capsys):
    run_ok(capsys, simulate_argv("--voltage", "3", "--integrator", "reference", duration="1"))
    assert read_csv("run.csv")["t"].size == 51


# ------------------------------------------------------------------ real processes
def test_subprocess_nan_voltage_exits_2_with_one_line_and_no_traceback(tmp_path):
    err = subprocess_error(["simulate", "--config", "torsional", "--voltage", "nan",
                            "--duration", "5", "--output", "run.csv"], tmp_path)
    assert "'nan'" in err
    assert not (tmp_path / "run.csv").exists()


def test_subprocess_non_monotone_schedule_exits_2_with_one_line(tmp_path):
    (tmp_path / "u.csv").write_text("t,u\n0,1\n2,2\n1,3\n")
    err = subprocess_error(["simulate", "--config", "torsional", "--schedule", "u.csv",
                            "--duration", "5", "--output", "run.csv"], tmp_path)
    assert "t = 1.0 s" in err


def test_subprocess_malformed_yaml_exits_2_with_one_line(tmp_path):
    (tmp_path / "bad.yaml").write_text("/**:\n  ros__parameters:\n    J_u: [1\n")
    err = subprocess_error(["equilibrium", "--config", "bad.yaml", "--voltage", "3"],
                           tmp_path)
    assert err.startswith("drill-sim: error: bad.yaml: malformed YAML at line")


def test_subprocess_saturated_run_exits_0_with_a_warning_and_u_at_the_limit(tmp_path):
    proc = run_subprocess(["simulate", "--config", "full", "--voltage", "7", "--duration",
                           "2", "--rate", "100", "--output", "run.csv"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.startswith("drill-sim: warning: ") and "saturated" in proc.stderr
    assert proc.stderr.count("\n") == 1
    cols = read_csv(tmp_path / "run.csv")
    assert np.all(cols["u"] == 5.0) and "x0" in cols
    assert all(math.isfinite(v) for v in cols["r"])
