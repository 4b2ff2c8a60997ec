"""Periodic branches of the torsional rig (figure 4.9, section 4.3.1): p1 from Hopf B
grazes at the discontinuous fold D, p2 (stable stick-slip) ends at E, where it meets the
unstable p3 without stick."""

import numpy as np
import pytest
from scipy.optimize import brentq

from drill_sim.equilibria.points import equilibria, equilibrium
from drill_sim.equilibria.stability import critical_pair_real_part, jacobian, pad_theta
from drill_sim.periodic.branches import (
    OrbitGuess,
    PeriodicSettings,
    ShootingError,
    continue_periodic,
    homoclinic_approach,
    orbit_from_hopf,
    orbit_from_simulation,
)


def _critical(params, model, u):
    """Equilibrium and the eigenpair with the largest real part among the complex ones
    (finite-difference Jacobian of the slip field)."""
    y = equilibrium(params, u).state(params)
    f0 = np.array(model.rhs(y.tolist(), u, 1, 1, True))
    J = np.empty((4, 4))
    for j in range(4):
        yj = y.copy()
        yj[j] += 1e-7
        J[:, j] = (np.array(model.rhs(yj.tolist(), u, 1, 1, True)) - f0) / 1e-7
    w, V = np.linalg.eig(J)
    k = int(np.argmax(np.where(np.abs(w.imag) > 1e-6, w.real, -np.inf)))
    return y, w[k], V[:, k]


def _hopf(params, model, a, b):
    u = brentq(lambda u: _critical(params, model, u)[1].real, a, b, xtol=1e-12)
    y, lam, v = _critical(params, model, u)
    return u, y, v, abs(lam.imag)


def test_p1_from_hopf_B_is_unstable_without_stick_and_grazes_at_fold_D(torsional_params,
                                                                       torsional):
    u_B, eq, v, omega = _hopf(torsional_params, torsional, 0.1848, 0.19)
    assert u_B == pytest.approx(0.1849, rel=2e-3)
    start = orbit_from_hopf(torsional_params, u_B, eq, v, omega)
    assert start.period == pytest.approx(2 * np.pi / omega)
    res = continue_periodic(torsional_params, start, p_range=(0.18, 0.19),
                            settings=PeriodicSettings(max_segments=2))
    p1 = res.branches[0]
    assert p1.origin == "hopf" and len(p1.points) > 5
    assert all(not pt.stick and not pt.stable for pt in p1.points[1:])
    assert all(pt.p < u_B + 1e-6 for pt in p1.points)           # subcritical
    fold_D = [b for b in res.bifurcations if b.type == "discontinuous_fold"]
    assert fold_D and fold_D[0].p == pytest.approx(0.1846, rel=2e-3)
    graze = [b for b in res.bifurcations if b.type == "grazing"][0]
    assert abs(graze.data["omega_l_min"]) < 1e-3
    # past D the branch goes on as stable stick-slip (p2) towards higher voltages
    p2 = res.branches[1]
    assert p2.points[-1].p > p2.points[0].p
    assert all(pt.stick and pt.stable for pt in p2.points)
    assert any(abs(m) < 1e-2 for m in p2.points[-1].multipliers)
    assert any(abs(m - 1) < 1e-9 for m in p2.points[-1].multipliers)


def test_p2_is_stable_stick_slip_up_to_fold_E(torsional_params):
    start = orbit_from_simulation(torsional_params, 3.8)
    assert start.origin == "simulation"
    res = continue_periodic(torsional_params, start, p_range=(3.79, 4.0), directions=(+1,),
                            settings=PeriodicSettings(max_segments=1))
    p2 = res.branches[0]
    assert all(pt.stick and pt.stable for pt in p2.points)
    graze = [b for b in res.bifurcations if b.type == "grazing"]
    assert graze and graze[0].p == pytest.approx(3.835, rel=2e-3)
    assert graze[0].data["stick_duration"] < 0.01       # the stick phase has shrunk away
    # simulated from rest: stick-slip persists to 3.82 V and is gone at 3.83 (measured)
    assert 3.82 < graze[0].p


