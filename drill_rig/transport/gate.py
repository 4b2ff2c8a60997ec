"""The plant's start gate in simulated time: the clock stays at 0 until named peers match.

Why it exists: DDS discovery takes from milliseconds to seconds, and a reader matched
after a writer has published does not get what it missed (volatile durability). A
recorder or filter started beside a simulated-time plant would lose the start of the
run, so the plant may wait (``wait_for_subscribers``) until each named topic has
enough matched peers: subscribers of its sensor topics, publishers of its pace topics.
The wait is bounded (``START_WAIT_S``): after it the plant starts anyway and says who
was missing.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping

from drill_sim.model.parameters import ParameterError

START_WAIT_S = 60.0   # longest wall wait for the named peers


def parse_subscriber_gate(text: str, publishers: Mapping[str, object]) -> dict:
    """'joint_states:2,applied_voltage' -> {topic: (peers, N)} (N defaults to 1), with
    ``peers`` the entry of ``publishers`` (a callable giving the matched peers of that
    topic: subscribers of our publishers, publishers of our pace readers);
    ParameterError naming an unknown topic or a bad count."""
    gate = {}
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        name, _, count = item.partition(":")
        name = name.strip()
        if name not in publishers:
            raise ParameterError(f"plant parameters: parameter 'wait_for_subscribers' = "
                                 f"{text!r}: {name!r} is not a plant topic (one of "
                                 f"{', '.join(publishers)})")
        try:
            n = int(count) if count.strip() else 1
        except ValueError:
            n = -1
        if n < 1:
            raise ParameterError(f"plant parameters: parameter 'wait_for_subscribers' = "
                                 f"{text!r}: count {count!r} of {name!r} must be an "
                                 "integer >= 1")
        gate[name] = (publishers[name], n)
    return gate


class StartGate:
    """``gate`` from :func:`parse_subscriber_gate` ({topic: (count callable, N)}); an
    empty gate is open from the start."""

    def __init__(self, gate: Mapping[str, tuple[Callable[[], int], int]],
                 wait_s: float = START_WAIT_S) -> None:
        self._gate = dict(gate)
        self._wait_s = wait_s
        self._since = time.monotonic()

    @property
    def is_open(self) -> bool:
        return not self._gate

    def poll(self) -> tuple[bool, tuple[str, str] | None]:
        """(open, what to log): the log line ``(level, text)`` comes once, on the call
        that opens a gate that was closed."""
        if not self._gate:
            return True, None
        have = {name: count() for name, (count, _) in self._gate.items()}
        missing = {name: (have[name], n) for name, (_, n) in self._gate.items()
                   if have[name] < n}
        waited = time.monotonic() - self._since
        if missing and waited < self._wait_s:
            return False, None
        self._gate = {}
        if missing:
            return True, ("warning", f"starting without all subscribers after "
                          f"{self._wait_s:g} s: " + ", ".join(
                              f"{k} has {have} of {n}" for k, (have, n) in missing.items()))
        return True, ("info", f"plant: subscribers matched after {waited:.2f} s; clock starts")


__all__ = ["START_WAIT_S", "StartGate", "parse_subscriber_gate"]
