"""The models (4.1) and (5.1): the simulator's right-hand sides against the thesis text."""

import math

import numpy as np
import pytest

from drill_sim import make_model

RNG = np.random.default_rng(7)


def thesis_residuals(p, y, acc, u):
    """The four equations of (5.1), written as printed, with alpha_dot = w_l - w_u and
    alpha_ddot = dw_l - dw_u; they must vanish for the model's accelerations."""
    a, x, yy, wu, wl, xd, yd = y[1], y[2], y[3], y[4], y[5], y[6], y[7]
    dwu, dwl, xdd, ydd, T_fu, T_fl = (acc.domega_u, acc.domega_l, acc.xddot, acc.yddot,
                                      acc.T_fu, acc.T_fl)
    ad, add = wl - wu, dwl - dwu
    mr, mt, e, k, b = p.m_r, p.m_t, p.e, p.k_lat, p.b_lat
    M = mr + mt
    s, c = math.sin(a), math.cos(a)
    r1 = p.J_u * dwu - p.k_theta * a + T_fu - p.k_m * u
    r2 = (M * xdd - mr * e * add * s - M * dwu * yy - mr * e * dwu * s + b * xd
          - 2 * M * wu * yd - 2 * mr * e * wu * ad * c - mr * e * ad ** 2 * c + k * x
          - M * wu ** 2 * x - b * wu * yy - mr * e * wu ** 2 * c)
    r3 = (M * ydd + mr * e * add * c + M * dwu * x + mr * e * dwu * c + b * yd
          + 2 * M * wu * xd - 2 * mr * e * wu * ad * s - mr * e * ad ** 2 * s + k * yy
          - M * wu ** 2 * yy + b * wu * x - mr * e * wu ** 2 * s)
    r4 = (-mr * xdd * e * s + mr * ydd * e * c + (mr * e ** 2 + p.J_C) * (add + dwu)
          + mr * dwu * e * (x * c + yy * s) + 2 * mr * e * xd * wu * c
          + 2 * mr * e * yd * wu * s + T_fl + mr * x * e * wu ** 2 * s
          - mr * yy * e * wu ** 2 * c + p.k_theta * a)
    return np.array([r1, r2, r3, r4])


def random_state(scale_lat=2e-3):
    return [0.3, RNG.uniform(-3, 3), RNG.normal(0, scale_lat), RNG.normal(0, scale_lat),
            RNG.uniform(0.5, 8), RNG.uniform(0.5, 12), RNG.normal(0, 0.02), RNG.normal(0, 0.02)]


@pytest.mark.parametrize("s_u,s_l", [(1, 1), (1, -1), (-1, 1), (1, 0), (0, 1), (0, 0)])
def test_full_model_satisfies_the_equations_of_5_1_in_every_mode(full, full_params, s_u, s_l):
    for _ in range(20):
        y = random_state()
        if s_u == 0:
            y[4] = 0.0
        if s_l == 0:
            y[5] = 0.0
        y[4] = abs(y[4]) * (s_u or 1) if s_u else 0.0
        y[5] = abs(y[5]) * (s_l or 1) if s_l else 0.0
        acc = full.accelerations(y, 2.5, s_u, s_l, fixed=False)
        res = thesis_residuals(full_params, y, acc, 2.5)
        assert np.max(np.abs(res)) < 1e-11, (s_u, s_l, res)
        if s_l == 0:
            assert acc.domega_l == 0.0       # stick: the holding torque keeps it at rest
        if s_u == 0:
            assert acc.domega_u == 0.0


def test_torsional_model_is_4_1(torsional, torsional_params):
    p = torsional_params
    y = [0.0, -1.2, 4.0, 6.0]
    dy = torsional.rhs(y, 3.0, 1, 1)
    T_fu = p.T_su + p.dT_su + (p.b_u + p.db_u) * 4.0
    T_fl = p.T_cl + (p.T_sl - p.T_cl) * math.exp(-(6.0 / p.omega_sl) ** p.delta_sl) + p.b_l * 6
    assert dy[0] == 4.0 and dy[1] == pytest.approx(2.0)
    assert dy[2] == pytest.approx((p.k_m * 3.0 + p.k_theta * -1.2 - T_fu) / p.J_u)
    assert dy[3] == pytest.approx((-p.k_theta * -1.2 - T_fl) / p.J_A)


def test_full_model_with_fixed_constraints_is_the_torsional_model(full_params):
    full = make_model(full_params)
    tors = make_model(full_params.replace(model="torsional", J_A=full_params.J_A_eff))
    for s_u, s_l in [(1, 1), (1, 0), (0, 1), (-1, -1)]:
        y4 = [0.2, -1.0, 3.0 * (s_u or 0), 5.0 * (s_l or 0)]
        y8 = [0.2, -1.0, 0.0, 0.0, y4[2], y4[3], 0.0, 0.0]
        d8 = full.rhs(y8, 2.0, s_u, s_l, fixed=True)
        d4 = tors.rhs(y4, 2.0, s_u, s_l)
        assert np.allclose([d8[0], d8[1], d8[4], d8[5]], d4, rtol=1e-14, atol=1e-15)
        assert d8[2] == d8[3] == d8[6] == d8[7] == 0.0


def test_J_A_of_table_4_1_is_J_C_plus_m_r_e_squared_of_table_5_1(full_params):
    assert full_params.J_A_eff == pytest.approx(0.0414, rel=1e-3)      # (3.23)


def test_holding_torque_of_the_full_model_depends_on_the_lateral_motion(full):
    y = [0.0, -1.0, 2e-3, -1e-3, 3.0, 0.0, 0.05, -0.02]
    at_rest = list(y)
    at_rest[2:4] = [0.0, 0.0]
    at_rest[6:8] = [0.0, 0.0]
    T_moving = full.lower_holding_torque(y, 2.0, 1)
    T_rest = full.lower_holding_torque(at_rest, 2.0, 1)
    assert T_rest == pytest.approx(0.0775 * 1.0, rel=1e-12)      # -k_theta alpha
    assert abs(T_moving - T_rest) > 1e-6


def test_impulsive_stop_conserves_the_lateral_momentum_equations(full, full_params):
    """Hold/kick apply an impulse on the lower disc only: the lateral rows of the
    mass matrix times the velocity jump vanish and omega_u is unchanged."""
    y = np.array([0.0, 0.7, 1e-3, 2e-3, 3.0, 6.0, 0.01, -0.03])
    z = full.velocity_jump_lower(y, 0.0)
    p = full_params
    M, eps = p.m_r + p.m_t, p.m_r * p.e
    d = z - y
    s, c = math.sin(y[1]), math.cos(y[1])
    assert z[5] == 0.0 and z[4] == y[4]
    assert M * d[6] - eps * s * d[5] == pytest.approx(0.0, abs=1e-15)
    assert M * d[7] + eps * c * d[5] == pytest.approx(0.0, abs=1e-15)


def test_fixing_the_constraints_recentres_the_disc(full):
    y = np.array([0.0, 0.7, 1e-3, 2e-3, 3.0, 6.0, 0.01, -0.03])
    z = full.fix_lateral(y)
    assert np.all(z[[2, 3, 6, 7]] == 0.0)
    assert z[4] == y[4] and z[1] == y[1]
