"""Pseudo-arclength continuation on problems with known branches."""

import math

import numpy as np
import pytest

from drill_sim.continuation import (
    ContinuationSettings,
    ConvergenceError,
    continue_branch,
    newton,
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
