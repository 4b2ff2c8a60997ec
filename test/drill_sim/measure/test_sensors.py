"""Claims about drill_sim.measure.sensors (thesis section 3.1, (3.36) corrected by (A.2))."""

import numpy as np
import pytest

from drill_sim.measure.sensors import (
    COUNTS_UPPER,
    GEAR_RATIO,
    SensorConfig,
    Sensors,
    brake_force,
    co_rotating,
    fixed_frame,
    quantize_angle,
)
from drill_sim.model.parameters import RigParameters


@pytest.mark.parametrize("counts", [4000 * 3969 / 289, 40000.0])
def test_quantisation_step_is_two_pi_over_counts_and_error_in_minus_step_to_zero(counts):
    theta = np.linspace(-0.5, 2.0, 200_001)   # finer than one step
    q = quantize_angle(theta, counts)
    step = 2 * np.pi / counts
    levels = np.unique(np.round(q / step))
    assert np.all(np.diff(levels) == 1)          # consecutive levels one step apart
    err = q - theta
    assert np.all(err <= 1e-12) and np.all(err >= -step - 1e-12)


def test_upper_encoder_counts_are_4000_times_gear_ratio():
    # the rig counts whole motor-encoder pulses: one count is 2 pi / (4000 n) exactly
    assert COUNTS_UPPER == 4 * 1000 * GEAR_RATIO == 4000 * 3969 / 289
    assert SensorConfig().counts_upper == RigParameters().encoder_counts_upper == COUNTS_UPPER
    from drill_sim.model.parameters import load_parameters
    for config in ("torsional", "full"):       # the shipped files carry the exact ratio
        assert load_parameters(config).encoder_counts_upper == COUNTS_UPPER


def test_constant_whirl_in_co_rotating_frame_is_a_circle_at_omega_in_fixed_frame():
    r, omega = 0.003, 5.2
    t = np.linspace(0.0, 10.0, 5001)
    theta_u = omega * t
    x0, y0 = fixed_frame(np.full_like(t, r), np.zeros_like(t), theta_u)
    np.testing.assert_allclose(x0**2 + y0**2, r**2, rtol=1e-12)
    phase = np.unwrap(np.arctan2(y0, x0))
    np.testing.assert_allclose(phase, theta_u, atol=1e-12)


def test_co_rotating_inverts_fixed_frame():
    rng = np.random.default_rng(1)
    x, y, th = rng.normal(size=(3, 1000))
    x0, y0 = fixed_frame(x, y, th)
    xb, yb = co_rotating(x0, y0, th)
    np.testing.assert_allclose(xb, x, atol=1e-14)
    np.testing.assert_allclose(yb, y, atol=1e-14)


def test_lvdt_and_force_noise_std_match_config_over_100k_samples():
    cfg = SensorConfig(lvdt_noise_std=2e-5, brake_force_noise_std=0.05, seed=3)
    n = 100_000
    t = np.arange(n) * 1e-3
    zeros = np.zeros(n)
    out = Sensors(cfg).read(t, zeros, zeros, zeros, x=zeros, y=zeros)
    assert np.std(out.x0) == pytest.approx(2e-5, rel=0.02)
    assert np.std(out.y0) == pytest.approx(2e-5, rel=0.02)
    assert np.std(out.brake_force) == pytest.approx(0.05, rel=0.02)
    assert abs(np.corrcoef(out.x0, out.y0)[0, 1]) < 0.02


def _motion(n):
    t = np.arange(n) * 1e-3
    theta_u = 5.0 * t
    theta_l = 5.0 * t + 0.1 * np.sin(t)
    torque = 0.2 + 0.01 * np.cos(t)
    x, y = 1e-3 * np.cos(t), 1e-3 * np.sin(t)
    return t, theta_u, theta_l, torque, x, y


def test_chunked_reads_equal_one_read_with_same_seed():
    cfg = SensorConfig(lvdt_noise_std=1e-4, brake_force_noise_std=0.1, seed=7)
    t, tu, tl, T, x, y = _motion(2000)
    whole = Sensors(cfg).read(t, tu, tl, T, x=x, y=y)
    s = Sensors(cfg)
    a = s.read(t[:1000], tu[:1000], tl[:1000], T[:1000], x=x[:1000], y=y[:1000])
    b = s.read(t[1000:], tu[1000:], tl[1000:], T[1000:], x=x[1000:], y=y[1000:])
    for field in ("t", "theta_u", "theta_l", "x0", "y0", "brake_force"):
        joined = np.concatenate([getattr(a, field), getattr(b, field)])
        np.testing.assert_array_equal(joined, getattr(whole, field))


