"""Set-valued friction laws (3.3), (3.26), (3.31), (4.1), (3.5)."""

import numpy as np
import pytest

from drill_sim.measure.sensors import brake_force
from drill_sim.model.friction import (
    BearingFriction,
    CoulombFriction,
    CoulombViscousFriction,
    NeuralFriction,
    StribeckFriction,
    brake_torque,
    lower_friction,
    upper_friction,
)


def test_upper_stick_interval_is_asymmetric_as_in_3_26(torsional_params):
    up = upper_friction(torsional_params)
    assert up.lo == pytest.approx(-0.37975 - 0.00575)
    assert up.hi == pytest.approx(0.37975 - 0.00575)


def test_upper_slip_branch_is_continuous_at_the_interval_edges(torsional_params):
    up = upper_friction(torsional_params)
    assert up.slip_torque(1e-12) == pytest.approx(up.hi)
    assert up.slip_torque(-1e-12) == pytest.approx(up.lo)
    # viscous slopes b_u + db_u and b_u - db_u
    assert up.slip_torque(2.0) - up.slip_torque(1.0) == pytest.approx(2.4245 - 0.0084)
    assert up.slip_torque(-1.0) - up.slip_torque(-2.0) == pytest.approx(2.4245 + 0.0084)


def test_stribeck_law_reaches_the_static_level_at_zero_speed(torsional_params):
    lo = lower_friction(torsional_params)
    assert isinstance(lo, StribeckFriction)
    assert lo.slip_torque(1e-9) == pytest.approx(0.2781)
    assert lo.slip_torque(-1e-9) == pytest.approx(-0.2781)
    assert (lo.lo, lo.hi) == (-0.2781, 0.2781)


def test_estimated_law_is_humped_like_figure_4_1(torsional_params):
    lo = lower_friction(torsional_params)
    # positive damping at very low speed (delta_sl > 1), negative in the Stribeck
    # region, positive again where viscous friction dominates
    assert lo.slope(1e-6) == pytest.approx(0.0105, rel=1e-3)
    assert lo.slope(1.5) < 0
    assert lo.slope(8.0) > 0


def test_slope_matches_finite_differences():
    laws = [StribeckFriction(0.2781, 0.0473, 1.4302, 2.0575, 0.0105),
            CoulombViscousFriction(0.1, 0.02), CoulombFriction(0.2),
            NeuralFriction(0.2, (-0.15, 0.05), (1.2, 0.3), 0.01)]
    w = np.linspace(0.05, 10, 50)
    for law in laws:
        fd = (law.slip_torque(w + 1e-6) - law.slip_torque(w - 1e-6)) / 2e-6
        assert np.allclose(law.slope(w), fd, rtol=1e-5, atol=1e-8), law


def test_set_valued_selection_clips_the_external_torque_in_stick():
    law = CoulombFriction(0.3)
    assert law.select(0.0, 0.1) == pytest.approx(0.1)
    assert law.select(0.0, 0.5) == pytest.approx(0.3)
    assert law.select(0.0, -0.5) == pytest.approx(-0.3)
    assert law.select(2.0, -0.5) == pytest.approx(0.3)   # slip: depends on speed only


def test_neural_law_is_tanh_network_of_3_5_and_symmetric():
    law = NeuralFriction(0.2, (-0.15,), (1.2,), 0.01)
    w = np.array([0.3, 1.0, 4.0])
    expected = 0.2 - 0.15 * (1 - 2 / (1 + np.exp(2 * 1.2 * w))) + 0.01 * w
    assert np.allclose(law.slip_torque(w), expected)
    assert np.allclose(law.slip_torque(-w), -expected)


def test_viscous_only_law_of_section_5_2_4_has_no_stick_interval():
    law = CoulombViscousFriction(0.0, 0.0105)
    assert (law.lo, law.hi) == (0.0, 0.0)
    assert law.slip_torque(3.0) == pytest.approx(0.0105 * 3.0)


def test_brake_part_is_total_minus_bearing_in_slip(torsional_params):
    lo = lower_friction(torsional_params)
    bearing = BearingFriction(0.0171, 0.0092)
    w = np.array([0.5, 2.0, 6.0])
    T_fl = lo.slip_torque(w)
    T_flb = brake_torque(T_fl, w, lo, bearing)
    assert np.allclose(T_flb, T_fl - (0.0171 + 0.0092 * w))
    assert np.allclose(brake_force(T_flb, 0.042), T_flb / 0.042)


def test_brake_part_in_stick_keeps_both_parts_inside_their_intervals(torsional_params):
    lo = lower_friction(torsional_params)
    bearing = BearingFriction(0.0171, 0.0092)
    hold = np.array([-0.2781, -0.1, 0.0, 0.2, 0.2781])
    T_flb = brake_torque(hold, np.zeros(5), lo, bearing)
    T_fla = hold - T_flb
    assert np.all(np.abs(T_fla) <= 0.0171 + 1e-15)
    assert np.all(np.abs(T_flb) <= 0.2781 - 0.0171 + 1e-15)
