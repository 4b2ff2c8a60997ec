"""Claims about identification.excitation: the estimation and validation voltages of figure 3.13
stay in the amplifier range, are reproducible per seed, play as schedules, and the
persistence-of-excitation measure tells a quasi-random signal from a constant voltage."""

import numpy as np
import pytest

from drill_sim.identification.excitation import (
    PE_ORDER,
    excitation_order,
    make_excitation,
    quasi_random,
    validation,
    write_excitation,
)
from drill_sim.model.inputs import InputError, read_schedule
from drill_sim.model.models import make_model
from drill_sim.simulate.simulator import simulate


@pytest.mark.parametrize("kind", ["quasi-random", "validation"])
def test_signals_stay_within_the_amplifier_range_and_repeat_per_seed(kind):
    a = make_excitation(kind, 60.0, seed=4)
    b = make_excitation(kind, 60.0, seed=4)
    c = make_excitation(kind, 60.0, seed=5)
    assert np.all(np.abs(a.u) <= 5.0)
    np.testing.assert_array_equal(a.t, b.t)
    np.testing.assert_array_equal(a.u, b.u)
    assert a.u.size != c.u.size or not np.allclose(a.u, c.u)
    assert a.t[0] == 0.0 and a.t[-1] < 60.0
    assert np.all(np.diff(a.t) > 0)


def test_quasi_random_levels_use_both_signs_and_are_held_between_half_and_three_seconds():
    q = quasi_random(120.0, seed=1)
    holds = np.diff(q.t)
    assert holds.min() >= 0.5 - 1e-12 and holds.max() <= 3.0 + 1e-12
    # switching on the 10 ms grid: a 1 kHz record sees each change at a sample
    np.testing.assert_allclose(q.t * 100, np.round(q.t * 100), atol=1e-9)
    assert q.u.min() < -3.0 and q.u.max() > 3.0
    # a smaller amplitude scales the range
    small = quasi_random(120.0, seed=1, amplitude=2.0)
    assert np.abs(small.u).max() <= 2.0 and np.abs(small.u).max() > 1.5


def test_validation_signal_reaches_the_amplitude_and_is_smooth_steps():
    v = validation(60.0, seed=0)
    assert np.abs(v.u).max() == pytest.approx(5.0)
    np.testing.assert_allclose(np.diff(v.t), 0.05)
    # a slow multisine: neighbouring 50 ms steps differ by little
    assert np.abs(np.diff(v.u)).max() < 0.5


def test_quasi_random_is_persistently_exciting_and_a_constant_voltage_is_not():
    q = quasi_random(60.0, seed=0)
    assert excitation_order(q.t, q.u) == PE_ORDER
    t = np.arange(0, 60.0, 0.001)
    assert excitation_order(t, np.full(t.size, 3.0)) == 1
    assert excitation_order(t, np.zeros(t.size)) == 0
    # one sine is exciting of order 2, as in Ljung's definition
    assert excitation_order(t, 3.0 * np.sin(t)) == 2
    v = validation(60.0, seed=0)
    assert 3 <= excitation_order(v.t, v.u) < PE_ORDER


def test_bad_duration_or_seed_is_an_input_error_naming_it():
    with pytest.raises(InputError, match="duration -1.0"):
        quasi_random(-1.0)
    with pytest.raises(InputError, match="seed -3"):
        validation(10.0, seed=-3)
    with pytest.raises(InputError, match="unknown excitation kind 'chirp'"):
        make_excitation("chirp", 10.0)


def test_written_signal_plays_as_a_schedule_in_the_simulator(tmp_path, torsional_params):
    exc = quasi_random(6.0, seed=2)
    path = tmp_path / "q.csv"
    write_excitation(path, exc)
    sched = read_schedule(path)
    np.testing.assert_array_equal(sched.t, exc.t)
    np.testing.assert_array_equal(sched.u, exc.u)
    result = simulate(make_model(torsional_params), 6.0, sched)
    tr = result.sample(np.arange(0, 6.0, 0.001))
    np.testing.assert_array_equal(tr.u, exc.schedule(tr.t))


def test_switching_times_are_the_same_floats_as_the_samples_of_a_1_khz_record():
    q = quasi_random(60.0, seed=0)
    samples = np.arange(60000) / 1000.0
    assert np.isin(q.t, samples).all()
    v = validation(10.0, seed=0)
    assert np.isin(v.t, samples).all()
