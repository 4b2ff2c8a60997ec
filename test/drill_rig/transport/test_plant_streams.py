"""Claims about drill_rig.transport.plant_streams: which ticks of applied_voltage go out."""

import numpy as np

from drill_rig.transport.plant_streams import APPLIED_KEEPALIVE_S, ChangeKeepAlive


def test_applied_voltage_ticks_are_the_changes_the_keep_alives_and_a_new_subscriber():
    """On 1 kHz ticks: the first tick, every change, every 0.1 s after the last one
    sent, none without subscribers, and the next tick again when a subscriber has
    joined."""
    subs = [1]
    keep = ChangeKeepAlive(lambda: subs[0])
    assert APPLIED_KEEPALIVE_S == 0.1
    t = np.arange(1, 301) / 1000.0
    u = np.where(t < 0.1505, 1.0, 2.5)
    assert keep.ticks(t, u) == [0, 100, 150, 250]
    t2 = t + 0.3
    assert keep.ticks(t2, np.full(300, 2.5)) == [50, 150, 250]
    subs[0] = 0
    assert keep.ticks(t2 + 0.3, np.full(300, 2.5)) == []
    subs[0] = 2
    assert keep.ticks(t2 + 0.6, np.full(300, 2.5))[:1] == [0]
