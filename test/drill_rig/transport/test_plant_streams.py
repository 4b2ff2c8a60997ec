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


class _Publisher:
    """A publisher stand-in: keeps what publish_raw sends."""

    def __init__(self, subscribers: int = 0):
        self.sent: list[bytes] = []
        self.subscribers = subscribers
        self.handle = self

    def publish_raw(self, data: bytes) -> None:
        self.sent.append(data)

    def get_subscription_count(self) -> int:
        return self.subscribers


def _clock_run(factor: float, plant_s: float, batch: int = 20, clock_hz: float = 100.0):
    """/clock values (s) PlantStreams sends for ``plant_s`` of 1 kHz ticks advanced
    ``batch`` at a time, the wall clock running 1/factor as fast as plant time."""
    import struct

    from drill_rig import interface
    from drill_rig.transport.plant_streams import PlantStreams
    from drill_sim.model.parameters import load_parameters
    from drill_sim.rig.plant import RigPlant

    pubs = {topic: _Publisher() for topic in (
        interface.JOINT_STATES, interface.LATERAL_DISPLACEMENT, interface.BRAKE_FORCE,
        interface.TRUE_STATE, interface.APPLIED_VOLTAGE, interface.CLOCK)}
    wall = [100.0]
    streams = PlantStreams(pubs, clock_hz=clock_hz, wall=lambda: wall[0])
    rig = RigPlant(load_parameters("torsional"), rate=1000.0)
    for _ in range(round(plant_s * 1000 / batch)):
        streams.publish(rig.advance(batch))
        wall[0] += batch / 1000.0 / factor
    return [sec + nsec * 1e-9 for _, sec, nsec in
            (struct.unpack("<4siI", d) for d in pubs[interface.CLOCK].sent)]


def test_clock_goes_out_at_most_clock_hz_per_plant_and_per_wall_second():
    """Real time: 100 /clock per plant second, 10 ms apart. At 20 times real time: still
    about 100 per wall second (0.2 s of plant time apart), not 2000."""
    real = _clock_run(factor=1.0, plant_s=2.0)
    assert 198 <= len(real) <= 200 and np.allclose(np.diff(real[2:]), 0.01)
    fast = _clock_run(factor=20.0, plant_s=4.0)        # 0.2 s of wall clock
    assert 19 <= len(fast) <= 21 and np.allclose(np.diff(fast[2:]), 0.2)
    assert all(b > a for a, b in zip(fast, fast[1:]))
    slow = _clock_run(factor=20.0, plant_s=4.0, clock_hz=10.0)
    assert 2 <= len(slow) <= 3



def _sent(samples, one_by_one: bool) -> dict:
    """Bytes PlantStreams sends per topic for ``samples`` published as one batch, or one
    tick at a time, every topic with a subscriber."""
    import dataclasses

    from drill_rig import interface
    from drill_rig.transport.plant_streams import PlantStreams

    pubs = {topic: _Publisher(subscribers=1) for topic in (
        interface.JOINT_STATES, interface.LATERAL_DISPLACEMENT, interface.BRAKE_FORCE,
        interface.TRUE_STATE, interface.APPLIED_VOLTAGE)}
    streams = PlantStreams(pubs)
    streams.epoch_ns = 1_700_000_000_123_456_789
    if not one_by_one:
        streams.publish(samples)
    for k in range(len(samples) if one_by_one else 0):
        streams.publish(dataclasses.replace(samples, **{
            f.name: getattr(samples, f.name)[k:k + 1] for f in dataclasses.fields(samples)
            if isinstance(getattr(samples, f.name), np.ndarray)}))
    return {topic: pub.sent for topic, pub in pubs.items()}


def test_a_tick_alone_is_encoded_to_the_same_bytes_as_in_a_batch():
    """The one-tick path (plain Python) and the array path send the same messages."""
    from drill_sim.model.parameters import load_parameters
    from drill_sim.rig.plant import RigPlant

    for config in ("torsional", "full"):
        rig = RigPlant(load_parameters(config), rate=1000.0)
        rig.command(0.0, 3.0)
        samples = rig.advance(40, true_state=True)
        one, batch = _sent(samples, True), _sent(samples, False)
        assert all(len(sent) == 40 for topic, sent in one.items()
                   if not topic.endswith("applied_voltage"))
        assert one == batch
