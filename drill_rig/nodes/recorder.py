"""``drill-rig recorder``: record the rig's topics into a rosbag2 bag (MCAP, rosbags).

    drill-rig recorder --output DIR [--split-duration S] [--topics a,b,...]
                       [--compress] [--sim-time] [--ros-args -r __ns:=/NS ...]

The node is named ``recorder``; its namespace is the rig's, given as for every node
(``-r __ns:=/rig2``, a launch file's ``namespace=``; ``--namespace NS`` is a deprecated
alias). Remapping ``/clock`` (``-r /clock:=/rig2/clock``) or ``/diagnostics`` for it
records and follows the rig's own clock and diagnostics (``drill-rig up`` does so).

Reads the serialized messages with :class:`drill_rig.transport.raw_reader.RawReader` (polled, no
executor callback per message) and writes each poll's batch straight into
:class:`drill_sim.io.bags.BagWriter` (no deserialization), in reception order, at log time
= the reception time (wall clock), or under ``use_sim_time`` the simulated time of
reception from the messages' own stamps (see :class:`Recorder`; the header stamps inside
the messages are the plant's simulation time either way). The bag folder is split every
``--split-duration`` seconds of log time into closed, indexed splits, so a killed recorder
loses at most the split it was writing (and even that is mostly recovered by
``drill_sim.io.bags.open_bag``).
SIGINT/SIGTERM close the bag cleanly, after writing what was already queued (until
nothing arrived for DRAIN_QUIET_S; a second signal closes at once). On exit it prints
the number of messages received per topic (one JSON line ``recorder: counts {...}``),
which benchmarks compare with what was published.

Topics: by default ``interface.RECORDED_TOPICS`` (the rows of the topic table,
``drill_sim.io.topics``, marked recorded: the relative ones in the node's namespace,
``/clock`` and ``/diagnostics``). Topics of the table are subscribed at once with its
message type; other topics given with ``--topics`` are subscribed when they appear in the
graph, with the type their publishers offer. QoS: the table's (``interface.queue_qos``;
topics not in it as the sensor streams) with a queue of at least RECORDER_QUEUE_DEPTH on
the volatile ones, so that the pause of a split rollover loses nothing. The node's
parameters and timers are spun by an EventsExecutor between polls.

Status (``drill_rig.transport.status``, ``~/status``): "starting" once the node exists,
"ready" once the bag is open and every reader has matched the publishers the graph
shows on its topic (detail: the topics recorded, those still waiting for a type),
"stopping" when it stops to close the bag.
"""

from __future__ import annotations

import argparse
import bisect
import json
import operator
import struct
import sys
import time

from rclpy.node import Node
from rclpy.parameter import Parameter

from drill_rig import interface
from drill_rig.cli import CommandParser
from drill_rig.runner import run_node
from drill_rig.transport.raw_reader import RawReader
from drill_rig.transport.status import StatusPublisher
from drill_sim.io import topics as table
from drill_sim.io.bags import BagError, BagWriter, check_output_folder
from drill_sim.model.parameters import ParameterError

NODE_NAME = "recorder"
DEFAULT_SPLIT_DURATION_S = 60.0
DISCOVERY_PERIOD_S = 0.5     # graph poll for topics of unknown type
#: after a stop signal, keep writing queued messages until none came for DRAIN_QUIET_S s
#: (at most DRAIN_MAX_S s; a second signal stops at once)
DRAIN_QUIET_S = 1.0
DRAIN_QUIET_SPINS = 25
DRAIN_MAX_S = 10.0
#: the recorder's own queue depth per volatile topic (QoS otherwise the table's):
#: 10 s of a 1 kHz stream, so a split rollover (~0.1 s) or a busy core loses nothing
RECORDER_QUEUE_DEPTH = 10_000
#: how often (s) the readers' matches are checked until the recorder is ready
READY_CHECK_S = 0.1
#: a poll takes at most this many messages per topic (bounds one pass of the loop)
POLL_LIMIT = 2000
#: wait for the node's own events (parameters, timers) when a poll found nothing, s
IDLE_WAIT_S = 0.002
#: sim time: publication times kept for messages that DDS delivers late (at least)
SIM_HISTORY = 50_000
#: sim time: a message waits at most this long (wall s) for the stamped streams to pass
#: it; a stamped stream that delivered nothing for SIM_FLOWING_S (wall s) is idle
SIM_HOLD_S = 0.05
SIM_FLOWING_S = 0.05
#: sim time: a header stamp this far from the last /clock is not simulated time
SIM_STAMP_WINDOW_NS = 10 * 1_000_000_000
_PUBLICATION_ORDER = operator.itemgetter(0, 1)
_CLOCK = struct.Struct("<iI")     # little-endian CDR (encapsulation 0x0001)
_CLOCK_BE = struct.Struct(">iI")  # big-endian CDR (0x0000)


