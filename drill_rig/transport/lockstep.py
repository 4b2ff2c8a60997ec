"""Lock-step: the plant publishes sample k, waits for every registered controller's
answer to it, then steps on (the closed-loop contract of the plant node's ``lockstep``).

Why it exists: in simulated time a plant runs as fast as it can, and a controller over
topics answers a sample a few hundred microseconds after it was published, by which time
an unpaced plant is hundreds of ticks further on. PX4's lock-step SITL and Gazebo's step
control solve it by making the simulator wait for the actuator message answering each
sensor sample; here with the rules:

* a controller **registers by answering** (a ``joint_commands`` stamped with the sample
  it answers, or a ``motor_voltage`` taken while the plant waits); controllers are told
  apart by their publisher's GID;
* after sample k (with k % N == 0, N ticks per control period), the plant waits until
  every registered controller has answered k; a command publisher that is matched but
  has not answered yet is waited for at most ``timeout`` (wall s) for its first
  answer; after that the plant runs free until it answers;
* a registered controller that does not answer within ``timeout`` is dropped from the
  registered set, with a report (the plant goes on; its command timeout brings the
  voltage to 0 V), and registers again by answering.

:class:`Registry` is that bookkeeping, with no ROS; :class:`CommandWait` blocks the
plant's thread on the command subscriptions (an rcl wait set: the thread sleeps in the
kernel until a message comes, so a controller on a 2-core machine gets the CPU).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence


class Registry:
    """The controllers the plant waits for; see the module docstring.

    ``timeout``: wall seconds an answer is waited for; ``report(text)``: says who was
    dropped; ``clock()``: wall time, s (monotonic).
    """

    def __init__(self, timeout: float, report: Callable[[str], None],
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.timeout = timeout
        self._report = report
        self._clock = clock
        self.answered: dict[bytes, int] = {}   # registered publisher -> last sample it answered
        self.awaiting: int | None = None        # the sample waited for
        self._since = 0.0
        self._silent = 0                        # matched publishers given up on
        self.dropped = 0                        # controllers dropped so far
        self.last_drop: str | None = None       # the last report, until one registers again

    @property
    def count(self) -> int:
        """Registered controllers."""
        return len(self.answered)

    def answer(self, publisher: bytes, k: int) -> None:
        """``publisher`` answered sample ``k`` (registers it)."""
        if publisher not in self.answered:
            self.last_drop = None
        self.answered[publisher] = max(k, self.answered.get(publisher, k))

    def start(self, k: int) -> None:
        """Sample ``k`` was published: wait for its answers."""
        self.awaiting, self._since = k, self._clock()

    def time_left(self) -> float:
        """Wall seconds until the current wait times out (0 when none)."""
        if self.awaiting is None:
            return 0.0
        return max(0.0, self._since + self.timeout - self._clock())

    def ready(self, matched: Callable[[], int]) -> bool:
        """True when the plant may step on past the awaited sample (``matched()``: the
        command publishers matched now, asked only when the registered have answered);
        drops and reports who did not answer in time."""
        k = self.awaiting
        if k is None:
            return True
        missing = [p for p, last in self.answered.items() if last < k]
        if missing and self._clock() - self._since < self.timeout:
            return False
        n = matched()
        # matched but not registered, beyond those already waited for: a newcomer
        self._silent = min(self._silent, max(0, n - self.count))
        newcomer = n - self.count > self._silent
        if not missing and not newcomer:
            self.awaiting = None
            return True
        if self._clock() - self._since < self.timeout:
            return False
        if missing:
            for p in missing:
                del self.answered[p]
            self.dropped += len(missing)
            self.last_drop = (f"lockstep: {len(missing)} controller(s) did not answer sample "
                              f"{k} within {self.timeout:g} s: dropped, going on without "
                              f"(the command timeout brings the voltage to 0 V); "
                              f"{self.count} registered")
            self._report(self.last_drop)
        self._silent = max(0, n - self.count)
        self.awaiting = None
        return True


class CommandWait:
    """Blocks until one of ``readers`` (:class:`~drill_rig.transport.raw_reader.RawReader`
    of ``node``) has a message, or a timeout."""

    def __init__(self, node, readers: Sequence) -> None:
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

        self._readers = list(readers)
        context = node.context
        with context.handle:
            self._wait_set = _rclpy.WaitSet(len(self._readers), 0, 0, 0, 0, 0, context.handle)

    def wait(self, timeout_s: float) -> bool:
        """Wait at most ``timeout_s`` wall seconds; True if a message is ready."""
        ws = self._wait_set
        ws.clear_entities()
        for reader in self._readers:
            ws.add_subscription(reader.handle)
        ws.wait(max(0, int(timeout_s * 1e9)))
        return bool(ws.get_ready_entities("subscription"))


__all__ = ["CommandWait", "Registry"]
