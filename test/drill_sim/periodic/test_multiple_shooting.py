"""Multiple shooting on the event-aware flow: known answers (Hopf normal form, a strongly
unstable cycle where single shooting fails), agreement with single shooting on the
torsional rig's orbits p2 (stick-slip, 3 V) and p3 (unstable, from Hopf C), the
continuation protocol, and clear errors."""

import math

import numpy as np
import pytest
from known_models import HopfNormalForm, RepellingCycle

from drill_sim.continuation.engine import ContinuationSettings, continue_branch
from drill_sim.periodic.floquet import Monodromy
from drill_sim.periodic.multiple_shooting import (
    MultipleShootingProblem,
    ShootingInputError,
    find_periodic_orbit_multiple,
    hopf_nodes,
    newton_condition,
    segments_for,
)
from drill_sim.periodic.shooting import (
    Flow,
    PeriodicOrbit,
    PeriodProblem,
    ShootingError,
    describe,
    find_periodic_orbit,
)
from drill_sim.simulate.simulator import simulate


def ring(r, n, offset):
    """n states of the known models on the circle of radius r, at angles 2 pi i / n."""
    a = 2 * math.pi * np.arange(n) / n
    return np.column_stack([0 * a, r * np.cos(a), 0 * a, offset + r * np.sin(a)])


@pytest.fixture(scope="module")
def p2_single(torsional):
    y = simulate(torsional, 60.0, 3.0, rtol=1e-8).simulator.y
    return y, find_periodic_orbit(torsional, 3.0, y, 4.75)


def test_hopf_normal_form_orbit_period_and_multipliers_with_four_segments():
    mu, omega = 0.3, 2.0
    model = HopfNormalForm(mu, omega)
    guess = ring(0.8, 1, model.offset)[0]              # radius 0.8, not sqrt(0.3)
    orbit = find_periodic_orbit_multiple(model, 0.0, guess, 3.0, segments=4,
                                         section="period")
    assert isinstance(orbit, PeriodicOrbit) and orbit.section == "period"
    assert orbit.segments == 4 and orbit.nodes.shape == (4, 4)
    assert orbit.period == pytest.approx(2 * math.pi / omega, rel=1e-9)
    radii = np.hypot(orbit.nodes[:, 1], orbit.nodes[:, 3] - model.offset)
    assert radii == pytest.approx(np.full(4, math.sqrt(mu)), rel=1e-8)
    assert np.diff(orbit.node_times) == pytest.approx(np.full(3, orbit.period / 4), rel=1e-12)
    mults = orbit.multipliers[np.argsort(-np.abs(orbit.multipliers))]
    assert mults[0] == pytest.approx(1.0, abs=1e-6)
    assert mults[1].real == pytest.approx(math.exp(-4 * math.pi * mu / omega), abs=1e-6)
    assert orbit.stable and not orbit.profile.stick and orbit.residual < 1e-9
    # the monodromy is the product of the segment Jacobians, as a floquet.Monodromy
    M = orbit.segment_jacobians[3] @ orbit.segment_jacobians[2] @ \
        orbit.segment_jacobians[1] @ orbit.segment_jacobians[0]
    assert isinstance(orbit.monodromy, Monodromy)
    assert orbit.monodromy.matrix == pytest.approx(M)
    assert orbit.monodromy.trivial_error < 1e-5        # M f = f: the flow direction


def test_strongly_unstable_cycle_single_shooting_fails_multiple_shooting_converges():
    model = RepellingCycle(2.2, 1.0)                   # radial multiplier 1.0e6
    G, T = model.multiplier(), 2 * math.pi
    assert G == pytest.approx(1.0075e6, rel=1e-4)
    with pytest.raises(ShootingError, match="shooting"):
        find_periodic_orbit(model, 0.0, ring(1.001, 1, model.offset)[0], 6.0,
                            section="period")
    orbit = find_periodic_orbit_multiple(model, 0.0, ring(1.001, 8, model.offset), 6.0,
                                         segments=8, section="period")
    assert orbit.period == pytest.approx(T, abs=1e-9)
    assert np.hypot(orbit.nodes[:, 1], orbit.nodes[:, 3] - model.offset) == \
        pytest.approx(np.ones(8), abs=1e-9)
    assert abs(orbit.nontrivial[0]) == pytest.approx(G, rel=1e-4)
    assert not orbit.stable and orbit.residual < 1e-9
    assert newton_condition(orbit.jacobian) < 100
    assert segments_for(G) == 7                        # growth of at most 10 per segment
    # single shooting's own matrix even at the exact orbit: condition ~ G, a residual
    # of the run's error times G, and finite differences taken over an O(1) excursion
    flow = Flow(model, 0.0)
    prob = PeriodProblem(lambda p: flow, ring(1.0, 1, model.offset)[0],
                         jacobian="fd").setup(model)
    X = prob.unknowns(ring(1.0, 1, model.offset)[0], T, 0.0)
    F, info = prob.evaluate(X)
    J = prob.jacobian(X, F, info)
    assert newton_condition(J) > 1e5
    assert np.linalg.norm(F) > 100 * orbit.residual
    mu_single = np.max(np.abs(prob.multipliers(J)[0]))
    assert abs(mu_single / G - 1) > 0.1
    # the variational equations take no excursion: the multiplier comes out right there
    exact = PeriodProblem(lambda p: flow, ring(1.0, 1, model.offset)[0]).setup(model)
    F, info = exact.evaluate(X)
    mu_var = np.max(np.abs(exact.multipliers(exact.jacobian(X, F, info))[0]))
    assert mu_var == pytest.approx(G, rel=1e-4)


