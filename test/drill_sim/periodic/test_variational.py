"""The monodromy from the variational equations with saltation matrices against finite
differences of the flow (the check: agreement to 1e-6 on the rig's orbits and on the
known models), the known multipliers, and shooting on one run per Newton step."""

import math

import numpy as np
import pytest
from known_models import BeltOscillator, HopfNormalForm

from drill_sim.periodic.floquet import monodromy
from drill_sim.periodic.shooting import Flow, find_periodic_orbit, free_indices
from drill_sim.periodic.variational import field_array, sensitivity
from drill_sim.simulate.simulator import Mode, simulate


def _reference(model, u, y0, T, section, rtol=1e-12, h=1e-3, order=4):
    """d x_end / d (x0, u) by central differences of the flow at a tight tolerance
    (fourth order: steps h times the state scale; second order with ``order=2``)."""
    n = model.n
    sc = model.state_scale()
    ks = (2, 1, -1, -2) if order == 4 else (1, -1)
    w = np.array([-1, 8, -8, 1]) / 12 if order == 4 else np.array([0.5, -0.5])
    M = np.zeros((n, n + 1))
    for j in range(n + 1):
        hj = h * (sc[j] if j < n else 1.0)
        vals = []
        for k in ks:
            y, uk = np.array(y0, float), u
            if j < n:
                y[j] += k * hj
            else:
                uk = u + k * hj
            flow = Flow(model, uk, rtol=rtol)
            vals.append((flow.to_section(y, 1, 3 * T + 5) if section else flow.run(y, T)).y)
        M[:, j] = sum(c * v for c, v in zip(w, vals)) / hj
    return M


def _scaled_error(model, S, ref, idx):
    """Largest difference of the two sensitivities in the scaled state (perturbations
    and responses in units of the state scale), over the free states and u."""
    sc = np.concatenate([model.state_scale(), [1.0]])
    cols = list(idx) + [model.n]
    D = (S[np.ix_(idx, cols)] - ref[np.ix_(idx, cols)]) * sc[cols][None, :] / sc[idx][:, None]
    return float(np.abs(D).max())


@pytest.fixture(scope="module")
def orbit_3V(torsional):
    y = simulate(torsional, 60.0, 3.0, rtol=1e-8).simulator.y
    return find_periodic_orbit(torsional, 3.0, y, 4.75, rtol=1e-12)


def test_stick_onset_return_map_of_the_torsional_orbit_agrees_with_finite_differences(
        torsional, orbit_3V):
    flow = Flow(torsional, 3.0, rtol=1e-10)
    run = flow.to_section(orbit_3V.state, 1, 20.0, dense=True)
    S = sensitivity(flow, run, with_u=True, section=True)
    ref = _reference(torsional, 3.0, orbit_3V.state, orbit_3V.period, True)
    idx = free_indices(torsional, stick=True)
    assert _scaled_error(torsional, S, ref, idx) < 1e-6
    # the section map: its multipliers (besides the trivial 1 of the orbit) are those of
    # shooting, and d omega_l = 0 on the section
    assert np.allclose(S[torsional.OMEGA_L], 0.0, atol=1e-12)
    mu = np.sort(np.abs(np.linalg.eigvals(S[np.ix_(idx, idx)])))
    assert mu == pytest.approx(np.sort(np.abs(orbit_3V.nontrivial)), abs=1e-6)


def test_monodromy_over_a_period_through_stick_and_slip_agrees_with_finite_differences(
        torsional, orbit_3V):
    var = monodromy(torsional, 3.0, orbit_3V.state, orbit_3V.period, method="variational")
    idx = var.indices
    ref = _reference(torsional, 3.0, var.start, orbit_3V.period, False)[np.ix_(idx, idx)]
    assert var.consistent
    assert np.abs(var.matrix - ref).max() < 1e-6
    # forward differences (the thesis's method, step 1e-6) carry ~1e-5 only
    fd = monodromy(torsional, 3.0, orbit_3V.state, orbit_3V.period)
    assert np.abs(var.matrix - fd.matrix).max() < 1e-4
    assert var.trivial_error < 1e-2 * fd.trivial_error
    # multipliers exact up to the integration tolerance: 1 (flow) and 0 (stick) exactly
    mu = np.sort(np.abs(var.multipliers))
    assert mu[0] < 1e-9 and abs(var.trivial() - 1.0) < 1e-8
    assert var.trivial_error < 1e-8


