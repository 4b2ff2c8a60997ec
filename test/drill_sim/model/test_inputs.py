"""Claims about drill_sim.model.inputs: voltage schedules, saturation as the amplifier does it,
and the perturbations of sections 4.3.1, 5.3.1; bad input is an InputError naming it."""

import math

import numpy as np
import pytest
from error_contract import one_line_error

from drill_sim.model.inputs import (
    FixLateral,
    Hold,
    InputError,
    Kick,
    ReleaseLateral,
    Saturation,
    Voltage,
    VoltageSchedule,
    check_perturbation,
    check_voltage,
    read_schedule,
    write_schedule,
)


def schedule_file(tmp_path, text, name="u.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def read_error(path) -> str:
    return one_line_error(InputError, read_schedule, path)


# ------------------------------------------------------------------ reading schedules
def test_schedule_csv_is_read_as_piecewise_constant_voltage(tmp_path):
    s = read_schedule(schedule_file(tmp_path, "t,u\n0,1.5\n2,3\n4.5,-1\n"))
    np.testing.assert_array_equal(s.t, [0.0, 2.0, 4.5])
    np.testing.assert_array_equal(s.u, [1.5, 3.0, -1.0])
    np.testing.assert_array_equal(s(np.array([0.0, 1.99, 2.0, 4.4, 4.5, 100.0])),
                                  [1.5, 1.5, 3.0, 3.0, -1.0, -1.0])
    np.testing.assert_array_equal(s.breakpoints(0.0, 4.0), [2.0])


def test_blank_lines_spaces_and_a_spreadsheet_bom_are_tolerated(tmp_path):
    s = read_schedule(schedule_file(tmp_path, "\ufefft , u\n0, 1\n\n 2 ,3\n,\n"))
    np.testing.assert_array_equal(s.u, [1.0, 3.0])


def test_write_schedule_round_trips(tmp_path):
    path = tmp_path / "w.csv"
    write_schedule(path, [0.0, 0.1, 1 / 3], [1.0, -2.5, 5.0])
    s = read_schedule(path)
    np.testing.assert_array_equal(s.t, [0.0, 0.1, 1 / 3])
    np.testing.assert_array_equal(s.u, [1.0, -2.5, 5.0])


@pytest.mark.parametrize("text, named", [
    pytest.param("t,u\n0,1\n1,\n", ["line 3", "['1', '']", "u.csv"], id="missing_cell"),
    pytest.param("t,u\n0,1\n2\n", ["line 3", "'2'"], id="missing_column"),
    pytest.param("t,u\n0,1,9\n", ["line 2", "'9'"], id="extra_column"),
    pytest.param("t,u\n0,1\n1,abc\n", ["line 3", "abc", "not a number"],
                 id="non_number_naming_the_value"),
])
def test_a_bad_row_is_rejected_naming_the_line(tmp_path, text, named):
    msg = read_error(schedule_file(tmp_path, text))
    for part in named:
        assert part in msg, (part, msg)


@pytest.mark.parametrize("cell", ["nan", "inf", "-inf"])
def test_non_finite_voltage_in_a_schedule_is_rejected_naming_line_and_value(tmp_path, cell):
    msg = read_error(schedule_file(tmp_path, f"t,u\n0,1\n1,{cell}\n"))
    assert "line 3" in msg and cell in msg and "finite" in msg


def test_non_increasing_time_is_rejected_naming_the_file_line_and_values(tmp_path):
    msg = read_error(schedule_file(tmp_path, "t,u\n0,1\n2,2\n\n1.5,3\n"))
    assert "line 5" in msg and "1.5" in msg and "2.0" in msg and "line 3" in msg


def test_duplicate_time_is_rejected_naming_the_line(tmp_path):
    msg = read_error(schedule_file(tmp_path, "t,u\n0,1\n1,2\n1,3\n"))
    assert "line 4" in msg and "1.0" in msg


@pytest.mark.parametrize("header", ["time,u", "t,v", "u,t", "t,u,x", "0,1"])
def test_wrong_header_is_rejected_showing_it(tmp_path, header):
    msg = read_error(schedule_file(tmp_path, f"{header}\n0,1\n"))
    assert "header must be 't,u'" in msg and header.split(",")[0] in msg


def test_empty_file_is_rejected(tmp_path):
    msg = read_error(schedule_file(tmp_path, ""))
    assert "empty" in msg


def test_header_without_rows_is_rejected(tmp_path):
    msg = read_error(schedule_file(tmp_path, "t,u\n\n"))
    assert "no data rows" in msg


def test_nonexistent_schedule_is_an_input_error(tmp_path):
    msg = read_error(tmp_path / "nope.csv")
    assert "nope.csv" in msg and "cannot read" in msg


def test_schedule_starting_after_t0_is_a_gap_naming_the_first_time(tmp_path):
    s = read_schedule(schedule_file(tmp_path, "t,u\n1,2\n3,1\n"))
    with pytest.raises(InputError) as info:
        s.check_covers(0.0)
    msg = str(info.value)
    assert "gap" in msg and "t = 1.0 s" in msg and "np.float64" not in msg
    s.check_covers(1.0)   # covers a run that starts at its first time
    read_schedule(schedule_file(tmp_path, "t,u\n0,2\n", "ok.csv")).check_covers(0.0)


# ------------------------------------------------------------------ VoltageSchedule itself
def test_schedule_object_rejects_non_monotone_time_naming_the_row():
    with pytest.raises(InputError, match=r"row 3: t = 1.0 after 2.0"):
        VoltageSchedule(np.array([0.0, 2.0, 1.0]), np.array([1.0, 2.0, 3.0]))


def test_schedule_object_rejects_nan_naming_the_row():
    with pytest.raises(InputError, match=r"row 2: t = 1.0, u = nan"):
        VoltageSchedule(np.array([0.0, 1.0]), np.array([1.0, np.nan]))


@pytest.mark.parametrize("t, u", [([], []), ([0.0, 1.0], [1.0]), ([[0.0]], [[1.0]])])
def test_schedule_object_rejects_empty_or_unequal_columns(t, u):
    with pytest.raises(InputError, match="equal-length, non-empty"):
        VoltageSchedule(np.array(t), np.array(u))


# ------------------------------------------------------------------ saturation
def test_schedule_values_beyond_the_limit_are_clipped_and_reported():
    s = VoltageSchedule(np.array([0.0, 1.0, 2.0, 3.0]), np.array([1.0, 6.0, -7.5, 4.0]))
    clipped, info = s.saturated(5.0)
    np.testing.assert_array_equal(clipped.u, [1.0, 5.0, -5.0, 4.0])
    np.testing.assert_array_equal(clipped.t, s.t)
    assert (info.count, info.first_value, info.first_time) == (2, 6.0, 1.0)
    msg = info.message(5.0)
    assert "saturated" in msg and "+-5 V" in msg and "2 value(s)" in msg and "6 V" in msg
    assert "t = 1 s" in msg


def test_schedule_within_the_limit_is_not_saturated():
    s = VoltageSchedule(np.array([0.0, 1.0]), np.array([-5.0, 5.0]))
    same, info = s.saturated(5.0)
    assert same is s and info.count == 0 and info == Saturation()


@pytest.mark.parametrize("u, clipped", [(7.0, 5.0), (-7.0, -5.0), (5.0000001, 5.0)])
def test_constant_voltage_beyond_the_limit_is_clipped_and_reported(u, clipped):
    v = Voltage.make(u, 5.0)
    assert v.kind == "constant" and v.constant == clipped and v.value(3.0) == clipped
    assert v.saturation.count == 1 and v.saturation.first_value == u


def test_constant_voltage_within_the_limit_is_kept_and_not_reported():
    v = Voltage.make(3.0, 5.0)
    assert v.constant == 3.0 and v.saturation.count == 0
    np.testing.assert_array_equal(v.values(np.array([0.0, 1.0])), [3.0, 3.0])


def test_voltage_from_a_schedule_is_saturated_and_keeps_its_breakpoints():
    v = Voltage.make(VoltageSchedule(np.array([0.0, 2.0]), np.array([9.0, 1.0])), 5.0)
    assert v.kind == "schedule" and v.saturation.count == 1
    assert v.value(1.0) == 5.0 and v.value(2.5) == 1.0
    np.testing.assert_array_equal(v.breakpoints(0.0, 10.0), [2.0])


def test_voltage_function_is_clipped_at_evaluation_and_non_finite_values_raise():
    v = Voltage.make(lambda t: 2.0 * t, 5.0)
    assert v.kind == "function" and v.value(1.0) == 2.0 and v.value(4.0) == 5.0
    np.testing.assert_array_equal(v.values(np.array([0.0, 10.0])), [0.0, 5.0])
    with pytest.raises(InputError, match="nan"):
        Voltage.make(lambda t: math.nan, 5.0).value(0.0)


@pytest.mark.parametrize("u", [math.nan, math.inf, -math.inf, "nan"])
def test_nan_or_inf_voltage_is_rejected(u):
    with pytest.raises(InputError, match="not a finite number"):
        Voltage.make(u, 5.0)


def test_check_voltage_names_what_was_checked():
    assert check_voltage("2.5") == 2.5
    with pytest.raises(InputError, match="--voltage inf V"):
        check_voltage(math.inf, "--voltage")


# ------------------------------------------------------------------ perturbations
def test_valid_perturbations_pass_the_check():
    for p in (Hold(1.0, 0.5), Kick(2.0, -1.0), ReleaseLateral(0.0), FixLateral(3.0)):
        check_perturbation(p, 0.0, has_lateral=True)


@pytest.mark.parametrize("p", [ReleaseLateral(1.0), FixLateral(1.0)])
def test_lateral_perturbation_on_the_torsional_model_is_rejected(p):
    with pytest.raises(InputError, match="needs the full model"):
        check_perturbation(p, 0.0, has_lateral=False)


@pytest.mark.parametrize("p, fragment", [
    (Hold(1.0, 0.0), "hold duration 0.0"),
    (Hold(1.0, -1.0), "hold duration -1.0"),
    (Hold(1.0, math.inf), "hold duration inf"),
    (Kick(1.0, math.nan), "kick nan"),
    (Kick(-1.0, 1.0), "time must be finite"),
    (Hold(math.nan, 1.0), "time must be finite"),
    ("push", "unknown perturbation 'push'"),
])
def test_bad_perturbation_is_rejected_naming_the_value(p, fragment):
    with pytest.raises(InputError, match=fragment):
        check_perturbation(p, 0.0, has_lateral=True)


class _StubSimulator:
    """The public state a perturbation works through, without any integration."""

    def __init__(self, model, y, fixed):
        self.model, self.y, self.fixed, self.held = model, np.array(y, float), fixed, False
        self.events = []

    def record(self, kind, detail=0.0):
        self.events.append((kind, detail))


def test_each_perturbation_applies_itself_through_the_simulators_public_state(full):
    y = [0.1, 0.2, 1e-4, -2e-4, 3.0, 4.0, 0.01, 0.02]
    sim = _StubSimulator(full, y, fixed=False)
    Kick(1.0, 0.5).perturb(sim)
    assert sim.y[full.OMEGA_L] == 4.5 and sim.y[full.OMEGA_U] == 3.0
    assert sim.y[full.XDOT] != 0.01                      # the lateral velocities follow (5.1)
    Hold(2.0, 0.25).perturb(sim)
    assert sim.held and sim.y[full.OMEGA_L] == 0.0
    FixLateral(3.0).perturb(sim)
    assert sim.fixed and np.all(sim.y[list(full.LATERAL)] == 0.0)
    ReleaseLateral(4.0).perturb(sim)
    assert not sim.fixed
    assert sim.events == [("kick", 0.5), ("hold_start", 0.25), ("fix_lateral", 0.0),
                          ("release_lateral", 0.0)]


def test_only_a_hold_lasts():
    assert Hold(2.0, 0.25).end_time() == 2.25
    assert [p.end_time() for p in (Kick(1.0, 1.0), ReleaseLateral(0.0), FixLateral(0.0))] == [
        None, None, None]
    assert [p.needs_lateral for p in (Hold(0, 1), Kick(0, 1), ReleaseLateral(0),
                                      FixLateral(0))] == [False, False, True, True]
