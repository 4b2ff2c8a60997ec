"""Claims about drill_rig.transport.gate: the plant's start gate in simulated time."""

import pytest

from drill_rig import interface
from drill_rig.transport.gate import StartGate, parse_subscriber_gate
from drill_sim.model.parameters import ParameterError


def test_wait_for_subscribers_names_an_unknown_topic_or_a_bad_count():
    pubs = {interface.JOINT_STATES: "pub_j", interface.APPLIED_VOLTAGE: "pub_u"}
    assert parse_subscriber_gate("", pubs) == {}
    assert parse_subscriber_gate(" joint_states:2 , applied_voltage", pubs) == {
        interface.JOINT_STATES: ("pub_j", 2), interface.APPLIED_VOLTAGE: ("pub_u", 1)}
    with pytest.raises(ParameterError, match="'motor_voltage' is not a plant topic"):
        parse_subscriber_gate("motor_voltage:1", pubs)
    for bad in ("joint_states:0", "joint_states:two", "joint_states:-1"):
        with pytest.raises(ParameterError, match="must be an integer >= 1"):
            parse_subscriber_gate(bad, pubs)


def test_the_gate_opens_once_every_topic_has_its_peers_and_says_so_once():
    peers = {"joint_states": 0, "applied_voltage": 1}
    gate = StartGate({name: (lambda name=name: peers[name], 1) for name in peers})
    assert gate.poll() == (False, None) and not gate.is_open
    peers["joint_states"] = 1
    is_open, said = gate.poll()
    assert is_open and said[0] == "info"
    assert said[1].startswith("plant: subscribers matched after ")
    assert said[1].endswith(" s; clock starts")
    assert gate.poll() == (True, None) and gate.is_open
    assert StartGate({}).poll() == (True, None)


def test_after_the_longest_wait_the_gate_opens_naming_who_is_missing():
    gate = StartGate({"joint_states": (lambda: 1, 2)}, wait_s=0.0)
    assert gate.poll() == (True, ("warning", "starting without all subscribers after 0 s: "
                                  "joint_states has 1 of 2"))