class RecorderError(ParameterError):
    """The bag cannot be written as asked (a one-line error, exit code 2)."""


def default_topics() -> list[str]:
    """The topic table's recorded topics (relative rig topics, /clock, /diagnostics)."""
    return list(interface.RECORDED_TOPICS)


def known_type(*names: str) -> str | None:
    """Message type of the first of ``names`` (as given, resolved) that is a rig topic of
    the table, else None (the nodes' private topics are no rig topics)."""
    for name in names:
        row = table.TOPICS.get(name)
        if row is not None and not row.private:
            return row.msgtype
    return None


def message_class(msgtype: str):
    """'sensor_msgs/msg/JointState' -> the rclpy message class (BagError if unavailable:
    the topic is not recorded)."""
    try:
        return interface.message_class(msgtype)
    except ValueError as err:
        raise BagError(str(err)) from None


def clock_ns(data: bytes) -> int:
    """Time (ns) in a serialized rosgraph_msgs/Clock: CDR header, int32 sec, uint32 nanosec."""
    sec, nanosec = (_CLOCK if data[1] == 1 else _CLOCK_BE).unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def stamped_type(store, msgtype: str) -> bool:
    """True if a ``msgtype`` message starts with a time (a std_msgs/Header, or a
    builtin_interfaces/Time as rosgraph_msgs/Clock does): its serialized stamp sits at
    bytes 4-12, right after the CDR encapsulation header."""
    try:
        first = store.fielddefs[msgtype][1][0][1]
    except (KeyError, IndexError):
        return False
    return first[1] in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")