def test_stick_slip_orbit_p2_at_3_V_agrees_with_single_shooting(torsional, p2_single):
    y, single = p2_single
    for section in ("stick_onset", "period"):
        orbit = find_periodic_orbit_multiple(torsional, 3.0, y, 4.75, segments=3,
                                             section=section)
        assert orbit.section == section and orbit.profile.stick
        assert orbit.period == pytest.approx(single.period, abs=5e-9)
        assert orbit.profile.stick_duration == pytest.approx(single.profile.stick_duration,
                                                             abs=5e-8)
        assert orbit.profile.omega_l_max == pytest.approx(single.profile.omega_l_max,
                                                          rel=1e-6)
        mu = np.sort(np.abs(orbit.multipliers))
        assert mu[-1] == pytest.approx(1.0, abs=1e-5)      # the flow direction
        assert mu[:-1].max() < 1e-3                          # stick: a zero multiplier
        assert orbit.stable and orbit.consistent and orbit.residual < 1e-9
        # nodes 1.. lie in slip phases: a stuck node would have no freedom in omega_l
        assert np.all(orbit.nodes[1:, torsional.OMEGA_L] != 0.0)
    assert orbit.nodes[0, torsional.OMEGA_L] != 0.0                   # "period"
    onset = find_periodic_orbit_multiple(torsional, 3.0, single.state, 4.75, segments=2,
                                         section="stick_onset")
    assert onset.state[torsional.OMEGA_L] == 0.0 and onset.state == pytest.approx(
        single.state, abs=1e-7)
    with pytest.raises(ShootingError, match="lies in a stick phase.*stick_onset section"):
        find_periodic_orbit_multiple(torsional, 3.0, single.state, 4.75, segments=3,
                                     section="period")


def test_long_stick_phase_at_0_27_V_keeps_the_zero_multipliers(torsional):
    """At 0.27 V the stick phase lasts ~16 of the ~21 s period and ends with the holding
    torque creeping up to T_sl: segment 0 must run through its end in one simulator
    (a restart exactly at the slip onset re-decides stick at the threshold, which showed
    up as a jump in the segment map and a spurious multiplier of 2e5)."""
    y = simulate(torsional, 150.0, 0.27, rtol=1e-8).simulator.y
    single = find_periodic_orbit(torsional, 0.27, y, None)
    multi = find_periodic_orbit_multiple(torsional, 0.27, single.state, single.period,
                                         segments=3, section="stick_onset")
    assert multi.period == pytest.approx(single.period, abs=1e-8)
    assert multi.profile.stick_duration > 0.75 * multi.period
    mu = np.sort(np.abs(multi.multipliers))
    assert mu[-1] == 1.0 and mu[:-1].max() < 1e-5
    assert np.abs(multi.segment_jacobians[0]).max() < 1e-3   # the stick phase forgets z


def test_full_model_stick_slip_orbit_at_3_V_agrees_with_single_shooting(full):
    y = simulate(full, 60.0, 3.0, rtol=1e-8).simulator.y
    single = find_periodic_orbit(full, 3.0, y, 4.78)
    multi = find_periodic_orbit_multiple(full, 3.0, y, 4.78, segments=3,
                                         section="stick_onset")
    assert multi.period == pytest.approx(single.period, abs=1e-9)
    assert multi.state == pytest.approx(single.state, abs=1e-8)
    assert multi.profile.r_max == pytest.approx(single.profile.r_max, rel=1e-5)
    a, b = np.sort(np.abs(multi.multipliers)), np.sort(np.abs(single.multipliers))
    assert a[-1] == pytest.approx(1.0, abs=1e-9) and a == pytest.approx(b, abs=1e-4)
    assert multi.stable and multi.consistent


