"""Waiting until the subscribers of reliable writers have received what was published.

Why it exists: DDS drops what a reader has not received when the writer goes away, and a
fast writer can run far ahead of a reader that the machine starves. ``wait_for_all_acked``
blocks until every matched reader has acknowledged each sample, so the plant calls it
every so many ticks in unpaced simulated time (back-pressure) and once on shutdown.
"""

from __future__ import annotations

import time
from collections.abc import Iterable


def _duration(seconds: float):
    from rclpy.duration import Duration

    return Duration(nanoseconds=int(seconds * 1e9))


def wait_for_acks(publishers: Iterable, timeout_s: float, shared: bool = False) -> None:
    """Wait until the subscribers of each publisher (one with subscribers) have
    acknowledged everything: at most ``timeout_s`` per publisher, or, with ``shared``,
    at most ``timeout_s`` for all of them together."""
    deadline = time.monotonic() + timeout_s
    for pub in publishers:
        left = deadline - time.monotonic() if shared else timeout_s
        if left > 0 and pub.get_subscription_count():
            pub.wait_for_all_acked(_duration(left))


__all__ = ["wait_for_acks"]
