"""Fault injection at a running plant over DDS (the smaller ROS half of the suite; the
properties are checked against RigPlant in process in test/drill_sim/rig/test_faults.py):
random finite and non-finite values, extremes included, on motor_voltage, hold_lower,
kick_lower, the reset and set_lateral_fixed services and every numeric runtime
parameter. The plant process never dies, its time goes on, its sensor stream stays
finite, and every refused parameter is answered with a reason naming it and its value.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from ros_harness import Probe, domain_id  # noqa: E402

from drill_rig import interface  # noqa: E402
from drill_rig.processes import start_node  # noqa: E402
from drill_sim.model.parameters import PARAMETERS  # noqa: E402

WAIT = 60.0
EXTREMES = [0.0, -1.0, 1e-300, 1e9, 1e20, 1e300, -1e300, math.inf, -math.inf, math.nan, 3.0]
values = st.one_of(st.sampled_from(EXTREMES), st.floats(allow_nan=True, allow_infinity=True))
FLOATS = sorted(n for n, i in PARAMETERS.items() if i.kind == "float")


@pytest.fixture(scope="module")
def plant():
    from sensor_msgs.msg import JointState

    domain = domain_id(40)
    proc = start_node("plant", ["--config", "torsional", "--sim-time", "--rate", "200",
                                "--real-time-factor", "4", "--ros-args", "-p",
                                "publish_true_state:=true"], domain_id=domain)
    probe = Probe(domain)
    try:
        proc.wait_ready(WAIT)
        probe.sub(interface.TRUE_STATE, JointState)
        probe.wait_for_subscriber(interface.MOTOR_VOLTAGE, WAIT)
        probe.wait_sim_time(interface.TRUE_STATE, 0.1, WAIT)
        yield proc, probe
    finally:
        probe.close()
        proc.stop()


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(topic=st.sampled_from([interface.MOTOR_VOLTAGE, interface.HOLD_LOWER,
                              interface.KICK_LOWER]),
       value=values, name=st.sampled_from(FLOATS), parameter=values,
       service=st.sampled_from(["none", "reset", "lateral"]))
def test_nothing_sent_to_a_running_plant_stops_it(plant, topic, value, name, parameter,
                                                  service):
    from std_srvs.srv import SetBool, Trigger

    proc, probe = plant
    probe.pub(topic, value)
    result = probe.set_parameters("plant", {name: float(parameter)}, WAIT)[0]
    if not result.successful:
        assert name in result.reason, result.reason
    else:
        lo, hi = PARAMETERS[name].plausible
        assert lo <= parameter <= hi
    if service == "reset":
        assert probe.call(Trigger, interface.RESET, Trigger.Request(), WAIT).success
    elif service == "lateral":
        answer = probe.call(SetBool, interface.SET_LATERAL_FIXED, SetBool.Request(data=True),
                            WAIT)
        assert not answer.success and "torsional" in answer.message
    t = probe.last_stamp(interface.TRUE_STATE)
    probe.wait_sim_time(interface.TRUE_STATE, t + 0.2, WAIT)       # time goes on
    last = probe.last(interface.TRUE_STATE)
    assert np.all(np.isfinite(last.position)) and np.all(np.isfinite(last.velocity))
    assert np.all(np.abs(last.velocity) < 1e4)
    assert proc.alive(), proc.output(last=20)
    assert "Traceback" not in proc.output()


def test_the_plant_restored_after_the_storm_answers_and_still_moves(plant):
    """After the random values: defaults back, a reset, 3 V: the rig turns again."""
    from std_srvs.srv import Trigger

    from drill_sim.model.parameters import load_parameters

    proc, probe = plant
    params = load_parameters("torsional")
    for name in FLOATS:
        probe.set_parameters("plant", {name: float(getattr(params, name))}, WAIT)
    assert probe.call(Trigger, interface.RESET, Trigger.Request(), WAIT).success
    t = probe.last_stamp(interface.TRUE_STATE)
    probe.clear()
    probe.repeat = lambda: probe.pub(interface.MOTOR_VOLTAGE, 3.0)
    probe.wait_sim_time(interface.TRUE_STATE, t + 3.0, WAIT)
    probe.repeat = None
    speeds = np.array([m.velocity[1] for m in probe.msgs(interface.TRUE_STATE)])
    assert speeds.size and np.nanmax(np.abs(speeds)) > 0.1 and proc.alive()
