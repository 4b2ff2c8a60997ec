"""Fault injection on RigPlant, in process: random finite and non-finite values,
extremes included, thrown at every command and runtime parameter. Whatever comes, no
exception escapes but the documented refusals (CommandRejected, ParameterError), every
refusal names the value, and the state stays finite and physical; a numerical failure
inside a tick trips the plant to rest at 0 V, reported, until reset (docs/robustness.md).

Few examples per property (the whole file runs in seconds): the strategies lean on the
extremes, where the bugs were.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drill_sim.model.parameters import PARAMETERS, ParameterError, load_parameters
from drill_sim.rig.plant import (
    HOLD_MAX_S,
    STATE_LIMITS,
    CommandRejected,
    RigPlant,
    kick_limit,
)

FAST = settings(max_examples=25, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])
EXTREMES = [0.0, -0.0, 1e-300, -1e-300, 5e-324, 1e-9, 1.0, -1.0, 3.0, 1e3, 1e9, 1e20,
            1e300, -1e300, 1.7976931348623157e308, math.inf, -math.inf, math.nan]
values = st.one_of(st.sampled_from(EXTREMES), st.floats(allow_nan=True, allow_infinity=True),
                   st.integers(min_value=-10**30, max_value=10**30))


@pytest.fixture(scope="module")
def params():
    return load_parameters("torsional")


def _physical(plant: RigPlant, samples) -> None:
    y = plant.sim.y
    assert np.all(np.isfinite(y)), y
    for name, value in zip(plant.model.state_names, y, strict=True):
        assert abs(value) <= STATE_LIMITS.get(name, math.inf), (name, value)
    assert np.all(np.isfinite(samples.theta_u)) and np.all(np.isfinite(samples.voltage))
    assert np.all(np.abs(samples.voltage) <= plant.params.voltage_limit)


def _names_value(text: str, value) -> bool:
    return repr(value) in text or (isinstance(value, float) and f"{value:g}" in text)


@FAST
@given(commands=st.lists(st.tuples(st.sampled_from(["voltage", "hold", "kick"]), values),
                         min_size=1, max_size=6))
def test_no_command_breaks_the_plant_and_every_refusal_names_the_value(params, commands):
    plant = RigPlant(params, rate=500.0)
    plant.command(plant.t, 3.0)
    plant.advance(50)
    for kind, value in commands:
        send = {"voltage": plant.command, "hold": plant.hold, "kick": plant.kick}[kind]
        try:
            send(plant.t, value)
        except CommandRejected as exc:
            assert _names_value(exc.notice.text, value), exc.notice.text
            if kind == "kick" and math.isfinite(value):
                assert abs(value) > kick_limit(params)
            if kind == "hold" and math.isfinite(value):
                assert not 0 < value <= HOLD_MAX_S
        samples = plant.advance(25, true_state=True)
        _physical(plant, samples)
    assert plant.fault is None


@FAST
@given(name=st.sampled_from([n for n, i in PARAMETERS.items() if i.kind == "float"]),
       value=values)
def test_no_runtime_parameter_breaks_the_plant(params, name, value):
    plant = RigPlant(params, rate=500.0)
    plant.command(plant.t, 3.0)
    plant.advance(50)
    try:
        new = params.replace(**{name: value})
    except ParameterError as exc:
        assert _names_value(str(exc), float(value) if not isinstance(value, float) else value
                            ) or repr(value) in str(exc), str(exc)
        return
    lo, hi = PARAMETERS[name].plausible
    assert lo <= float(value) <= hi                 # accepted: within the plausible range
    plant.set_parameters(new)
    samples = plant.advance(100, true_state=True)
    if plant.fault is None:
        _physical(plant, samples)
    else:                                           # tripped: at rest, reported
        assert any(n.kind == "fault" for n in samples.notices)


def tick_by_tick(plant, monkeypatch) -> None:
    """Make the plant's simulator take every tick with an advance() call (no tick served
    from a step taken ahead), so a failure injected into advance() hits a known tick."""
    monkeypatch.setattr(plant.sim, "_ahead_ticks", lambda times, i, voltage, Y: i)


def test_a_failure_inside_a_block_of_ticks_keeps_the_ticks_before_it(params, monkeypatch):
    plant = RigPlant(params, rate=1000.0)
    plant.command(plant.t, 3.0)
    plant.advance(300)
    sim, ahead = plant.sim, plant.sim._ahead_ticks

    def failing(times, i, voltage, Y):       # serves at most 25 ticks, then fails
        if i >= 25:
            raise OverflowError("math range error")
        return max(min(ahead(times, i, voltage, Y), 25), i)

    monkeypatch.setattr(sim, "_ahead_ticks", failing)
    samples = plant.advance(100)
    assert len(samples) == 25 and plant.fault is not None
    assert "OverflowError" in plant.fault.text
    assert plant.t == pytest.approx(samples.t[-1])


@pytest.mark.parametrize("failure", [OverflowError("math range error"),
                                     FloatingPointError("overflow"),
                                     ZeroDivisionError("float division by zero")])
def test_an_arithmetic_failure_in_a_tick_trips_the_plant_to_rest_and_reset_brings_it_back(
        params, failure, monkeypatch):
    plant = RigPlant(params, rate=1000.0)
    plant.command(plant.t, 3.0)
    plant.advance(300)
    advance, calls = plant.sim.advance, []

    def failing(t, volt):
        calls.append(t)
        if len(calls) == 40:
            raise failure
        return advance(t, volt)

    monkeypatch.setattr(plant.sim, "advance", failing)
    tick_by_tick(plant, monkeypatch)
    samples = plant.advance(100, true_state=True)
    assert len(samples) == 39                        # the good ticks before the failure
    fault = [n for n in samples.notices if n.kind == "fault"]
    assert len(fault) == 1 and type(failure).__name__ in fault[0].text
    assert plant.fault is fault[0] and plant.status().fault == fault[0].text
    assert plant.t == pytest.approx(0.3 + 39e-3)
    assert plant.volt.constant == 0.0 and np.all(plant.sim.y[1:] == 0.0)
    with pytest.raises(CommandRejected, match=r"motor_voltage = 3.0 V rejected: the plant "
                                              r"tripped"):
        plant.command(plant.t, 3.0)
    rest = plant.advance(100, true_state=True)       # the ticks go on, at rest
    assert len(rest) == 100 and np.all(rest.true_state[:, 4:6] == 0.0)
    assert "cleared" in plant.reset()
    plant.command(plant.t, 3.0)
    after = plant.advance(2000, true_state=True)
    assert plant.fault is None and np.ptp(after.true_state[:, 5]) > 0.1   # moves again


def test_a_state_that_is_not_finite_or_beyond_its_limit_trips_the_plant(params, monkeypatch):
    for bad in (math.nan, 1e7):
        plant = RigPlant(params, rate=1000.0)
        plant.command(plant.t, 3.0)
        plant.advance(500)
        sim, calls = plant.sim, []
        advance = sim.advance
        k = plant.model.state_names.index("omega_l")

        def diverging(t, volt, sim=sim, advance=advance, calls=calls, bad=bad, k=k):
            advance(t, volt)
            calls.append(t)
            if len(calls) >= 5:        # the integrator "returns" a state gone wrong
                sim.y = sim.y.copy()
                sim.y[k] = bad

        monkeypatch.setattr(sim, "advance", diverging)
        tick_by_tick(plant, monkeypatch)
        samples = plant.advance(10)
        assert len(samples) == 4 and plant.fault is not None
        assert "omega_l" in plant.fault.text and "state not physical" in plant.fault.text
        assert np.all(np.isfinite(plant.sim.y)) and plant.volt.constant == 0.0


def test_a_collapsing_step_size_trips_the_plant_instead_of_hanging(params, monkeypatch):
    import drill_sim.rig.plant as plant_module

    monkeypatch.setattr(plant_module, "MAX_STEPS_PER_TICK", 2)   # every tick "too long"
    plant = RigPlant(params, rate=10.0)
    plant.command(plant.t, 3.0)
    samples = plant.advance(20)
    assert plant.fault is not None and "step budget" in plant.fault.text
    assert len(samples) < 20
