"""Claims about drill_sim.control.laws: tunables are checked at the boundary (one line
naming the law, the tunable and the value), the set-point ramps at its rate, the laws
answer with a voltage within the amplifier's limit, and each law's continuous-time form
(LinearLaw) is the limit of the sampled law."""

import math
from functools import partial

import numpy as np
import pytest
from error_contract import one_line_error
from scipy.linalg import expm

from drill_sim.control.laws import (
    SetpointRamp,
    controller_names,
    make_controller,
)
from drill_sim.model.inputs import InputError


def test_both_laws_are_registered():
    assert {"pi_speed", "soft_torque"} <= set(controller_names())


@pytest.mark.parametrize("name", ["pi_speed", "soft_torque"])
@pytest.mark.parametrize("value", [math.nan, math.inf, "fast"])
def test_a_tunable_rejects_a_value_that_is_no_finite_number_naming_it(name, value):
    msg = one_line_error(InputError, partial(make_controller, kp=value), name, 0.001)
    assert f"{name}.kp" in msg and repr(value) in msg


def test_set_changes_all_or_nothing_and_names_an_unknown_tunable():
    law = make_controller("pi_speed", 0.001, setpoint=5.0)
    before = law.values()
    msg = one_line_error(InputError, partial(law.set, ki=0.3, gain=2.0))
    assert "'gain'" in msg and "pi_speed" in msg
    assert law.values() == before          # ki not changed either


def test_a_gain_outside_its_range_is_refused():
    msg = one_line_error(InputError, partial(make_controller, impedance=0.0),
                         "soft_torque", 0.001)
    assert "soft_torque.impedance = 0.0" in msg


def test_the_set_point_ramps_at_its_rate_and_stops_at_the_target():
    r = SetpointRamp(0.001)
    values = [r.update(5.0, 2.0) for _ in range(3000)]
    assert values[999] == pytest.approx(2.0, abs=1e-9)     # 1 s at 2 rad/s^2
    assert values[2499] == pytest.approx(5.0, abs=1e-9) and values[-1] == 5.0
    assert r.update(4.0, 0.0) == 4.0                          # rate 0: a step


@pytest.mark.parametrize("name", ["pi_speed", "soft_torque"])
def test_the_output_stays_within_the_limit(name):
    law = make_controller(name, 0.001, limit=5.0, setpoint=50.0, ramp=0.0, kp=5.0)
    out = [law.step(k * 0.001, 0.0, 0.0) for k in range(1, 2000)]
    assert max(abs(u) for u in out) == 5.0


@pytest.mark.parametrize("name", ["pi_speed", "soft_torque"])
def test_the_continuous_time_form_is_the_limit_of_the_sampled_law(name):
    """Unquantised angles of a rig turning at omega_u = 4.2 rad/s with a twist of
    1.3 rad and omega_l = 4 rad/s for 3 s: the sampled law's voltage is that of its
    LinearLaw (integrated exactly, matrix exponential) to 2e-3 V."""
    law = make_controller(name, 0.001, limit=1e6, setpoint=5.0, ramp=0.0)
    lin = law.linear()
    w_u, w_l, alpha0 = 4.2, 4.0, -1.3
    T = 3.0
    u = 0.0
    for k in range(1, int(T * 1000) + 1):
        t = k * 0.001
        th_u = w_u * t
        th_l = th_u + alpha0 + (w_l - w_u) * t
        u = law.step(t, th_u, th_l)
    n = len(lin.state_names)

    # x' = A x + B y(t) + E r with y = (alpha0 + (w_l - w_u) t, w_u, w_l): augment with
    # (1, t) so the forcing is linear, integrate exactly
    M = np.zeros((n + 2, n + 2))
    M[:n, :n] = lin.A
    M[:n, n] = lin.B @ np.array([alpha0, w_u, w_l]) + lin.E * 5.0
    M[:n, n + 1] = lin.B @ np.array([w_l - w_u, 0.0, 0.0])
    M[n + 1, n] = 1.0
    x0 = np.zeros(n + 2)
    x0[n] = 1.0
    x = expm(M * T) @ x0
    y = np.array([alpha0 + (w_l - w_u) * T, w_u, w_l])
    u_lin = lin.C @ x[:n] + lin.D @ y + lin.F * 5.0
    assert u == pytest.approx(u_lin, abs=2e-3)
