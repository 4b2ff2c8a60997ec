"""The event-driven simulator reproduces the thesis's claims about the rig."""

import math

import numpy as np
import pytest

from drill_sim import (
    FixLateral,
    Hold,
    Kick,
    ReleaseLateral,
    VoltageSchedule,
    load_parameters,
    make_model,
    simulate,
)
from drill_sim.equilibria.points import equilibrium, equilibrium_set, whirl_radius
from drill_sim.measure.cycles import stick_slip_metrics
from drill_sim.measure.sensors import fixed_frame
from drill_sim.model.inputs import InputError
from drill_sim.simulate.reference import ReferenceSimulator
from drill_sim.simulate.simulator import PythonLoopSimulator, Trajectory


@pytest.fixture(scope="module")
def run_3V(torsional):
    return simulate(torsional, 100.0, 3.0)


@pytest.fixture(scope="module")
def run_3V_full(full):
    return simulate(full, 100.0, 3.0)


@pytest.mark.parametrize("fraction", [0.3, 0.8, 0.99])
def test_below_u_Ep_the_lower_disc_never_moves_and_the_upper_comes_to_rest(torsional, fraction):
    p = torsional.params
    u = fraction * p.u_Ep
    r = simulate(torsional, 250.0, u)
    tr = r.sample(np.linspace(0, 250, 25001))
    assert np.all(tr["omega_l"] == 0.0) and np.all(tr.stick_lower)
    rest = equilibrium_set(p, u)
    # the overdamped upper disc winds the string up and creeps (time constant ~31 s)
    # towards the edge alpha_max of the equilibrium set (4.14), (4.15)
    assert abs(tr["omega_u"][-1]) < 1e-3
    assert rest.alpha_min <= tr["alpha"][-1] <= rest.alpha_max + 0.01


def test_with_the_motor_torque_inside_the_upper_interval_nothing_moves(torsional):
    u = 0.9 * (torsional.params.T_su + torsional.params.dT_su) / torsional.params.k_m
    r = simulate(torsional, 10.0, u)
    tr = r.sample(np.linspace(0, 10, 101))
    assert np.all(tr.states == 0.0)
    assert np.all(tr.stick_upper & tr.stick_lower)


def test_during_stick_omega_l_is_exactly_zero_and_the_holding_torque_fits(run_3V, torsional):
    tr = run_3V.sample(np.linspace(0, 100, 100001))
    stuck = tr.stick_lower
    assert stuck.sum() > 1000
    assert np.all(tr["omega_l"][stuck] == 0.0)
    T_sl = torsional.params.T_sl
    assert np.all(np.abs(tr.T_fl[stuck]) <= T_sl * (1 + 1e-12))
    # outside stick the disc really slips (forward stick-slip: omega_l > 0)
    assert np.all(tr["omega_l"][~stuck] > 0.0)


def test_stick_ends_where_the_holding_torque_reaches_T_sl(run_3V, torsional):
    p = torsional.params
    for t in run_3V.event_times("slip_lower")[1:5]:
        alpha = run_3V.sample([t])["alpha"][0]
        assert -p.k_theta * alpha == pytest.approx(p.T_sl, rel=1e-9)


def test_stable_equilibrium_attracts_the_rig_from_rest(torsional, full):
    for model in (torsional, full):
        eq = equilibrium(model.params, 5.0)
        tr = simulate(model, 150.0, 5.0).sample([150.0])
        assert tr["omega_l"][0] == pytest.approx(eq.omega, abs=1e-4)
        assert tr["omega_u"][0] == pytest.approx(eq.omega, abs=1e-4)
        assert tr["alpha"][0] == pytest.approx(eq.alpha, abs=1e-4)


def test_torsional_rig_at_3_V_settles_into_stick_slip(run_3V):
    c = stick_slip_metrics(run_3V)
    assert c.n_cycles > 10
    assert 4.0 < c.period < 5.5 and c.omega_l_max > 10.0 and c.omega_l_min == 0.0


def test_full_model_at_3_V_settles_into_stick_slip_with_whirl(run_3V_full):
    c = stick_slip_metrics(run_3V_full)
    assert c.n_cycles > 10 and c.stick_duration > 0.1
    tr = run_3V_full.sample(np.linspace(50, 100, 5001))
    r = np.hypot(tr["x"], tr["y"])
    assert r.max() > 1e-3 and r.min() < 0.2 * r.max()       # the whirl grows and decays


