"""Monodromy by finite differences of the event-aware flow: the trivial multiplier 1
and, for a stick-slip orbit, the multiplier 0 of the stick phase."""

import math

import numpy as np
import pytest
from known_models import BeltOscillator, HopfNormalForm

from drill_sim.periodic.floquet import monodromy
from drill_sim.periodic.saltation import saltation_matrix
from drill_sim.periodic.shooting import find_periodic_orbit
from drill_sim.simulate.simulator import simulate


def test_stick_slip_orbit_multipliers_include_1_and_during_stick_0(torsional):
    y = simulate(torsional, 60.0, 3.0, rtol=1e-8).simulator.y
    orbit = find_periodic_orbit(torsional, 3.0, y, 4.75)
    M = monodromy(torsional, 3.0, orbit.state, orbit.period)
    assert M.consistent, M.message
    mu = np.abs(M.multipliers)
    assert mu[0] == pytest.approx(1.0, abs=1e-4)          # flow direction
    assert M.trivial_error < 1e-3                           # M f = f
    assert mu[-1] < 1e-3                                    # stick: rank lost
    # the same nontrivial multipliers as the stick-onset return map
    assert np.sort(mu)[1] == pytest.approx(np.sort(np.abs(orbit.nontrivial))[-1], abs=1e-3)


def test_belt_oscillator_monodromy_has_multipliers_1_and_0():
    belt = BeltOscillator()
    orbit = find_periodic_orbit(belt, 0.0, [0.0, 0.0, 0.0, 0.0], None)
    M = monodromy(belt, 0.0, orbit.state, orbit.period)
    assert M.consistent
    assert np.sort(np.abs(M.multipliers)) == pytest.approx([0.0, 1.0], abs=1e-5)


def test_hopf_normal_form_monodromy():
    mu, omega = 0.2, 1.5
    model = HopfNormalForm(mu, omega)
    state = np.array([0.0, math.sqrt(mu), 0.0, model.offset])
    M = monodromy(model, 0.0, state, 2 * math.pi / omega, from_slip=False)
    assert sorted(M.multipliers.real) == pytest.approx(
        [math.exp(-4 * math.pi * mu / omega), 1.0], abs=1e-5)


def test_a_perturbation_that_changes_the_event_sequence_is_reported(torsional):
    y = simulate(torsional, 60.0, 3.0, rtol=1e-8).simulator.y
    orbit = find_periodic_orbit(torsional, 3.0, y, 4.75)
    # starting exactly at the stick onset, a perturbation of omega_l adds a slip phase
    M = monodromy(torsional, 3.0, orbit.state, orbit.period, from_slip=False, step=1e-3)
    assert not M.consistent and "event sequence" in M.message


def test_saltation_matrix_entering_stick_loses_a_dimension():
    # slip field f- with omega_l falling through 0, stick field f+ with omega_l held
    f_minus = np.array([1.0, -2.0])       # (alpha', omega_l') at the event
    f_plus = np.array([1.0, 0.0])
    S = saltation_matrix(f_minus, f_plus, [0.0, 1.0])
    assert np.linalg.matrix_rank(S) == 1 and np.allclose(S @ f_minus, f_plus)
    with pytest.raises(ValueError, match="grazing"):
        saltation_matrix([1.0, 0.0], f_plus, [0.0, 1.0])
