"""The lean steppers are scipy's RK45 and DOP853: same step, same error norm, same dense output."""

import math

import numpy as np
import pytest
from scipy.integrate import DOP853 as ScipyDOP853
from scipy.integrate import RK45 as ScipyRK45

from drill_sim.simulate import rk


def oscillator(t, y):
    # a damped, driven Duffing oscillator: smooth and non-trivial
    return [y[1], -0.3 * y[1] - y[0] - 0.5 * y[0] ** 3 + math.cos(1.3 * t)]


@pytest.mark.parametrize("method,scipy_cls", [(rk.DP5, ScipyRK45), (rk.DOP853, ScipyDOP853)])
def test_one_step_matches_scipy(method, scipy_cls):
    y0 = np.array([0.4, -0.2])
    h, rtol, atol = 0.05, 1e-6, 1e-9
    ref = scipy_cls(lambda t, y: np.array(oscillator(t, y)), 0.0, y0, 1.0, rtol=rtol,
                    atol=atol, first_step=h)
    ref.step()
    assert ref.t == pytest.approx(h)        # the first step was accepted
    f0 = oscillator(0.0, y0.tolist())
    y_new, f_new, err, K = method.step(oscillator, 0.0, y0.tolist(), f0, h, rtol, [atol] * 2)
    assert np.allclose(y_new, ref.y, rtol=1e-14, atol=1e-15)
    scale = atol + rtol * np.maximum(np.abs(y0), np.abs(ref.y))
    assert err == pytest.approx(ref._estimate_error_norm(ref.K, h, scale), rel=1e-10)
    Cm = method.dense(oscillator, 0.0, y0.tolist(), h, K, y_new)
    dense = ref.dense_output()
    for s in (0.1, 0.37, 0.8, 1.0):
        assert np.allclose(rk.evaluate(y0, Cm, s), dense(s * h), rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("method,order,n", [(rk.DP5, 5, 16), (rk.DOP853, 8, 4)])
def test_global_error_shrinks_with_the_order_of_the_method(method, order, n):
    def integrate(n):
        y, t, h = [1.0, 0.0], 0.0, 1.0 / n
        f = oscillator(t, y)
        for _ in range(n):
            y, f, _, _ = method.step(oscillator, t, y, f, h, 1e-6, [1e-9, 1e-9])
            t += h
        return np.array(y)

    exact = integrate(256)
    e1 = np.abs(integrate(n) - exact).max()
    e2 = np.abs(integrate(2 * n) - exact).max()
    assert math.log2(e1 / e2) == pytest.approx(order, abs=0.8)


def test_hermite_interpolates_a_cubic_exactly():
    y0, y1 = [0.0], [1.0]                   # y = s^3 on [0, 1]: y' = 0 at 0, 3 at 1
    for s in (0.25, 0.5, 0.9):
        assert rk.hermite(y0, [0.0], y1, [3.0], 1.0, s)[0] == pytest.approx(s ** 3)
