"""Pseudo-arclength continuation on problems with known branches."""

import math

import numpy as np
import pytest

from drill_sim.continuation.engine import (
    BranchSwitchError,
    ContinuationSettings,
    ConvergenceError,
    continue_branch,
    newton,
    switch_branch,
)


class Circle:
    """x^2 + p^2 = 1: folds in p at p = +-1, x = 0; a test function x - 0.5."""

    def evaluate(self, X):
        return np.array([X[0] ** 2 + X[1] ** 2 - 1.0]), None

    def jacobian(self, X, F, info):
        return np.array([[2 * X[0], 2 * X[1]]])

    def tests(self, X, J, info, data):
        return {"half": float(X[0] - 0.5)}


def test_goes_around_the_fold_where_natural_stepping_stops():
    res = continue_branch(Circle(), np.array([-0.9, math.sqrt(1 - 0.81)]),
                          settings=ContinuationSettings(ds=0.05, ds_max=0.1, max_points=60),
                          p_range=(-2.0, 2.0))
    folds = [z for z in res.zeros if z.name == "fold"]
    assert folds and folds[0].point.p == pytest.approx(1.0, abs=1e-9)
    assert folds[0].point.X[0] == pytest.approx(0.0, abs=1e-4)
    half = [z for z in res.zeros if z.name == "half"]
    assert half and half[0].point.X[0] == pytest.approx(0.5, abs=1e-6)
    xs = np.array([pt.X[0] for pt in res.points])
    assert xs.max() > 0.5             # came back along the upper half
    for pt in res.points:
        assert pt.X[0] ** 2 + pt.X[1] ** 2 == pytest.approx(1.0, abs=1e-8)


def test_trace_only_finds_no_zeros_and_a_stop_hook_ends_the_branch():
    """locate=False: the same branch, no folds or test-function zeros located (the
    equilibrium curves locate their events afterwards); stop_reason ends it after the
    point that triggers it."""
    class Stopping(Circle):
        def stop_reason(self, points):
            return "x crossed 0.5" if points[-1].X[0] > 0.5 else None

    settings = ContinuationSettings(ds=0.05, ds_max=0.1, max_points=60, locate=False)
    res = continue_branch(Stopping(), np.array([-0.9, math.sqrt(1 - 0.81)]),
                          settings=settings, p_range=(-2.0, 2.0))
    assert res.zeros == []
    assert res.stop == "end: x crossed 0.5"
    xs = np.array([pt.X[0] for pt in res.points])
    assert xs[-1] > 0.5 and np.all(xs[:-1] <= 0.5)
    assert max(pt.p for pt in res.points) == pytest.approx(1.0, abs=2e-3)   # round the fold


def test_stops_at_the_end_of_the_parameter_range():
    class Line:
        def evaluate(self, X):
            return np.array([X[0] - 2 * X[1]]), None

        def jacobian(self, X, F, info):
            return np.array([[1.0, -2.0]])

    res = continue_branch(Line(), np.array([0.0, 0.0]), p_range=(-1.0, 0.7),
                          settings=ContinuationSettings(ds=0.1, ds_max=0.3))
    assert res.stop == "range"
    assert res.points[-1].p == pytest.approx(0.7, abs=1e-9)
    assert res.points[-1].X[0] == pytest.approx(1.4, abs=1e-9)


def test_newton_without_a_solution_says_where_it_failed():
    class NoRoot:
        def evaluate(self, X):
            return np.array([X[0] ** 2 + 1.0]), None

        def jacobian(self, X, F, info):
            return np.array([[2 * X[0], 0.0]])

    with pytest.raises(ConvergenceError) as err:
        newton(NoRoot(), np.array([0.3, 0.0]), np.array([0.0, 1.0]), 0.0, np.ones(2),
               ContinuationSettings(max_iter=8))
    assert err.value.iteration >= 1 and err.value.residual > 0.5


