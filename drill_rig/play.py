"""``drill-rig play BAG``: republish a bag's messages with /clock, like ``ros2 bag play
--clock``, so the filter or a user's own nodes (with ``use_sim_time:=true``) run on
recorded data.

    drill-rig play BAG [--rate X] [--namespace NS] [--clock-hz HZ] [--topics a,b]
                       [--wait S] [--ros-args ...]

Every recorded topic is published with its recorded type, in log-time order, paced so
that log time advances X times as fast as wall time (``--rate``, default 1). The
serialized messages are published as they are (no deserialization). A recorded
``/clock`` is not replayed: ``/clock`` is published from the log time instead, every
1/HZ s of log time (``--clock-hz``, default 100) and always just before the first
message. ``--namespace NS`` prefixes /NS to every topic except /clock and /diagnostics.
``--wait S`` (default 3 s): at most this long, wait for subscribers to discover the
publishers first (until their number has been steady for 0.5 s).
The run is bounded by the bag; it ends at its last message (Ctrl-C ends it early,
cleanly) and prints how many messages it published.

QoS: the topic table's (``interface.queue_qos``: reliability and durability of the
topic, topics not in the table as the sensor streams; a volatile topic's queue at least
SENSOR_QUEUE_DEPTH deep), so subscribers of the live rig match.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

from drill_rig import interface
from drill_rig.cli import CommandParser
from drill_sim.io.bags import NS_PER_S, BagError, BagRecoveryWarning, open_bag

DEFAULT_CLOCK_HZ = 100.0
DEFAULT_WAIT_S = 3.0
#: discovery is taken as done when the subscriber counts have not changed for this long
DISCOVERY_STEADY_S = 0.5
#: longest single sleep while pacing (s), so Ctrl-C is seen promptly
MAX_SLEEP_S = 0.1


def parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="drill-rig play", description="Republish a bag with /clock.")
    p.add_argument("bag", help="bag folder")
    p.add_argument("--rate", type=float, default=1.0,
                   help="log-time seconds per wall second (default 1)")
    p.add_argument("--namespace", default="", help="prefix /NS to the bag's topics")
    p.add_argument("--clock-hz", type=float, default=DEFAULT_CLOCK_HZ,
                   help=f"/clock messages per second of log time (default {DEFAULT_CLOCK_HZ:g})")
    p.add_argument("--topics", help="comma-separated topics of the bag to play (default all)")
    p.add_argument("--wait", type=float, default=DEFAULT_WAIT_S,
                   help="at most this many s to wait for subscribers before playing "
                   f"(default {DEFAULT_WAIT_S:g})")
    return p


def target_topic(topic: str, namespace: str) -> str:
    """Where a recorded topic is played: /NS prefixed except /clock and /diagnostics."""
    ns = namespace.strip("/")
    if not ns or topic in (interface.CLOCK, interface.DIAGNOSTICS):
        return topic
    return f"/{ns}{topic}"


def _check(name: str, value: float, allow_zero: bool = False) -> None:
    ok = value == value and value < float("inf") and (value >= 0 if allow_zero else value > 0)
    if not ok:
        raise ValueError(f"{name} {value!r}: must be a finite number "
                         f"{'>= 0' if allow_zero else '> 0'}")


def play(node, bag, rate: float, namespace: str = "", clock_hz: float = DEFAULT_CLOCK_HZ,
         topics=None, ok=lambda: True, wait: float = DEFAULT_WAIT_S) -> dict[str, int]:
    """Publish the bag's messages from ``node``; returns the count per played topic.

    Before the first message, waits (at most ``wait`` s) for discovery: until the
    subscriber counts of the publishers have been steady for DISCOVERY_STEADY_S."""
    from rosgraph_msgs.msg import Clock

    chosen = [t for t in bag.topics if t != interface.CLOCK]
    if topics is not None:
        unknown = [t for t in topics if t not in bag.topics]
        if unknown:
            raise BagError(f"topic(s) {unknown} are not in the bag; it has "
                           f"{sorted(bag.topics)}")
        chosen = [t for t in chosen if t in topics]
    pubs = {}
    for topic in chosen:
        pubs[topic] = node.create_publisher(
            interface.message_class(bag.topics[topic]), target_topic(topic, namespace),
            interface.queue_qos(topic, interface.SENSOR_QUEUE_DEPTH))
    clock_pub = node.create_publisher(Clock, interface.CLOCK, interface.qos(interface.CLOCK))
    _wait_for_subscribers([*pubs.values(), clock_pub], wait, ok)
    counts = dict.fromkeys(chosen, 0)
    clock_step = int(NS_PER_S / clock_hz)
    next_clock = None
    t_first = w0 = None
    for topic, _, log_ns, data in bag.messages(chosen):
        if not ok():
            break
        if t_first is None:
            t_first, w0 = log_ns, time.monotonic()
        due = w0 + (log_ns - t_first) / NS_PER_S / rate
        while ok():
            # clock ticks that fall before this message, each at its own wall time
            if next_clock is None or next_clock <= log_ns:
                tick = log_ns if next_clock is None else next_clock
                tick_due = w0 + (tick - t_first) / NS_PER_S / rate
                left = tick_due - time.monotonic()
                if left > 0:
                    time.sleep(min(left, MAX_SLEEP_S))
                    continue
                clock_pub.publish(Clock(clock=_ros_time(tick)))
                next_clock = (tick // clock_step + 1) * clock_step
                continue
            left = due - time.monotonic()
            if left <= 0:
                break
            time.sleep(min(left, MAX_SLEEP_S))
        if not ok():
            break
        pubs[topic].publish(data)
        counts[topic] += 1
    return counts


def _wait_for_subscribers(pubs, wait: float, ok) -> None:
    deadline = time.monotonic() + wait
    last, steady_since = None, time.monotonic()
    while ok() and time.monotonic() < deadline:
        counts = [p.get_subscription_count() for p in pubs]
        now = time.monotonic()
        if counts != last:
            last, steady_since = counts, now
        elif sum(counts) and now - steady_since >= DISCOVERY_STEADY_S:
            return
        time.sleep(0.05)


def _ros_time(ns: int):
    from builtin_interfaces.msg import Time

    return Time(sec=int(ns // NS_PER_S), nanosec=int(ns % NS_PER_S))


def main(argv=None) -> int:
    from drill_rig.params import parse_node_args

    args, ros_args = parse_node_args(parser(), argv)
    try:
        _check("--rate", args.rate)
        _check("--clock-hz", args.clock_hz)
        _check("--wait", args.wait, allow_zero=True)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", BagRecoveryWarning)
            bag = open_bag(args.bag)
    except (BagError, ValueError) as err:
        print(f"drill-rig: error: play: {err}", file=sys.stderr)
        return 2
    for note in bag.notes:
        print(f"drill-rig: warning: play: {args.bag}: {note}", file=sys.stderr)
    topics = None
    if args.topics is not None:
        topics = [t.strip() for t in args.topics.split(",") if t.strip()]

    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=["drill_rig_play", *ros_args])
    node = None
    code = 0
    try:
        node = rclpy.create_node("drill_rig_play")
        print(f"play: {args.bag}: {sum(bag.counts.values())} messages on {len(bag.topics)} "
              f"topics, rate {args.rate:g}", flush=True)
        t0 = time.monotonic()
        counts = play(node, bag, args.rate, args.namespace, args.clock_hz, topics, rclpy.ok,
                      wait=args.wait)
        done = "stopped early" if not rclpy.ok() else "done"
        print(f"play: {done}: published {sum(counts.values())} messages in "
              f"{time.monotonic() - t0:.2f} s", flush=True)
    except (BagError, ValueError) as err:
        print(f"drill-rig: error: play: {err}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        print("play: stopped early", flush=True)
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
