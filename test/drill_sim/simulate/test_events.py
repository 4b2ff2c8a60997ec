"""User events: functions g(t, y) with terminal and direction, as for solve_ivp."""

import math

import numpy as np
import pytest

from drill_sim import simulate
from drill_sim.model.inputs import Hold, InputError, Voltage, VoltageSchedule
from drill_sim.simulate.events import (
    EventFunction,
    FunctionEvent,
    ScheduledEvent,
    SpeedZero,
    StickLimit,
    as_event,
)
from drill_sim.simulate.reference import ReferenceSimulator
from drill_sim.simulate.simulator import Simulator, timeline


def one_turn(t, y):
    """theta_l = theta_u + alpha crosses 2 pi: the lower disc completes a turn."""
    return y[0] + y[1] - 2.0 * math.pi


def user_events(result, name):
    return [e for e in result.events if e.kind == name]


def test_a_user_event_is_located_to_the_integrator_tolerance(torsional):
    r = simulate(torsional, 20.0, 3.0, rtol=1e-9, events=[one_turn])
    (ev,) = user_events(r, "one_turn")
    assert ev.detail == 1.0
    # on the run's own dense output the root is exact to the event tolerance
    assert abs(r.sample([ev.t]).theta_l[0] - 2.0 * math.pi) < 1e-10
    # and the time agrees with the solve_ivp reference (rtol 1e-10) to the tolerance
    ref = simulate(torsional, 20.0, 3.0, rtol=1e-10, events=[one_turn],
                   simulator_class=ReferenceSimulator)
    (ref_ev,) = user_events(ref, "one_turn")
    assert abs(ev.t - ref_ev.t) < 1e-6
    # the lower disc turns once in the first stick-slip cycles, not at the start
    assert 1.0 < ev.t < 5.0


@pytest.mark.parametrize("config", ["torsional", "full"])
def test_a_non_terminal_user_event_leaves_the_rest_of_the_run_as_it_was(config, request):
    model = request.getfixturevalue(config)
    plain = simulate(model, 30.0, 3.0, rtol=1e-9)
    marked = simulate(model, 30.0, 3.0, rtol=1e-9, events=[one_turn])
    others = [e for e in marked.events if e.kind != "one_turn"]
    assert [e.kind for e in others] == [e.kind for e in plain.events]
    assert max(abs(a.t - b.t) for a, b in zip(others, plain.events)) < 1e-6
    assert marked.t1 == 30.0 and len(user_events(marked, "one_turn")) >= 1


def test_a_terminal_user_event_ends_the_run_there(torsional):
    def g(t, y):
        return one_turn(t, y)

    g.terminal = True
    r = simulate(torsional, 100.0, 3.0, events=[g])
    assert r.events[-1].kind == "g"
    assert r.t1 == r.events[-1].t == r.simulator.t == r.simulator.stopped.t
    y = r.simulator.y
    assert abs(y[0] + y[1] - 2.0 * math.pi) < 1e-10
    assert r.sample_rate(100.0).t[-1] <= r.t1
    with pytest.raises(InputError, match="sample times must lie"):
        r.sample([r.t1 + 1.0])


def test_direction_selects_rising_or_falling_crossings(torsional):
    def fast(t, y):
        return y[torsional.OMEGA_L] - 1.0   # omega_l passes 1 rad/s twice per cycle

    both = simulate(torsional, 30.0, 3.0, events=[fast])
    details = [e.detail for e in user_events(both, "fast")]
    assert len(details) >= 8
    assert all(a == -b for a, b in zip(details[:-1], details[1:]))   # they alternate
    rising = FunctionEvent(fast, name="up", direction=1)
    falling = FunctionEvent(fast, name="down", direction=-1)
    split = simulate(torsional, 30.0, 3.0, events=[rising, falling])
    up = user_events(split, "up")
    down = user_events(split, "down")
    assert {e.detail for e in up} == {1.0} and {e.detail for e in down} == {-1.0}
    t_both = sorted(e.t for e in user_events(both, "fast"))
    assert np.allclose(sorted(e.t for e in up + down), t_both, atol=1e-6)
    # theta_l only grows at 3 V: a falling crossing of one turn never happens
    never = FunctionEvent(one_turn, name="back", direction=-1)
    assert not user_events(simulate(torsional, 30.0, 3.0, events=[never]), "back")