# ------------------------------------------------------------------------------------------
# Branch switching at period doublings, on the logistic map x -> r x (1 - x): the fixed
# point 1 - 1/r doubles at r = 3, the period-2 orbit x = (r + 1 +- sqrt((r - 3)(r + 1)))/(2r)
# at r = 1 + sqrt(6), the period-4 orbit at r = 3.5440903596 (the known cascade values).
class LogisticCycle:
    """Fixed points of the k-th iterate: F(x, r) = f^k(x) - x; test function
    1 + (f^k)'(x) (a multiplier -1 of the cycle)."""

    def __init__(self, k):
        self.k = k

    def _iterate(self, x, r):
        d, dr = 1.0, 0.0
        for _ in range(self.k):
            d, dr = r * (1 - 2 * x) * d, r * (1 - 2 * x) * dr + x * (1 - x)
            x = r * x * (1 - x)
        return x, d, dr

    def evaluate(self, X):
        return np.array([self._iterate(X[0], X[1])[0] - X[0]]), None

    def jacobian(self, X, F, info):
        _, d, dr = self._iterate(X[0], X[1])
        return np.array([[d - 1.0, dr]])

    def tests(self, X, J, info, data):
        return {"period_doubling": float(1.0 + self._iterate(X[0], X[1])[1])}


def _doubling(res):
    return [z.point for z in res.zeros if z.name == "period_doubling"][0]


def _switch_at(point, k):
    """The doubled cycle (iterate 2k) from a located PD point of the k-cycle; a point
    that is still a k-cycle is refused."""
    old = LogisticCycle(k)

    def not_old(pt):
        return abs(old.evaluate(pt.X)[0][0]) > 1e-8

    return switch_branch(LogisticCycle(2 * k), point.X, point.tangent, np.array([1.0, 0.0]),
                         accept=not_old)


def test_period_doubling_switch_lands_on_the_period_2_orbit_of_the_logistic_map():
    fixed = continue_branch(LogisticCycle(1), np.array([1 - 1 / 2.8, 2.8]),
                            p_range=(2.8, 3.2), settings=ContinuationSettings(ds=0.05))
    pd1 = _doubling(fixed)
    assert pd1.p == pytest.approx(3.0, abs=1e-9)
    first = _switch_at(pd1, 1)
    r = first.p
    assert r > 3.0                                    # supercritical: the 2-cycle is above
    x_pm = (r + 1 + np.array([1, -1]) * math.sqrt((r - 3) * (r + 1))) / (2 * r)
    assert np.min(np.abs(x_pm - first.X[0])) < 1e-9   # on the 2-cycle, not the fixed point
    assert abs(first.X[0] - (1 - 1 / r)) > 1e-3
    res = continue_branch(LogisticCycle(2), first.X, first=first, p_range=(3.0, 3.5),
                          settings=ContinuationSettings(ds=0.02, ds_max=0.05))
    for pt in res.points:
        x_pm = (pt.p + 1 + np.array([1, -1]) * math.sqrt((pt.p - 3) * (pt.p + 1))) / (2 * pt.p)
        assert np.min(np.abs(x_pm - pt.X[0])) < 1e-8
    assert _doubling(res).p == pytest.approx(1 + math.sqrt(6), abs=1e-8)


def test_the_cascade_to_period_8_gives_the_known_doubling_values_and_ratio():
    res = continue_branch(LogisticCycle(1), np.array([1 - 1 / 2.8, 2.8]), p_range=(2.8, 3.2),
                          settings=ContinuationSettings(ds=0.05))
    r_pd = [_doubling(res).p]
    pt, k = _doubling(res), 1
    for _ in range(3):
        first = _switch_at(pt, k)
        k *= 2
        res = continue_branch(LogisticCycle(k), first.X, first=first, p_range=(2.8, 3.6),
                              settings=ContinuationSettings(ds=0.005, ds_max=0.02))
        pt = _doubling(res)
        r_pd.append(pt.p)
    # 3, 1 + sqrt 6, 3.5440903596, 3.5644072661 (period 1 -> 2 -> 4 -> 8 -> 16)
    assert r_pd == pytest.approx([3.0, 1 + math.sqrt(6), 3.5440903596, 3.5644072661],
                                 abs=1e-8)
    ratios = np.diff(r_pd)[:-1] / np.diff(r_pd)[1:]
    assert ratios == pytest.approx([4.7514, 4.6562], abs=1e-4)   # -> Feigenbaum 4.6692


def test_a_switch_along_the_old_branch_is_refused():
    res = continue_branch(LogisticCycle(1), np.array([1 - 1 / 2.8, 2.8]), p_range=(2.8, 3.2),
                          settings=ContinuationSettings(ds=0.05))
    pd1 = _doubling(res)
    with pytest.raises(BranchSwitchError, match="along the old branch"):
        switch_branch(LogisticCycle(2), pd1.X, pd1.tangent, pd1.tangent)
