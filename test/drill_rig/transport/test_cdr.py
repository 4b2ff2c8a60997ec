"""The CDR codec: byte for byte what rclpy serialises, and what rclpy serialised decoded.

rclpy (Fast CDR) leaves alignment bytes uninitialised and its buffer can run a few bytes
past the message: those bytes are not compared; the rest must be identical."""

from __future__ import annotations

import numpy as np
import pytest

from drill_rig import interface
from drill_rig.transport import cdr

rclpy = pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

T = np.array([0.0, 0.001, 1.2345678914, 7.999999999, 123456.789])


def _same(template, ours: bytes, msg) -> None:
    """``ours`` is rclpy's serialisation of ``msg`` (bar the padding) and reads back as it."""
    theirs = serialize_message(msg)
    assert len(ours) == template.size <= len(theirs)
    diff = [i for i in range(len(ours)) if ours[i] != theirs[i] and i not in template.padding]
    assert diff == []
    assert deserialize_message(ours, type(msg)) == msg


def _time(sec, nanosec):
    from builtin_interfaces.msg import Time

    return Time(sec=int(sec), nanosec=int(nanosec))


def test_stamps_round_to_the_nanosecond_as_the_plant_did():
    sec, nsec = cdr.stamps(T)
    for t, s, n in zip(T, sec, nsec):
        ns = int(round(t * 1e9))
        assert (s, n) == (ns // 10**9, ns % 10**9)


@pytest.mark.parametrize("names, n_pos, n_vel, frame", [
    (interface.JOINTS, 2, 0, ""), (interface.JOINTS, 2, 2, ""),
    (interface.JOINTS + interface.LATERAL_JOINTS, 4, 4, ""),
    (interface.LATERAL_FILTERED_NAMES, 3, 0, "rig"), (("a", "bcd", "efgh"), 3, 3, "odd")])
def test_joint_state_template_is_rclpys_serialisation(names, n_pos, n_vel, frame):
    from sensor_msgs.msg import JointState

    rng = np.random.default_rng(1)
    pos, vel = rng.normal(size=(T.size, n_pos)), rng.normal(size=(T.size, n_vel))
    sec, nsec = cdr.stamps(T)
    values = {"position": pos} | ({"velocity": vel} if n_vel else {})
    tpl = cdr.joint_state_template(names, n_pos, n_vel, frame_id=frame)
    got = tpl.encode(sec=sec, nanosec=nsec, **values)
    for k, data in enumerate(got):
        m = JointState(name=list(names), position=pos[k].tolist(), velocity=vel[k].tolist())
        m.header.stamp, m.header.frame_id = _time(sec[k], nsec[k]), frame
        _same(tpl, data, m)
        head, n, p, v, e = cdr.decode_joint_state(data)
        assert (head.sec, head.nanosec, head.frame_id) == (sec[k], nsec[k], frame)
        assert n == tuple(names) and p == tuple(pos[k]) and v == tuple(vel[k]) and e == ()


def test_vector3_wrench_and_float64_templates_are_rclpys_serialisation():
    from geometry_msgs.msg import Vector3Stamped, WrenchStamped
    from std_msgs.msg import Float64

    rng = np.random.default_rng(2)
    vec, wr = rng.normal(size=(T.size, 3)), rng.normal(size=(T.size, 6))
    sec, nsec = cdr.stamps(T)
    tpl_lat, tpl_brake, tpl_u = (cdr.vector3_stamped_template(),
                                 cdr.wrench_stamped_template("brake"), cdr.float64_template())
    lat = tpl_lat.encode(sec=sec, nanosec=nsec, vector=vec)
    brake = tpl_brake.encode(sec=sec, nanosec=nsec, wrench=wr)
    volts = tpl_u.encode(data=vec[:, 0])
    for k in range(T.size):
        m = Vector3Stamped()
        m.header.stamp = _time(sec[k], nsec[k])
        m.vector.x, m.vector.y, m.vector.z = vec[k]
        _same(tpl_lat, lat[k], m)
        head, xyz = cdr.decode_vector3_stamped(lat[k])
        assert head.seconds == pytest.approx(T[k], abs=1e-9) and xyz == tuple(vec[k])
        w = WrenchStamped()
        w.header.stamp, w.header.frame_id = _time(sec[k], nsec[k]), "brake"
        f, q = w.wrench.force, w.wrench.torque
        f.x, f.y, f.z, q.x, q.y, q.z = wr[k]
        _same(tpl_brake, brake[k], w)
        assert cdr.read_stamp(brake[k]) == (sec[k], nsec[k])
        _same(tpl_u, volts[k], Float64(data=vec[k, 0]))


def test_the_decoders_read_what_rclpy_serialises():
    from geometry_msgs.msg import Vector3Stamped
    from sensor_msgs.msg import JointState

    m = JointState(name=["upper_disc", "x"], position=[1.5], velocity=[], effort=[2.0, 3.0])
    m.header.stamp, m.header.frame_id = _time(12, 345), "frame_é"
    head, names, p, v, e = cdr.decode_joint_state(serialize_message(m))
    assert (head.sec, head.nanosec, head.frame_id) == (12, 345, "frame_é")
    assert names == ("upper_disc", "x") and p == (1.5,) and v == () and e == (2.0, 3.0)
    back = deserialize_message(cdr.joint_state_template(("q",), 1).encode(
        sec=3, nanosec=4, position=[[0.25]])[0], JointState)
    assert back.name == ["q"] and list(back.position) == [0.25]
    assert back.header.stamp.sec == 3 and back.header.stamp.nanosec == 4
    v3 = Vector3Stamped()
    v3.vector.y = -2.0
    assert cdr.decode_vector3_stamped(serialize_message(v3))[1] == (0.0, -2.0, 0.0)


def test_big_endian_messages_are_decoded_and_bad_ones_refused():
    import struct

    be = (b"\x00\x00\x00\x00" + struct.pack(">iII", 7, 8, 1) + b"\x00" + b"\x00" * 3
          + struct.pack(">3d", 1.0, 2.0, 3.0))
    head, xyz = cdr.decode_vector3_stamped(be)
    assert (head.sec, head.nanosec, xyz) == (7, 8, (1.0, 2.0, 3.0))
    assert cdr.read_stamp(be) == (7, 8)
    good = cdr.joint_state_template(interface.JOINTS, 2).encode(sec=1, nanosec=0,
                                                                position=[[1.0, 2.0]])[0]
    with pytest.raises(cdr.CdrError, match="truncated"):
        cdr.decode_joint_state(good[:-10])
    with pytest.raises(cdr.CdrError, match="encapsulation"):
        cdr.decode_joint_state(b"\x07" + good[1:])
    with pytest.raises(cdr.CdrError, match="missing"):
        cdr.float64_template().encode()


def test_rosbags_reads_the_templates_as_bag_analysis_does():
    typesys = pytest.importorskip("rosbags.typesys")
    store = typesys.get_typestore(typesys.Stores.ROS2_KILTED)
    sec, nsec = cdr.stamps([1.5])
    true = cdr.joint_state_template(interface.JOINTS + interface.LATERAL_JOINTS, 4, 4).encode(
        sec=sec, nanosec=nsec, position=[[1.0, 2.0, 3.0, 4.0]], velocity=[[5.0, 6, 7, 8]])[0]
    m = store.deserialize_cdr(true, "sensor_msgs/msg/JointState")
    assert list(m.name) == list(interface.JOINTS + interface.LATERAL_JOINTS)
    assert m.position.tolist() == [1.0, 2.0, 3.0, 4.0] and m.velocity.tolist() == [5, 6, 7, 8]
    assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1, 500_000_000)
    wr = cdr.wrench_stamped_template().encode(sec=sec, nanosec=nsec,
                                              wrench=[[9.0, 0, 0, 0, 0, -1.0]])[0]
    w = store.deserialize_cdr(wr, "geometry_msgs/msg/WrenchStamped")
    assert (w.wrench.force.x, w.wrench.torque.z) == (9.0, -1.0)