def test_at_constant_speed_the_lvdt_orbit_is_a_circle_of_radius_r_eq(full):
    p = full.params
    eq = equilibrium(p, 5.0)
    r = simulate(full, 40.0, 5.0, y0=eq.state(p), rtol=1e-10)
    tr = r.sample(np.linspace(20, 40, 4001))
    x0, y0 = fixed_frame(tr["x"], tr["y"], tr["theta_u"])
    radius = np.hypot(x0, y0)
    assert np.allclose(radius, float(whirl_radius(p, eq.omega)), rtol=1e-6)
    # forward whirl at the rotation speed (figure 5.5)
    phase = np.unwrap(np.arctan2(y0, x0))
    speed = np.polyfit(tr.t, phase, 1)[0]
    assert speed == pytest.approx(eq.omega, rel=1e-6)


@pytest.mark.parametrize("config", ["torsional", "full"])
def test_stick_slip_period_and_peak_agree_with_the_tight_reference(config):
    model = make_model(load_parameters(config))
    fast = stick_slip_metrics(simulate(model, 60.0, 3.0))
    ref = stick_slip_metrics(simulate(model, 60.0, 3.0, rtol=1e-10,
                                      simulator_class=ReferenceSimulator))
    assert fast.period == pytest.approx(ref.period, rel=1e-4)
    assert fast.omega_l_max == pytest.approx(ref.omega_l_max, rel=1e-4)


@pytest.mark.parametrize("config", ["torsional", "full"])
@pytest.mark.parametrize("use_kernel", [True, False])
def test_a_trajectory_of_one_sample_is_that_row_of_the_batch_to_a_few_ulp(
        config, use_kernel, request):
    """Trajectory.build of one row (a plant's tick, scalar arithmetic) gives the numbers
    of the array pass, in stick and in slip, on the states of either integrator: the
    modes exactly, the torques to a few units in the last place (numpy's vectorised exp
    and the C library's, which the scalar path calls, may round the last bit differently,
    and the torques are sums of such terms)."""
    model = request.getfixturevalue(config)
    res = simulate(model, 4.0, voltage=3.0,
                   simulator_class=None if use_kernel else PythonLoopSimulator)
    t = np.linspace(0.01, 4.0, 400)
    Y, seg = res.simulator.sample(t)
    whole = Trajectory.build(model, t, Y, seg, res.simulator.segments)
    assert whole.stick_lower.any() and not whole.stick_lower.all()
    for i in range(t.size):
        one = Trajectory.build(model, t[i:i + 1], Y[i:i + 1], seg[i:i + 1],
                               res.simulator.segments)
        for field in ("stick_upper", "stick_lower", "lateral_fixed"):
            assert getattr(one, field)[0] == getattr(whole, field)[i], (field, i)
        for field in ("u", "T_fu", "T_fl", "T_flb"):
            np.testing.assert_array_max_ulp(getattr(one, field)[0], getattr(whole, field)[i],
                                            maxulp=4)


def test_runs_are_deterministic(torsional):
    a = simulate(torsional, 20.0, 3.0).sample(np.linspace(0, 20, 2001))
    b = simulate(torsional, 20.0, 3.0).sample(np.linspace(0, 20, 2001))
    assert np.array_equal(a.states, b.states)


def test_mass_on_a_belt_has_the_analytic_stick_slip_period():
    """A known answer (the mass on a belt, Leine & Nijmeijer 2004): a huge upper inertia
    turns the upper disc into a belt at v_b; a Stribeck velocity of 1e-9 rad/s makes the
    law a static/Coulomb jump."""
    v_b = 1.0
    p = load_parameters("torsional").replace(J_u=1e9, J_A=0.05, k_theta=0.2, T_sl=0.3,
                                             T_cl=0.1, b_l=0.0, omega_sl=1e-9, delta_sl=2.0)
    u = (p.T_su + p.dT_su + (p.b_u + p.db_u) * v_b) / p.k_m
    c = stick_slip_metrics(simulate(make_model(p), 30.0, u, y0=[0, 0, v_b, 0], rtol=1e-8))
    delta = (p.T_sl - p.T_cl) / p.k_theta
    w = math.sqrt(p.k_theta / p.J_A)
    stick = 2 * delta / v_b
    slip = (math.pi + 2 * math.atan(v_b / (w * delta))) / w
    assert c.stick_duration == pytest.approx(stick, rel=1e-5)
    assert c.period == pytest.approx(stick + slip, rel=1e-5)


