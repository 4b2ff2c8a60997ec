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


def test_the_profile_measures_the_correctors_run_when_it_is_that_run():
    """Given the dense fixed-time run from y0 over T, orbit_profile measures it (no new
    run, the same profile); a run to the stick-onset section or from another state is
    not that run, and a new one is made."""
    import dataclasses

    from drill_sim.model.models import make_model
    from drill_sim.model.parameters import load_parameters
    from drill_sim.periodic.flow import Flow
    from drill_sim.periodic.orbit import orbit_profile

    flow = Flow(make_model(load_parameters("torsional")), 3.0)
    y0 = flow.to_section(flow.model.rest_state(), returns=3).y
    T = flow.to_section(y0).T
    idx = np.arange(1, 4)
    fresh = orbit_profile(flow, y0, T, idx=idx)
    run = flow.run(y0, T, dense=True)
    runs = flow.n_runs
    same = orbit_profile(flow, y0, T, idx=idx, run=run)
    assert flow.n_runs == runs
    for f in dataclasses.fields(fresh):
        a, b = getattr(same, f.name), getattr(fresh, f.name)
        assert np.array_equal(a, b, equal_nan=True), f.name
    for other in (flow.to_section(y0, dense=True), flow.run(y0 + 1e-3, T, dense=True),
                  flow.run(y0, T)):
        runs = flow.n_runs
        orbit_profile(flow, y0, T, idx=idx, run=other)
        assert flow.n_runs == runs + 1
