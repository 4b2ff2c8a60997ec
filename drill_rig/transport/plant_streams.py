"""The plant's sensor samples onto their topics: a batch encoded at once, published raw.

Why it exists: at 1 kHz the plant publishes three to five messages per tick, and the
fixed cost per DDS message (rclpy's message objects, serialisation, the publish
wrapper: several microseconds each) is most of a tick, far more than the physics.
So a batch of ticks is serialized with numpy into byte templates
(:mod:`drill_rig.transport.cdr`; one tick in plain Python) and handed to the rcl
publishers as they are (``publish_raw``), tick by tick in stamp order (``joint_states``
carries the voltage applied at its tick as the effort of ``upper_disc``); a writer
without readers (counted every SUBSCRIBERS_POLL_S of wall time) is skipped (a volatile
writer delivers to nobody, and a reader matched later does not get old samples).
``applied_voltage`` goes out only when it changes, at least every APPLIED_KEEPALIVE_S
of plant time and at once to a new subscriber
(:class:`ChangeKeepAlive`; a zero-order hold of it is the applied voltage of every
tick), and in simulated-time mode ``/clock`` at most ``clock_hz`` times per second of
plant time and per second of wall-clock time (default CLOCK_HZ: 100 Hz; at 20 times real
time the clock then steps 0.2 s of plant time, where a fixed plant-time period gave 2 kHz
of ``/clock``, more than ``ros2 topic echo`` and other tools keep up with).
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable

import numpy as np

from drill_rig import interface
from drill_rig.transport import cdr

#: applied_voltage is published when it changes and at least this often (plant s): it is
#: constant for seconds, and the zero-order hold of the readers keeps every tick's value
APPLIED_KEEPALIVE_S = 0.1
#: wall s between the polls of the writers' subscriber counts: a subscriber matched
#: after a poll gets the samples from the next one on
SUBSCRIBERS_POLL_S = 0.01
#: /clock messages per second (of plant time and of wall-clock time, at most) in
#: simulated-time mode, by default (the plant's clock_hz parameter)
CLOCK_HZ = 100.0
_CLOCK_CDR = struct.Struct("<4siI")   # rosgraph_msgs/Clock: encapsulation, sec, nanosec


class ChangeKeepAlive:
    """Which ticks of a value to publish: where it changes, ``every`` s after the last
    one sent, and the first tick after a new subscriber matched; none without
    subscribers (``subscribers()``: their count)."""

    def __init__(self, subscribers: Callable[[], int],
                 every: float = APPLIED_KEEPALIVE_S) -> None:
        self._subscribers = subscribers
        self._every = every - 1e-9
        self._last: tuple[float, float] | None = None   # (t, value) last published
        self._n_subs = 0

    def ticks(self, t: np.ndarray, u: np.ndarray) -> list[int]:
        """Indices of the ticks (times ``t`` s, values ``u``) to publish."""
        n_sub = self._subscribers()
        if n_sub > self._n_subs:
            self._last = None                  # a new subscriber: publish at once
        self._n_subs = n_sub
        if not n_sub:
            return []
        out = []
        last = self._last
        for k, (tk, uk) in enumerate(zip(t.tolist(), u.tolist())):
            if last is None or uk != last[1] or tk - last[0] >= self._every:
                out.append(k)
                last = (tk, uk)
        self._last = last
        return out


class PlantStreams:
    """Publishes :class:`~drill_sim.rig.plant.PlantSamples` on the plant's topics.

    ``publishers``: the rclpy publishers by topic (interface.JOINT_STATES,
    LATERAL_DISPLACEMENT, BRAKE_FORCE, TRUE_STATE, APPLIED_VOLTAGE, and CLOCK in
    simulated-time mode); ``clock_hz``: the most /clock messages per second of plant time
    and per second of wall-clock time (``wall``: the wall clock, s).
    """

    def __init__(self, publishers: dict, clock_hz: float = CLOCK_HZ,
                 wall: Callable[[], float] = time.monotonic) -> None:
        self.pubs = publishers
        #: ns added to every stamp: 0 in simulated time (stamps = plant time), the epoch
        #: of the node's ROS clock in real time (stamps = epoch + plant time)
        self.epoch_ns = 0
        self._clock = publishers.get(interface.CLOCK)
        self.clock_hz = clock_hz
        self._wall = wall
        self._clock_next = 0.0          # plant time
        self._clock_next_wall = -float("inf")
        self._last_wall: float | None = None    # wall time of the last batch
        self._joint = cdr.template(interface.JOINT_STATES)
        self._lateral = cdr.template(interface.LATERAL_DISPLACEMENT)
        self._brake = cdr.template(interface.BRAKE_FORCE)
        self._true = cdr.template(interface.TRUE_STATE)
        self._applied = cdr.template(interface.APPLIED_VOLTAGE)
        self._counts: dict[str, int] = {}
        self._counted_at = -float("inf")        # wall time of _counts
        self.applied = ChangeKeepAlive(lambda: self._counts[interface.APPLIED_VOLTAGE])

    def _subscribers(self) -> dict[str, int]:
        """The writers' matched subscriber counts, asked at most every SUBSCRIBERS_POLL_S
        of wall time (five rcl calls per tick were a tenth of a lock-step tick)."""
        now = self._wall()
        if now - self._counted_at >= SUBSCRIBERS_POLL_S:
            self._counts = {topic: pub.get_subscription_count()
                            for topic, pub in self.pubs.items() if topic != interface.CLOCK}
            self._counted_at = now
        return self._counts

    def subscribers(self, topic: str) -> int:
        """Subscribers matched on the writer of ``topic`` (counted as for the publishing)."""
        return self._subscribers()[topic]

    def publish(self, s) -> None:
        """One batch of samples ``s``, tick by tick."""
        if not len(s):
            return
        sec, nanosec, encoders = self._encoders(s)
        counts = self._subscribers()
        streams = [(self.pubs[topic].handle.publish_raw, encode())
                   for topic, encode in encoders.items() if counts[topic]]
        ticks = self.applied.ticks(s.t, s.voltage)
        applied = (dict(zip(ticks, self._applied.encode(data=s.voltage[ticks])))
                   if len(ticks) > 1 else
                   {ticks[0]: self._applied.encode_one(data=float(s.voltage[ticks[0]]))}
                   if ticks else {})
        publish_applied = self.pubs[interface.APPLIED_VOLTAGE].handle.publish_raw
        # the batch's ticks spread over the wall time since the last batch (a batch is
        # published at once), for the wall-clock cap of /clock
        now = self._wall()
        last = now if self._last_wall is None else self._last_wall
        self._last_wall = now
        wall_step = (now - last) / len(s)
        for k, t in enumerate(s.t.tolist()):
            for publish_raw, data in streams:
                publish_raw(data[k])
            if k in applied:                  # after the sensors of its tick
                publish_applied(applied[k])
            if self._clock is not None and t >= self._clock_next - 1e-12:
                wall = last + (k + 1) * wall_step
                if wall >= self._clock_next_wall - 1e-9:
                    self._clock.handle.publish_raw(_CLOCK_CDR.pack(
                        cdr.ENCAPSULATION_LE, int(sec[k]), int(nanosec[k])))
                    self._clock_next = t + 1.0 / self.clock_hz
                    self._clock_next_wall = wall + 1.0 / self.clock_hz

    def _fields(self, s) -> dict:
        """{topic: (template, {field: value})} of a batch: a value is an (N, k) array, or
        its k columns, each a batch array or 0.0 for a slot that is always zero."""
        fields = {
            interface.JOINT_STATES: (self._joint, {"position": (s.theta_u, s.theta_l),
                                                   "effort": (s.voltage, 0.0)}),
            interface.LATERAL_DISPLACEMENT: (self._lateral, {"vector": (s.x0, s.y0, 0.0)}),
            interface.BRAKE_FORCE: (self._brake, {"wrench": (
                s.brake_force, 0.0, 0.0, 0.0, 0.0, s.brake_torque)}),
        }
        if s.true_state is not None:
            fields[interface.TRUE_STATE] = (self._true, {"position": s.true_state[:, :4],
                                                         "velocity": s.true_state[:, 4:]})
        return fields

    def _encoders(self, s) -> tuple:
        """(sec, nanosec, {topic: () -> its messages}) of a batch: by arrays, or for a
        batch of one tick in plain Python (the same bytes: the stamp rounds as
        cdr.stamps does)."""
        if len(s) == 1:
            sec, nanosec = divmod(round(float(s.t[0]) * 1e9) + int(self.epoch_ns),
                                  1_000_000_000)
            stamps = ([sec], [nanosec])

            def row(v):
                if v.__class__ is np.ndarray:
                    return v[0].tolist()
                return [c if c.__class__ is float else float(c[0]) for c in v]

            def encoder(template, fields):
                return lambda: [template.encode_one(sec=sec, nanosec=nanosec, **{
                    name: row(v) for name, v in fields.items()})]
        else:
            stamps = cdr.stamps(s.t, self.epoch_ns)
            zero = np.zeros(len(s))

            def block(v):
                if v.__class__ is np.ndarray:
                    return v
                return np.column_stack([zero if c.__class__ is float else c for c in v])

            def encoder(template, fields):
                return lambda: template.encode(sec=stamps[0], nanosec=stamps[1], **{
                    name: block(v) for name, v in fields.items()})
        return (*stamps, {topic: encoder(*spec) for topic, spec in self._fields(s).items()})


__all__ = ["APPLIED_KEEPALIVE_S", "CLOCK_HZ", "ChangeKeepAlive", "PlantStreams",
           "SUBSCRIBERS_POLL_S"]
