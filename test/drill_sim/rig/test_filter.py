"""The rig's filter without ROS (drill_sim.rig.filter): the stamps' sample grid, gaps and
restarts, the speeds as drill_sim computes them (differentiation + causal 200 rad/s
low-pass, section 3.1), the 5 Hz LVDT low-pass and r, cut-off changes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drill_sim.measure.signals import LowPass, velocity_from_angle
from drill_sim.model.parameters import ParameterError
from drill_sim.rig.filter import FilterSettings, RigFilter, Sampling


def _stamps(t) -> np.ndarray:
    ns = np.rint(np.asarray(t) * 1e9).astype(np.int64)
    return np.column_stack((ns // 10**9, ns % 10**9))


def _seconds(stamps) -> np.ndarray:
    return stamps[:, 0] + stamps[:, 1] * 1e-9


def test_stamps_are_placed_on_the_sample_grid():
    s = Sampling()
    assert s.place(10.000) == ("pending", None)
    assert s.place(10.001) == ("first", 1)
    assert s.fs == 1000.0
    assert s.place(10.002) == ("ok", 2)
    assert s.place(10.002) == ("skip", None)          # duplicate
    assert s.place(10.0015) == ("skip", None)         # out of order
    assert s.place(10.005) == ("gap", 5)              # two samples lost
    assert s.place(10.0063) == ("pending", None)      # off the grid: a new stream
    assert s.place(10.0073) == ("first", 1)
    assert s.place(2.0)[0] == "pending"               # far back: a bag played again
    fixed = Sampling(500.0)
    assert fixed.place(3.0) == ("new", 0) and fixed.place(3.002) == ("ok", 1)


def test_a_block_is_placed_only_if_it_continues_the_grid():
    s = Sampling(1000.0)
    s.place(1.0)
    assert np.array_equal(s.place_block(1.0 + np.arange(1, 4) * 1e-3), [1, 2, 3])
    assert s.place_block(1.0 + np.array([5, 6]) * 1e-3) is None     # sample 4 missing
    assert s.index == 3                                              # nothing changed
    assert s.place(1.005) == ("gap", 5)


def test_in_chunks_the_filter_gives_drill_sims_batch_velocities():
    f = RigFilter()
    t = 5.0 + np.arange(600) * 1e-3
    theta = 3.0 * t + 0.5 * np.sin(7.0 * t)
    angles = np.column_stack((theta, 2 * theta))
    out = []
    for a in range(0, t.size, 37):                    # chunks of one, then of 37
        f.add_joints(_stamps(t[a:a + 1]), angles[a:a + 1])
        f.add_joints(_stamps(t[a + 1:a + 37]), angles[a + 1:a + 37])
        out.append(f.take_joints())
    stamps = np.concatenate([o.stamps for o in out])
    velocity = np.concatenate([o.velocity for o in out])
    assert np.allclose(_seconds(stamps), t)
    assert np.array_equal(np.concatenate([o.position for o in out]), angles)
    assert np.allclose(velocity[:, 0], velocity_from_angle(t, theta), atol=1e-9)
    assert np.allclose(velocity[:, 1], velocity_from_angle(t, 2 * theta), atol=1e-9)
    assert np.array_equal(stamps, _stamps(t))         # the input stamps, exactly


def test_real_time_stamps_on_the_system_clock_give_the_same_speeds_as_stamps_from_0():
    """A real-time plant stamps with its ROS clock (~1.8e9 s): the grid and the speeds
    are those of the same samples stamped from 0 (the rate is estimated from the stamps)."""
    t = np.arange(1, 801) * 1e-3
    theta = 3.0 * t + 0.5 * np.sin(7.0 * t)
    angles = np.column_stack((theta, 2 * theta))
    epoch = _stamps([0.0])[0] + np.array([1_797_592_928, 770_777_523])
    got = []
    for offset in (np.zeros(2, np.int64), epoch):
        f = RigFilter()
        ns = _stamps(t)[:, 0] * 10**9 + _stamps(t)[:, 1] + offset[0] * 10**9 + offset[1]
        stamps = np.column_stack((ns // 10**9, ns % 10**9))
        for a in range(0, t.size, 50):
            f.add_joints(stamps[a:a + 1], angles[a:a + 1])
            f.add_joints(stamps[a + 1:a + 50], angles[a + 1:a + 50])
        out = f.take_joints()
        assert np.array_equal(out.stamps, stamps)
        got.append(out.velocity)
    np.testing.assert_allclose(got[1], got[0], rtol=0, atol=1e-9)


def test_the_lvdt_readings_are_low_passed_at_5_hz_from_the_first_reading():
    f = RigFilter(FilterSettings(rate=1000.0))
    t = 2.0 + np.arange(400) * 1e-3
    xy = np.column_stack((np.cos(t), np.sin(t)))
    f.add_lateral(_stamps(t[:150]), xy[:150])
    first = f.take_lateral()
    f.add_lateral(_stamps(t[150:]), xy[150:])
    pos = np.vstack((first.position, f.take_lateral().position))
    for j in range(2):
        lp = LowPass(2 * np.pi * 5.0, 1000.0)
        lp.reset(xy[0, j])
        assert np.allclose(pos[:, j], lp.process(xy[:, j]), atol=1e-12)
    assert np.allclose(pos[:, 2], np.hypot(pos[:, 0], pos[:, 1]))
    # a 5 Hz low-pass: a 50 Hz ripple is cut to below 2 % (second order: (5/50)^2 = 1 %)
    f = RigFilter(FilterSettings(rate=1000.0))
    t = np.arange(3000) * 1e-3
    f.add_lateral(_stamps(t), np.column_stack((np.sin(2 * np.pi * 50 * t), 0 * t)))
    assert np.max(np.abs(f.take_lateral().position[1000:, 0])) < 0.02


def test_duplicates_are_skipped_and_gaps_restart_the_filters_with_one_warning():
    warnings: list[str] = []
    f = RigFilter(warn=warnings.append)
    t = np.arange(1, 301) * 1e-3
    keep = np.ones(t.size, bool)
    keep[150:153] = False                              # three samples lost
    for k in np.flatnonzero(keep):
        f.add_joints(_stamps([t[k]]), [[2.0 * t[k], 0.0]])
        if k in (10, 11, 200):
            f.add_joints(_stamps([t[k]]), [[2.0 * t[k], 0.0]])  # the same stamp again
    f.add_joints(_stamps([0.5]), [[math.nan, 1.0]])
    got = f.take_joints()
    assert len(got.stamps) == keep.sum()
    assert np.allclose(_seconds(got.stamps), t[keep])
    assert np.allclose(got.velocity[:, 0], 2.0)         # a ramp: 2 rad/s throughout
    assert sum("duplicate or out-of-order" in w for w in warnings) == 1
    assert sum("samples missing" in w for w in warnings) == 1
    assert sum("non-finite" in w for w in warnings) == 1


def test_after_a_gap_the_speeds_start_again_from_the_new_samples():
    """A restart after a gap: the filter forgets the samples before it, so the speed
    right after the gap is that of the new samples, not a jump across the gap."""
    f = RigFilter(FilterSettings(rate=1000.0))
    t = np.arange(200) * 1e-3
    f.add_joints(_stamps(t), np.column_stack((1.0 * t, 0 * t)))
    t2 = 1.0 + np.arange(200) * 1e-3                  # 0.8 s lost, angle jumped by 5 rad
    f.add_joints(_stamps(t2), np.column_stack((5.0 - 1.0 * t2, 0 * t2)))
    v = f.take_joints().velocity[:, 0]
    assert np.allclose(v[:200], 1.0) and np.allclose(v[200:], -1.0)


def test_a_block_with_a_gap_or_a_nan_is_refused_whole():
    f = RigFilter()
    t = 1.0 + np.arange(100) * 1e-3
    angles = np.column_stack((t, 2 * t))
    f.add_joints(_stamps(t[:2]), angles[:2])          # the rate from the first two stamps
    assert f.add_joint_block(_stamps(t[2:50]), angles[2:50])
    assert not f.add_joint_block(_stamps(t[51:60]), angles[51:60])   # 50 missing
    bad = angles[50:60].copy()
    bad[3, 1] = math.nan
    assert not f.add_joint_block(_stamps(t[50:60]), bad)
    assert len(f.joint) == 50
    assert f.add_joint_block(_stamps(t[50:]), angles[50:])
    got = f.take_joints()
    assert np.allclose(got.velocity, [1.0, 2.0])


def test_the_stamps_give_the_rate_and_a_new_cut_off_starts_new_streams():
    t = np.arange(400) * 2e-3                         # 500 Hz from the stamps
    theta = np.sin(9.0 * t)
    f = RigFilter()
    f.add_joints(_stamps(t), np.column_stack((theta, theta)))
    assert f.joint.sampling.fs == 500.0
    default = f.take_joints().velocity[:, 0]
    assert np.allclose(default, velocity_from_angle(t, theta), atol=1e-9)
    assert f.configure(velocity_cutoff=100.0) == {"velocity_cutoff"}
    assert f.configure(velocity_cutoff=100.0) == set()
    f.add_joints(_stamps(t), np.column_stack((theta, theta)))   # same stamps: a new stream
    slow = f.take_joints().velocity[:, 0]
    assert np.allclose(slow, velocity_from_angle(t, theta, cutoff_rad_s=100.0), atol=1e-9)
    assert not np.allclose(slow, default, atol=1e-3)


def test_cut_offs_beyond_the_nyquist_frequency_are_refused_naming_the_value():
    f = RigFilter(FilterSettings(rate=100.0))
    with pytest.raises(ParameterError, match="'velocity_cutoff' = 400.0"):
        f.configure(velocity_cutoff=400.0)
    with pytest.raises(ParameterError, match="'lvdt_cutoff' = 60.0"):
        RigFilter(FilterSettings(rate=100.0, lvdt_cutoff=60.0))
    assert f.settings.velocity_cutoff == 200.0          # unchanged after a refusal