def test_p3_from_hopf_C_is_unstable_without_stick_and_meets_p2_at_fold_E(torsional_params,
                                                                        torsional):
    u_C, eq, v, omega = _hopf(torsional_params, torsional, 1.6, 1.75)
    assert u_C == pytest.approx(1.6865, rel=2e-3)
    res = continue_periodic(torsional_params, orbit_from_hopf(torsional_params, u_C, eq, v,
                                                              omega),
                            p_range=(1.6, 4.0),
                            settings=PeriodicSettings(max_segments=2, max_points=120))
    p3, p2 = res.branches[0], res.branches[1]
    assert all(not pt.stick and not pt.stable for pt in p3.points[1:])
    assert all(pt.p > u_C - 1e-6 for pt in p3.points)             # subcritical
    fold_E = [b for b in res.bifurcations if b.type == "discontinuous_fold"]
    assert fold_E and fold_E[0].p == pytest.approx(3.835, rel=2e-3)
    # the multipliers jump across the unit circle at E instead of passing +1
    assert max(abs(m) for m in p3.points[-1].multipliers) > 1.5
    assert max(abs(m) for m in p2.points[0].multipliers if abs(m - 1) > 1e-6) < 0.5
    assert all(pt.stick and pt.stable for pt in p2.points)
    assert p2.points[-1].p == pytest.approx(1.6, abs=1e-6)


def test_no_periodic_orbit_from_a_simulation_that_settles_on_the_equilibrium(torsional_params):
    eq = equilibrium(torsional_params, 4.5).state(torsional_params)
    with pytest.raises(ShootingError, match="u = 4.5 V.*equilibrium"):
        orbit_from_simulation(torsional_params, 4.5, y0=eq, duration=50.0)


def test_a_start_far_from_any_orbit_is_a_clear_error(torsional_params):
    bad = OrbitGuess(4.5, np.array([0.0, -3.0, 6.0, 0.0]), 4.7, "simulation",
                     section="stick_onset")
    with pytest.raises(ShootingError, match="u = 4.5 V"):
        continue_periodic(torsional_params, bad, p_range=(4.0, 5.0))


def test_unknown_parameter_is_refused(torsional_params):
    start = OrbitGuess(0.0775, np.zeros(4), 4.7, "simulation")
    with pytest.raises(ValueError, match="k_thta"):
        continue_periodic(torsional_params, start, parameter="k_thta", u=3.0)


# ------------------------------------------------------------------------------------------
# Full model (5.1), issue 3: the coupling-induced periodic branch p4 from Hopf point F
# (figure 5.9(a)). ~25 s here; the rest of the branch (8.72-9.2 V, more period doublings,
# folds) and the doubled branches are in bench/bench_full_periodic.py.
def test_full_p4_from_supercritical_hopf_F_is_stable_up_to_a_period_doubling_near_8_745_V(
        full_params, full):
    def crit(u):
        y = equilibria(full_params, u)[0].state(full_params)
        return y, jacobian(full, y[None], u)[0]

    u_F = brentq(lambda u: float(critical_pair_real_part(np.linalg.eigvals(crit(u)[1]))[0]),
                 8.5, 8.75, xtol=1e-12)
    assert u_F == pytest.approx(8.724239, abs=1e-5)
    eq, J = crit(u_F)
    w, V = np.linalg.eig(J)
    k = int(np.argmax(np.where(np.abs(w.imag) > 1e-9, w.real, -np.inf)))
    start = orbit_from_hopf(full_params, u_F, eq, pad_theta(full, V[:, k]), abs(w[k].imag),
                            amplitude=0.01)
    res = continue_periodic(full_params, start, p_range=(8.72, 8.748),
                            settings=PeriodicSettings(max_points=60, double_period=False))
    p4 = res.branches[0]
    pd = [b for b in res.bifurcations if b.type == "period_doubling"]
    assert len(pd) == 1
    assert pd[0].p == pytest.approx(8.7450, abs=5e-4)
    assert pd[0].data["multiplier"] == pytest.approx(-1.0, abs=1e-5)
    # supercritical: the stable orbits exist above F only, without stick
    assert all(pt.p > u_F - 1e-6 and not pt.stick for pt in p4.points)
    assert all(pt.stable for pt in p4.points[1:] if pt.p < pd[0].p - 1e-4)
    # beyond the doubling a real multiplier is below -1: p4 is unstable (p4' of fig. 5.9)
    beyond = [pt for pt in p4.points if pt.p > pd[0].p + 1e-4]
    assert beyond and all(not pt.stable and min(m.real for m in pt.multipliers) < -1.0
                          for pt in beyond)