class Recorder:
    """The recorder node: raw readers into a BagWriter, counts per topic.

    The data readers are rcl subscriptions of ``node`` that no executor dispatches:
    :meth:`poll` takes what every reader has queued (about half the CPU per message of an
    executor callback, which matters at several kHz of messages) and writes the batch in the
    order it was published (the publishers' source timestamps: one host, one clock; a sample
    that DDS had to send again keeps its place), so across topics the bag has the plant's
    order of a tick (read_record places each voltage after the joint_states written before
    it). The node itself (parameters, the discovery timer) is spun by the caller's executor
    between polls.

    Log time: the reception time (wall clock, ns), or under ``use_sim_time`` the
    simulated time of publication, exact instead of the 10 ms steps of ``/clock``: the
    largest stamp published up to the message (by the publishers' source timestamps),
    counting its own header stamp (``/clock``: its clock value). So the plant's messages
    get their own stamps, its applied_voltage the stamp of the tick it belongs to, the
    filter's outputs the plant time at which they were published (their stamps stay in
    the messages), and log times never decrease on a topic. A stamp that is unset (0) or
    more than SIM_STAMP_WINDOW_NS away from the last ``/clock`` (a wall-clock stamp from
    another node) does not count.
    """

    def __init__(self, node, writer: BagWriter, topics: list[str]) -> None:
        self.node = node
        self.writer = writer
        self.sim_time = bool(node.get_parameter("use_sim_time").value)
        # sim time: publication times (ns, wall) of the stamped messages written and the
        # largest usable stamp published up to each (the log time of what follows)
        self._hist_src: list[int] = []
        self._hist_top: list[int] = []
        self._clock_ns: int | None = None
        # sim time: per stamped reader, (source ns of its last message, wall s it came)
        self._last_source: dict[int, tuple[int, float]] = {}
        self._held: list[tuple] = []     # unstamped messages waiting for the stamped
        self._ready_timer = None
        self.received: dict[str, int] = {}
        self.error: Exception | None = None
        self._readers: dict[str, RawReader] = {}
        # per reader: (take, topic, kind), kind 0 unstamped,
        # 1 stamped, 2 /clock, 3 /clock followed for the log time but not recorded
        self._takes: list[tuple] = []
        self._pending: list[str] = []
        # /clock and /diagnostics as remapped for this node (a rig's own clock)
        self._clock = node.resolve_topic_name(interface.CLOCK)
        self._diagnostics = node.resolve_topic_name(interface.DIAGNOSTICS)
        resolved = [node.resolve_topic_name(name) for name in topics]
        if self.sim_time and self._clock not in resolved:
            self._subscribe_clock_only()
        for name in topics:
            full = node.resolve_topic_name(name)
            msgtype = known_type(name, full)
            if msgtype is None:
                self._pending.append(full)
            else:
                self._subscribe(full, msgtype)
        self._timer = (node.create_timer(DISCOVERY_PERIOD_S, self._discover)
                       if self._pending else None)
        self.status = StatusPublisher(node)       # "starting": the readers exist

    def _reader(self, topic: str, msgtype: str, kind: int) -> None:
        reader = RawReader(self.node, message_class(msgtype), topic,
                           interface.queue_qos(topic, RECORDER_QUEUE_DEPTH))
        self._readers[topic] = reader
        self._takes.append((reader.take, topic, kind))

    def _subscribe(self, topic: str, msgtype: str) -> None:
        self.writer.add_topic(topic, msgtype)
        self.received[topic] = 0
        # /diagnostics is shared by every plant of the domain: with several sim-time plants
        # (own clocks) its stamps are another plant's time, so they never set a log time
        kind = (2 if topic == self._clock else
                1 if (stamped_type(self.writer.store, msgtype)
                      and topic != self._diagnostics) else 0)
        self._reader(topic, msgtype, kind)

    def _subscribe_clock_only(self) -> None:
        """Follow /clock for the log time without recording it."""
        self._reader(self._clock, table.TOPICS[interface.CLOCK].msgtype, 3)

    def unmatched(self) -> list[str]:
        """The topics on which the graph shows more publishers than the reader matched
        (counting only publishers whose QoS the reader can match: a best-effort
        publisher never matches a reliable reader)."""
        from rclpy.qos import QoSCompatibility, qos_check_compatible

        def offered(topic: str, qos) -> int:
            return sum(qos_check_compatible(info.qos_profile, qos)[0] != QoSCompatibility.ERROR
                       for info in self.node.get_publishers_info_by_topic(topic))

        return [topic for topic, reader in self._readers.items()
                if reader.publisher_count() < offered(topic, reader.qos)]

    def report_ready(self) -> None:
        """Report "ready" on the status topic once no reader lacks a match (checked every
        READY_CHECK_S by the node's executor); call once the bag is open."""
        if self._ready_timer is None:
            self._ready_timer = self.node.create_timer(READY_CHECK_S, self._check_ready)

    def _check_ready(self) -> None:
        if self.unmatched():
            return
        self.status.set("ready", topics=sorted(self.received), waiting=list(self._pending))
        self._ready_timer.cancel()

    def poll(self, limit: int = POLL_LIMIT, hold: bool = True) -> int:
        """Take up to ``limit`` queued messages per topic, write them in publication order;
        the number written (0: nothing was queued, or writing failed: see ``error``).

        Under sim time a message waits (at most SIM_HOLD_S of wall time, a poll or two)
        until every stamped stream that is flowing has delivered a message published
        after it: DDS delivers each writer's samples in order, but not one writer's
        before another's, and a log time is the largest stamp published before. So the
        bag is written in publication order with log times that never decrease.
        ``hold=False`` writes the waiting ones too (before closing)."""
        if self.error is not None:
            return 0
        batch = []
        append = batch.append
        now = time.monotonic()
        last = self._last_source
        for i, (take, _, kind) in enumerate(self._takes):
            got = take(limit)
            for source_ns, recv_ns, data in got:
                append((source_ns, i, recv_ns, data, now))
            if got and kind:
                last[i] = (got[-1][0], now)
        if self._held:
            batch += self._held
            self._held = []
        if not batch:
            return 0
        if len(batch) > 1:
            batch.sort(key=_PUBLICATION_ORDER)
        takes, sim = self._takes, self.sim_time
        if sim:
            flowing = [src for src, seen in last.values() if now - seen < SIM_FLOWING_S]
            watermark = min(flowing) if flowing else None
        out = []
        for k, message in enumerate(batch):
            source_ns, i, recv_ns, data, since = message
            _, topic, kind = takes[i]
            if sim:
                if (hold and watermark is not None and source_ns > watermark
                        and now - since < SIM_HOLD_S):
                    self._held = batch[k:]          # this one and all published after it
                    break
                t_ns = self._sim_log_time(kind, source_ns, data)
                if kind == 3:
                    continue
            else:
                t_ns = recv_ns
            out.append((topic, t_ns, data))
        try:
            self.writer.write_batch(out)
        except Exception as err:  # noqa: BLE001 -- disk full etc.: stop and close
            self.error = err
            self.node.get_logger().error(f"writing the bag failed: {err}; stopping")
            return 0
        received = self.received
        for topic, _, _ in out:
            received[topic] += 1
        return len(out)

    def _sim_log_time(self, kind: int, source_ns: int, data: bytes) -> int:
        """Log time (ns, simulated) of one message published at wall time ``source_ns``:
        the largest usable stamp published before it, or its own (see the class
        docstring), from the history of (publication time, largest stamp up to it)."""
        src, top = self._hist_src, self._hist_top
        j = len(src)
        if j and source_ns < src[-1]:                  # delivered late
            j = bisect.bisect_right(src, source_ns)
        before = top[j - 1] if j else 0
        if kind == 0 or len(data) < 12:
            return before
        stamp = clock_ns(data)
        if kind >= 2:
            self._clock_ns = stamp
        elif (stamp == 0 or (self._clock_ns is not None
                             and abs(stamp - self._clock_ns) > SIM_STAMP_WINDOW_NS)):
            return before
        t_ns = stamp if stamp > before else before
        if j == len(src):
            if j >= 2 * SIM_HISTORY:
                del src[:SIM_HISTORY], top[:SIM_HISTORY]
            src.append(source_ns)
            top.append(t_ns)
        else:
            src.insert(j, source_ns)
            top.insert(j, t_ns)
        return t_ns

    def _discover(self) -> None:
        found = dict(self.node.get_topic_names_and_types())
        for topic in list(self._pending):
            if topic in found and found[topic]:
                self._pending.remove(topic)
                try:
                    self._subscribe(topic, found[topic][0])
                except BagError as err:     # e.g. a type rosbags does not know: skip it
                    self.node.get_logger().error(f"not recording {topic}: {err}")
                    continue
                self.node.get_logger().info(f"recording {topic} ({found[topic][0]})")
        if not self._pending and self._timer is not None:
            self._timer.cancel()

    def stopping(self) -> None:
        """Say "stopping" (and never "ready" after it): the bag is about to be closed."""
        if self._ready_timer is not None:
            self._ready_timer.cancel()
        self.status.set("stopping")

    def stop(self) -> None:
        """Stop receiving (destroy the readers), saying "stopping" first."""
        self.stopping()
        for reader in self._readers.values():
            reader.destroy()
        self._readers.clear()
        self._takes.clear()


