"""The plant's voltage commands off the wire: decoded without rclpy, checked, stamped.

Why it exists: a 1 kHz controller sends a command per sample, and the plant takes them
between ticks from raw readers (:mod:`drill_rig.transport.raw_reader`), so decoding must
cost microseconds, not an rclpy message object each. Two command topics:

* ``motor_voltage`` (std_msgs/Float64): the voltage, no stamp; the plant dates it by
  when it arrived (:class:`Arrivals`);
* ``joint_commands`` (sensor_msgs/JointState, the pairing of ros2_control's topic-based
  hardware interface): name ``[upper_disc]`` (other joints may come along and are
  ignored), effort ``[V]``, header.stamp = the stamp of the ``joint_states`` sample it
  answers. It is refused (:class:`CommandRefused`, naming the value) if it has no
  ``upper_disc`` effort, if that is not a finite number or beyond ``voltage_limit``
  (a controller that answers samples should know the amplifier's range; ``motor_voltage``
  is saturated instead, as the amplifier does).

The decoders take the rig's own layouts by a byte template (:mod:`drill_rig.transport.cdr`)
and anything else (big-endian, more joints, position or velocity arrays) by the generic
CDR reader.
"""

from __future__ import annotations

import bisect
import math
import time
from collections.abc import Callable

from drill_rig import interface
from drill_rig.transport import cdr


class CommandRefused(ValueError):
    """A command refused at the boundary; the message names the value."""


class VoltageDecoder:
    """``motor_voltage`` bytes -> the voltage (V, as sent: NaN stays NaN for the plant to
    refuse)."""

    def __init__(self) -> None:
        self._tpl = cdr.template(interface.MOTOR_VOLTAGE)

    def decode(self, data) -> float:
        fixed = self._tpl.decode_fixed(data)
        if fixed is not None:
            return fixed[0]
        r = cdr._Reader(data)            # a big-endian writer
        return r.unpack("d", 8)[0]


class JointCommandDecoder:
    """``joint_commands`` bytes -> (stamp in ns, voltage in V); CommandRefused naming the
    value (``limit``: the amplifier's range, V, read at every call so a new
    voltage_limit counts at once)."""

    def __init__(self, joint: str = interface.JOINTS[0]) -> None:
        self.joint = joint
        self._tpl = cdr.template(interface.JOINT_COMMANDS)

    def decode(self, data, limit: float) -> tuple[int, float]:
        fixed = self._tpl.decode_fixed(data)
        if fixed is not None:
            sec, nanosec, u = fixed
        else:
            try:
                head, names, _, _, effort = cdr.decode_joint_state(data)
            except (cdr.CdrError, UnicodeDecodeError) as exc:
                raise CommandRefused(f"{interface.JOINT_COMMANDS} not readable ({exc}) "
                                     "rejected") from None
            sec, nanosec = head.sec, head.nanosec
            if self.joint not in names:
                raise CommandRefused(f"{interface.JOINT_COMMANDS} names {list(names)!r} "
                                     f"rejected: no joint {self.joint!r}")
            i = names.index(self.joint)
            if i >= len(effort):
                raise CommandRefused(f"{interface.JOINT_COMMANDS} rejected: no effort for "
                                     f"{self.joint!r} (names {list(names)!r}, effort "
                                     f"{list(effort)!r})")
            u = effort[i]
        if not math.isfinite(u):
            raise CommandRefused(f"{interface.JOINT_COMMANDS} effort = {u!r} V rejected: "
                                 "not a finite number")
        if abs(u) > limit:
            raise CommandRefused(f"{interface.JOINT_COMMANDS} effort = {u!r} V rejected: "
                                 f"beyond the amplifier's range +-{limit:g} V "
                                 "(voltage_limit)")
        return sec * 1_000_000_000 + nanosec, float(u)


class Arrivals:
    """The plant time at which an unstamped command came: the last tick the plant had
    published before the command's DDS reception (both on the system clock), so it
    acts from the tick after the last sample its sender could have seen, however the
    plant's batches fell in wall time (a batch late, a pace that held it).

    ``published(t)`` after each batch of ticks (``t``: its last tick, s);
    ``tick_before(received_ns)``: that tick, or None before the first batch.
    """

    KEEP = 4096   # publications remembered (commands are taken every few ms)

    def __init__(self, clock_ns: Callable[[], int] = time.time_ns) -> None:
        self._clock_ns = clock_ns
        self._ns: list[int] = []
        self._t: list[float] = []

    def published(self, t: float) -> None:
        if len(self._ns) >= self.KEEP:
            del self._ns[:self.KEEP // 2], self._t[:self.KEEP // 2]
        self._ns.append(self._clock_ns())
        self._t.append(t)

    def tick_before(self, received_ns: int) -> float | None:
        if not self._t:
            return None
        i = bisect.bisect_right(self._ns, received_ns) - 1
        return self._t[max(i, 0)]

    def clear(self) -> None:
        """Forget the publications (the tick grid changed: a reset, a new rate)."""
        self._ns.clear()
        self._t.clear()


class AnswerPattern:
    """Which samples stamped controllers answer, from the ticks their answers came for:
    the next answer is expected for the sample N ticks after the last one answered, N
    the step between the last two, 1 after the first (a free-running plant waits a
    little for it before its next tick: the plant node's ANSWER_BEHIND). Once the plant
    is past that sample without it, none is expected until answers come again."""

    def __init__(self) -> None:
        self.last: int | None = None       # tick index of the last answered sample
        self._step: int | None = None

    def answered(self, k: int) -> None:
        """An answer to sample ``k`` (its tick index) was taken."""
        if self.last is None or k < self.last:   # the first, or the ticks restarted
            self.last, self._step = k, None
        elif k > self.last:
            self.last, self._step = k, k - self.last

    def expects(self, k: int) -> bool:
        """An answer to sample ``k`` is due and has not come (after a first answer, the
        next sample's: a controller's first answers are often its slowest)."""
        return self.last is not None and k - self.last == (self._step or 1)

    def answering(self, k: int, window: int) -> bool:
        """At sample ``k``, a stamped controller is answering: its last answer is at most
        ``window`` ticks or two of its steps old (the plant then runs its ticks one at a
        time; the window covers the answers still on their way to a batch of ticks)."""
        return self._step is not None and k - self.last <= max(2 * self._step, window)

    def clear(self) -> None:
        self.last = self._step = None


__all__ = ["AnswerPattern", "Arrivals", "CommandRefused", "JointCommandDecoder",
           "VoltageDecoder"]