# the period-2 orbit on p5 at 8.748782552757 V (bench/bench_full_periodic.py --doublings 1,
# state in the model's order, period in s): just below p5's own period doubling
P5_U = 8.748782552757095
P5_PERIOD = 15.857513705483731
P5_STATE = [0.0, -6.480076233962836, -0.017497924599227846, -0.021752758716287682,
            15.288676589960193, 15.570670371014469, 0.004609524134161148,
            -0.0024060332496628510]


def test_full_p5_doubles_again_near_8_7489_V_onto_a_stable_period_4_branch(full_params):
    """Figure 5.9(b): the period-2 branch p5 has its own period doubling (our model:
    8.7489304 V); the switch lands on the period-4 orbit (twice p5's period, stable just
    above the doubling), not back on p5."""
    start = OrbitGuess(P5_U, np.array(P5_STATE), P5_PERIOD, "simulation", section="period")
    res = continue_periodic(full_params, start, p_range=(8.7487, 8.7492), directions=(+1,),
                            settings=PeriodicSettings(max_points=3, max_doublings=1))
    pd = [b for b in res.bifurcations if b.type == "period_doubling"]
    assert len(pd) == 1
    assert pd[0].p == pytest.approx(8.7489304, abs=2e-6)
    assert pd[0].data["multiplier"] == pytest.approx(-1.0, abs=1e-5)
    assert pd[0].data["period"] == pytest.approx(15.8667, abs=1e-3)
    p5, p6 = res.branches
    assert p6.origin == "period_doubling" and len(p6.points) >= 2
    assert all(pt.period == pytest.approx(2 * pd[0].data["period"], rel=2e-3)
               for pt in p6.points)
    assert all(pt.p > pd[0].p and pt.stable and not pt.stick for pt in p6.points)
    beyond = [pt for pt in p5.points if pt.p > pd[0].p + 1e-5]
    assert beyond and not any(pt.stable for pt in beyond)         # p5' of figure 5.9(b)


def test_a_branch_whose_period_grows_while_u_winds_onto_one_value_nears_a_homoclinic_orbit():
    """The full model's coupling-induced branch from 9.795 V down to 9.0858 V: the period
    grows from 12 s to 16 s in ever tighter folds about one voltage (Shil'nikov's
    wiggles); the branch ends there, with the window and the growth in the reason."""
    k = np.arange(40)
    p = 9.0858 + 2e-3 * np.exp(-k / 8.0) * np.cos(1.3 * k)
    T = 12.0 + 0.1 * k
    reason = homoclinic_approach(p, T)
    assert reason is not None and reason.startswith("homoclinic approach")
    assert "[9.08" in reason and "s to 15.9 s" in reason
    # the first points, before the period has grown by 20 % in the window: not yet
    assert homoclinic_approach(p[:12], T[:12]) is None


def test_folds_and_cascades_in_a_narrow_voltage_window_are_not_a_homoclinic_approach():
    k = np.arange(30)
    # a fold: p turns within 1e-4 V, the period changes by 1 %
    fold_p = 9.1165 - 1e-6 * (k - 15.0) ** 2
    assert homoclinic_approach(fold_p, 12.78 - 0.006 * k) is None
    # the period grows by 30 % but along a branch that crosses 0.3 V: a smooth branch
    assert homoclinic_approach(8.8 + 0.01 * k, 9.0 + 0.1 * k) is None
    # a growing period whose last point is not its largest (it shrinks again)
    p = np.full(30, 9.0858)
    T = np.concatenate([12.0 + 0.2 * k[:20], 16.0 - 0.2 * k[:10]])
    assert homoclinic_approach(p, T) is None
    with pytest.raises(ValueError, match="shapes"):
        homoclinic_approach(p, T[:-1])


