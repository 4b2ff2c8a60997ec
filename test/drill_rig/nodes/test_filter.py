"""The filter node: serialized samples of any layout in and out of drill_sim.rig.filter
(velocities as the rig computes them, 5 Hz LVDT low-pass and r), its parameters, its
status, and the node over DDS beside the plant. The sample grid, gaps and the filters'
response are tested without ROS in test/drill_sim/rig/test_filter.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")

from ros_harness import Probe, domain_id, stamp_s  # noqa: E402

from drill_rig import interface  # noqa: E402
from drill_rig.nodes.filter import FilterNode  # noqa: E402
from drill_rig.processes import ProcessGroup  # noqa: E402
from drill_sim.measure.signals import LowPass, velocity_from_angle  # noqa: E402

WAIT = 60.0


def _joint(t, qu, ql, names=interface.JOINTS):
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState

    m = JointState()
    ns = int(round(t * 1e9))
    m.header.stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
    m.name = list(names)
    m.position = [float(qu), float(ql)]
    return m


@pytest.fixture
def node():
    import rclpy

    rclpy.init(args=["test_filter"])
    f = FilterNode()
    out = []

    def keep(data: bytes) -> None:                # the node publishes serialized messages
        from rclpy.serialization import deserialize_message
        from sensor_msgs.msg import JointState

        m = deserialize_message(data, JointState)
        out.append((stamp_s(m), *m.velocity))

    f._publish_joint = keep
    try:
        yield f, out
    finally:
        f.destroy_node()
        rclpy.shutdown()


def test_serialized_inputs_of_any_layout_give_the_same_velocities_and_lvdt_values(node):
    from rclpy.serialization import serialize_message

    f, out = node
    lateral = _keep_lateral(f)
    t = 2.0 + np.arange(400) * 1e-3
    theta = 3.0 * t + 0.5 * np.sin(7.0 * t)
    plants, lvdt = _plant_messages(t, theta)
    for k in range(t.size):
        if k % 2:                                   # another layout: names swapped, frame
            m = _joint(t[k], 2 * theta[k], theta[k], names=interface.JOINTS[::-1])
            m.header.frame_id = "rig"
            f._on_joint_raw(serialize_message(m))
        else:
            f._on_joint_raw(plants[k])
        f._on_lateral_raw(lvdt[k])
    f._on_joint_raw(b"\x00\x01\x00\x00\x01")       # truncated: skipped
    f.flush()
    got = np.array(out)
    assert np.allclose(got[:, 0], t)
    assert np.allclose(got[:, 1], velocity_from_angle(t, theta), atol=1e-9)
    assert np.allclose(got[:, 2], velocity_from_angle(t, 2 * theta), atol=1e-9)
    lat = np.array(lateral)
    assert lat.shape == (t.size, 3)
    lp = LowPass(2 * np.pi * 5.0, 1000.0)
    lp.reset(np.cos(t[0]))                          # started at the first reading
    assert np.allclose(lat[:, 0], lp.process(np.cos(t)), atol=1e-12)
    assert np.allclose(lat[:, 2], np.hypot(lat[:, 0], lat[:, 1]))


def _keep_lateral(f) -> list:
    """The (x0, y0, r) the node publishes on lateral_filtered (a Vector3Stamped in the
    rig's fixed frame, r in z), kept."""
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import deserialize_message

    lateral: list = []

    def keep(data):
        msg = deserialize_message(data, Vector3Stamped)
        assert msg.header.frame_id == interface.RIG_BASE
        lateral.append([msg.vector.x, msg.vector.y, msg.vector.z])

    f._publish_lateral = keep
    return lateral


def _plant_messages(t, theta):
    """joint_states (angles theta, 2 theta) and lateral_displacement (cos t, sin t) at
    stamps t, serialized as the plant sends them."""
    from drill_rig.transport import cdr

    sec, nsec = cdr.stamps(t)
    js = cdr.template(interface.JOINT_STATES).encode(
        sec=sec, nanosec=nsec, position=np.column_stack((theta, 2 * theta)),
        effort=np.column_stack((0 * t + 3.0, 0 * t)))     # the applied voltage, 0
    lvdt = cdr.template(interface.LATERAL_DISPLACEMENT).encode(
        sec=sec, nanosec=nsec, vector=np.column_stack((np.cos(t), np.sin(t), 0 * t)))
    return js, lvdt


def test_a_polls_batch_of_the_plants_messages_is_filtered_as_one_by_one(node):
    """_joint_block/_lateral_block (numpy over a whole poll) give what the messages
    one by one give; a batch with a gap, a foreign layout or a NaN is refused whole (and
    then taken one by one, which restarts the filters or skips)."""
    f, out = node
    lateral = _keep_lateral(f)
    t = 1.0 + np.arange(900) * 1e-3
    theta = 3.0 * t + 0.5 * np.sin(7.0 * t)
    js, lvdt = _plant_messages(t, theta)
    for k in (0, 1):                              # the rate from the first two stamps
        f._on_joint_raw(js[k])
        f._on_lateral_raw(lvdt[k])
    assert f._joint_block(js[2:400]) and f._lateral_block(lvdt[2:400])
    assert not f._joint_block(js[401:500])        # sample 400 missing: refused whole
    assert not f._joint_block(js[400:450] + [_nan_joint(t[450])])
    assert f._joint_block(js[400:900]) and f._lateral_block(lvdt[400:900])
    assert f.n_in == 900
    f.flush()
    got = np.array(out)
    assert np.allclose(got[:, 0], t)
    assert np.allclose(got[:, 1], velocity_from_angle(t, theta), atol=1e-9)
    assert np.allclose(got[:, 2], velocity_from_angle(t, 2 * theta), atol=1e-9)
    lp = LowPass(2 * np.pi * 5.0, 1000.0)
    lp.reset(np.cos(t[0]))
    assert np.allclose(np.array(lateral)[:, 0], lp.process(np.cos(t)), atol=1e-12)


def _nan_joint(t: float) -> bytes:
    from rclpy.serialization import serialize_message

    return serialize_message(_joint(t, math.nan, 0.0))


def test_bad_messages_are_skipped_with_one_warning_each(node):
    """Through the node's input path (serialized messages): duplicates, gaps, foreign
    names and NaN are each warned about once; the good samples are filtered."""
    from rclpy.serialization import serialize_message

    f, out = node
    warnings = []
    f.log.warning = warnings.append
    t = np.arange(1, 301) * 1e-3
    keep = np.ones(t.size, bool)
    keep[150:153] = False                              # three samples lost
    for k in np.flatnonzero(keep):
        f._on_joint_raw(serialize_message(_joint(t[k], 2.0 * t[k], 0.0)))
        if k in (10, 11, 200):                         # the same stamp again
            f._on_joint_raw(serialize_message(_joint(t[k], 2.0 * t[k], 0.0)))
    f._on_joint_raw(serialize_message(_joint(0.5, 1.0, 1.0, names=("a", "b"))))
    f._on_joint_raw(serialize_message(_joint(0.5, math.nan, 1.0)))
    f._on_joint_raw(b"\x00\x01\x00\x00\x01")
    f._on_joint_raw(b"\x00\x01\x00\x00\x01")
    f.flush()
    got = np.array(out)
    assert got.shape[0] == keep.sum()
    assert np.allclose(got[:, 1], 2.0)                 # a ramp: 2 rad/s throughout
    assert f.n_in == keep.sum() + 3 + 4
    for text in ("duplicate or out-of-order", "samples missing", "without positions",
                 "non-finite", "not readable"):
        assert sum(text in w for w in warnings) == 1, (text, warnings)


def test_the_status_is_starting_until_both_outputs_are_matched(node):
    f, _ = node
    f._report_matches()
    assert f.status.state == "starting"
    f.pub_lateral.get_subscription_count = lambda: 1
    f._report_matches()
    assert f.status.state == "starting"
    f.pub_joint.get_subscription_count = lambda: 2
    f._report_matches()
    assert f.status.state == "ready"


def test_cut_offs_beyond_the_nyquist_frequency_are_refused(node):
    from rclpy.parameter import Parameter

    f, _ = node
    result = f.set_parameters([Parameter("rate", value=100.0)])[0]
    assert result.successful
    result = f.set_parameters([Parameter("velocity_cutoff", value=400.0)])[0]
    assert not result.successful and "'velocity_cutoff' = 400.0" in result.reason
    result = f.set_parameters([Parameter("lvdt_cutoff", value=-5.0)])[0]
    assert not result.successful
    result = f.set_parameters([Parameter("no_such", value=1.0)])[0]
    assert not result.successful and "no_such" in result.reason


def test_over_dds_in_sim_time_the_filtered_signals_are_drill_sims(tmp_path):
    """Plant (full model, 3.7 V, sim time) and filter (use_sim_time) as processes: the
    filtered speeds are the batch differentiate-and-low-pass of the encoder angles the
    plant sent, and follow the true speeds; x0, y0 are the 5 Hz low-pass of the LVDTs
    and r their radius."""
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import JointState

    from drill_rig.transport.status import StatusWatcher

    domain = domain_id(32)
    with ProcessGroup(domain_id=domain) as group:
        filt = group.start("filter", ros_args=["-p", "use_sim_time:=true"])
        filt.wait_ready(WAIT)
        probe = Probe(domain)
        try:
            for topic in (interface.JOINT_STATES, interface.JOINT_STATES_FILTERED,
                          interface.TRUE_STATE):
                probe.sub(topic, JointState)
            for topic in (interface.LATERAL_DISPLACEMENT, interface.LATERAL_FILTERED):
                probe.sub(topic, Vector3Stamped)
            # the filter says on ~/status when its outputs are matched (start_plants
            # waits for it), and logs it for people
            watcher = StatusWatcher(probe.node, ["/filter"])
            assert watcher.wait(["/filter"], "ready", probe.spin_for, WAIT) == []
            assert watcher.statuses["/filter"]["detail"]["matched"] == {
                interface.JOINT_STATES_FILTERED: 1, interface.LATERAL_FILTERED: 1}
            filt.wait_for_output(r"filter: outputs matched by 1 and 1 subscriber", WAIT)
            plant = group.start("plant", ["--config", "full", "--sim-time", "--rate", "500",
                                          "--real-time-factor", "4", "--command-timeout", "0"],
                                ros_args=["-p", "publish_true_state:=true"])
            plant.wait_ready(WAIT)
            probe.wait_for_subscriber(interface.MOTOR_VOLTAGE, WAIT)
            # the probe sees raw and filtered samples while the rig is still at rest,
            # so both start from the same (steady) filter state
            streams = (interface.JOINT_STATES, interface.JOINT_STATES_FILTERED,
                       interface.TRUE_STATE, interface.LATERAL_DISPLACEMENT,
                       interface.LATERAL_FILTERED)
            for topic in streams:
                probe.wait_sim_time(topic, 0.0, WAIT)
            t_all = max(stamp_s(probe.msgs(topic)[0]) for topic in streams)
            probe.pub(interface.MOTOR_VOLTAGE, 3.7)
            probe.repeat = lambda: probe.pub(interface.MOTOR_VOLTAGE, 3.7)
            for topic in streams:
                probe.wait_sim_time(topic, t_all + 6.0, WAIT)
            raw = {stamp_s(m): m.position for m in probe.msgs(interface.JOINT_STATES)}
            filtered = np.array([(stamp_s(m), *m.position, *m.velocity)
                                 for m in probe.msgs(interface.JOINT_STATES_FILTERED)])
            true = {stamp_s(m): m.velocity for m in probe.msgs(interface.TRUE_STATE)}
            lvdt = {stamp_s(m): (m.vector.x, m.vector.y)
                    for m in probe.msgs(interface.LATERAL_DISPLACEMENT)}
            lateral = np.array([(stamp_s(m), m.vector.x, m.vector.y, m.vector.z)
                                for m in probe.msgs(interface.LATERAL_FILTERED)])
        finally:
            probe.close()
        codes = group.stop_all()
        log = filt.output() + "\n" + plant.output()
    assert codes == {"filter": 0, "plant": 0}

    assert np.allclose(np.diff(filtered[:, 0]), 2e-3), f"filtered samples lost:\n{log}"
    # reliable streams arrive in order and whole, but not in step with each other: the
    # probe may hold a filtered sample whose input it has not been given yet (the probe
    # takes five topics, the filter two): compare where both streams overlap
    filtered = filtered[(filtered[:, 0] >= min(raw)) & (filtered[:, 0] <= max(raw))]
    t = filtered[:, 0]
    assert all(tk in raw for tk in t)
    angles = np.array([raw[tk] for tk in t])
    assert np.array_equal(filtered[:, 1:3], angles)     # positions: the encoder angles
    for j in range(2):
        batch = velocity_from_angle(t, angles[:, j])
        assert np.allclose(filtered[:, 3 + j], batch, atol=1e-6)
        have = np.array([tk in true for tk in t])
        speed = np.array([true[tk][j] for tk in t[have]])
        late = have & (t > t[0] + 1.0)
        assert late.sum() > 1000
        # the 200 rad/s low-pass lags by about 1.4 / 200 s and smooths the counts
        lag = np.interp(t[late] - 0.007, t[have], speed)
        assert np.sqrt(np.mean((filtered[late, 3 + j] - lag) ** 2)) < 0.1
    lateral = lateral[(lateral[:, 0] >= min(lvdt)) & (lateral[:, 0] <= max(lvdt))]
    tl = lateral[:, 0]
    x0 = np.array([lvdt[tk][0] for tk in tl])
    y0 = np.array([lvdt[tk][1] for tk in tl])
    for col, signal in ((1, x0), (2, y0)):
        # the filter's state where the probe came in is unknown; 0.5 s later (15 time
        # constants of the 5 Hz low-pass) it no longer matters
        lp = LowPass(2 * math.pi * 5.0, 500.0)
        lp.reset(lateral[0, col])
        assert np.allclose(lateral[250:, col], lp.process(signal)[250:], atol=1e-9)
    assert np.allclose(lateral[:, 3], np.hypot(lateral[:, 1], lateral[:, 2]))
