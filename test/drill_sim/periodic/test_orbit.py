"""The checks after Newton converged, shared by single and multiple shooting."""

import math

import numpy as np
import pytest

from drill_sim.periodic.flow import ShootingError
from drill_sim.periodic.orbit import OrbitProfile, PeriodicOrbit, check_converged


def orbit(sub_period=1, amplitude=2.0):
    profile = OrbitProfile(3.0, 0.0, 0.0, 0.0, True, 0.5, amplitude, sub_period)
    return PeriodicOrbit(3.0, np.zeros(4), 4.0, "period", np.array([1.0, 0.2]),
                         np.array([0.2]), True, profile, ("stick_lower",), 3, 1e-12)


def test_a_minimal_orbit_passes_unchanged():
    o = orbit()
    assert check_converged(o, "period", "u = 3 V", True, "shooting") is o


def test_an_orbit_that_closes_after_half_the_period_is_refused_naming_method_and_where():
    with pytest.raises(ShootingError, match=r"multiple shooting at u = 3 V .*T/2"):
        check_converged(orbit(sub_period=2), "period", "u = 3 V", True, "multiple shooting")
    # unless the caller asked for no minimal-period check
    assert check_converged(orbit(sub_period=2), "period", "u = 3 V", False, "shooting")


def test_an_equilibrium_found_on_the_period_section_is_refused():
    with pytest.raises(ShootingError, match="converged to an equilibrium"):
        check_converged(orbit(amplitude=1e-7), "period", "u = 3 V", True, "shooting")
    # on the stick-onset section a small amplitude is not checked
    assert check_converged(orbit(amplitude=1e-7), "stick_onset", "u", True, "shooting")
    assert math.isnan(orbit().profile.half_gap)