def test_the_period_4_branch_does_not_fall_back_onto_p5_run_twice_and_reaches_its_own_doubling(
        full_params):
    """With the diagram's long steps (full model: rtol 1e-8, step growth after 5 of 8
    iterations) the corrector's second step on p6 used to land on p5 run twice (a
    solution of the period-2T problem too, unstable there: multiplier mu^2 > 1), so p6
    never reached its period doubling and was followed for 400 points at four times
    p4's period. A point that closes after half its period is refused as a jump and the
    step shortened: p6 ends at its own doubling, 8.7497886 V (figure 5.9(b))."""
    from drill_sim.bifurcation.diagram import FULL_RTOL

    start = OrbitGuess(P5_U, np.array(P5_STATE), P5_PERIOD, "simulation", section="period")
    res = continue_periodic(full_params, start, p_range=(8.7487, 8.7499), directions=(+1,),
                            settings=PeriodicSettings(max_points=40, max_doublings=1, easy=5,
                                                      max_iter=8, rtol=FULL_RTOL))
    p5, p6 = res.branches
    assert p6.origin == "period_doubling" and p6.end == "zero: period_doubling"
    pds = sorted(b.p for b in res.bifurcations if b.type == "period_doubling")
    assert pds == [pytest.approx(8.7489304, abs=2e-6), pytest.approx(8.7497886, abs=2e-6)]
    assert all(pt.period == pytest.approx(2 * 15.8667, rel=5e-3) for pt in p6.points)


def test_a_stick_slip_orbit_with_two_stick_phases_per_period_is_continued_on_two_returns(
        full_params):
    """With a softer, less damped lateral support and a larger eccentricity the lower
    disc sticks twice per period (3.45 s and 4.05 s apart at 0.85 V): the simulated
    orbit repeats after two stick onsets, and the branch is shot on two returns of the
    stick-onset map (on one return Newton does not converge: no such orbit)."""
    import dataclasses

    params = dataclasses.replace(full_params, b_lat=0.78456, e=0.01637, k_lat=781.5)
    guess = orbit_from_simulation(params, 0.85, duration=400.0)
    assert guess.section == "stick_onset" and guess.returns == 2
    assert guess.period == pytest.approx(7.4963, abs=2e-3)
    res = continue_periodic(params, guess, p_range=(0.845, 0.855), directions=(+1,),
                            settings=PeriodicSettings(max_points=4, rtol=1e-8))
    (branch,) = res.branches
    assert len(branch.points) >= 3
    assert all(pt.stick and pt.stable for pt in branch.points)
    assert all(pt.period == pytest.approx(7.496, abs=0.01) for pt in branch.points)


def test_a_sign_change_of_det_M_plus_I_without_a_multiplier_near_minus_1_is_no_period_doubling(
        full_params):
    """A stick-slip branch continued in the eccentricity e (soft, less damped lateral
    support, 0.75 V) ends where its corrector fails at e = 0.02151; the test function
    det(M + I) changes sign over that last step though the multipliers there are a
    complex pair of modulus 0.65: the point is not reported as a period doubling. (With
    finite-difference Jacobians: the variational equations do not produce that sign
    change at all.)"""
    import dataclasses

    params = dataclasses.replace(full_params, b_lat=1.3, k_lat=781.5)
    start_params = dataclasses.replace(params, e=0.01637)
    guess = orbit_from_simulation(start_params, 0.01637, parameter="e", u=0.75,
                                  duration=400.0)
    res = continue_periodic(params, guess, parameter="e", u=0.75, p_range=(0.01, 0.03),
                            directions=(+1,),
                            settings=PeriodicSettings(max_points=40, rtol=1e-8,
                                                      jacobian="fd"))
    assert not [b for b in res.bifurcations if b.type == "period_doubling"]
    assert any("without a multiplier near -1" in m for m in res.messages)
    assert all(pt.stick for pt in res.branches[0].points)