@pytest.mark.parametrize("row", [r for r in interface.TOPICS_TABLE if r.layout is not None],
                         ids=lambda r: r.name)
def test_the_template_of_each_table_topic_is_its_rclpy_message(row):
    """cdr.template(topic) is built from the table's layout: what it encodes rclpy reads
    as the topic's message type with the table's joint names, and serialises back."""
    import importlib

    pkg, sub, name = row.msgtype.split("/")
    cls = getattr(importlib.import_module(f"{pkg}.{sub}"), name)
    tpl = cdr.template(row.name)
    assert tpl is cdr.template(row.name)                 # built once per topic
    rng = np.random.default_rng(3)
    values = {f: rng.normal(size=(2, *tpl.dtype[f].shape)) for f in tpl.fields
              if f not in ("sec", "nanosec")}
    sec, nsec = cdr.stamps([0.25, 3.5])
    stamps = {"sec": sec, "nanosec": nsec} if "sec" in tpl.fields else {}
    for k, data in enumerate(tpl.encode(**stamps, **values)):
        msg = deserialize_message(data, cls)
        _same(tpl, data, msg)
        if row.layout.codec == "joint_state":
            assert list(msg.name) == list(row.layout.names)
            assert len(msg.position) == row.layout.position
            assert len(msg.velocity) == row.layout.velocity
            assert len(msg.effort) == row.layout.effort
            for seq in ("position", "velocity", "effort"):
                if seq in values:
                    np.testing.assert_array_equal(getattr(msg, seq), values[seq][k])


