"""First Lyapunov coefficient on problems with known answers, and on the rig (4.2.2)."""

import numpy as np
import pytest

from drill_sim.equilibria.hopf import critical_vectors, lyapunov_coefficient


def _normal_form(sigma, omega=2.0):
    """z' = i omega z + sigma |z|^2 z (the Hopf normal form at mu = 0)."""
    def f(X):
        x, y = X[:, 0], X[:, 1]
        r2 = x * x + y * y
        return np.stack([-omega * y + sigma * r2 * x, omega * x + sigma * r2 * y], axis=1)
    return f


@pytest.mark.parametrize("sigma", [-1.0, -0.3, 0.5])
def test_normal_form_sign_and_size(sigma):
    A = np.array([[0.0, -2.0], [2.0, 0.0]])
    d = lyapunov_coefficient(_normal_form(sigma), np.zeros(2), A)
    # with |q| = 1, |x|^2 = 2 |z|^2, so c1 = 2 sigma and l1 = Re c1 / omega = sigma
    assert d.l1 == pytest.approx(sigma, rel=1e-6)
    assert d.subtype == ("supercritical" if sigma < 0 else "subcritical")
    assert d.omega == pytest.approx(2.0)
    assert d.period == pytest.approx(np.pi)


def _gh_coefficient(fc, gc, w):
    """Guckenheimer-Holmes (3.4.11) 16 a for x' = -w y + f, y' = w x + g."""
    (fxx, fxy, fyy, fxxx, fxyy), (gxx, gxy, gyy, gxxy, gyyy) = fc, gc
    return (fxxx + fxyy + gxxy + gyyy
            + (fxy * (fxx + fyy) - gxy * (gxx + gyy) - fxx * gxx + fyy * gyy) / w)


@pytest.mark.parametrize("seed", range(5))
def test_quadratic_and_cubic_terms_agree_with_guckenheimer_holmes(seed):
    rng = np.random.default_rng(seed)
    fc, gc = rng.normal(size=5), rng.normal(size=5)
    w = 1.3

    def f(X):
        x, y = X[:, 0], X[:, 1]
        fxx, fxy, fyy, fxxx, fxyy = fc
        gxx, gxy, gyy, gxxy, gyyy = gc
        F = (fxx * x * x / 2 + fxy * x * y + fyy * y * y / 2 + fxxx * x ** 3 / 6
             + fxyy * x * y * y / 2)
        G = (gxx * x * x / 2 + gxy * x * y + gyy * y * y / 2 + gxxy * x * x * y / 2
             + gyyy * y ** 3 / 6)
        return np.stack([-w * y + F, w * x + G], axis=1)

    d = lyapunov_coefficient(f, np.zeros(2), np.array([[0.0, -w], [w, 0.0]]))
    a16 = _gh_coefficient(fc, gc, w)
    assert np.sign(d.l1) == np.sign(a16)
    # both are positive multiples of Re c1: with |q| = 1, l1 = 2 a / omega for any coefficients
    assert d.l1 / a16 == pytest.approx(2.0 / (16 * w), rel=1e-5)


def test_extra_stable_direction_does_not_change_the_sign():
    """3-D: the normal form plus a decaying z coupled quadratically, a known supercritical case
    (x' = -y - x z, y' = x - y z, z' = -z + x^2 + y^2: the centre manifold z = r^2 gives
    r' = -r^3)."""
    def f(X):
        x, y, z = X[:, 0], X[:, 1], X[:, 2]
        return np.stack([-y - x * z, x - y * z, -z + x * x + y * y], axis=1)

    A = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    d = lyapunov_coefficient(f, np.zeros(3), A)
    assert d.subtype == "supercritical"
    assert np.allclose(A @ d.q, 1j * d.omega * d.q)
    assert np.vdot(d.p, d.q) == pytest.approx(1.0)


def test_no_complex_pair_is_refused():
    with pytest.raises(ValueError, match="no complex eigenvalue pair"):
        critical_vectors(np.diag([-1.0, -2.0]))