class RecorderNode(Node):
    """The recorder as a node: its parameters and bag, a :class:`Recorder` over its raw
    readers, polled by drill_rig.runner between spins (``work``); after a stop signal
    ``finish`` writes what is still queued, ``close`` closes the bag."""

    #: wait for the node's own events (parameters, timers) when a poll found nothing, s
    idle_wait = IDLE_WAIT_S

    def __init__(self, output: str, topics: list[str], namespace: str = "",
                 sim_time: bool = False, split_duration: float = DEFAULT_SPLIT_DURATION_S,
                 compress: bool = False) -> None:
        overrides = [Parameter("use_sim_time", value=True)] if sim_time else []
        super().__init__(NODE_NAME, namespace=namespace or None,
                         parameter_overrides=overrides)
        self.output = output
        self.exit_code = 0
        self.writer = BagWriter(output, split_duration=split_duration, compress=compress)
        self.recorder = Recorder(self, self.writer, topics)
        self.writer.open()
        waiting = self.recorder._pending
        print(f"recorder: recording {len(self.recorder.received)} topics into {output}"
              + (f" (waiting for {', '.join(waiting)})" if waiting else ""), flush=True)
        self.recorder.report_ready()

    @property
    def done(self) -> bool:
        return self.recorder.error is not None

    def work(self) -> bool:
        return bool(self.recorder.poll())

    def finish(self, spin_once, abort) -> None:
        """Write what is still queued after a stop signal: poll until nothing has arrived
        for DRAIN_QUIET_S and DRAIN_QUIET_SPINS empty polls (a starved process counts no
        wall time as quiet that it did not spin through), at most DRAIN_MAX_S, or until
        ``abort()``."""
        recorder = self.recorder
        recorder.stopping()
        quiet_since, empty = time.monotonic(), 0
        deadline = quiet_since + DRAIN_MAX_S
        while recorder.error is None and not abort() and time.monotonic() < deadline:
            n = recorder.poll()
            now = time.monotonic()
            if n:
                quiet_since, empty = now, 0
                spin_once(0.0)
            else:
                empty += 1
                if now - quiet_since >= DRAIN_QUIET_S and empty >= DRAIN_QUIET_SPINS:
                    break
                spin_once(0.02)

    def close(self) -> None:
        recorder = self.recorder
        if recorder.error is None:
            recorder.poll(hold=False)       # what still waits for its log time
        else:
            print(f"drill-rig: error: recorder: writing failed: {recorder.error}",
                  file=sys.stderr)
            self.exit_code = 1
        recorder.stop()
        t0 = time.perf_counter()
        try:
            self.writer.close()
            print(f"recorder: closed {self.output}: {len(self.writer.closed_splits)} "
                  f"split(s), {sum(self.writer.counts.values())} messages "
                  f"(closing took {time.perf_counter() - t0:.3f} s)", flush=True)
        except Exception as err:  # noqa: BLE001 -- report, keep the closed splits
            print(f"drill-rig: error: recorder: closing {self.output} failed: {err}",
                  file=sys.stderr)
            self.exit_code = self.exit_code or 1
        print("recorder: counts " + json.dumps(recorder.received), flush=True)