def test_unstable_orbit_p3_from_hopf_C_agrees_with_single_shooting(torsional_params,
                                                                   torsional):
    from drill_sim.equilibria.points import equilibria
    from drill_sim.equilibria.stability import jacobian, pad_theta

    u = 1.70                                   # just above Hopf C (1.6851 V), on p3
    eq = equilibria(torsional_params, u)[0].state(torsional_params)
    w, V = np.linalg.eig(jacobian(torsional, eq[None], u)[0])
    k = int(np.argmax(np.where(np.abs(w.imag) > 1e-9, w.real, -np.inf)))
    q, omega = pad_theta(torsional, V[:, k]), abs(w[k].imag)
    nodes = hopf_nodes(eq, q, omega, 0.4, 4, torsional.OMEGA_L)   # the linearised orbit
    T = 2 * math.pi / omega
    multi = find_periodic_orbit_multiple(torsional, u, nodes, T, segments=4,
                                         section="period")
    single = find_periodic_orbit(torsional, u, nodes[0], T, section="period")
    assert not multi.profile.stick and not multi.stable
    assert multi.period == pytest.approx(single.period, abs=2e-8)
    assert multi.profile.amplitude == pytest.approx(single.profile.amplitude, rel=1e-5)
    top = np.max(np.abs(multi.multipliers))
    assert 1.05 < top < 1.2                    # p3 is unstable (the thesis's dashed p3)
    assert top == pytest.approx(np.max(np.abs(single.multipliers)), rel=1e-5)


def test_multiple_shooting_problem_follows_the_continuation_protocol():
    """continue_branch drives the problem in mu of the Hopf normal form: radius sqrt(mu)."""
    omega = 2.0

    def flow_at(p):
        return Flow(HopfNormalForm(p, omega), 0.0)

    mu0 = 0.3
    model = HopfNormalForm(mu0, omega)
    prob = MultipleShootingProblem(flow_at, ring(0.5, 1, model.offset)[0], math.pi,
                                   segments=3).setup(model)
    X0 = prob.unknowns(None, math.pi, mu0, states=ring(math.sqrt(mu0), 3, model.offset))
    assert X0.size == 3 * 2 + 2
    # a single-shooting vector (x, T, p) lands on node 0, T and p
    assert prob.embed([1.0, 2.0, 3.0, 4.0]) == pytest.approx([1, 2, 0, 0, 0, 0, 3, 4])
    assert prob.embed([0.0, 5.0, 0.0, 6.0], state=True) == pytest.approx([5, 6, 0, 0, 0, 0, 0, 0])
    res = continue_branch(prob, X0, p_range=(0.3, 0.5), scale=prob.unknown_scale(),
                          settings=ContinuationSettings(ds=0.05, ds_max=0.1, max_points=8))
    assert len(res.points) >= 3 and res.points[-1].p > 0.35
    for pt in res.points:
        nodes = prob.nodes(pt.X)
        assert np.hypot(*np.array(nodes).T + [[0], [-model.offset]]) == pytest.approx(
            np.full(3, math.sqrt(pt.p)), rel=1e-6)
        assert prob.period_of(pt.X, pt.info) == pytest.approx(math.pi, rel=1e-8)
        mu = prob.multipliers(pt.J)[1]
        assert mu[0].real == pytest.approx(math.exp(-4 * math.pi * pt.p / omega), abs=1e-5)
    # shooting.describe (what periodic_branches calls per point) reads it like its own
    last = res.points[-1]
    a, b = describe(prob, last.X, last.J, last.info), prob.describe(last.X, last.J, last.info)
    assert a.period == b.period and a.multipliers == pytest.approx(b.multipliers)
    assert a.profile.amplitude == pytest.approx(b.profile.amplitude, rel=1e-6)
    assert b.profile.amplitude == pytest.approx(2 * math.sqrt(last.p), rel=1e-6)


@pytest.mark.parametrize("segments", [1, 0, -3, 2.5, True, "4"])
def test_fewer_than_two_segments_or_a_non_integer_count_is_refused(segments):
    model = HopfNormalForm(0.3, 2.0)
    with pytest.raises(ShootingInputError, match=f"segments must be an integer >= 2.*"
                       f"{segments!r}"):
        find_periodic_orbit_multiple(model, 0.0, ring(0.5, 1, model.offset)[0], 3.0,
                                     segments=segments)


