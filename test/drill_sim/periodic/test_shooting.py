"""Shooting on the event-aware flow: the section stop of the simulator, known answers
(Hopf normal form, belt oscillator) and the 3 V stick-slip orbit of the torsional rig."""

import math

import numpy as np
import pytest
from known_models import BeltOscillator, HopfNormalForm

from drill_sim.periodic.shooting import Flow, ShootingError, find_periodic_orbit
from drill_sim.simulate.simulator import Simulator, simulate


def test_a_run_with_stop_events_ends_exactly_at_the_stick_onset(torsional):
    from drill_sim.periodic.shooting import analysis_voltage
    sim = Simulator(torsional, rtol=1e-9, keep_dense=False)
    sim.stop_events = frozenset({"stick_lower"})
    ev = sim.advance(100.0, analysis_voltage(3.0))
    assert ev is not None and ev.kind == "stick_lower" and sim.stopped is ev
    assert sim.t == ev.t < 100.0 and sim.y[torsional.OMEGA_L] == 0.0
    assert sim.mode.s_l == 0
    # going on reaches the next onset, one period later
    ev2 = sim.advance(100.0, analysis_voltage(3.0))
    assert ev2.kind == "stick_lower" and ev2.t > ev.t
    # without stop events the same run goes to the end
    plain = simulate(torsional, 10.0, 3.0, rtol=1e-9)
    assert plain.t1 == 10.0 and plain.simulator.stopped is None


def test_stick_slip_orbit_at_3_V_has_the_simulated_period_and_multipliers_1_and_0(torsional):
    y = simulate(torsional, 60.0, 3.0, rtol=1e-8).simulator.y
    orbit = find_periodic_orbit(torsional, 3.0, y, 4.75)
    assert orbit.section == "stick_onset" and orbit.profile.stick
    assert orbit.period == pytest.approx(4.746731889, rel=1e-8)
    assert orbit.profile.omega_l_max == pytest.approx(11.3419178, rel=1e-6)
    assert orbit.state[torsional.OMEGA_L] == 0.0
    mu = np.sort(np.abs(orbit.multipliers))
    assert mu[-1] == pytest.approx(1.0, abs=1e-12)        # the flow direction
    assert mu[0] < 1e-3                                    # stick: one dimension lost
    assert orbit.stable and orbit.residual < 1e-9


def test_hopf_normal_form_orbit_radius_period_and_multiplier():
    mu, omega = 0.3, 2.0
    model = HopfNormalForm(mu, omega)
    guess = np.array([0.0, 0.8, 0.0, model.offset])        # radius 0.8, not sqrt(0.3)
    orbit = find_periodic_orbit(model, 0.0, guess, 3.0, section="period")
    assert orbit.period == pytest.approx(2 * math.pi / omega, rel=1e-7)
    r = math.hypot(orbit.state[1], orbit.state[3] - model.offset)
    assert r == pytest.approx(math.sqrt(mu), rel=1e-7)
    assert (orbit.profile.omega_l_max - model.offset) == pytest.approx(math.sqrt(mu), rel=1e-6)
    mults = orbit.multipliers[np.argsort(-np.abs(orbit.multipliers))]
    assert mults[0] == pytest.approx(1.0, abs=1e-5)
    assert mults[1].real == pytest.approx(math.exp(-4 * math.pi * mu / omega), abs=1e-4)
    assert not orbit.profile.stick and orbit.stable


def test_belt_oscillator_stick_and_slip_times_and_multipliers():
    belt = BeltOscillator()
    orbit = find_periodic_orbit(belt, 0.0, [0.0, 0.0, 0.0, 0.0], None)
    assert orbit.section == "stick_onset"
    assert orbit.profile.stick_duration == pytest.approx(belt.stick_time(), rel=1e-8)
    assert orbit.period - orbit.profile.stick_duration == pytest.approx(belt.slip_time(),
                                                                        rel=1e-8)
    assert sorted(np.abs(orbit.multipliers)) == pytest.approx([0.0, 1.0], abs=1e-6)


def test_minimal_period_check_refuses_an_orbit_traversed_twice():
    model = HopfNormalForm(0.3, 2.0)
    guess = np.array([0.0, math.sqrt(0.3), 0.0, model.offset])
    with pytest.raises(ShootingError, match="minimal period"):
        find_periodic_orbit(model, 0.0, guess, 2 * (2 * math.pi / 2.0), section="period")


def test_no_stick_slip_orbit_above_fold_E_is_a_clear_error(torsional):
    y = simulate(torsional, 60.0, 3.0, rtol=1e-8).simulator.y
    with pytest.raises(ShootingError) as err:
        find_periodic_orbit(torsional, 4.5, Flow(torsional, 3.0).to_section(y).y, 4.7,
                            section="stick_onset")
    msg = str(err.value)
    assert "u = 4.5 V" in msg and "stick_onset" in msg and ("section" in msg)


def test_a_guess_that_settles_on_the_equilibrium_is_refused(torsional):
    from drill_sim.equilibria.points import equilibrium
    eq = equilibrium(torsional.params, 4.5).state(torsional.params)
    with pytest.raises(ShootingError, match="u = 4.5 V"):
        find_periodic_orbit(torsional, 4.5, eq + np.array([0, 0.01, 0, 0]), 4.6,
                            section="period")


def test_full_model_stick_slip_orbit_at_3_V(full):
    y = simulate(full, 60.0, 3.0, rtol=1e-8).simulator.y
    orbit = find_periodic_orbit(full, 3.0, y, 4.78)
    assert orbit.section == "stick_onset" and orbit.profile.stick and orbit.stable
    assert orbit.period == pytest.approx(4.775770668, rel=1e-8)
    assert orbit.profile.omega_l_max == pytest.approx(11.1576972, rel=2e-6)
    assert orbit.profile.r_max > 0                       # the disc whirls while it slips
    assert orbit.multipliers.size == full.n - 1           # theta_u left out
    assert min(np.abs(orbit.multipliers)) < 1e-3
