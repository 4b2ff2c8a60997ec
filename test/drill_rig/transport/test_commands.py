"""Decoding and checking the plant's voltage commands (drill_rig.transport.commands)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import serialize_message  # noqa: E402

from drill_rig import interface  # noqa: E402
from drill_rig.transport import cdr  # noqa: E402
from drill_rig.transport.commands import (  # noqa: E402
    AnswerPattern,
    Arrivals,
    CommandRefused,
    JointCommandDecoder,
    VoltageDecoder,
)


def _joint(names, effort, position=(), sec=3, nanosec=4_000_000):
    from builtin_interfaces.msg import Time
    from sensor_msgs.msg import JointState

    m = JointState(name=list(names), effort=[float(e) for e in effort],
                   position=[float(p) for p in position])
    m.header.stamp = Time(sec=sec, nanosec=nanosec)
    return serialize_message(m)


def test_a_joint_command_gives_its_stamp_and_voltage_in_the_fast_layout_or_any_other():
    d = JointCommandDecoder()
    fast = cdr.template(interface.JOINT_COMMANDS).encode(sec=[3], nanosec=[4_000_000],
                                                         effort=[[2.5]])[0]
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    msg = deserialize_message(fast, JointState)           # what rclpy reads of our bytes
    assert (list(msg.name), list(msg.effort), msg.header.stamp.nanosec) == (
        ["upper_disc"], [2.5], 4_000_000)
    assert d.decode(fast, 5.0) == (3_004_000_000, 2.5)
    # ros2_control style: more joints, positions too
    assert d.decode(_joint(["lower_disc", "upper_disc"], [0.0, -1.5], [1.0, 2.0]), 5.0) \
        == (3_004_000_000, -1.5)


@pytest.mark.parametrize("names, effort, message", [
    (["upper_disc"], [float("nan")], r"effort = nan V rejected: not a finite number"),
    (["upper_disc"], [float("inf")], r"effort = inf V rejected"),
    (["upper_disc"], [-5.5], r"effort = -5.5 V rejected: beyond the amplifier's range \+-5 V"),
    (["lower_disc"], [1.0], r"names \['lower_disc'\] rejected: no joint 'upper_disc'"),
    (["upper_disc"], [], r"rejected: no effort for 'upper_disc'"),
])
def test_a_bad_joint_command_is_refused_naming_the_value(names, effort, message):
    with pytest.raises(CommandRefused, match=message):
        JointCommandDecoder().decode(_joint(names, effort), 5.0)


def test_a_motor_voltage_decodes_as_sent():
    from std_msgs.msg import Float64

    d = VoltageDecoder()
    assert d.decode(serialize_message(Float64(data=-1.25))) == -1.25
    assert np.isnan(d.decode(serialize_message(Float64(data=float("nan")))))


def test_an_unstamped_command_is_dated_at_the_last_tick_published_before_it_came():
    now = [100]
    a = Arrivals(lambda: now[0])
    assert a.tick_before(150) is None                  # nothing published yet
    for ns, t in ((100, 0.001), (200, 0.011), (300, 0.021)):
        now[0] = ns
        a.published(t)
    assert a.tick_before(250) == 0.011
    assert a.tick_before(300) == 0.021
    assert a.tick_before(50) == 0.001                  # before the first kept: the oldest
    a.clear()
    assert a.tick_before(250) is None


def test_an_answer_is_expected_n_ticks_after_the_last_at_the_controllers_step():
    """A controller answering every 10th sample: after answers to 0 and 10, one to 20 is
    expected (not to 19 or 21); after the first answer alone, the next sample's; once the
    plant is past 20 without it, none is, until the answers come again; a reset (ticks
    back) starts afresh."""
    p = AnswerPattern()
    assert not p.expects(0)
    p.answered(0)
    assert p.expects(1) and not p.expects(10)    # one answer: step 1 until a second
    p.answered(10)
    assert p.expects(20) and not p.expects(19) and not p.expects(21)
    p.answered(20)
    assert not p.expects(20) and p.expects(30)
    p.answered(20)                               # a second controller, same sample
    assert p.expects(30)
    assert p.answering(30, 5) and p.answering(40, 5) and not p.answering(41, 5)
    assert p.answering(60, 40) and not p.answering(61, 40)
    p.answered(3)                                # the ticks went back: a reset
    assert p.last == 3 and p.expects(4) and not p.expects(13)
    p.clear()
    assert p.last is None and not p.expects(0)
