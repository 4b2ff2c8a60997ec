"""Pure analysis of recorded runs (drill_sim.experiment.records): steps from voltage changes
or from the experiment's events, speeds from encoder angles, gaps."""

import numpy as np
import pytest

from drill_sim.experiment import records as ra


def test_constant_voltage_runs_become_steps_classified_on_their_last_window():
    t = np.arange(0, 300.0, 0.01)
    u = np.select([t < 100, t < 160, t < 160.5], [2.0, 3.0, 0.0], 2.5)
    steps = ra.segment_steps(t, u)
    # the 0.5 s dip to 0 V is a switching transient, not a step
    assert [(s.voltage, s.direction) for s in steps] == [(2.0, "up"), (3.0, "up"),
                                                          (2.5, "down")]
    first, second, third = steps
    # the 50 s window of section 4.3.1, but never more than the second half of a step
    # (the transient after the change is left out)
    assert (first.t0, first.t1) == (pytest.approx(0.5 * 99.99), pytest.approx(99.99))
    assert second.t0 == pytest.approx(0.5 * (100.0 + 159.99))
    assert third.t0 == pytest.approx(299.99 - 50)
    assert ra.segment_steps(t, u, record=20.0)[0].t0 == pytest.approx(79.99)
    with pytest.raises(ra.RecordError, match="no constant-voltage step of at least 500 s"):
        ra.segment_steps(t, u, min_step=500.0)
    bad = u.copy()
    bad[7] = np.nan
    with pytest.raises(ra.RecordError, match=r"u\[7\] = nan at t = 0.07"):
        ra.segment_steps(t, bad)


def test_steps_from_experiment_events_use_their_record_windows():
    events = [
        {"event": "lead_in", "step": -1, "voltage": 1.0, "t": 0.0},
        {"event": "step_start", "step": 0, "voltage": 2.0, "direction": "up", "t": 10.0},
        {"event": "record_start", "step": 0, "t": 40.0},
        {"event": "step_end", "step": 0, "t": 90.0},
        {"event": "step_start", "step": 1, "voltage": 1.5, "direction": "down", "t": 90.0,
         "perturbation": "kick:2"},
        {"event": "record_start", "step": 1, "t": 120.0},
        {"event": "done", "t": 150.0},
    ]
    steps = ra.steps_from_events(events, t_end=150.0)
    assert [(s.index, s.voltage, s.direction, s.t0, s.t1, s.perturbation) for s in steps] == [
        (0, 2.0, "up", 40.0, 90.0, ""), (1, 1.5, "down", 120.0, 150.0, "kick:2")]


def test_lower_speed_from_the_encoder_where_the_filtered_one_is_missing():
    t = np.arange(0, 5.0, 1e-3)
    theta = 3.0 * t
    w = ra.lower_speed(t, theta)
    assert np.allclose(w, 3.0, atol=1e-9)
    filtered = np.full(t.size, 2.0)
    filtered[1000:2000] = np.nan
    w = ra.lower_speed(t, theta, filtered)
    assert np.all(w[:1000] == 2.0) and np.allclose(w[1000:2000], 3.0)


def test_lateral_radius_from_the_lvdts_where_the_filtered_one_is_missing():
    t = np.arange(0, 5.0, 1e-3)
    x0, y0 = np.full(t.size, 3e-4), np.full(t.size, -4e-4)
    assert np.allclose(ra.lateral_radius(t, x0, y0), 5e-4, rtol=1e-9)
    filtered = np.full(t.size, 1e-4)
    # fully recorded: the LVDT signals are not needed (here they are all missing)
    assert np.array_equal(ra.lateral_radius(t, x0 * np.nan, y0, filtered), filtered)
    filtered[1000:2000] = np.nan
    r = ra.lateral_radius(t, x0, y0, filtered)
    assert np.all(r[:1000] == 1e-4) and np.allclose(r[1000:2000], 5e-4, rtol=1e-9)
    with pytest.raises(ra.RecordError, match="no LVDT sample in the record"):
        ra.lateral_radius(t, x0 * np.nan, y0, filtered)


def test_gaps_count_intervals_far_above_the_median():
    t = np.r_[np.arange(0, 1.0, 0.01), np.arange(1.5, 2.0, 0.01)]
    assert ra.gaps(t) == (1, pytest.approx(0.51))
    assert ra.gaps(np.arange(0, 1.0, 0.01)) == (0, 0.0)
