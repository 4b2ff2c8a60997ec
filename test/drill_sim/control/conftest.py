"""The expensive closed-loop runs, computed once per session and shared by the modules."""

import functools

import pytest

from drill_sim.control.closed_loop import run_closed_loop
from drill_sim.control.config import load_controller_config
from drill_sim.model.parameters import load_parameters
from drill_sim.rig.plant import RigPlant

SETPOINT = 5.0


@functools.cache
def tuned_run(name: str, duration: float = 30.0, **gains):
    """``name`` with the shipped tuning (and ``gains``) from rest to 5 rad/s on the
    torsional configuration, true state kept. 30 s: both laws are within 2 % of the
    set-point from 17.4 s (pi_speed) and 9.8 s (soft_torque) on, before the last 10 s
    that the tests judge."""
    params = load_parameters("torsional")
    law = load_controller_config().make(name, limit=params.voltage_limit, setpoint=SETPOINT,
                                        **gains)
    return run_closed_loop(RigPlant(params), law, duration, true_state=True)


@pytest.fixture(scope="session")
def from_rest_run():
    return tuned_run
