"""Analytic markers (4.7), (4.11), (4.20), (4.30)-(4.32), (5.12)-(5.14) against the thesis."""

import math

import pytest

from drill_sim import load_parameters
from drill_sim.equilibria.markers import critical_speed, d_min, markers, voltage_at


def test_torsional_markers_match_the_printed_values(torsional_params):
    m = markers(torsional_params)
    assert m.u_Ep == pytest.approx(0.1509, abs=5e-5)          # (4.7), thesis section 4.2.1
    assert m.d_min == pytest.approx(-0.00124, abs=5e-6)       # (4.21)
    # (4.30) are the Hopf points B and C of figure 4.9: 0.1849 V and 1.6865 V
    assert m.u_s1 == pytest.approx(0.1849, rel=2e-3)
    assert m.u_s2 == pytest.approx(1.6865, rel=2e-3)
    assert m.omega_e1 < m.omega_s1 < m.omega_s2 < m.omega_e2
    # the estimated law is of the type of figure 4.5(c): T_cl never climbs back to T_sl's
    # level before the valley, so there is no u_g1; u_g2 lies above fold E (3.835 V)
    assert m.u_g1 is None and m.u_g2 > 3.835
    assert m.omega_c is None and m.r_c is None and m.u_cc is None


def test_d_min_is_the_largest_of_d1_d2_d3(torsional_params):
    p = torsional_params
    b = p.b_u + p.db_u
    assert d_min(p) >= -b
    assert d_min(p) >= -b * p.J_A / p.J_u


def test_full_model_critical_speed_and_voltage(full_params):
    m = markers(full_params)
    omega_c, r_c = critical_speed(full_params)
    M = full_params.m_r + full_params.m_t
    assert omega_c == pytest.approx(math.sqrt(full_params.k_lat / M), rel=5e-3)
    assert m.u_cc == pytest.approx(voltage_at(full_params, omega_c))
    # the coupling-induced instabilities start above about 8.6 V (section 5.2.2)
    assert 8.5 < m.u_cc < 8.8
    assert r_c == pytest.approx(m.r_c)


@pytest.mark.parametrize("dm, thesis_ucc", [(5.0, 13.1712), (7.0, 16.2750)])
def test_u_cc_of_the_viscous_unbalance_cases_of_figure_5_16(dm, thesis_ucc):
    p = load_parameters("full", {"friction_law": "coulomb_viscous", "T_sl": 0.0,
                                 "T_sla": 0.0, "added_mass": dm})
    # our (5.14) with table 5.1 and (5.15) is 0.47-0.48 % below the printed values
    assert markers(p).u_cc == pytest.approx(thesis_ucc, rel=6e-3)


def test_g1_exists_for_a_law_that_rises_above_its_valley():
    """Figure 4.5(a): a hump above T_sl, a valley above T_sl: both u_g1 and u_g2 exist."""
    p = load_parameters("torsional", {"friction_law": "neural", "T_sl": 0.1,
                                      "nn_T": [0.3, -0.2], "nn_w": [2.0, 0.5], "b_l": 0.02})
    m = markers(p)
    assert m.omega_g1 is not None and m.omega_g1 < m.omega_e1 < m.omega_e2 < m.omega_g2
    assert m.u_Ep < m.u_g1 < m.u_g2