def test_an_event_subclass_stops_a_streaming_simulator(full):
    class Whirl(EventFunction):
        """The lateral displacement reaches 0.1 mm."""

        name, terminal, direction = "whirl", True, 1

        def __call__(self, t, y):
            return math.hypot(y[full.X], y[full.Y]) - 1e-4

    model = full
    sim = Simulator(model, keep_dense=False, events=[Whirl()], lateral_fixed=False)
    volt = Voltage.make(3.0, model.params.voltage_limit)
    stop = None
    for k in range(1, 2001):
        stop = sim.advance(k * 1e-2, volt)
        if stop is not None:
            break
    assert stop is not None and stop.kind == "whirl" and sim.t == stop.t < k * 1e-2
    assert math.hypot(sim.y[model.X], sim.y[model.Y]) == pytest.approx(1e-4, abs=1e-12)


def test_plain_functions_become_events_with_their_attributes():
    def g(t, y):
        return t - 1.0

    g.terminal, g.direction = True, -1
    ev = as_event(g)
    assert (ev.name, ev.terminal, ev.direction, ev(3.0, [])) == ("g", True, -1.0, 2.0)
    assert as_event(ev) is ev
    with pytest.raises(InputError, match="event 3 is not a function"):
        as_event(3)
    with pytest.raises(InputError, match="direction nan"):
        FunctionEvent(g, direction=math.nan)


def test_builtin_switching_surfaces_are_events_of_the_same_type(torsional):
    sim = Simulator(torsional, y0=[0.0, 0.0, 1.0, 0.0])
    volt = Voltage.make(3.0, torsional.params.voltage_limit)
    sim.advance(0.0, volt)           # decide the modes
    upper, lower = sim.contacts
    checks = sim._event_checks(volt)
    assert [type(c) for c in checks] == [SpeedZero, StickLimit]
    speed, stick = checks
    y = [0.0, 0.1, 1.0, 0.0]
    assert speed(0.0, y) == 1.0 and speed.terminal and speed.direction == -1
    # holding torque -k alpha inside [lo, hi]: g is its distance to the nearer bound
    T = -torsional.params.k_theta * 0.1
    assert stick(0.0, y) == pytest.approx(min(lower.law.hi - T, T - lower.law.lo))
    assert all(isinstance(c, EventFunction) for c in checks)


def test_schedule_steps_and_perturbations_are_scheduled_events_in_firing_order(torsional):
    sched = VoltageSchedule(np.array([0.0, 2.0, 5.0]), np.array([3.0, 1.0, 3.0]))
    volt = Voltage.make(sched, torsional.params.voltage_limit)
    events = timeline(volt, [Hold(2.0, 3.0), Hold(1.0, 0.5)], 0.0, 10.0)
    assert all(isinstance(e, ScheduledEvent) for e in events)
    assert [(e.t, e.name) for e in events] == [
        (1.0, "Hold"), (1.5, "Hold_end"), (2.0, "voltage_step"), (2.0, "Hold"),
        (5.0, "voltage_step"), (5.0, "Hold_end")]
    assert events[0](0.25, None) == -0.75 and events[0].direction == 1


def test_a_time_event_fires_while_the_rig_is_at_rest(torsional):
    """At 0 V from rest nothing moves; an event on t alone is still found."""
    def five(t, y):
        return t - 5.0

    r = simulate(torsional, 10.0, 0.0, events=[five])
    (ev,) = user_events(r, "five")
    assert ev.t == pytest.approx(5.0, abs=1e-11) and ev.detail == 1.0
    assert np.all(r.sample(np.linspace(0.0, 10.0, 11)).states == 0.0)
