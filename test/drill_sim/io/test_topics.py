"""The topic table (drill_sim.io.topics): one row per topic, the names other code uses
derived from it, types and field paths that exist, record fields that fill RigRecord."""

import dataclasses

import pytest

from drill_sim.io import topics
from drill_sim.io.bags import RigRecord, typestore


def test_the_name_constants_are_the_tables_rows():
    assert topics.JOINT_STATES == "joint_states" and topics.CLOCK == "/clock"
    for name in (topics.MOTOR_VOLTAGE, topics.HOLD_LOWER, topics.KICK_LOWER,
                 topics.JOINT_STATES, topics.LATERAL_DISPLACEMENT, topics.BRAKE_FORCE,
                 topics.TRUE_STATE, topics.APPLIED_VOLTAGE, topics.JOINT_STATES_FILTERED,
                 topics.LATERAL_FILTERED, topics.EXPERIMENT_EVENT, topics.EXPERIMENT_PROGRESS,
                 topics.CLOCK, topics.DIAGNOSTICS, topics.STATUS):
        assert topics.TOPICS[name].name == name
    assert len(topics.TOPICS) == len(topics.TOPICS_TABLE)
    assert topics.RESET not in topics.TOPICS          # services are not topics


def test_a_recorder_takes_the_plants_filters_and_experiments_topics_by_default():
    assert topics.RECORDED_TOPICS == (
        "motor_voltage", "joint_commands", "speed_setpoint", "applied_voltage", "joint_states",
        "lateral_displacement",
        "brake_force", "joint_states_true", "joint_states_filtered", "lateral_filtered",
        "experiment_event", "/clock", "/diagnostics")


def test_every_message_type_exists_and_every_field_path_is_in_it():
    store = typestore()
    for row in topics.TOPICS_TABLE:
        assert row.msgtype in store.types, row.name
        defs = dict((name, kind) for name, kind in store.fielddefs[row.msgtype][1])
        for field in row.fields:
            path = field.path
            first = path[0] if isinstance(path, tuple) else path.split(".")[0]
            assert first in defs, (row.name, path)
            if isinstance(path, tuple):
                assert row.msgtype == "sensor_msgs/msg/JointState", row.name
                assert row.layout is None or path[1] in row.layout.names, (row.name, path)
            assert field.unit and field.meaning, (row.name, path)


def test_joint_state_layouts_match_their_fields():
    for row in topics.TOPICS_TABLE:
        if row.layout is None or row.layout.codec != "joint_state":
            continue
        n = len(row.layout.names)
        assert row.layout.position in (0, n) and row.layout.velocity in (0, n), row.name
        for seq, count in (("position", row.layout.position),
                           ("velocity", row.layout.velocity)):
            joints = [f.path[1] for f in row.fields if f.path[0] == seq]
            assert joints == (list(row.layout.names) if count else []), (row.name, seq)


def test_the_record_fields_fill_every_signal_of_a_rig_record():
    signals = {f.name for f in dataclasses.fields(RigRecord)} - {"t", "notes"}
    filled = [f.record for row in topics.TOPICS_TABLE for f in row.fields if f.record]
    assert set(filled) == signals
    # u comes from the two voltages (preferred in order), every other signal from one topic
    assert sorted(filled) == sorted([*signals, "u"])


def test_namespaced_names_find_their_row_and_unknown_topics_get_the_sensor_qos():
    assert topics.find("/rig2/experiment_event") is topics.TOPICS["experiment_event"]
    assert topics.find("/clock") is topics.TOPICS["/clock"]
    assert topics.find("/rig2/unknown") is None
    assert topics.qos_of("/rig2/experiment_event") == topics.QoS(
        depth=100, reliability="reliable", durability="transient_local")
    assert topics.qos_of("/rig2/unknown") == topics.SENSOR_QOS
    assert topics.SENSOR_QOS.depth == topics.SENSOR_QUEUE_DEPTH == 1000
    assert topics.TOPICS[topics.STATUS].private and topics.TOPICS[topics.STATUS].qos.depth == 1


@pytest.mark.parametrize("kwargs, match", [
    ({"depth": 0}, "depth 0"), ({"depth": 1.5}, "depth 1.5"),
    ({"depth": 1, "reliability": "sometimes"}, "reliability 'sometimes'"),
    ({"depth": 1, "durability": "forever"}, "durability 'forever'")])
def test_a_bad_qos_names_the_value(kwargs, match):
    with pytest.raises(ValueError, match=match):
        topics.QoS(**kwargs)
