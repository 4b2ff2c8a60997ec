"""A periodic branch ends before it repeats orbits already found (issue 12): at a
period-doubling junction with the branch of half its period, where it comes back onto
itself, where it runs onto a known branch; a start on a known branch is not continued.
On small models with known orbits (test/known_models.py), short continuations."""

import math

import numpy as np
import pytest
from known_models import DoublingTorus, Isola

import drill_sim.periodic.branches as branches
from drill_sim.model.parameters import load_parameters
from drill_sim.periodic.branches import OrbitGuess, PeriodicSettings, continue_periodic
from drill_sim.periodic.orbit import orbit_profile
from drill_sim.periodic.retrace import REPEAT_TOL, Known, RetraceCheck, signature
from drill_sim.periodic.shooting import Flow, find_periodic_orbit, free_indices


@pytest.fixture
def use_model(monkeypatch):
    """Continue a known model: the branch code builds its model from the parameters."""
    params = load_parameters("torsional")

    def use(model):
        monkeypatch.setattr(branches, "make_model", lambda p: model)
        return params
    return use


def _settings(**kw):
    base = dict(max_segments=1, ds=0.1, ds_max=0.5, max_points=60)
    base.update(kw)
    return PeriodicSettings(**base)


def _isola_guess(iso, u, outer=True):
    r = iso.radii(u)[1 if outer else 0]
    return OrbitGuess(u, np.array([0.0, r, 0.0, iso.offset]), 2 * math.pi / iso.omega,
                      "simulation", section="period")


def test_the_signature_does_not_depend_on_where_the_orbit_starts():
    iso = Isola()
    orbit = find_periodic_orbit(iso, 0.5, _isola_guess(iso, 0.5).state, math.pi,
                                section="period")
    flow = Flow(iso, 0.5)
    idx = free_indices(iso, stick=False)
    sigs = []
    for shift in (0.0, 0.3 * orbit.period, 0.71 * orbit.period):
        y = flow.run(orbit.state, shift).y if shift else orbit.state
        prof = orbit_profile(flow, y, orbit.period, idx=idx)
        sigs.append(signature(0.5, orbit.period, prof.omega_l_max, prof.omega_l_min,
                              prof.r_max, prof.r_min, orbit.multipliers, 4.0))
    assert np.abs(sigs[1] - sigs[0]).max() < 1e-4 * REPEAT_TOL
    assert np.abs(sigs[2] - sigs[0]).max() < 1e-4 * REPEAT_TOL
    # the other orbit at the same u (inner circle, unstable) is far away
    inner = find_periodic_orbit(iso, 0.5, _isola_guess(iso, 0.5, outer=False).state,
                                math.pi, section="period")
    prof = orbit_profile(flow, inner.state, inner.period, idx=idx)
    other = signature(0.5, inner.period, prof.omega_l_max, prof.omega_l_min, prof.r_max,
                      prof.r_min, inner.multipliers, 4.0)
    assert np.linalg.norm(other - sigs[0]) > 100 * REPEAT_TOL


def test_a_doubled_branch_stops_at_the_junction_with_the_branch_of_half_its_period(
        use_model):
    torus = DoublingTorus()
    params = use_model(torus)
    guess = OrbitGuess(0.25, torus.doubled_state(0.25), 2.0, "simulation", section="period")
    res = continue_periodic(params, guess, p_range=(-0.5, 0.5), directions=(-1,),
                            settings=_settings(ds=0.05, ds_max=0.2, max_points=30))
    b = res.branches[0]
    assert "period-doubling junction" in b.end
    u = np.array([pt.p for pt in b.points])
    # down to the period doubling of the circle at u = 0, monotonically: not back up
    # along the half-period-shifted copy
    assert np.all(np.diff(u) < 0) and 0 < u[-1] < 0.03
    assert all(pt.period == pytest.approx(2.0, rel=1e-7) for pt in b.points)
    assert not [z for z in res.bifurcations if z.type == "fold"]   # no turn located there
    # without the check the branch turns at the junction and climbs its shifted copy
    again = continue_periodic(params, guess, p_range=(-0.5, 0.5), directions=(-1,),
                              settings=_settings(ds=0.05, ds_max=0.2, max_points=12,
                                                 stop_on_repeat=False))
    ua = np.array([pt.p for pt in again.branches[0].points])
    assert ua.min() < u[-1] and ua[-1] > 0.1
    assert [z for z in again.bifurcations if z.type == "fold"][0].p == pytest.approx(0,
                                                                                   abs=5e-3)


def test_a_branch_that_comes_back_onto_itself_stops_there(use_model):
    iso = Isola()
    params = use_model(iso)
    res = continue_periodic(params, _isola_guess(iso, 0.0), p_range=(-2.0, 2.0),
                            directions=(+1,), settings=_settings(max_points=200))
    b = res.branches[0]
    assert "comes back onto itself" in b.end
    assert len(b.points) < 200
    u = np.array([pt.p for pt in b.points])
    # once around the loop: both folds (u = +-1), both circles
    folds = sorted(z.p for z in res.bifurcations if z.type == "fold")
    assert folds == pytest.approx([-1.0, 1.0], abs=1e-5)
    radius = np.array([pt.omega_l_max - iso.offset for pt in b.points])
    assert radius.min() < 1.1 and radius.max() > 2.9
    # and no further: the last point is back near the start, not past it again
    assert abs(u[-1]) < 0.6 and radius[-1] > 2.5