def parser() -> argparse.ArgumentParser:
    p = CommandParser(prog="drill-rig recorder",
                description="Record the rig's topics into a rosbag2 bag (MCAP storage).")
    p.add_argument("--output", "-o", required=True,
                   help="new bag folder (must not exist; its parent must be writable)")
    p.add_argument("--namespace", default="", help="deprecated: the rig's namespace, e.g. "
                   "rig2; give it as for every node: --ros-args -r __ns:=/rig2")
    p.add_argument("--split-duration", type=float, default=DEFAULT_SPLIT_DURATION_S,
                   help=f"s of log time per split (default {DEFAULT_SPLIT_DURATION_S:g})")
    p.add_argument("--topics", help="comma-separated topics instead of the default set "
                   "(relative names are in the namespace)")
    p.add_argument("--compress", action="store_true", help="zstd-compress the MCAP chunks")
    p.add_argument("--sim-time", action="store_true",
                   help="log time from /clock (use_sim_time:=true)")
    return p


def main(argv=None) -> int:
    from drill_rig.params import parse_node_args

    args, ros_args = parse_node_args(parser(), argv)
    split = args.split_duration
    if not (split == split and 0 < split < float("inf")):
        print(f"drill-rig: error: recorder: --split-duration {split!r}: must be a finite "
              f"number of seconds > 0", file=sys.stderr)
        return 2
    topics = default_topics()
    if args.topics is not None:
        topics = [t.strip() for t in args.topics.split(",") if t.strip()]
        if not topics:
            print(f"drill-rig: error: recorder: --topics {args.topics!r}: no topic names",
                  file=sys.stderr)
            return 2
    try:
        check_output_folder(args.output)    # before anything subscribes
    except BagError as err:
        print(f"drill-rig: error: recorder: {err}", file=sys.stderr)
        return 2

    def make() -> RecorderNode:
        try:
            return RecorderNode(args.output, topics, args.namespace, args.sim_time, split,
                                args.compress)
        except BagError as err:
            raise RecorderError(f"recorder: {err}") from None

    # the events executor: the node's parameters and timers between polls, at little
    # Python per event
    return run_node(make, NODE_NAME, ros_args, executor="events")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
