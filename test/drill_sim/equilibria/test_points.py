"""Equilibria (4.5), (4.9), (4.14), (5.2)/(5.3), (5.11)."""

import numpy as np
import pytest

from drill_sim import load_parameters
from drill_sim.equilibria.points import (
    equilibria,
    equilibrium,
    equilibrium_set,
    model_residual,
    residual,
    whirl_radius,
)


def test_u_Ep_of_4_7_is_0_1509_V(torsional_params):
    assert torsional_params.u_Ep == pytest.approx(0.1509, abs=5e-5)


def test_omega_eq_at_3_V_is_5_17_rad_s(torsional_params):
    # thesis 4.3.1: the model's equilibrium is close to the measured 5.1964 rad/s
    assert equilibrium(torsional_params, 3.0).omega == pytest.approx(5.17, abs=5e-3)


@pytest.mark.parametrize("config", ["torsional", "full"])
@pytest.mark.parametrize("u", [0.16, 0.5, 1.0, 3.0, 5.0, -1.0, -3.0])
def test_closed_form_equilibrium_zeroes_the_model_right_hand_side(config, u):
    params = load_parameters(config)
    eq = equilibrium(params, u)
    assert abs(residual(params, u, eq.omega)) < 1e-12
    assert model_residual(params, eq) < 1e-12
    assert np.sign(eq.omega) == np.sign(u)


def test_no_rotating_equilibrium_between_u_En_and_u_Ep(torsional_params):
    p = torsional_params
    for u in np.linspace(p.u_En * 0.999, p.u_Ep * 0.999, 7):
        assert equilibria(p, u) == []
        assert equilibrium_set(p, u) is not None
    assert equilibrium_set(p, p.u_Ep * 1.01) is None


def test_equilibrium_set_of_4_15(torsional_params):
    p = torsional_params
    s = equilibrium_set(p, 0.1)
    assert s.alpha_min == pytest.approx(max((-p.k_m * 0.1 - (p.T_su - p.dT_su)) / p.k_theta,
                                            -p.T_sl / p.k_theta))
    assert s.alpha_max == pytest.approx(min((-p.k_m * 0.1 + p.T_su + p.dT_su) / p.k_theta,
                                            p.T_sl / p.k_theta))
    # at u_Ep the set shrinks to the single point A of figure 4.7
    a = equilibrium_set(p, p.u_Ep)
    assert a.alpha_min == pytest.approx(a.alpha_max)


def test_whirl_radius_is_5_11_and_tends_to_m_r_e_over_M(full_params):
    p = full_params
    eq = equilibrium(p, 3.0)
    assert eq.r == pytest.approx(float(whirl_radius(p, eq.omega)), rel=1e-12)
    assert float(whirl_radius(p, 1e4)) == pytest.approx(p.m_r * p.e / (p.m_r + p.m_t), rel=1e-4)


def test_large_unbalance_gives_several_equilibria_as_in_figure_5_16():
    p = load_parameters("full", {"friction_law": "coulomb_viscous", "T_sl": 0.0, "T_sla": 0.0,
                                 "added_mass": 7.0, "voltage_limit": 30.0})
    assert len(equilibria(p, 15.0)) == 3
    assert len(equilibria(p, 17.0)) == 1
    for eq in equilibria(p, 15.0):
        assert model_residual(p, eq) < 1e-10