def test_a_topic_without_a_fixed_layout_has_no_template():
    with pytest.raises(cdr.CdrError, match="'experiment_event'.*no fixed CDR layout"):
        cdr.template(interface.EXPERIMENT_EVENT)
    with pytest.raises(cdr.CdrError, match="'nope' is not in the topic table"):
        cdr.template("nope")


def test_the_stamped_topics_carry_their_frames():
    """Every stamped topic of the table is sent with its frame (docs/ros-interface.md):
    the encoders and LVDTs in the rig's fixed frame, the brake force in the brake's."""
    from geometry_msgs.msg import Vector3Stamped, WrenchStamped
    from sensor_msgs.msg import JointState

    expected = {interface.JOINT_STATES: (JointState, "rig_base"),
                interface.TRUE_STATE: (JointState, "rig_base"),
                interface.JOINT_STATES_FILTERED: (JointState, "rig_base"),
                interface.LATERAL_DISPLACEMENT: (Vector3Stamped, "rig_base"),
                interface.LATERAL_FILTERED: (Vector3Stamped, "rig_base"),
                interface.BRAKE_FORCE: (WrenchStamped, "brake")}
    for topic, (cls, frame) in expected.items():
        template = cdr.template(topic)
        values = {name: 0.0 for name in template.fields if name not in ("sec", "nanosec")}
        data = template.encode(sec=[3], nanosec=[5], **values)[0]
        msg = deserialize_message(data, cls)
        assert interface.topic_class(topic) is cls
        assert (msg.header.frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec) == (
            frame, 3, 5), topic


@pytest.mark.parametrize("row", [r for r in interface.TOPICS_TABLE if r.layout is not None],
                         ids=lambda r: r.name)
def test_one_message_encoded_in_plain_python_is_the_batch_encodings_row(row):
    """encode_one (a plant tick) gives the bytes of encode (a batch) for the same values."""
    tpl = cdr.template(row.name)
    rng = np.random.default_rng(3)
    values = {name: (int(rng.integers(0, 2**31)) if name in ("sec", "nanosec") else
                     rng.normal(size=tpl.dtype[name].shape).tolist()
                     if tpl.dtype[name].shape else float(rng.normal()))
              for name in tpl.fields}
    batch = tpl.encode(**{k: np.array([v]) for k, v in values.items()})
    assert tpl.encode_one(**values) == batch[0]
    with pytest.raises(cdr.CdrError, match="missing"):
        tpl.encode_one(**{k: v for k, v in values.items() if k != tpl.fields[0]})