def test_a_branch_that_runs_onto_a_known_branch_stops_and_a_start_on_one_is_not_continued(
        use_model):
    iso = Isola()
    params = use_model(iso)
    # known: the stable (outer) circles for u in [0, 0.6]
    known = continue_periodic(params, _isola_guess(iso, 0.0), p_range=(0.0, 0.6),
                              directions=(+1,), settings=_settings(ds_max=0.1)).branches[0]
    known.label = "p1"
    assert known.points[-1].p == pytest.approx(0.6)
    # from the unstable (inner) circle at u = 0.3: up to the fold at u = 1, back along the
    # outer circles, onto p1 at u = 0.6
    res = continue_periodic(params, _isola_guess(iso, 0.3, outer=False), p_range=(-2.0, 2.0),
                            directions=(+1,), settings=_settings(max_points=200),
                            known=[known])
    b = res.branches[0]
    assert "runs onto p1" in b.end
    last = b.points[-1]
    # at its first point inside p1's range: the one before lies beyond p1's end
    assert 0.0 < last.p <= 0.6 < b.points[-2].p
    assert last.omega_l_max - iso.offset == pytest.approx(iso.radii(last.p)[1], rel=1e-4)
    assert max(pt.p for pt in b.points) == pytest.approx(1.0, abs=1e-3)
    # a start on p1 (the outer circle at 0.3 V) is not continued at all
    n0 = Flow.total_runs()
    res = continue_periodic(params, _isola_guess(iso, 0.3), p_range=(-2.0, 2.0),
                            settings=_settings(), known=[known])
    assert not res.branches
    assert any("lies on p1" in m and "not continued" in m for m in res.messages)
    assert Flow.total_runs() - n0 < 40          # two first orbits, nothing more


def test_the_check_keeps_the_two_arms_of_a_fold_apart():
    """A fold turns back in p with a multiplier on either side of +1: the arms near the
    turn are as far apart as they are long, no repeat."""
    check = RetraceCheck([], 1.0)
    for a in np.linspace(-0.2, 0.2, 41):
        p = 0.5 - a * a
        sig = signature(p, 1.0, 1.0 + a, 0.5, 0.0, 0.0, [1.0, 1.0 + a], 1.0)
        assert check.check(sig) is None
        check.accept(sig, None)


def test_a_start_on_the_branch_it_restarts_from_is_expected():
    Q = np.array([signature(p, 1.0, 1.0, 0.0, 0.0, 0.0, [0.5], 1.0)
                  for p in np.linspace(0, 0.1, 5)])
    sig = Q[-1]
    assert RetraceCheck([Known("p1", Q)], 1.0).start(sig) is not None
    check = RetraceCheck([Known("p1", Q, predecessor=True)], 1.0)
    assert check.start(sig) is None
    check.accept(sig, None)
    # still on it: no stop; leaving it and coming back: stop
    assert check.check(Q[-2]) is None
    check.accept(Q[-2], None)
    away = signature(0.05, 1.5, 1.0, 0.0, 0.0, 0.0, [0.5], 1.0)
    assert check.check(away) is None
    check.accept(away, None)
    found = check.check(Q[1])
    assert found is not None and "runs onto p1" in found[0] and found[1]


def test_a_flip_of_the_gap_at_the_start_alone_is_no_junction():
    """A stick-slip orbit whose stick phase lasts about half its period is near its start
    at T / 2 without being near a half-period orbit: only an orbit close to itself
    shifted by T / 2 all along is at a junction."""
    sig = [signature(0.5 + 1e-3 * k, 1.0, 1.0, 0.0, 0.0, 0.0, [0.1], 1.0) for k in range(2)]
    check = RetraceCheck([], 1.0)
    check.accept(sig[0], np.array([0.02, 0.0]), 0.9)
    assert check.check(sig[1], np.array([-0.1, 0.0]), 0.9) is None
    found = check.check(sig[1], np.array([-0.1, 0.0]), 0.08)
    assert found is not None and "junction" in found[0] and not found[1]


def _branch(ps, periods, label=""):
    from drill_sim.continuation.results import Branch, BranchPoint
    return Branch("periodic", "u", [BranchPoint(p=p, state=np.zeros(4), stable=True,
                                                omega_l_max=1.0 + p, omega_l_min=0.0,
                                                period=T, multipliers=np.array([1.0, 0.2]))
                                    for p, T in zip(ps, periods)], label=label)


def test_a_result_that_met_a_branch_it_did_not_know_is_found_out():
    """The diagram's pool gives each start the branches merged so far: a result that ran
    onto (or started on) one it was not given has to be computed again knowing it."""
    from drill_sim.periodic.retrace import runs_onto
    other = _branch(np.linspace(0.0, 0.2, 11), np.full(11, 2.0))
    onto = _branch(np.linspace(0.4, 0.1, 16), np.full(16, 2.0))      # runs onto it at 0.2
    apart = _branch(np.linspace(0.4, 0.1, 16), np.full(16, 3.0))     # another period
    starts_on = _branch(np.linspace(0.1, 0.3, 11), np.full(11, 2.0))
    assert runs_onto([onto], [other], 4.0)
    assert runs_onto([starts_on], [other], 4.0)
    assert not runs_onto([apart], [other], 4.0)
    assert not runs_onto([onto], [], 4.0)