def test_holding_the_lower_disc_moves_the_rig_from_equilibrium_to_stick_slip(torsional):
    """Figure 4.18(c): at 3 V a stable equilibrium and a stable stick-slip orbit coexist."""
    p = torsional.params
    eq = equilibrium(p, 3.0)
    r = simulate(torsional, 80.0, 3.0, y0=eq.state(p), perturbations=[Hold(30.0, 0.5)])
    assert r.sample([29.9])["omega_l"][0] == pytest.approx(eq.omega, abs=1e-6)
    held = r.sample(np.linspace(30.0, 30.5, 51))
    assert np.all(held["omega_l"] == 0.0)
    assert (r.event_times("stick_lower") > 40).sum() >= 5


def test_a_kick_during_stick_moves_the_rig_from_stick_slip_to_equilibrium(torsional):
    base = simulate(torsional, 40.0, 3.0)
    t_kick = base.event_times("stick_lower")[-1] + 0.1
    r = simulate(torsional, 120.0, 3.0, perturbations=[Kick(t_kick, 5.0)])
    assert (r.event_times("stick_lower") > t_kick).sum() == 0
    eq = equilibrium(torsional.params, 3.0)
    assert r.sample([120.0])["omega_l"][0] == pytest.approx(eq.omega, abs=1e-3)


def test_releasing_the_constraints_at_3_7_V_kills_the_torsional_vibration(full):
    """Figure 5.22: stick-slip with the constraints fixed, none once they are released."""
    r = simulate(full, 250.0, 3.7, lateral_fixed=True, perturbations=[ReleaseLateral(100.0)])
    onsets = r.event_times("stick_lower")
    assert (onsets < 100).sum() >= 10
    assert (onsets > 100).sum() == 0
    tr = r.sample([99.0, 250.0])
    assert tr["x"][0] == 0.0 and tr.lateral_fixed[0] and not tr.lateral_fixed[1]
    eq = equilibrium(full.params, 3.7)
    assert tr["omega_l"][1] == pytest.approx(eq.omega, abs=1e-3)


def test_fixing_the_constraints_again_and_holding_restores_stick_slip(full):
    eq = equilibrium(full.params, 3.7)
    r = simulate(full, 120.0, 3.7, y0=eq.state(full.params),
                 perturbations=[FixLateral(20.0), Hold(20.0, 1.0)])
    assert (r.event_times("stick_lower") > 30).sum() >= 5
    tr = r.sample(np.linspace(20.0, 120.0, 101))
    assert np.all(tr["x"] == 0.0) and np.all(tr.lateral_fixed)


def test_upper_disc_sticks_and_reverses_with_the_voltage(torsional):
    sched = VoltageSchedule(np.array([0.0, 20.0, 40.0]), np.array([3.0, 0.0, -3.0]))
    r = simulate(torsional, 60.0, sched)
    kinds = [e.kind for e in r.events]
    assert "voltage_step" in kinds and "stick_upper" in kinds
    tr = r.sample(np.linspace(0, 60, 6001))
    assert np.all(tr.u[tr.t < 20] == 3.0) and np.all(tr.u[tr.t >= 40] == -3.0)
    assert tr["omega_u"][-1] < -4.0 and np.all(tr["omega_u"][(tr.t > 1) & (tr.t < 20)] > 0)
    # both discs stuck at once somewhere after the voltage drops to zero
    assert np.any(tr.stick_upper & tr.stick_lower & (tr.t > 20) & (tr.t < 40))


def test_voltage_function_and_saturation(torsional):
    r = simulate(torsional, 10.0, lambda t: 2.0 + math.sin(t))
    tr = r.sample(np.linspace(0, 10, 11))
    assert np.allclose(tr.u, 2.0 + np.sin(tr.t))
    r = simulate(torsional, 1.0, 9.0)
    assert r.saturation.count == 1 and r.sample([0.5]).u[0] == 5.0


def test_bad_voltages_and_perturbations_raise(torsional):
    for bad in (float("nan"), float("inf")):
        with pytest.raises(InputError, match="not a finite number"):
            simulate(torsional, 1.0, bad)
    with pytest.raises(InputError, match="full model"):
        simulate(torsional, 5.0, 1.0, perturbations=[ReleaseLateral(1.0)])
    with pytest.raises(InputError, match="duration"):
        simulate(torsional, 1.0, 1.0, perturbations=[Hold(0.5, -1.0)])
    with pytest.raises(InputError, match="gap"):
        simulate(torsional, 1.0, VoltageSchedule(np.array([1.0]), np.array([1.0])))


def test_stick_slip_from_rest_ends_near_fold_E_and_earlier_with_lateral_motion(torsional, full):
    """Fold E at 3.835 V (4.3.1); with the constraints released the vibrations vanish
    between 3.5 and 3.6 V on the rig (5.3.1)."""
    def sticks_late(model, u):
        return (simulate(model, 250.0, u).event_times("stick_lower") > 150.0).sum() > 0

    assert sticks_late(torsional, 3.8) and not sticks_late(torsional, 3.9)
    assert sticks_late(full, 3.5) and not sticks_late(full, 3.6)