def test_sample_by_sample_reads_equal_one_read_bit_for_bit():
    """A plant reads one sample per tick (a path of its own): the same readings."""
    cfg = SensorConfig(lvdt_noise_std=1e-4, brake_force_noise_std=0.1, seed=7)
    t, tu, tl, T, x, y = _motion(300)
    whole = Sensors(cfg).read(t, tu, tl, T, x=x, y=y)
    s = Sensors(cfg)
    one = [s.read(t[i:i + 1], tu[i:i + 1], tl[i:i + 1], T[i:i + 1], x=x[i:i + 1],
                  y=y[i:i + 1]) for i in range(t.size)]
    for field in ("t", "theta_u", "theta_l", "x0", "y0", "brake_force"):
        joined = np.concatenate([getattr(r, field) for r in one])
        np.testing.assert_array_equal(joined, getattr(whole, field), err_msg=field)


def test_reconfigure_changes_the_noise_level_and_continues_the_noise_stream():
    """After reconfigure the LVDT noise is the old stream's next normals times the new
    std: twice the std, exactly twice the deviation of an unchanged sensor's reading."""
    t, tu, tl, T, x, y = _motion(200)
    cfg = SensorConfig(lvdt_noise_std=1e-4, seed=3)
    plain, changed = Sensors(cfg), Sensors(cfg)
    plain.read(t[:100], tu[:100], tl[:100], T[:100], x=x[:100], y=y[:100])
    changed.read(t[:100], tu[:100], tl[:100], T[:100], x=x[:100], y=y[:100])
    changed.reconfigure(SensorConfig(lvdt_noise_std=2e-4, seed=99))
    a = plain.read(t[100:], tu[100:], tl[100:], T[100:], x=x[100:], y=y[100:])
    b = changed.read(t[100:], tu[100:], tl[100:], T[100:], x=x[100:], y=y[100:])
    x0, _ = fixed_frame(x[100:], y[100:], tu[100:])
    np.testing.assert_allclose(b.x0 - x0, 2.0 * (a.x0 - x0), rtol=1e-9, atol=1e-15)
    changed.reset()                       # the new seed from here on
    np.testing.assert_array_equal(
        changed.read(t, tu, tl, T, x=x, y=y).x0,
        Sensors(SensorConfig(lvdt_noise_std=2e-4, seed=99)).read(t, tu, tl, T, x=x, y=y).x0)
    with pytest.raises(ValueError, match="must be a SensorConfig"):
        changed.reconfigure({"lvdt_noise_std": 1e-4})


def test_different_seed_gives_different_noise():
    t, tu, tl, T, x, y = _motion(100)
    a = Sensors(SensorConfig(seed=1)).read(t, tu, tl, T, x=x, y=y)
    b = Sensors(SensorConfig(seed=2)).read(t, tu, tl, T, x=x, y=y)
    assert not np.array_equal(a.x0, b.x0)


def test_torsional_model_reading_has_no_lvdt_and_quantised_angles():
    t, tu, tl, T, _, _ = _motion(100)
    out = Sensors().read(t, tu, tl, T)
    assert out.x0 is None and out.y0 is None
    np.testing.assert_array_equal(out.theta_u, quantize_angle(tu, COUNTS_UPPER))
    np.testing.assert_array_equal(out.theta_l, quantize_angle(tl, 40000.0))


def test_brake_force_is_torque_over_4p2_cm():
    T = np.array([0.0, 0.1, 0.2781])
    np.testing.assert_allclose(brake_force(T, 0.042), T / 0.042)
    out = Sensors().read(np.arange(3.0), np.zeros(3), np.zeros(3), T)
    np.testing.assert_allclose(out.brake_force, T / 0.042)


def test_config_from_parameters_takes_sensor_fields():
    p = RigParameters(lvdt_noise_std=1e-4, brake_force_noise_std=0.2, sensor_seed=5,
                      encoder_counts_lower=10000.0)
    cfg = SensorConfig.from_parameters(p)
    assert cfg == SensorConfig(counts_upper=p.encoder_counts_upper, counts_lower=10000.0,
                               lvdt_noise_std=1e-4, brake_force_noise_std=0.2, seed=5,
                               r_brake=0.042)


@pytest.mark.parametrize("field, value", [("counts_upper", 0.0), ("counts_lower", -1.0),
                                          ("lvdt_noise_std", -1e-5),
                                          ("brake_force_noise_std", float("nan")),
                                          ("r_brake", 0.0)])
def test_invalid_config_raises_value_error_naming_field_and_value(field, value):
    with pytest.raises(ValueError, match=f"{field} = {value!r}"):
        SensorConfig(**{field: value})


def test_quantize_rejects_non_positive_counts_and_read_rejects_shape_mismatch():
    with pytest.raises(ValueError, match="counts_per_rev = 0"):
        quantize_angle(1.0, 0)
    with pytest.raises(ValueError, match="theta_l"):
        Sensors().read(np.arange(3.0), np.zeros(3), np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="both"):
        Sensors().read(np.arange(3.0), np.zeros(3), np.zeros(3), np.zeros(3), x=np.zeros(3))
