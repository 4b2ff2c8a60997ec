"""Claims about drill_sim.measure.steady_state (thesis sections 4.3.1, 5.3.1)."""

import numpy as np
import pytest

from drill_sim.measure.steady_state import classify, local_extrema

T = np.arange(0, 50.0, 1e-3)   # a 50 s record at 1 kHz, as in the experiments


def stick_slip(t, period=3.0, stick=2.0, peak=10.0):
    """Flat zero for `stick` s, then a half-sine pulse up to `peak` for the rest."""
    phase = np.mod(t, period)
    slip = phase >= stick
    w = np.zeros_like(t)
    w[slip] = peak * np.sin(np.pi * (phase[slip] - stick) / (period - stick))
    return w


def test_all_zeros_is_stuck():
    s = classify(T, np.zeros_like(T))
    assert s.cls == "stuck"
    assert s.mean == 0.0 and np.isnan(s.period) and s.n_cycles == 0


def test_constant_with_small_noise_is_equilibrium_with_its_mean():
    w = 5.17 + 0.01 * np.random.default_rng(0).normal(size=T.size)
    s = classify(T, w)
    assert s.cls == "equilibrium"
    assert s.mean == pytest.approx(5.17, abs=1e-3)
    assert s.max_mean == s.min_mean == s.mean
    assert np.isnan(s.period)


def test_stick_slip_is_limit_cycle_with_period_3_s_max_10_min_0():
    s = classify(T, stick_slip(T))
    assert s.cls == "limit_cycle"
    assert s.period == pytest.approx(3.0, rel=0.01)
    assert s.max_mean == pytest.approx(10.0, abs=1e-3)
    assert s.min_mean == pytest.approx(0.0, abs=1e-9)
    assert s.n_cycles >= 15
    assert s.mean == pytest.approx(10.0 * 2 / np.pi / 3.0, rel=1e-3)   # pulse area / period


def test_noisy_stick_slip_still_gives_one_extremum_per_cycle():
    w = stick_slip(T) + 0.02 * np.random.default_rng(1).normal(size=T.size)
    s = classify(T, w)
    assert s.cls == "limit_cycle"
    assert s.period == pytest.approx(3.0, rel=0.01)
    assert s.max_mean == pytest.approx(10.0, abs=0.1)
    assert s.min_mean == pytest.approx(0.0, abs=0.1)


def test_sine_around_6_with_amplitude_2_is_limit_cycle_with_its_period():
    w = 6.0 + 2.0 * np.sin(2 * np.pi * T / 1.7)
    r = 0.002 + 0.001 * np.cos(2 * np.pi * T / 1.7)
    s = classify(T, w, r=r)
    assert s.cls == "limit_cycle"
    assert s.period == pytest.approx(1.7, rel=1e-3)
    assert s.max_mean == pytest.approx(8.0, abs=1e-3)
    assert s.min_mean == pytest.approx(4.0, abs=1e-3)
    assert s.mean == pytest.approx(6.0, abs=1e-3)
    assert s.r_mean == pytest.approx(0.002, abs=1e-6)
    assert s.r_max_mean == pytest.approx(0.003, abs=1e-6)
    assert s.r_min_mean == pytest.approx(0.001, abs=1e-6)


def test_fewer_than_two_cycles_is_not_a_limit_cycle():
    t = np.arange(0, 1.5, 1e-3)
    s = classify(t, 6.0 + 2.0 * np.sin(2 * np.pi * t / 1.0))
    assert s.cls == "equilibrium"


def test_a_spiral_into_the_equilibrium_just_above_E_is_no_limit_cycle():
    """At 4.0 V (above fold E = 3.835 V) the equilibrium is a focus with eigenvalues
    -0.142 +- 1.368i /s: an oscillation left by the step loses about half its amplitude
    per 4.6 s period. Many periods of it are still in a 30 s record, but it dies out."""
    t = np.arange(0, 30.0, 1e-2)
    w = 6.95 + 5.0 * np.exp(-0.142 * t) * np.cos(1.368 * t)
    s = classify(t, w)
    assert s.cls == "equilibrium"
    assert s.mean == pytest.approx(6.95, abs=0.2)
    # just above the fold the run lingers near the vanished stick-slip orbit for a few
    # periods before it spirals in: whole periods in the record, but dying out
    ghost = np.where(t < 12.0, stick_slip(t, period=4.6, stick=1.5, peak=14.0),
                     6.95 + 4.0 * np.exp(-0.142 * (t - 12.0)) * np.cos(1.368 * (t - 12.0)))
    assert classify(t, ghost).cls == "equilibrium"
    assert classify(t, ghost, decay_ratio=0.0).cls == "limit_cycle"   # the test turned off


def test_a_limit_cycle_reached_from_a_larger_transient_is_still_a_limit_cycle():
    w = stick_slip(T) * (1.0 + 0.5 * np.exp(-T / 5.0))     # settles onto the cycle
    assert classify(T, w).cls == "limit_cycle"
    growing = 6.0 + 2.0 * (1 - np.exp(-T / 5.0)) * np.sin(2 * np.pi * T / 1.7)
    assert classify(T, growing).cls == "limit_cycle"


def test_r_statistics_are_nan_without_r():
    s = classify(T, np.full_like(T, 3.0))
    assert np.isnan(s.r_mean) and np.isnan(s.r_max_mean) and np.isnan(s.r_min_mean)


def test_local_extrema_plateau_is_one_extremum_and_a_flat_step_is_none():
    x = np.array([0, 1, 1, 1, 0, 0, 0, 2, 2, 3, 1], dtype=float)
    maxima, minima = local_extrema(x)
    assert list(maxima) == [2, 9]          # plateau 1..3 -> middle; 2,2 is a step, not a max
    assert list(minima) == [5]             # plateau 4..6 -> middle


@pytest.mark.parametrize("t, w, match", [
    (np.arange(5.0), np.zeros(4), "omega_l has 4 samples"),
    (np.array([0.0, 1.0, 1.0, 2.0]), np.zeros(4), "strictly increasing"),
    (np.arange(4.0), np.array([0.0, np.nan, 0.0, 0.0]), r"omega_l must be finite"),
    (np.arange(2.0), np.zeros(2), "at least 3 samples"),
])
def test_bad_inputs_raise_value_error_naming_the_problem(t, w, match):
    with pytest.raises(ValueError, match=match):
        classify(t, w)


def test_bad_r_and_bad_thresholds_raise():
    with pytest.raises(ValueError, match="r has 3 samples"):
        classify(np.arange(4.0), np.zeros(4), r=np.zeros(3))
    with pytest.raises(ValueError, match="stuck_speed"):
        classify(np.arange(4.0), np.zeros(4), stuck_speed=0.0)
    with pytest.raises(ValueError, match="decay_ratio = 1.5"):
        classify(np.arange(4.0), np.zeros(4), decay_ratio=1.5)
