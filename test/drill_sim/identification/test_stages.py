"""The estimator's parameter facts come from the parameter metadata and the friction
registry (drill_sim.identification.stages): bounds, scales and each law's names."""

import numpy as np
import pytest

from drill_sim.identification.stages import (
    FITTABLE,
    LAW_NAMES,
    POSITIVE,
    TYPICAL,
    UPPER_NAMES,
    lower_bound,
    simulate_upper,
)
from drill_sim.model.parameters import load_parameters


def test_positive_fitted_parameters_are_those_the_metadata_requires_above_zero():
    assert POSITIVE == {"J_u", "k_m", "k_theta", "J_A", "J_C", "m_r", "k_lat", "omega_sl",
                        "delta_sl"}
    assert POSITIVE <= set(FITTABLE)


def test_fit_bounds_are_one_thousandth_zero_or_none_by_the_metadata():
    assert lower_bound("k_theta") == 1e-3
    assert lower_bound("T_sl") == 0.0 and lower_bound("b_lat") == 0.0
    assert lower_bound("dT_su") == -np.inf and lower_bound("db_u") == -np.inf
    signed = [n for n in FITTABLE if lower_bound(n) == -np.inf]
    assert signed == ["dT_su", "db_u"]


def test_zero_start_scales_are_the_typical_magnitudes_of_table_5_1():
    assert TYPICAL == {"dT_su": 0.01, "db_u": 0.01, "T_su": 0.4, "b_u": 2.0, "T_sl": 0.3,
                       "T_cl": 0.05, "b_l": 0.01, "T_sla": 0.02, "b_la": 0.01, "e": 0.005,
                       "m_t": 3.0, "b_lat": 25.0}


def test_each_laws_fittable_names_are_its_numeric_parameters():
    assert dict(LAW_NAMES) == {
        "stribeck": ("T_sl", "T_cl", "omega_sl", "delta_sl", "b_l"),
        "coulomb": ("T_sl",),
        "coulomb_viscous": ("T_sl", "b_l"),
        "neural": ("T_sl", "b_l"),
    }
    assert UPPER_NAMES == ("J_u", "k_m", "T_su", "dT_su", "b_u", "db_u")
    with pytest.raises(KeyError):
        LAW_NAMES["no_such_law"]


def test_upper_closed_form_reaches_the_speed_of_the_upper_law():
    """(3.10) with (3.26): at constant u the upper disc tends to (k_m u - T_su - dT_su) /
    (b_u + db_u); theta_u grows at that rate."""
    p = load_parameters("torsional")
    t = np.array([20.0, 21.0])
    theta = simulate_upper(p, [0.0], [1.0], t)
    w = (p.k_m * 1.0 - p.T_su - p.dT_su) / (p.b_u + p.db_u)
    assert theta[1] - theta[0] == pytest.approx(w, rel=1e-12)
