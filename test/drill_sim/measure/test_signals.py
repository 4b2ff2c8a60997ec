"""Claims about drill_sim.measure.signals (thesis section 3.1, figure 4.20)."""

import numpy as np
import pytest

from drill_sim.measure.signals import (
    Differentiator,
    LowPass,
    differentiate,
    power_spectral_density,
    velocity_from_angle,
    zero_phase_lowpass,
)

FS = 1000.0
T = np.arange(0, 20_000) / FS   # 20 s at 1 kHz


def test_velocity_of_ramp_3t_is_3_from_the_start():
    v = velocity_from_angle(T, 3.0 * T)
    np.testing.assert_allclose(v, 3.0, rtol=1e-9)


def _amplitude_ratio(f_hz):
    theta = np.sin(2 * np.pi * f_hz * T)
    v = velocity_from_angle(T, theta)
    steady = v[T > 10.0]
    return np.max(np.abs(steady)) / (2 * np.pi * f_hz)


def test_velocity_preserves_amplitude_of_a_0p2_hz_sine_within_1_percent():
    assert _amplitude_ratio(0.2) == pytest.approx(1.0, rel=0.01)


def test_velocity_attenuates_a_200_hz_sine_by_more_than_20_db():
    assert 20 * np.log10(_amplitude_ratio(200.0)) < -20.0


def test_lowpass_cutoff_is_minus_3_db_at_200_rad_s():
    lp = LowPass(200.0, FS)
    tt = np.arange(0, 5.0, 1 / FS)
    y = lp.process(np.sin(200.0 * tt))
    gain = np.max(np.abs(y[tt > 2.0]))
    assert 20 * np.log10(gain) == pytest.approx(-3.01, abs=0.05)


def test_lowpass_chunks_equal_one_call_and_step_equals_process():
    x = np.random.default_rng(0).normal(size=3000)
    whole = LowPass(200.0, FS).process(x)
    lp = LowPass(200.0, FS)
    parts = np.concatenate([lp.process(x[:1234]), lp.process(x[1234:2000]),
                            [lp.step(v) for v in x[2000:2010]], lp.process(x[2010:])])
    np.testing.assert_allclose(parts, whole, rtol=1e-12, atol=1e-12)


def test_lowpass_reset_gives_steady_state_for_a_constant_input():
    lp = LowPass(200.0, FS, order=4)
    lp.reset(2.5)
    np.testing.assert_allclose(lp.process(np.full(100, 2.5)), 2.5, rtol=1e-12)


def test_chunked_differentiator_equals_batch_velocity():
    theta = 5.0 * T[:5000] + 0.3 * np.sin(2 * np.pi * 0.8 * T[:5000])
    batch = velocity_from_angle(T[:5000], theta)
    d = Differentiator()
    cuts = [0, 2, 700, 701, 2500, 5000]
    chunks = zip(cuts[:-1], cuts[1:], strict=True)
    stream = np.concatenate([d.process(T[a:b], theta[a:b]) for a, b in chunks])
    np.testing.assert_allclose(stream, batch, rtol=1e-10, atol=1e-10)


def test_differentiator_with_single_first_sample_matches_batch_after_sample_0():
    t = T[:500]
    theta = 2.0 * t + 0.1 * np.sin(t)
    batch = velocity_from_angle(t, theta)
    d = Differentiator(fs_hz=FS)
    stream = np.concatenate([d.process(t[:1], theta[:1]), d.process(t[1:], theta[1:])])
    assert stream[0] == 0.0
    np.testing.assert_allclose(stream[1:], batch[1:], rtol=1e-10, atol=1e-10)


def test_differentiator_rejects_a_gap_between_chunks():
    d = Differentiator()
    d.process(T[:100], T[:100])
    with pytest.raises(ValueError, match="uniformly sampled"):
        d.process(T[200:300], T[200:300])


def test_zero_phase_lowpass_has_no_lag_on_a_0p5_hz_sine():
    fs = 200.0
    tt = np.arange(0, 40.0, 1 / fs)
    clean = np.sin(2 * np.pi * 0.5 * tt)
    noisy = clean + 0.3 * np.random.default_rng(2).normal(size=tt.size)
    y = zero_phase_lowpass(noisy, fs, cutoff_hz=5.0)
    xc = np.correlate(y - y.mean(), clean - clean.mean(), mode="full")
    lag = int(np.argmax(xc)) - (tt.size - 1)
    assert lag == 0
    assert np.std(y - clean) < 0.1


def test_psd_of_a_0p83_hz_sine_peaks_at_0p83_hz():
    fs = 100.0
    tt = np.arange(0, 50.0, 1 / fs)
    x = 5.1964 + 0.2 * np.sin(2 * np.pi * 0.83 * tt)
    f, S = power_spectral_density(x, fs)
    resolution = f[1] - f[0]
    assert f[np.argmax(S)] == pytest.approx(0.83, abs=resolution)


def test_differentiate_repeats_the_second_sample_at_sample_0():
    v = differentiate([0.0, 0.1, 0.2], [0.0, 1.0, 3.0])
    np.testing.assert_allclose(v, [10.0, 10.0, 20.0])


def test_non_increasing_t_raises_value_error_naming_t():
    with pytest.raises(ValueError, match=r"strictly increasing: t\[2\]"):
        differentiate([0.0, 0.1, 0.1], [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="strictly increasing"):
        velocity_from_angle([0.0, 0.2, 0.1], [0.0, 1.0, 2.0])


def test_non_uniform_sampling_raises_value_error_naming_it():
    t = np.array([0.0, 0.001, 0.002, 0.0035, 0.0045])
    with pytest.raises(ValueError, match="not uniformly sampled"):
        velocity_from_angle(t, t)


def test_cutoff_above_nyquist_raises_value_error():
    with pytest.raises(ValueError, match="Nyquist"):
        LowPass(200.0, 50.0)
    with pytest.raises(ValueError, match="Nyquist"):
        zero_phase_lowpass(np.zeros(100), 8.0, cutoff_hz=5.0)
