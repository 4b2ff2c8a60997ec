"""The rig's power amplifier (thesis section 3.1): the motor voltage it is commanded and
the voltage it applies.

It applies the last valid command, saturated at +-``limit`` (the amplifier's range,
``RigParameters.voltage_limit``), and falls to 0 V when no command has come for
``timeout`` seconds of plant time (0 = never), as a watchdog on the controller.
A command that is not a finite number is refused and the last valid one stays.
What the amplifier has to say (saturation, time-out, resumption) comes back as
:class:`Notice` data, for the caller to log or show.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

from drill_sim.io.topics import MOTOR_VOLTAGE
from drill_sim.model.inputs import InputError


@dataclass(frozen=True)
class Notice:
    """Something the plant reports: at plant time ``t`` (s), ``level`` "info",
    "warning" or "error", ``kind`` a short key (e.g. "saturated"), ``text`` the message."""

    t: float
    level: str
    kind: str
    text: str


class CommandRejected(InputError):
    """A command refused at the boundary (not a finite number, a non-positive hold);
    ``notice`` is the warning to report. The plant goes on with its last valid command."""

    def __init__(self, notice: Notice) -> None:
        super().__init__(notice.text)
        self.notice = notice


def check_limit(limit: float) -> float:
    limit = float(limit)
    if not (math.isfinite(limit) and limit > 0):
        raise InputError(f"voltage_limit = {limit!r} V: must be a positive number")
    return limit


def check_timeout(timeout: float) -> float:
    timeout = float(timeout)
    if not (math.isfinite(timeout) and timeout >= 0):
        raise InputError(f"command_timeout = {timeout!r} s: must be a number >= 0")
    return timeout


class Amplifier:
    """Commanded voltage in, applied (unsaturated) voltage out; see the module docstring.

    ``command`` is the last valid command (V), ``command_time`` the plant time it was
    applied (s, None before the first), ``timed_out`` whether the watchdog has fired.
    """

    def __init__(self, limit: float, timeout: float = 0.0) -> None:
        self.limit = check_limit(limit)
        self.timeout = check_timeout(timeout)
        self.command = 0.0
        self.command_time: float | None = None
        self.timed_out = False
        self._saturation_warned = False

    def check(self, t: float, u, keeping: float) -> float:
        """``u`` as a float, or CommandRejected naming it (``keeping``: the voltage that
        stays, V)."""
        if isinstance(u, numbers.Real) and not isinstance(u, bool):
            u = float(u)
        if not isinstance(u, float) or not math.isfinite(u):
            raise CommandRejected(Notice(
                t, "warning", "voltage_rejected", f"{MOTOR_VOLTAGE} = {u!r} V rejected: "
                f"not a finite number; keeping {keeping:g} V"))
        return u

    def apply(self, t: float, u: float) -> list[Notice]:
        """Take the command ``u`` (V, checked) at plant time ``t``; what to report."""
        notices = []
        if abs(u) > self.limit:
            if not self._saturation_warned:     # once until a command within range
                notices.append(Notice(t, "warning", "saturated",
                                      f"{MOTOR_VOLTAGE} = {u:g} V saturated at "
                                      f"+-{self.limit:g} V as the amplifier does"))
                self._saturation_warned = True
        else:
            self._saturation_warned = False
        if self.timed_out:
            notices.append(Notice(t, "info", "resumed", f"{MOTOR_VOLTAGE} resumed: {u:g} V"))
        self.command, self.command_time, self.timed_out = u, t, False
        return notices

    @property
    def output(self) -> float:
        """The voltage the amplifier puts out before saturation, V."""
        return 0.0 if self.timed_out else self.command

    def timeout_at(self) -> float:
        """Plant time at which the watchdog fires (inf when it will not)."""
        if self.timeout > 0 and self.command_time is not None and not self.timed_out:
            return self.command_time + self.timeout
        return math.inf

    def time_out(self, t: float, applied: float) -> Notice:
        """The watchdog fires at ``t``: 0 V from now on (``applied``: the voltage until
        now, V, for the message)."""
        self.timed_out = True
        return Notice(t, "warning", "timeout", f"no {MOTOR_VOLTAGE} for {self.timeout:g} s: "
                      f"voltage falls from {applied:g} V to 0 V")

    def reset(self) -> None:
        """No command yet: 0 V until the next one."""
        self.command, self.command_time, self.timed_out = 0.0, None, False


__all__ = ["Amplifier", "CommandRejected", "Notice", "check_limit", "check_timeout"]