def test_non_finite_guess_wrong_shape_and_bad_period_are_named():
    model = HopfNormalForm(0.3, 2.0)
    guess = ring(0.5, 1, model.offset)[0]
    bad = guess.copy()
    bad[3] = math.nan
    with pytest.raises(ShootingError, match="not finite: entry omega_l = nan"):
        find_periodic_orbit_multiple(model, 0.0, bad, 3.0, segments=3)
    with pytest.raises(ValueError, match=r"shape \(4,\) or \(3, 4\).*\(2, 4\)"):
        find_periodic_orbit_multiple(model, 0.0, ring(0.5, 2, model.offset), 3.0, segments=3)
    with pytest.raises(ShootingInputError, match="period must be a positive.*-1.0"):
        find_periodic_orbit_multiple(model, 0.0, guess, -1.0, segments=3)
    with pytest.raises(ShootingInputError, match="voltage u must be a finite.*inf"):
        find_periodic_orbit_multiple(model, math.inf, guess, 3.0, segments=3)


def test_a_start_that_does_not_converge_names_iteration_residual_and_segment():
    model = RepellingCycle(2.2, 1.0)
    with pytest.raises(ShootingError) as err:
        find_periodic_orbit_multiple(model, 0.0, ring(1.05, 4, model.offset), 6.0,
                                     segments=4, section="period")
    msg = str(err.value)
    assert "did not converge at u = 0.0 V" in msg and "4 segments" in msg
    assert "iteration" in msg and "residual" in msg and "at segment" in msg
    # a segment's run that cannot be evaluated: an orbit without stick on the stick section
    hopf = HopfNormalForm(0.3, 2.0)
    with pytest.raises(ShootingError, match="does not reach the section"):
        find_periodic_orbit_multiple(hopf, 0.0, ring(0.5, 1, hopf.offset)[0], 3.0,
                                     segments=3, section="stick_onset")


def test_minimal_period_check_refuses_an_orbit_traversed_twice():
    model = HopfNormalForm(0.3, 2.0)
    with pytest.raises(ShootingError, match="closes after T/2: not a minimal period"):
        find_periodic_orbit_multiple(model, 0.0, ring(math.sqrt(0.3), 1, model.offset)[0],
                                     2 * math.pi, segments=3, section="period")


def test_segment_count_keeps_the_growth_per_segment_below_the_given_factor():
    assert segments_for(1e6) == 6 and segments_for(1.0075e6) == 7
    assert segments_for(12.9) == 2 and segments_for(0.5) == 2
    assert segments_for(1e8, growth=100.0) == 4
    assert segments_for(math.inf) == 64 and segments_for(1e300, max_segments=16) == 16


def test_segments_auto_uses_multiple_shooting_only_where_single_shooting_is_ill_conditioned():
    """find_periodic_orbit(segments="auto"): a well-conditioned orbit stays with single
    shooting; a cycle with multiplier 535 that single shooting cannot solve from a guess
    0.1 % off is solved by the multiple-shooting fallback."""
    from drill_sim.periodic.multiple_shooting import MultipleShootingOrbit

    stable = HopfNormalForm(0.3, 2.0)
    orbit = find_periodic_orbit(stable, 0.0, ring(0.8, 1, stable.offset)[0], 3.0,
                                section="period", segments="auto")
    assert not isinstance(orbit, MultipleShootingOrbit)
    assert orbit.period == pytest.approx(math.pi, rel=1e-9)

    model = RepellingCycle(1.0, 1.0)
    G = model.multiplier()
    assert G == pytest.approx(535.49, rel=1e-4)
    guess = ring(1.001, 1, model.offset)[0]
    with pytest.raises(ShootingError, match="did not converge"):
        find_periodic_orbit(model, 0.0, guess, 6.0, section="period")
    orbit = find_periodic_orbit(model, 0.0, guess, 6.0, section="period", segments="auto")
    assert isinstance(orbit, MultipleShootingOrbit) and orbit.segments == 4
    assert orbit.period == pytest.approx(2 * math.pi, abs=1e-7)
    assert np.max(np.abs(orbit.multipliers)) == pytest.approx(G, rel=1e-3)
    with pytest.raises(ShootingError, match="did not help"):
        find_periodic_orbit(RepellingCycle(2.2, 1.0), 0.0, guess, 6.0, section="period",
                            segments="auto")
