"""Linearisation of the slip field at rotating equilibria, against (4.17) and (5.6)."""

import numpy as np
import pytest

from drill_sim import load_parameters, make_model
from drill_sim.equilibria.branches import equilibrium_states, voltage_of_speed
from drill_sim.equilibria.stability import (
    critical_pair_real_part,
    jacobian,
    pad_theta,
    reduced_names,
    spectrum,
    vector_field,
)


def _fd_jacobian(model, X, u):
    n = X.size
    J = np.zeros((n, n))
    for j in range(n):
        h = 1e-6
        Xp, Xm = X.copy(), X.copy()
        Xp[j] += h
        Xm[j] -= h
        diff = vector_field(model, Xp[None], u, 1)[0] - vector_field(model, Xm[None], u, 1)[0]
        J[:, j] = diff / (2 * h)
    return J[1:, 1:]


def test_torsional_jacobian_is_the_derivative_of_the_model(torsional_params, torsional):
    w = np.array([0.05, 1.0, 5.0])
    X = equilibrium_states(torsional_params, w)
    u = voltage_of_speed(torsional_params, w)
    J = jacobian(torsional, X, u)
    for i in range(3):
        assert np.allclose(J[i], _fd_jacobian(torsional, X[i], u[i]), atol=1e-7)
    assert reduced_names(torsional) == ("alpha", "omega_u", "omega_l")


def test_equilibrium_is_a_fixed_point_of_the_field(full_params, full):
    X = equilibrium_states(full_params, [0.5, 5.0, 20.0])
    u = voltage_of_speed(full_params, [0.5, 5.0, 20.0])
    f = vector_field(full, X, u, 1)
    assert np.max(np.abs(f[:, 1:])) < 1e-12


def _routh_hurwitz_417(p, d_l):
    """(4.17): R1..R4; stable iff all have one sign."""
    J_u, J_A, k = p.J_u, p.J_A, p.k_theta
    b = p.b_u + p.db_u
    R1 = J_u * J_A
    R2 = d_l * J_u + b * J_A
    R3 = d_l ** 2 * J_u * b + d_l * J_u ** 2 * k + d_l * b ** 2 * J_A + b * J_A ** 2 * k
    R4 = k * (b + d_l)
    R = np.array([R1, R2, R3, R4])
    return bool(np.all(R > 0) or np.all(R < 0))


def test_stability_agrees_with_routh_hurwitz_417(torsional_params, torsional):
    w = np.geomspace(1e-3, 30.0, 400)
    X = equilibrium_states(torsional_params, w)
    u = voltage_of_speed(torsional_params, w)
    stable = spectrum(torsional, X, u).stable
    rh = np.array([_routh_hurwitz_417(torsional_params, torsional.lower.slope(wi)) for wi in w])
    assert np.array_equal(stable, rh)
    assert stable.any() and not stable.all()


@pytest.mark.parametrize("u, stable", [(0.17, True), (1.0, False), (3.0, True)])
def test_branches_e2_e3_e4_of_figure_4_7(torsional_params, torsional, u, stable):
    from drill_sim.equilibria.points import equilibrium

    eq = equilibrium(torsional_params, u)
    assert spectrum(torsional, eq.state(torsional_params)[None], u).stable[0] == stable


def _matrix_56(p, w, X, d_l):
    """(5.6) as printed, states ordered [x, y, alpha, omega_u, xdot, ydot, alpha_dot]
    (the order its blocks O, I', K (4x3) and C (4x4) act on)."""
    a, x, y = X[1], X[2], X[3]
    M, me, b, k, JC, kt = p.m_r + p.m_t, p.m_r * p.e, p.b_lat, p.k_lat, p.J_C, p.k_theta
    s, c = np.sin(a), np.cos(a)
    D = M ** 2 * w ** 4 + b ** 2 * w ** 2 - 2 * k * M * w ** 2 + k ** 2
    Mb = np.array([[p.J_u, 0, 0, 0], [-M * y - me * s, M, 0, -me * s],
                   [M * x + me * c, 0, M, me * c],
                   [me * x * c + me * y * s + JC + me * p.e, -me * s, me * c, JC + me * p.e]])
    c24, c34 = -2 * me * w * c, -2 * me * w * s
    Cb = np.array([[p.b_u + p.db_u, 0, 0, 0],
                   [-2 * me * w * c - 2 * M * x * w - b * y, b, -2 * M * w, c24],
                   [-2 * me * w * s - 2 * M * y * w + b * x, 2 * M * w, b, c34],
                   [2 * me ** 2 * w ** 4 * b / D + d_l, -c24, -c34, d_l]])
    k44 = kt + me ** 2 * w ** 4 * (k - M * w ** 2) / D
    Kb = np.array([[0, 0, -kt], [-M * w ** 2 + k, -b * w, me * w ** 2 * s],
                   [b * w, -M * w ** 2 + k, -me * w ** 2 * c],
                   [me * w ** 2 * s, -me * w ** 2 * c, k44]])
    A = np.zeros((7, 7))
    A[0:3, 4:7] = np.eye(3)
    Mi = np.linalg.inv(Mb)
    A[3:, :3] = -Mi @ Kb
    A[3:, 3:] = -Mi @ Cb
    return A


@pytest.mark.parametrize("w", [0.3, 5.0, 15.2, 25.0])
def test_full_jacobian_matches_the_thesis_linearisation_56(full_params, full, w):
    X = equilibrium_states(full_params, [w])[0]
    u = float(voltage_of_speed(full_params, w))
    A56 = _matrix_56(full_params, w, X, float(full.lower.slope(w)))
    # ours: [alpha, x, y, omega_u, omega_l, xdot, ydot]; theirs: [x, y, alpha, omega_u,
    # xdot, ydot, alpha_dot] with alpha_dot = omega_l - omega_u
    P = np.zeros((7, 7))
    P[0, 2] = P[1, 0] = P[2, 1] = P[3, 3] = P[5, 4] = P[6, 5] = 1.0
    P[4, 3] = P[4, 6] = 1.0
    ours = jacobian(full, X[None], u)[0]
    assert np.allclose(ours, P @ A56 @ np.linalg.inv(P), rtol=1e-6, atol=1e-6 * np.abs(ours).max())


def test_critical_pair_and_padding(torsional_params, torsional):
    ev = np.array([[-1 + 0j, 0.2 + 3j, 0.2 - 3j], [-1, -2, -3]], complex)
    r = critical_pair_real_part(ev)
    assert r[0] == pytest.approx(0.2) and np.isnan(r[1])
    v = pad_theta(torsional, np.array([1.0, 2.0, 3.0]))
    assert v.tolist() == [0.0, 1.0, 2.0, 3.0]
    fixed = load_parameters("full", {"lateral_fixed": True})
    m = make_model(fixed)
    assert reduced_names(m) == ("alpha", "omega_u", "omega_l")
    X = equilibrium_states(fixed, [3.0])
    assert spectrum(m, X, voltage_of_speed(fixed, 3.0)).stable[0]