def test_advancing_in_1_ms_ticks_matches_one_run_and_keeps_no_history(torsional):
    """The ROS plant advances the simulator tick by tick without dense output."""
    from drill_sim.model.inputs import Voltage
    from drill_sim.simulate.simulator import Simulator

    sim = Simulator(torsional, keep_dense=False, rtol=1e-8)
    volt = Voltage.make(3.0, torsional.params.voltage_limit)
    for k in range(1, 12001):
        sim.advance(k * 1e-3, volt)
    whole = simulate(torsional, 12.0, 3.0, rtol=1e-8).sample([12.0])
    assert np.allclose(sim.y, whole.states[0], rtol=1e-5, atol=1e-6)
    assert len(sim.segments) <= 2 and not sim.steps.records


@pytest.mark.parametrize("config", ["torsional", "full"])
def test_random_voltages_keep_every_invariant_and_match_the_reference(config):
    """Reversals of both discs, stick of either or both: the fast integrator and the
    solve_ivp reference see the same events, and stick is exact throughout."""
    model = make_model(load_parameters(config))
    rng = np.random.default_rng(3)
    times = np.arange(0.0, 30.0, 0.5)
    sched = VoltageSchedule(times, rng.uniform(-5.0, 5.0, times.size))
    fast = simulate(model, 30.0, sched, rtol=1e-9)
    ref = simulate(model, 30.0, sched, rtol=1e-10, simulator_class=ReferenceSimulator)
    kinds = [(e.kind, e.detail) for e in fast.events]
    assert kinds == [(e.kind, e.detail) for e in ref.events]
    assert {"reverse_upper", "reverse_lower", "stick_lower"} <= {k for k, _ in kinds}
    assert max(abs(a.t - b.t) for a, b in zip(fast.events, ref.events)) < 1e-6
    tr = fast.sample(np.linspace(0.0, 30.0, 30001))
    assert np.all(tr["omega_l"][tr.stick_lower] == 0.0)
    assert np.all(tr["omega_u"][tr.stick_upper] == 0.0)
    assert np.all(np.abs(tr.T_fl[tr.stick_lower]) <= model.lower.hi + 1e-12)
    assert np.all((tr.T_fu[tr.stick_upper] >= model.upper.lo - 1e-12)
                  & (tr.T_fu[tr.stick_upper] <= model.upper.hi + 1e-12))
    ref_states = ref.sample(tr.t[::100]).states
    assert np.allclose(tr.states[::100], ref_states, rtol=1e-5, atol=1e-6)


def test_a_neural_network_friction_law_gives_stick_slip_too(torsional_params):
    """(3.5) with one node shaped like the estimated hump: T_sl - 0.23 tanh(0.9 |w|)."""
    p = torsional_params.replace(friction_law="neural", nn_T=(-0.23,), nn_w=(0.9,))
    c = stick_slip_metrics(simulate(make_model(p), 80.0, 2.0))
    assert c.n_cycles >= 5 and c.omega_l_min == 0.0


@pytest.mark.parametrize("config", ["torsional", "full"])
def test_streaming_with_commands_and_perturbations_matches_a_scheduled_run(config):
    """A plant loop: 1 ms ticks, a voltage command at 20 s, a hold at 10 s for 0.5 s."""
    from drill_sim.model.inputs import Voltage
    from drill_sim.simulate.simulator import Simulator

    model = make_model(load_parameters(config))
    limit = model.params.voltage_limit
    sim = Simulator(model, keep_dense=False, rtol=1e-9)
    volt = Voltage.make(3.0, limit)
    for k in range(1, 30001):
        t = k * 1e-3
        sim.advance(t, volt)
        if k == 10000:
            sim.apply(Hold(t, 0.5), volt)
        elif k == 10500:
            sim.release_hold(volt)
        elif k == 20000:
            volt = Voltage.make(1.0, limit)
            sim.voltage_step(volt)
    sched = VoltageSchedule(np.array([0.0, 20.0]), np.array([3.0, 1.0]))
    whole = simulate(model, 30.0, sched, perturbations=[Hold(10.0, 0.5)], rtol=1e-9)
    stream_kinds = [e.kind for e in sim.events]
    assert stream_kinds == [e.kind for e in whole.events]
    assert max(abs(a.t - b.t) for a, b in zip(sim.events, whole.events)) < 1e-6
    assert np.allclose(sim.y, whole.sample([30.0]).states[0], rtol=1e-5, atol=1e-6)
