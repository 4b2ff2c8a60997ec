"""How many ticks the plant runs per timer callback: wall-clock pacing and back-pressure.

Why it exists: the plant's physics is driven by an rclpy timer, and what a timer
callback may do depends on the mode:

* real time (factor 1) and paced simulated time (``real_time_factor`` > 0): the ticks
  due by the wall clock since an anchor, in chunks of 10 ms of wall time (commands are
  taken between chunks, so they act within that), one tick at a time while a controller
  answers the samples (up to a tick per wall ms); a lag over MAX_LAG_S is dropped
  (the anchor moves) instead of being caught up in a burst;
* unpaced simulated time (factor 0): batches of ACK_BATCH ticks for as long as the
  subscribers keep up: every ACK_EVERY ticks the plant waits for their
  acknowledgements (DDS acknowledges a sample when it reaches the reader's queue, so
  this bounds how far a writer runs ahead of a reader's queue, not of its processing).

In simulated time the followers (:class:`Followers`: the filter's output, the
experiment's progress, read from ``pace_topic``) hold the plant: it stays at most
``max_ahead`` plant seconds ahead of the last stamp each has sent. A callback works at
most BATCH_WALL_S of wall time, so the executor serves services and parameters.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Sequence

from drill_rig.transport import cdr

BATCH_WALL_S = 0.02   # a timer callback works at most this long before yielding
CHUNK_WALL_S = 0.01   # paced: the ticks of this much wall time per batch
PER_TICK_HZ = 1000.0  # paced at up to this many ticks per wall second: a tick per batch
ACK_BATCH = 200       # unpaced: ticks per batch (the pace is checked between batches)
#: unpaced: ticks published between waits for the acknowledgements (far below the
#: writers' queue depth, and rare enough that the waits do not dominate the batches)
ACK_EVERY = 1000
MAX_LAG_S = 0.5       # paced: further behind than this (scaled by the factor), drop the lag
PACE_STALL_S = 2.0    # wall s without progress of a follower before going on alone


class Followers:
    """The nodes that follow the plant in simulated time, by the stamps they publish.

    ``readers``: one :class:`~drill_rig.transport.raw_reader.RawReader` (depth 1) per
    pace topic of stamped messages. A follower counts from its first stamp on (one
    whose own subscriptions are still in discovery has nothing to report, and waiting
    for it would wait for ever), or from t = 0 if its reader has a true ``from_start``
    (the plant's own view of the controllers' joint_commands); one that makes no
    progress for PACE_STALL_S of wall time is left behind, with a warning
    (``warn(text)``), until it moves.
    """

    def __init__(self, readers: Sequence, max_ahead: float,
                 warn: Callable[[str], None]) -> None:
        self.readers = list(readers)
        self.max_ahead = max_ahead
        self._warn = warn
        self._state: list[list | None] = [None] * len(self.readers)  # [stamp, wall time]

    def blocked(self, t: float) -> bool:
        """True while a follower is more than max_ahead behind plant time ``t`` (s)."""
        now = time.monotonic()
        for i, reader in enumerate(self.readers):
            if reader.publisher_count() == 0:
                self._state[i] = None          # gone; a new one starts afresh
                continue
            latest = reader.take_latest()
            state = self._state[i]
            if state is None and getattr(reader, "from_start", False):
                state = self._state[i] = [0.0, now]    # followed from t = 0 on
            if latest is not None:
                sec, nanosec = cdr.read_stamp(latest)
                stamp = sec + nanosec * 1e-9
                if state is None or stamp != state[0]:
                    state = self._state[i] = [stamp, now]
            if state is None or t - state[0] <= self.max_ahead:
                continue
            if now - state[1] <= PACE_STALL_S:
                return True
            self._warn(f"{reader.topic} has not followed for {PACE_STALL_S:g} s (at "
                       f"{state[0]:.3f} s, plant at {t:.3f} s): going on without it")
        return False


class TickSchedule:
    """The batches of ticks of one timer callback (see the module docstring).

    ``sim_time``: simulated-time mode; ``factor``: plant seconds per wall second there
    (0 = unpaced); real time has factor 1. ``followers``: a :class:`Followers` (sim time
    only, else None); ``wait_for_acks()``: the unpaced back-pressure; ``warn(text)``:
    the lag warning of real time. ``clock_ns()``: the clock the ticks follow, ns: in
    real time the node's ROS clock (the system clock, or ``/clock`` under
    ``use_sim_time``), else (the default) the monotonic clock.

    Real time: plant time t is at ROS time ``epoch_ns + t`` (set at every
    :meth:`reanchor`), which is what the plant stamps its samples with.
    """

    def __init__(self, sim_time: bool, factor: float, followers: Followers | None,
                 wait_for_acks: Callable[[], None], warn: Callable[[str], None],
                 clock_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self.sim_time = sim_time
        self.factor = factor if sim_time else 1.0
        self.followers = followers
        self._wait_for_acks = wait_for_acks
        self._warn = warn
        self._clock_ns = clock_ns
        self._unacked = 0                  # ticks published since the last ack wait
        self.epoch_ns = 0
        self.reanchor(0.0)

    def set_factor(self, factor: float, t: float) -> None:
        """Sim time: a new real_time_factor from plant time ``t`` on."""
        self.factor = factor
        self.reanchor(t)

    def reanchor(self, t: float) -> None:
        """Count the clock from now, at plant time ``t`` (real time: a new epoch)."""
        now = self._clock_ns()
        self._wall_anchor_ns = now
        self._plant_anchor = t
        if not self.sim_time:
            self.epoch_ns = now - round(t * 1e9)

    def timer_period(self, rate: float) -> float:
        """Wall seconds between timer callbacks at ``rate`` Hz."""
        if self.sim_time and self.factor == 0:
            return 0.001        # a blocked callback returns at once; no busy loop
        if self.sim_time:
            # up to a tick per wall ms: a callback per tick, so that a controller's
            # answer can come between two ticks (at most 10 ms); faster: batches of
            # 10 ms of wall time (a callback per tick would cost the pace)
            per_tick = 1.0 / (rate * self.factor)
            return min(0.01, per_tick) if per_tick >= 0.001 else 0.01
        return min(1.0 / rate, 0.001)

    def due_in(self, t: float) -> float:
        """Paced modes: wall seconds until plant time ``t`` is due (< 0: overdue)."""
        wall = self._wall_anchor_ns + (t - self._plant_anchor) / self.factor * 1e9
        return (wall - self._clock_ns()) * 1e-9

    def blocked(self, t: float) -> bool:
        """True while a follower holds the plant at plant time ``t`` (s)."""
        return self.followers is not None and self.followers.blocked(t)

    _blocked = blocked

    def published(self, n: int) -> None:
        """``n`` ticks were published outside :meth:`batches` (lock-step): the unpaced
        back-pressure counts them."""
        self._unacked += n
        if self._unacked >= ACK_EVERY:
            self._unacked = 0
            self._wait_for_acks()

    def batches(self, plant, per_tick: bool = False) -> Iterator[int]:
        """Tick counts to run now, one batch at a time (``plant``: its ``t`` and ``rate``
        are read before each batch, so run the batch before asking for the next).
        ``per_tick`` (paced modes: a controller answers the samples): one tick per batch
        up to a tick per wall ms, else chunks of CHUNK_WALL_S."""
        start = time.monotonic()
        factor = self.factor
        if factor == 0:
            n = max(1, min(ACK_BATCH, int(plant.rate * 0.2)))
            if self.followers is not None:     # never run past max_ahead in one batch
                n = max(1, min(n, int(self.followers.max_ahead * plant.rate + 1e-9)))
            while time.monotonic() - start < BATCH_WALL_S and not self._blocked(plant.t):
                yield n
                self._unacked += n
                if self._unacked >= ACK_EVERY:
                    self._unacked = 0
                    self._wait_for_acks()
            return
        target = self._plant_anchor + (self._clock_ns() - self._wall_anchor_ns) * 1e-9 * factor
        due = int(math.floor((target - plant.t) * plant.rate + 1e-9))
        if due / plant.rate < -MAX_LAG_S * factor:
            self._warn(f"the clock went back by {-due / plant.rate:.3f} s: the ticks go on "
                       "from now")
            self.reanchor(plant.t)
            return
        if due / plant.rate > MAX_LAG_S * factor:
            if not self.sim_time:
                self._warn(f"plant cannot keep up with real time at {plant.rate:g} Hz: "
                           f"{due} ticks behind, dropping the lag")
            self.reanchor(plant.t)
            due = 1
        # a controller answering, up to a tick per wall ms (real time at 1 kHz): one tick
        # per batch, the commands taken before each, so that an answer that came in time
        # acts at its tick (a batch costs some four times a tick of a longer batch)
        chunk = 1 if per_tick and plant.rate * factor <= PER_TICK_HZ else max(
            1, int(plant.rate * CHUNK_WALL_S * factor))
        while due > 0 and time.monotonic() - start < BATCH_WALL_S:
            if self.sim_time and self._blocked(plant.t):
                break
            n = min(due, chunk)
            yield n
            due -= n


__all__ = ["ACK_BATCH", "ACK_EVERY", "BATCH_WALL_S", "CHUNK_WALL_S", "Followers",
           "PER_TICK_HZ",
           "MAX_LAG_S", "PACE_STALL_S", "TickSchedule"]
