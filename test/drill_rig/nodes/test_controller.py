"""The controller node: every N-th joint_states sample answered on joint_commands with
the sample's stamp and the law's value (the law run in-process on the same samples),
its parameters at run time (refused bad values name them), the set-point topic, the
resets, and the node over DDS in its own process. The laws themselves are tested
without ROS in test/drill_sim/control."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from ros_harness import Probe, domain_id  # noqa: E402

from drill_rig import interface  # noqa: E402
from drill_rig.nodes.controller import Controller, tunable_rows  # noqa: E402
from drill_rig.processes import ProcessGroup  # noqa: E402
from drill_rig.transport import cdr  # noqa: E402
from drill_sim.control.laws import controller_names, make_controller  # noqa: E402

WAIT = 60.0


def _samples(n: int, t0: float = 0.0, rate: float = 1000.0):
    """n plant samples (serialized joint_states) of a disc pair spinning up, with their
    times and quantised angles."""
    t = t0 + np.arange(1, n + 1) / rate
    count = 2 * np.pi / 4000
    qu = np.round((2.0 * t ** 2 + 0.3 * np.sin(9 * t)) / count) * count
    ql = np.round((1.5 * t ** 2) / count) * count
    sec, nsec = cdr.stamps(t)
    datas = cdr.template(interface.JOINT_STATES).encode(
        sec=sec, nanosec=nsec, position=np.column_stack((qu, ql)), effort=np.zeros((n, 2)))
    return t, qu, ql, datas


def _answers(out):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    rows = []
    for data in out:
        m = deserialize_message(data, JointState)
        rows.append((m.header.stamp.sec, m.header.stamp.nanosec, list(m.name),
                     list(m.effort)))
    return rows


@pytest.fixture
def node():
    import rclpy

    made = []

    def make(**overrides):
        rclpy.init(args=["test_controller"])
        c = Controller({"controller": "pi_speed", **overrides})
        out: list[bytes] = []
        c._publish = out.append        # the node publishes serialized messages
        made.append(c)
        return c, out

    try:
        yield make
    finally:
        for c in made:
            c.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


@pytest.mark.parametrize("period", [0.001, 0.01])
def test_every_nth_sample_is_answered_with_its_stamp_and_the_laws_value(node, period):
    c, out = node(period=period, **{"pi_speed.setpoint": 5.0, "pi_speed.kp": 2.0})
    t, qu, ql, datas = _samples(600)
    for data in datas:
        c.on_sample(data)
    law = make_controller("pi_speed", period, setpoint=5.0, kp=2.0)
    every = round(period * 1000)
    k = np.arange(1, t.size + 1)
    want = [(i, law.step(t[i], qu[i], ql[i])) for i in np.flatnonzero(k % every == 0)]
    got = _answers(out)
    assert len(got) == len(want) == 600 // every
    sec, nsec = cdr.stamps(t)
    for (i, u), (s, ns, names, effort) in zip(want, got):
        assert (s, ns) == (sec[i], nsec[i])           # the stamp of the sample answered
        assert names == [interface.JOINTS[0]]
        assert effort == [u]                          # bit for bit
    assert max(abs(e[0]) for *_, e in got) > 0.5      # the law did something


def test_parameters_change_at_run_time_and_bad_values_are_refused_naming_them(node):
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64

    c, _ = node()
    set_one = lambda name, value: c.set_parameters([Parameter(name, value=value)])[0]  # noqa: E731
    assert set_one("pi_speed.setpoint", 4.0).successful
    assert c.law.setpoint == 4.0
    assert set_one("pi_speed.kp", 3).successful and c.law.kp == 3.0   # an integer is a gain
    for name, value, text in [("pi_speed.kp", 5000.0, "5000.0"),
                              ("pi_speed.setpoint", "fast", "'fast'"),
                              ("pi_speed.ki", float("nan"), "nan"),
                              ("controller", "bang_bang", "'bang_bang'"),
                              ("period", 0.0, "0.0"),
                              ("pi_speed.gain", 1.0, "pi_speed.gain")]:
        result = set_one(name, value)
        assert not result.successful, name
        assert text in result.reason, result.reason
    assert (c.law.setpoint, c.law.kp) == (4.0, 3.0)   # the refused values changed nothing
    c._on_setpoint(Float64(data=6.5))                 # the speed_setpoint topic
    assert c.law.setpoint == 6.5 and c.get_parameter("pi_speed.setpoint").value == 6.5
    c._on_setpoint(Float64(data=float("inf")))
    assert c.law.setpoint == 6.5
    assert set_one("period", 0.01).successful
    assert (c.every, c.law.period, c.law.setpoint) == (10, 0.01, 6.5)


def test_every_tunable_of_every_law_is_a_nested_parameter(node):
    c, _ = node()
    names = {p for p in c._parameters}
    for law in controller_names():
        for row in make_controller(law, 0.001).tunables:
            assert f"{law}.{row.name}" in names
    assert set(tunable_rows()) <= names


def test_the_law_is_reset_when_the_plant_restarts_or_returns_to_rest(node):
    c, out = node(**{"pi_speed.setpoint": 5.0, "pi_speed.ramp": 0.0})
    _, _, _, datas = _samples(200)
    for data in datas:
        c.on_sample(data)
    assert c.law.integral > 0 and c.n_resets == 0
    c.on_sample(datas[50])                            # stamps went back: a new plant
    assert c.n_resets == 1
    rest = cdr.template(interface.JOINT_STATES).encode(
        sec=[1], nanosec=[0], position=np.zeros((1, 2)), effort=np.zeros((1, 2)))[0]
    c.on_sample(rest)                                 # at rest after moving: a plant reset
    assert c.n_resets == 2
    assert c.law.integral == pytest.approx(5.0 * 1e-3)  # one step since the reset


def test_the_node_in_its_own_process_answers_over_dds_with_parameters_and_setpoint_topic():
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    dom = domain_id(5)
    probe = Probe(dom)
    t, qu, ql, datas = _samples(300)
    msgs = [deserialize_message(d, JointState) for d in datas]
    got = probe.sub(interface.JOINT_COMMANDS, JointState)
    pub = probe.node.create_publisher(JointState, interface.JOINT_STATES,
                                      interface.sensor_qos())
    law = make_controller("pi_speed", 0.001, setpoint=5.0)
    want = []

    def run(lo, hi):
        for i in range(lo, hi):
            pub.publish(msgs[i])
            want.append(law.step(t[i], qu[i], ql[i]))
        probe.spin_until(lambda: len(got) >= hi, WAIT, f"{hi} answers")

    try:
        with ProcessGroup(domain_id=dom) as group:
            ctl = group.start("controller", ["--controller", "pi_speed", "--setpoint", "5.0"])
            ctl.wait_ready(WAIT)
            probe.spin_until(lambda: pub.get_subscription_count() > 0, WAIT)
            run(0, 100)
            # as ros2 param set: one by one, each answered
            ok, bad = probe.set_parameters("/controller", {"pi_speed.kp": 2.5,
                                                           "pi_speed.ki": -1.0})
            assert ok.successful
            assert not bad.successful and "pi_speed.ki = -1.0" in bad.reason
            law.set(kp=2.5)
            run(100, 200)
            probe.pub(interface.SPEED_SETPOINT, 2.0)
            probe.spin_until(lambda: ctl.output().count("setpoint = 2") > 0, WAIT,
                             "the set-point taken")
            law.set(setpoint=2.0)
            run(200, 300)
            answers = probe.msgs(interface.JOINT_COMMANDS)
            assert [m.effort[0] for m in answers] == want
            assert [(m.header.stamp.sec, m.header.stamp.nanosec) for m in answers] == \
                [(m.header.stamp.sec, m.header.stamp.nanosec) for m in msgs]
            assert ctl.stop() == 0
    finally:
        probe.close()


#: plant s from rest to 5 rad/s: the transient is over after about 10 s (soft_torque)
#: and 18 s (pi_speed: it ramps the set-point at 1 rad/s^2)
LOOP_SECONDS = {"soft_torque": 12.0, "pi_speed": 20.0}
LOOP_WINDOW = 2.0       # judged at the end


def _in_process(law_name: str, n_ticks: int, **values):
    from drill_sim.control.closed_loop import run_closed_loop
    from drill_sim.model.parameters import load_parameters
    from drill_sim.rig.plant import RigPlant

    params = load_parameters("torsional")
    law = make_controller(law_name, 0.001, params.voltage_limit, **values)
    return run_closed_loop(RigPlant(params, rate=1000.0), law, n_ticks=n_ticks)


def _lockstep_run(dom: int, law: str, n_ticks: int, controller_args=(), ros_args=()):
    """A plant (lock-step, simulated time) and a controller node with ``law`` in their
    own processes; the first ``n_ticks`` samples of joint_states (stamp ns, angles,
    applied voltage)."""
    from sensor_msgs.msg import JointState

    probe = Probe(dom)
    try:
        box = probe.sub(interface.JOINT_STATES, JointState)
        with ProcessGroup(domain_id=dom) as group:
            group.start("controller", ["--controller", law, *controller_args],
                        ros_args=["-p", "use_sim_time:=true", *ros_args]).wait_ready(WAIT)
            plant = group.start("plant", ["--config", "torsional", "--sim-time"], ros_args=[
                "-p", "lockstep:=true", "-p", f"wait_for_subscribers:={interface.JOINT_STATES}:2"])
            plant.wait_ready(WAIT)
            probe.spin_until(lambda: len(box) >= n_ticks, 30 * n_ticks / 1000 + WAIT,
                             f"{n_ticks} lock-step samples")
            codes = group.stop_all()
        rows = cdr.template(interface.JOINT_STATES).decode_block(box[:n_ticks])
    finally:
        probe.close()
    assert codes == {"controller": 0, "plant": 0}
    return rows


@pytest.mark.parametrize("law", [pytest.param(name, marks=pytest.mark.slow)
                                 if name == "pi_speed" else name
                                 for name in controller_names()])   # pi_speed: 53 s
def test_each_law_over_ros_in_lockstep_is_the_in_process_loop_and_suppresses_stick_slip(law):
    """From rest to 5 rad/s on the torsional rig: the lock-step samples equal the
    in-process closed loop bit for bit (angles and the voltage of every tick), and in
    the last seconds the lower disc neither sticks nor leaves 5 rad/s +- 2 %."""
    n = int(LOOP_SECONDS.get(law, 20.0) * 1000)
    rows = _lockstep_run(domain_id(6), law, n, ["--setpoint", "5.0"])
    ref = _in_process(law, n, setpoint=5.0)
    t = (rows["sec"].astype(np.int64) * 10**9 + rows["nanosec"]) * 1e-9
    assert np.allclose(t, ref.t, rtol=0, atol=1e-9)
    assert np.array_equal(rows["position"][:, 0], ref.theta_u)
    assert np.array_equal(rows["position"][:, 1], ref.theta_l)
    assert np.array_equal(rows["effort"][:, 0], ref.voltage)
    verdict = ref.assess(window=LOOP_WINDOW, setpoint=5.0)
    assert verdict.suppressed, verdict.summary()