def test_full_model_stick_slip_orbit_agrees_with_finite_differences(full):
    y = simulate(full, 60.0, 3.0, rtol=1e-8).simulator.y
    orbit = find_periodic_orbit(full, 3.0, y, 4.75, rtol=1e-12)
    flow = Flow(full, 3.0, rtol=1e-10)
    run = flow.to_section(orbit.state, 1, 20.0, dense=True)
    S = sensitivity(flow, run, with_u=True, section=True)
    ref = _reference(full, 3.0, orbit.state, orbit.period, True, h=1e-4, order=2)
    assert _scaled_error(full, S, ref, free_indices(full, stick=True)) < 1e-6


def test_belt_oscillator_multipliers_are_exactly_1_and_0_and_agree_with_differences():
    belt = BeltOscillator()
    orbit = find_periodic_orbit(belt, 0.0, [0.0, 0.0, 0.0, 0.0], None)
    T = belt.stick_time() + belt.slip_time()
    assert orbit.period == pytest.approx(T, rel=1e-8)
    var = monodromy(belt, 0.0, orbit.state, orbit.period, method="variational")
    ref = _reference(belt, 0.0, var.start, orbit.period, False)
    assert np.abs(var.matrix - ref[np.ix_(var.indices, var.indices)]).max() < 1e-6
    mu = np.sort(np.abs(var.multipliers))
    assert mu[0] < 1e-10 and mu[-1] == pytest.approx(1.0, abs=1e-8)   # rtol 1e-10 runs


def test_hopf_normal_form_multiplier_is_exact_and_agrees_with_differences():
    mu, omega = 0.3, 2.0
    model = HopfNormalForm(mu, omega)
    state = np.array([0.0, math.sqrt(mu), 0.0, model.offset])
    T = 2 * math.pi / omega
    var = monodromy(model, 0.0, state, T, method="variational", from_slip=False)
    ref = _reference(model, 0.0, var.start, T, False)
    assert np.abs(var.matrix - ref[np.ix_(var.indices, var.indices)]).max() < 1e-6
    m = var.multipliers[np.argsort(-np.abs(var.multipliers))]
    assert m[0] == pytest.approx(1.0, abs=1e-8)
    assert m[1].real == pytest.approx(math.exp(-4 * math.pi * mu / omega), abs=1e-8)


def test_shooting_uses_one_run_per_newton_step_and_finds_the_same_orbit(torsional):
    y = simulate(torsional, 60.0, 3.0, rtol=1e-8).simulator.y
    runs = {}
    orbits = {}
    for method in ("variational", "fd"):
        n0 = Flow.total_runs()
        orbits[method] = find_periodic_orbit(torsional, 3.0, y, 4.75, jacobian=method)
        runs[method] = Flow.total_runs() - n0
    v, f = orbits["variational"], orbits["fd"]
    assert v.period == pytest.approx(f.period, rel=1e-9)
    assert np.allclose(v.state, f.state, atol=1e-8)
    assert np.sort(np.abs(v.nontrivial)) == pytest.approx(np.sort(np.abs(f.nontrivial)),
                                                          abs=1e-5)
    assert runs["variational"] < runs["fd"]
    with pytest.raises(ValueError, match="jacobian 'exact'"):
        find_periodic_orbit(torsional, 3.0, y, 4.75, jacobian="exact")


@pytest.mark.parametrize("name", ["torsional", "full"])
def test_the_vectorised_field_is_the_models_right_hand_side(name, request):
    model = request.getfixturevalue(name)
    rng = np.random.default_rng(1)
    Y = rng.normal(size=(5, model.n)) * model.state_scale()
    fixed_options = (True,) if name == "torsional" else (True, False)
    for s_u in (-1, 0, 1):
        for s_l in (-1, 0, 1):
            for fixed in fixed_options:
                F = field_array(model, Y, 2.5, Mode(s_u, s_l, fixed))
                for y, f in zip(Y, F):
                    assert f == pytest.approx(np.array(model.rhs(y.tolist(), 2.5, s_u, s_l,
                                                                 fixed)), rel=1e-12,
                                              abs=1e-12)
