"""Rosbag2 bags of the rig in MCAP storage: writing, reading, recovering (no rclpy here).

A *recording* is one rosbag2 bag folder ``DIR`` holding closed splits
``DIR/<name>_<k>.mcap`` and a ``metadata.yaml`` that lists them (rewritten after every
split closes, so ``rosbags.highlevel.AnyReader`` and ``ros2 bag`` open the folder as one
bag). The split being written lives in ``DIR/<name>_<k>/`` until it is closed; after a
crash (SIGKILL, power loss) that folder holds an unindexed MCAP, which :func:`open_bag`
reads sequentially with the ``mcap`` library's non-seeking reader as far as it is intact
and reports how much it recovered. So a killed recording loses at most the unwritten
tail of its last split.

* :class:`BagWriter` -- split-by-duration writer over ``rosbags.rosbag2.Writer``
  (version 9, MCAP, optional zstd chunk compression); :func:`write_record` writes a
  :class:`RigRecord` as the rig's topics (for simulated bags and round-trip tests).
* :func:`open_bag` -> :class:`Bag`: every message of a recording, complete splits through
  AnyReader, unindexed or truncated files recovered; ``Bag.notes`` says what was lost.
* :func:`read_record` -> :class:`RigRecord`: the rig's signals as arrays on the
  joint_states time base, for analysis and estimation.

Bad input (no folder, no bag in it, a file that is not MCAP, a missing topic) raises
:class:`BagError` with the offending path or topic in the message.

Units: s, V, rad, rad/s, m, N (as on the topics, see drill_sim/io/topics.py).
"""

from __future__ import annotations

import heapq
import shutil
import struct
import warnings
import zlib
from collections import defaultdict
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path

import numpy as np

from drill_sim.io import topics
from drill_sim.measure.sensors import R_BRAKE

METADATA = "metadata.yaml"
NS_PER_S = 1_000_000_000
#: the ROS distribution whose message definitions the bags hold (the typestore's), as
#: rosbag2 writes it into metadata.yaml (its ROS_DISTRO)
ROS_DISTRO = "kilted"
#: rmw's "infinite" duration, as rosbag2 writes an unset deadline, lifespan or lease
_INFINITE = (9223372036, 854775807)
#: log times within this of the header stamps (median) are on the same (simulated) clock
SAME_TIME_BASE_S = 0.1
#: an MCAP Message record's head: opcode, length, channel id, sequence, log/publish time
_MCAP_MESSAGE = struct.Struct("<BQHIQQ")
#: rosbags' McapWriter closes a chunk once it holds more than this (bytes)
_MCAP_CHUNK_SIZE = 2**20
#: BagWriter also closes a chunk once it spans this much log time (ns), and hands the
#: closed chunk to the kernel at once: a recorder killed with SIGKILL loses at most the
#: open chunk, i.e. the last CHUNK_MAX_S of log time (or 1 MiB, ~2 s at the rig's 1 kHz
#: streams), plus the messages it had not yet taken from DDS
CHUNK_MAX_S = 1.0
_CHUNK_MAX_NS = int(CHUNK_MAX_S * 1e9)
#: a voltage message is placed at the stamp of the joint_states received just before it,
#: unless its log time says it came more than this much later (s)
VOLTAGE_MATCH_S = 0.05


class BagError(Exception):
    """A bag that cannot be written or read as asked; the message names path or topic."""


class BagRecoveryWarning(UserWarning):
    """Part of a bag was unindexed or truncated; what could be read was recovered."""


def typestore():
    """The rosbags type store of this ROS distribution (Kilted message definitions)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


def topic_name(name: str, namespace: str = "") -> str:
    """Absolute topic of a relative rig topic ``name`` in ``namespace`` ('/clock' stays)."""
    if name.startswith("/"):
        return name
    ns = namespace.strip("/")
    return f"/{ns}/{name}" if ns else f"/{name}"


# --- messages -------------------------------------------------------------------------

def _stamp(store, t_s: float):
    ns = int(round(float(t_s) * NS_PER_S))
    return store.types["builtin_interfaces/msg/Time"](sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


def _header(store, t_s: float, frame_id: str = ""):
    return store.types["std_msgs/msg/Header"](stamp=_stamp(store, t_s), frame_id=frame_id)


def stamp_seconds(stamp) -> float:
    """builtin_interfaces/Time -> s."""
    return stamp.sec + stamp.nanosec * 1e-9


def joint_state(store, t_s: float, names, position=(), velocity=(), effort=(),
                frame_id: str = ""):
    """sensor_msgs/JointState with exact float64 arrays (rosbags needs ndarrays)."""
    f64 = np.float64
    return store.types["sensor_msgs/msg/JointState"](
        header=_header(store, t_s, frame_id), name=list(names),
        position=np.asarray(position, dtype=f64), velocity=np.asarray(velocity, dtype=f64),
        effort=np.asarray(effort, dtype=f64))


def float64(store, value: float):
    return store.types["std_msgs/msg/Float64"](data=float(value))


def vector3_stamped(store, t_s: float, x: float, y: float, z: float = 0.0,
                    frame_id: str = ""):
    vec = store.types["geometry_msgs/msg/Vector3"]
    return store.types["geometry_msgs/msg/Vector3Stamped"](
        header=_header(store, t_s, frame_id), vector=vec(x=float(x), y=float(y), z=float(z)))


def wrench_stamped(store, t_s: float, force_x: float, torque_z: float, frame_id: str = ""):
    vec = store.types["geometry_msgs/msg/Vector3"]
    wrench = store.types["geometry_msgs/msg/Wrench"](
        force=vec(x=float(force_x), y=0.0, z=0.0), torque=vec(x=0.0, y=0.0, z=float(torque_z)))
    return store.types["geometry_msgs/msg/WrenchStamped"](
        header=_header(store, t_s, frame_id), wrench=wrench)


def clock(store, t_s: float):
    return store.types["rosgraph_msgs/msg/Clock"](clock=_stamp(store, t_s))


# --- writing --------------------------------------------------------------------------

def offered_qos(topic: str) -> list:
    """The QoS profiles (rosbags ``Qos``) the rig's publishers of ``topic`` offer, as
    rosbag2 records them in ``offered_qos_profiles``: the topic table's history depth,
    reliability and durability, rmw's defaults (infinite) for the rest; [] for a topic
    not in the table (its publishers' QoS is not known here)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    row = topics.find(topic)
    if row is None:
        return []
    infinite = QosTime(*_INFINITE)
    return [Qos(QosHistory.KEEP_LAST, row.qos.depth, QosReliability[row.qos.reliability.upper()],
                QosDurability[row.qos.durability.upper()], infinite, infinite,
                QosLiveliness.AUTOMATIC, infinite, False)]


def _add_channel_with_type_hash(storage) -> None:
    """Make rosbags' MCAP writer ``storage`` write each channel's metadata as rosbag2's
    MCAP plugin does: ``offered_qos_profiles`` and ``topic_type_hash`` (the RIHS01 type
    description hash; rosbags writes only the first). Left as it is if rosbags' internals
    differ from what this expects."""
    try:
        from rosbags.rosbag2.storage_mcap import Channel, write_channel, write_string
    except ImportError:
        return
    if not all(hasattr(storage, a) for a in ("channels", "channel_stats", "chunk", "schemas")):
        return

    def add_connection(connection, offered_qos_profiles: str) -> None:
        metadata = BytesIO()
        for key, value in (("offered_qos_profiles", offered_qos_profiles),
                           ("topic_type_hash", connection.digest or "")):
            write_string(metadata, key)
            write_string(metadata, value)
        storage.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                        connection.ext.serialization_format,
                                        metadata.getvalue()))
        storage.channel_stats[connection.id] = 0
        write_channel(storage.chunk.bio, storage.channels[-1], storage.schemas)

    storage.add_connection = add_connection


def _load_yaml(text: str):
    """A metadata.yaml's content, with libyaml where PyYAML has it: a split rollover
    reads one and writes one, and ruamel's pure-Python safe loader took ten times as
    long (0.75 s against 0.04 s for a 5 kB file on a loaded 2-core machine)."""
    import yaml

    return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def _dump_yaml(data, stream) -> None:
    import yaml

    yaml.dump(data, stream, Dumper=getattr(yaml, "CSafeDumper", yaml.SafeDumper),
              default_flow_style=False, sort_keys=False, width=1000)


def check_output_folder(path) -> Path:
    """A new bag folder ``path``: it must not exist and its parent must be writable.

    Raises BagError naming the path otherwise; leaves nothing behind (the folder is
    tried: created and removed, :func:`drill_sim.io.paths.check_output_dir`).
    """
    from drill_sim.io.paths import OutputPathError, check_output_dir

    try:
        return check_output_dir(path, "bag folder")
    except OutputPathError as exc:
        raise BagError(str(exc)) from None


class BagWriter:
    """A recording folder written as splits of at most ``split_duration`` s of log time.

    ``add_topic(topic, msgtype)`` once per topic, then ``write(topic, t_ns, data)`` with
    serialized CDR bytes (e.g. from a raw subscription) or ``write_msg`` with a message
    object. Log times are in ns (the recorder's clock). When a message's log time is
    ``split_duration`` or more past the start of the current split, the split is closed
    (indexed, moved into the folder, metadata.yaml rewritten) and a new one begins.
    ``split_duration=None`` writes one split. ``compress=True`` zstd-compresses the MCAP
    chunks (readable by rosbags and by the mcap library).

    Always ``close()`` (or use as a context manager): an unclosed split has no index.
    """

    def __init__(self, path, split_duration: float | None = None, compress: bool = False,
                 store=None) -> None:
        if split_duration is not None and not (np.isfinite(split_duration)
                                               and split_duration > 0):
            raise BagError(f"split_duration = {split_duration!r} s: must be finite and > 0")
        self.path = check_output_folder(path)
        self.path.mkdir()
        self.split_ns = None if split_duration is None else int(split_duration * NS_PER_S)
        self.compress = compress
        self.store = typestore() if store is None else store
        self.topics: dict[str, str] = {}
        self.counts: dict[str, int] = {}
        self.closed_splits: list[dict] = []
        self._writer = None
        self._conns: dict[str, object] = {}
        self._ids: dict[str, int] = {}
        self._msgdefs: dict[str, tuple[str, str]] = {}
        self._fast = False
        self._split_start: int | None = None
        self._index = 0

    # context manager
    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def add_topic(self, topic: str, msgtype: str | None = None) -> None:
        """Add ``topic`` of ``msgtype``; by default its type in the topic table (a rig
        topic by its name or, namespaced, its last part; BagError for another topic)."""
        if msgtype is None:
            row = topics.find(topic)
            if row is None:
                raise BagError(f"topic {topic!r} is not in the topic table "
                               f"(drill_sim.io.topics): give its message type")
            msgtype = row.msgtype
        if topic in self.topics:
            if self.topics[topic] != msgtype:
                raise BagError(f"topic {topic!r} already added with type "
                               f"{self.topics[topic]!r}, not {msgtype!r}")
            return
        if msgtype not in self.store.types:
            raise BagError(f"topic {topic!r}: unknown message type {msgtype!r}")
        self.topics[topic] = msgtype
        self.counts[topic] = 0
        if msgtype not in self._msgdefs:   # generating these costs ms: once per type
            self._msgdefs[msgtype] = (self.store.generate_msgdef(msgtype, ros_version=2)[0],
                                      self.store.hash_rihs01(msgtype))
        if self._writer is not None:
            self._conns[topic] = self._add_connection(self._writer, topic)
            self._ids[topic] = self._conns[topic].id

    def _add_connection(self, writer, topic: str):
        msgtype = self.topics[topic]
        msgdef, rihs01 = self._msgdefs[msgtype]
        return writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01=rihs01,
                                     offered_qos_profiles=offered_qos(topic))

    def open(self) -> None:
        """Open the first split now (else the first write does; that takes a few ms)."""
        if self._writer is None:
            self._open_split()

    def _open_split(self) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

        split_dir = self.path / f"{self.path.name}_{self._index}"
        writer = Writer(split_dir, version=9, storage_plugin=StoragePlugin.MCAP)
        if self.compress:
            writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        writer.open()
        self._writer = writer
        st = writer.storage
        if type(st).__name__ == "McapWriter":
            _add_channel_with_type_hash(st)
        self._fast = (type(st).__name__ == "McapWriter"
                      and writer.compression_mode != CompressionMode.MESSAGE
                      and all(hasattr(st, a) for a in (
                          "chunk", "channel_stats", "message_start_time", "message_end_time",
                          "bio", "chunks", "compressor", "compression"))
                      and all(hasattr(st.chunk, a) for a in (
                          "bio", "msgs", "message_start_time", "message_end_time"))
                      and all(hasattr(writer, a) for a in ("counts", "min_timestamp",
                                                            "max_timestamp")))
        self._conns = {topic: self._add_connection(writer, topic) for topic in self.topics}
        self._ids = {topic: conn.id for topic, conn in self._conns.items()}
        # the pending chunk's message index: channel id, log time, offset per message
        self._cids: list[int] = []
        self._times: list[int] = []
        self._offsets: list[int] = []

    def _close_split(self) -> None:
        writer, self._writer = self._writer, None
        if writer is None:
            return
        if self._fast and writer.storage.chunk.bio.tell():
            self._close_chunk(writer)
        writer.close()
        split_dir = writer.path
        mcap = split_dir / f"{split_dir.name}.mcap"
        info = _load_yaml((split_dir / METADATA).read_text())["rosbag2_bagfile_information"]
        mcap.replace(self.path / mcap.name)
        shutil.rmtree(split_dir)
        self.closed_splits.append(info)
        self._index += 1
        self._split_start = None
        self._write_metadata()

    def _write_metadata(self) -> None:
        """metadata.yaml of the folder: the closed splits as one rosbag2 bag (version 9)."""
        splits = self.closed_splits
        topics: dict[str, dict] = {}
        for info in splits:
            for entry in info["topics_with_message_count"]:
                name = entry["topic_metadata"]["name"]
                if name in topics:
                    topics[name]["message_count"] += entry["message_count"]
                else:
                    topics[name] = {"topic_metadata": dict(entry["topic_metadata"]),
                                    "message_count": entry["message_count"]}
        files = [f for info in splits for f in info["files"]]
        counted = [f for f in files if f["message_count"]]
        if counted:
            start = min(f["starting_time"]["nanoseconds_since_epoch"] for f in counted)
            end = max(f["starting_time"]["nanoseconds_since_epoch"] + f["duration"]["nanoseconds"]
                      for f in counted)
        else:
            start = end = 0
        meta = {"rosbag2_bagfile_information": {
            "version": 9,
            "storage_identifier": "mcap",
            "relative_file_paths": [f["path"] for f in files],
            "duration": {"nanoseconds": end - start},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": sum(f["message_count"] for f in files),
            "topics_with_message_count": list(topics.values()),
            "compression_format": "",
            "compression_mode": "",
            "files": files,
            "custom_data": None,
            "ros_distro": ROS_DISTRO,
        }}
        tmp = self.path / (METADATA + ".tmp")
        with tmp.open("w") as fh:
            _dump_yaml(meta, fh)
        tmp.replace(self.path / METADATA)

    def write(self, topic: str, t_ns: int, data) -> None:
        """Write serialized CDR ``data`` on ``topic`` at log time ``t_ns`` (ns)."""
        self.write_batch(((topic, t_ns, data),))

    def write_batch(self, messages) -> None:
        """Write ``(topic, t_ns, data)`` messages in this order (as :meth:`write` each).

        With rosbags' MCAP storage (and no per-message compression) the records of the
        batch are laid out here, joined and written at once, and the chunk's message
        index is built with numpy when the chunk closes (:meth:`_close_chunk`): rosbags'
        own path costs several BytesIO writes per message and two per index entry. The
        records are the same as rosbags writes; the tests read them with rosbags and with
        the mcap library."""
        if self._writer is None:
            self._open_split()
        split_ns, pack = self.split_ns, _MCAP_MESSAGE.pack
        parts: list = []
        counts = self.counts
        for topic, t_ns, data in messages:
            t_ns = int(t_ns)
            if self._split_start is None:
                self._split_start = t_ns
            elif split_ns is not None and t_ns - self._split_start >= split_ns:
                self._flush(parts)
                parts = []
                self._close_split()
                self._open_split()
                self._split_start = t_ns
            try:
                cid = self._ids[topic]
            except KeyError:
                self._flush(parts)
                raise BagError(f"topic {topic!r} was not added to the bag") from None
            if t_ns < 0:
                t_ns = 0
            if self._fast:
                parts.append(pack(0x05, 22 + len(data), cid, 0, t_ns, t_ns))
                parts.append(data)
                self._cids.append(cid)
                self._times.append(t_ns)
            else:
                self._writer.write(self._conns[topic], t_ns, data)
            counts[topic] += 1
        self._flush(parts)

    def _flush(self, parts: list) -> None:
        """Append the records ``parts`` (header, data, header, data, ...) to the pending
        chunk, note their offsets, close the chunk once it holds _MCAP_CHUNK_SIZE bytes."""
        if not parts:
            return
        writer = self._writer
        bio = writer.storage.chunk.bio
        pos = bio.tell()
        offsets = self._offsets
        for k in range(0, len(parts), 2):
            offsets.append(pos)
            pos += 31 + len(parts[k + 1])     # a Message record: 31 bytes + data
        bio.write(b"".join(parts))
        times = self._times
        if bio.tell() > _MCAP_CHUNK_SIZE or (times and times[-1] - times[0] >= _CHUNK_MAX_NS):
            self._close_chunk(writer)

    def _close_chunk(self, writer) -> None:
        """Close the pending MCAP chunk of ``writer`` as rosbags' McapWriter.close_chunk
        does (Chunk record, one Message Index record per channel, the Chunk Index kept
        for the summary), with the message index of this writer's batches, and update the
        statistics rosbags writes on close (per channel counts, start and end times)."""
        st = writer.storage
        chunk = st.chunk
        cids = np.asarray(self._cids, dtype=np.int64)
        times = np.asarray(self._times, dtype=np.int64)
        offsets = np.asarray(self._offsets, dtype=np.int64)
        self._cids, self._times, self._offsets = [], [], []
        if times.size:
            start, end = int(times.min()), int(times.max())
            st.message_start_time = min(st.message_start_time, start)
            st.message_end_time = max(st.message_end_time, end)
            writer.min_timestamp = min(writer.min_timestamp, start)
            writer.max_timestamp = max(writer.max_timestamp, end)
        else:
            start, end = chunk.message_start_time, chunk.message_end_time
        raw = chunk.bio.getvalue()
        compressed = st.compressor(raw)
        comp = st.compression.encode()
        # with the CRC of the records: a damaged chunk is found (drill_sim.io.mcap_salvage)
        body = (struct.pack("<QQQI", start, end, len(raw), zlib.crc32(raw))
                + struct.pack("<I", len(comp)) + comp + struct.pack("<Q", len(compressed)))
        out = st.bio
        chunk_start = out.tell()
        out.write(struct.pack("<BQ", 0x06, len(body) + len(compressed)))
        out.write(body)
        out.write(compressed)
        chunk_end = out.tell()
        index_offsets = []
        _, first = np.unique(cids, return_index=True)
        for cid in cids[np.sort(first)].tolist():     # channels in order of appearance
            mine = cids == cid
            pairs = np.empty((int(mine.sum()), 2), dtype="<u8")
            pairs[:, 0] = times[mine]
            pairs[:, 1] = offsets[mine]
            index_offsets.append((cid, out.tell()))
            data = pairs.tobytes()
            out.write(struct.pack("<BQHI", 0x07, 6 + len(data), cid, len(data)))
            out.write(data)
            n = int(mine.sum())
            st.channel_stats[cid] += n
            writer.counts[cid] += n
        rec = BytesIO()
        rec.write(struct.pack("<QQQQI", start, end, chunk_start, chunk_end - chunk_start,
                              10 * len(index_offsets)))
        for cid, offset in index_offsets:
            rec.write(struct.pack("<HQ", cid, offset))
        rec.write(struct.pack("<Q", out.tell() - chunk_end))
        rec.write(struct.pack("<I", len(comp)) + comp)
        rec.write(struct.pack("<QQ", len(compressed), len(raw)))
        st.chunks.append(rec)
        st.chunk = type(chunk)(2**63 - 1, 0, BytesIO(), defaultdict(list))
        out.flush()          # to the kernel: a SIGKILL of this process cannot lose it

    def write_msg(self, topic: str, t_ns: int, msg) -> None:
        """Serialize ``msg`` (a rosbags message of the topic's type) and write it."""
        self.write(topic, t_ns, self.store.serialize_cdr(msg, self.topics[topic]))

    def close(self) -> None:
        """Close the current split (index, metadata); an empty recording gets one split."""
        if self._writer is None and not self.closed_splits:
            self._open_split()
        self._close_split()


# --- reading --------------------------------------------------------------------------

@dataclass
class Bag:
    """All messages of a recording, in log-time order (see :func:`open_bag`).

    topics: topic -> message type. counts: topic -> number of readable messages.
    notes: what was unindexed/truncated and how much of it was recovered (empty for a
    cleanly closed recording). files: the MCAP files read.
    """

    path: Path
    topics: dict[str, str]
    counts: dict[str, int]
    files: list[Path]
    notes: list[str] = field(default_factory=list)
    _indexed: list[Path] = field(default_factory=list, repr=False)
    _recovered: list[tuple[int, str, bytes]] = field(default_factory=list, repr=False)
    _store: object = field(default=None, repr=False)

    @property
    def store(self):
        return self._store

    @property
    def recovered(self) -> bool:
        return bool(self.notes)

    def messages(self, topics: Iterable[str] | None = None
                 ) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, msgtype, log_time_ns, cdr_bytes) of every message, by log time."""
        wanted = None if topics is None else set(topics)
        streams = []
        if self._indexed:
            streams.append(self._indexed_messages(wanted))
        if self._recovered:
            streams.append((t, topic, data) for t, topic, data in self._recovered
                           if wanted is None or topic in wanted)
        for t, topic, data in heapq.merge(*streams, key=lambda m: m[0]):
            yield topic, self.topics[topic], t, data

    def _indexed_messages(self, wanted):
        from rosbags.highlevel import AnyReader

        try:
            with AnyReader([self.path]) as reader:
                conns = [c for c in reader.connections if wanted is None or c.topic in wanted]
                if not conns:
                    return
                for conn, t, data in reader.messages(connections=conns):
                    yield t, conn.topic, bytes(data)
        except Exception as err:  # noqa: BLE001 -- a reader error mid-file is bad input
            raise BagError(f"bag {str(self.path)!r}: reading failed: {err}") from err

    def decode(self, data: bytes, msgtype: str):
        return self._store.deserialize_cdr(data, msgtype)

    def decoded(self, topics: Iterable[str] | None = None):
        """(topic, log_time_ns, message) for the given topics, by log time."""
        for topic, msgtype, t, data in self.messages(topics):
            yield topic, t, self._store.deserialize_cdr(data, msgtype)


def _listed_files(path: Path) -> dict[Path, int] | None:
    """Files listed in metadata.yaml with their message counts (None without metadata)."""
    meta = path / METADATA
    if not meta.is_file():
        return None
    try:
        info = _load_yaml(meta.read_text())["rosbag2_bagfile_information"]
        counts = {Path(f["path"]).name: int(f.get("message_count", -1))
                  for f in info.get("files") or []}
        return {path / Path(p).name: counts.get(Path(p).name, -1)
                for p in info["relative_file_paths"]}
    except Exception as err:  # noqa: BLE001
        raise BagError(f"bag {str(path)!r}: unreadable {METADATA}: {err}") from err


def _recover_mcap(file: Path, store) -> tuple[list[tuple[int, str, bytes]], dict[str, str], str]:
    """Read an unindexed or truncated MCAP front to back as far as it is intact.

    Returns (messages as (log_ns, topic, data), topic -> type, how it ended).
    """
    from rosbags.typesys import get_types_from_msg

    from drill_sim.io.mcap_salvage import salvage

    try:
        s = salvage(file)
    except OSError as err:
        return [], {}, f"unreadable ({err.strerror})"
    for name, encoding, data in s.schemas.values():
        if name not in store.types and encoding == "ros2msg":
            try:
                store.register(get_types_from_msg(data.decode(), name))
            except Exception:  # noqa: BLE001 -- unknown type: keep raw bytes
                pass
    topic_of = {cid: topic for cid, (topic, _, _) in s.channels.items()}
    msgs = [(t, topic_of[cid], data) for t, cid, data in s.messages if cid in topic_of]
    skipped = "; ".join(str(k) for k in s.skipped)
    if s.complete and not s.skipped:
        ended = "complete"
    elif s.complete:
        ended = f"has damaged regions, skipped: {skipped}"
    else:
        ended = "truncated (no footer" + (f"; skipped {skipped}" if skipped else "") + ")"
    return msgs, s.topic_types(), ended


def _mcap_files(path: Path) -> list[Path]:
    """MCAP files in the folder and in unfinished split folders one level down."""
    files = sorted(path.glob("*.mcap"))
    files += sorted(p for p in path.glob("*/*.mcap") if p.is_file())
    return files


def open_bag(path) -> Bag:
    """Open a recording folder (see the module docstring) for reading.

    The splits listed in metadata.yaml are read with rosbags' AnyReader. MCAP files it
    cannot read -- not listed (a split that was being written when the recorder was
    killed), unindexed or truncated -- are read sequentially as far as they are intact;
    ``Bag.notes`` says per file how many messages were recovered, and a
    :class:`BagRecoveryWarning` is issued. BagError if the folder does not exist, holds no
    MCAP file, or nothing in it is readable.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f"bag {str(path)!r} does not exist")
    if path.is_file():
        raise BagError(f"bag {str(path)!r} is a file; give the bag folder (the one with "
                       f"{METADATA} and the .mcap splits)")
    store = typestore()
    listed = _listed_files(path)
    all_files = _mcap_files(path)
    if not all_files and not listed:
        raise BagError(f"bag {str(path)!r}: no {METADATA} and no .mcap file in it; not a bag")
    notes: list[str] = []
    topics: dict[str, str] = {}
    counts: dict[str, int] = {}
    indexed: list[Path] = []
    damaged: dict = {}
    if listed is not None:
        missing = [p for p in listed if not p.is_file()]
        if missing:
            notes.append(f"files listed in {METADATA} are missing: "
                         + ", ".join(p.name for p in missing))
        else:
            from drill_sim.io.mcap_salvage import check

            damaged = {p: check(p) for p in listed}
            damaged = {p: d for p, d in damaged.items() if d}
        if listed is not None and not missing and damaged:
            notes.append("damaged split(s) " + ", ".join(p.name for p in damaged)
                         + ": reading every file record by record, skipping what is damaged")
        elif listed is not None and not missing:
            try:
                from rosbags.highlevel import AnyReader

                with AnyReader([path]) as reader:
                    for conn in reader.connections:
                        topics[conn.topic] = conn.msgtype
                        counts[conn.topic] = counts.get(conn.topic, 0) + conn.msgcount
                indexed = list(listed)
            except Exception as err:  # noqa: BLE001 -- unreadable index: recover below
                notes.append(f"rosbags could not open the bag ({err}); reading its files "
                             f"sequentially instead")
                topics.clear()
                counts.clear()
    else:
        notes.append(f"no {METADATA} (the recording was not closed)")
    to_recover = [p for p in all_files if p not in indexed]
    recovered: list[tuple[int, str, bytes]] = []
    for file in to_recover:
        msgs, types, ended = _recover_mcap(file, store)
        for topic, msgtype in types.items():
            if topic in topics and topics[topic] != msgtype:
                raise BagError(f"bag {str(path)!r}: topic {topic!r} has type {topics[topic]!r} "
                               f"in one file and {msgtype!r} in {file.name}")
            topics[topic] = msgtype
        for _, topic, _ in msgs:
            counts[topic] = counts.get(topic, 0) + 1
        recovered.extend(msgs)
        expected = listed.get(file, -1) if listed else -1
        if ended == "complete" and (expected < 0 or expected == len(msgs)):
            continue        # intact, only read sequentially
        span = (f", log time {msgs[0][0] / NS_PER_S:.3f} .. {msgs[-1][0] / NS_PER_S:.3f} s"
                if msgs else "")
        of = f" of {expected} listed" if expected >= 0 else ""
        state = "unfinished split" if file.parent != path else "split"
        lost = ("no message lost" if expected == len(msgs)
                else "the rest of it is lost")
        notes.append(f"{state} {file.relative_to(path)} {ended}: recovered {len(msgs)}{of} "
                     f"messages{span}; {lost}")
    recovered.sort(key=lambda m: m[0])
    if not indexed and not recovered:
        raise BagError(f"bag {str(path)!r}: no readable messages ({'; '.join(notes)})")
    bag = Bag(path=path, topics=topics, counts=counts, files=indexed + to_recover,
              notes=notes, _indexed=indexed, _recovered=recovered, _store=store)
    if notes:
        warnings.warn(f"bag {str(path)!r}: " + "; ".join(notes), BagRecoveryWarning,
                      stacklevel=2)
    return bag


# --- the rig's record -----------------------------------------------------------------

@dataclass
class RigRecord:
    """The rig's signals from a bag, on the time base of joint_states (SI units).

    t: s, header stamps of joint_states (simulation time).
    u: V, applied voltage at t (zero-order hold of applied_voltage, else of motor_voltage,
        0 V before the first command).
    theta_u, theta_l: rad, encoder angles (quantised) from joint_states.
    x0, y0: m, LVDT readings at t (latest sample at or before t), None if not recorded.
    brake_force: N at t, None if not recorded.
    omega_u, omega_l: rad/s from joint_states_filtered at t, None if not recorded.
    r: m, radial displacement from lateral_filtered at t, None if not recorded.
    The optional streams are NaN at times they do not cover: before their first sample,
    and in gaps longer than 2.5 of their median sample intervals (a topic that lost
    messages, or started later than joint_states).
    notes: what was recovered from an unclosed or truncated bag (empty if it was clean).
    """

    t: np.ndarray
    u: np.ndarray
    theta_u: np.ndarray
    theta_l: np.ndarray
    x0: np.ndarray | None = None
    y0: np.ndarray | None = None
    brake_force: np.ndarray | None = None
    omega_u: np.ndarray | None = None
    omega_l: np.ndarray | None = None
    r: np.ndarray | None = None
    notes: tuple[str, ...] = ()


def _hold(t_src: np.ndarray, v_src: np.ndarray, t: np.ndarray, before=None,
          max_gap: float | None = None) -> np.ndarray:
    """Zero-order hold of samples (t_src, v_src) at times t (latest sample at or before t).

    Before the first sample: ``before`` if given, else the first sample's value.
    ``max_gap`` (s): NaN where the latest sample is older than this, and before the
    first sample -- for sampled streams, so a gap is not hidden by the hold.
    """
    order = np.argsort(t_src, kind="stable")
    t_src, v_src = t_src[order], v_src[order]
    idx = np.searchsorted(t_src, t, side="right") - 1
    out = v_src[np.clip(idx, 0, None)].astype(float)
    if max_gap is not None:
        out[(idx < 0) | (t - t_src[np.clip(idx, 0, None)] > max_gap)] = np.nan
    elif before is not None:
        out[idx < 0] = before
    return out


def _stream_gap(t_src: np.ndarray) -> float:
    """Gap (s) beyond which a sampled stream counts as missing: 2.5 median intervals."""
    if t_src.size < 2:
        return np.inf
    return 2.5 * float(np.median(np.diff(np.sort(t_src))))


def _align(o: int, n: int) -> int:
    return o + (-o) % n


def _u32(data, o: int) -> int:
    return struct.unpack_from("<I", data, 4 + o)[0]


def _skip_header(data) -> int:
    """Payload offset after std_msgs/Header (stamp, frame_id) in little-endian CDR."""
    return 12 + _u32(data, 8)


def _float64_offsets(data, msgtype: str, fields) -> list[int] | None:
    """Payload offsets of the float64 ``fields`` of one CDR message (None: unsupported).

    fields: "stamp" (two offsets: int32 sec, uint32 nanosec), "data", "vector.x|y",
    "wrench.force.x", or ("position"|"velocity"|"effort", index) of a JointState.
    """
    offsets: list[int] = []
    if msgtype == "std_msgs/msg/Float64":
        named = {"data": 0}
    elif msgtype in ("geometry_msgs/msg/Vector3Stamped", "geometry_msgs/msg/WrenchStamped"):
        o = _align(_skip_header(data), 8)
        named = ({"vector.x": o, "vector.y": o + 8, "vector.z": o + 16}
                 if msgtype.endswith("Vector3Stamped")
                 else {"wrench.force.x": o, "wrench.torque.z": o + 40})
    elif msgtype == "sensor_msgs/msg/JointState":
        o = _align(_skip_header(data), 4)
        n, o = _u32(data, o), o + 4
        for _ in range(n):
            o = _align(o, 4)
            o += 4 + _u32(data, o)
        named = {}
        for seq in ("position", "velocity", "effort"):
            o = _align(o, 4)
            n, o = _u32(data, o), o + 4
            if n:
                o = _align(o, 8)
            named.update({(seq, k): o + 8 * k for k in range(n)})
            o += 8 * n
    else:
        return None
    for f in fields:
        if f == "stamp":
            offsets += [0, 4]
        elif f in named:
            offsets.append(named[f])
        else:
            return None
    return offsets


def _field_value(msg, f):
    if f == "stamp":
        return stamp_seconds(msg.header.stamp)
    if isinstance(f, tuple):
        return getattr(msg, f[0])[f[1]]
    for part in f.split("."):
        msg = getattr(msg, part)
    return msg


def _columns(store, msgtype: str, datas: list, fields, topic: str = "") -> np.ndarray:
    """(n, len(fields)) float array of the fields of n serialized messages.

    Fast path: when every message has the same length and is little-endian CDR, the
    fields sit at the same byte offsets in each; they are read with numpy from one
    buffer, and checked against rosbags' decoding of the first and last message.
    Otherwise (or if that check fails) every message is decoded with rosbags.
    """
    n = len(datas)
    lengths = {len(d) for d in datas}
    fast = None
    if len(lengths) == 1 and all(d[1] == 1 for d in (datas[0], datas[-1])):
        try:
            offs = _float64_offsets(datas[0], msgtype, fields)
        except struct.error:
            offs = None
        if offs is not None:
            buf = np.frombuffer(b"".join(bytes(d) for d in datas), dtype=np.uint8)
            buf = buf.reshape(n, lengths.pop())
            if np.all(buf[:, 1] == 1):
                out, k = np.empty((n, len(fields))), 0
                for j, f in enumerate(fields):
                    if f == "stamp":
                        sec = buf[:, 4 + offs[k]:8 + offs[k]].copy().view("<i4")[:, 0]
                        nsec = buf[:, 8 + offs[k]:12 + offs[k]].copy().view("<u4")[:, 0]
                        out[:, j] = sec + nsec * 1e-9
                        k += 2
                    else:
                        out[:, j] = buf[:, 4 + offs[k]:12 + offs[k]].copy().view("<f8")[:, 0]
                        k += 1
                fast = out
    if fast is not None:
        for i in (0, n - 1):
            msg = store.deserialize_cdr(datas[i], msgtype)
            if [_field_value(msg, f) for f in fields] != fast[i].tolist():
                fast = None
                break
    if fast is not None:
        return fast
    rows = []
    for i, d in enumerate(datas):
        try:
            msg = store.deserialize_cdr(d, msgtype)
        except Exception as err:  # noqa: BLE001 -- a corrupt message is bad input
            raise BagError(f"topic {topic!r}: message {i} is not a valid {msgtype}: "
                           f"{err}") from None
        try:
            rows.append([_field_value(msg, f) for f in fields])
        except IndexError:
            rows.append([np.nan] * len(fields))    # e.g. a JointState without velocities
    return np.asarray(rows, dtype=float).reshape(n, len(fields))


def _joint_index(names, wanted: str, topic: str) -> int:
    try:
        return list(names).index(wanted)
    except ValueError:
        raise BagError(f"topic {topic!r}: no joint {wanted!r} in names {list(names)!r}") from None


# The record from the topic table: the time base gives t and its own record fields, the
# voltages (no header) give u, every other topic with record fields is a sampled stream
# held on t. A new signal in the record is a Field(record=...) of its topic's row and a
# RigRecord attribute.
#: the record's time base: its header stamps are t (simulation time)
_TIME_BASE = topics.JOINT_STATES
#: u from the first of these that has messages: what the amplifier applied, else what
#: was sent to it
_VOLTAGES = (topics.APPLIED_VOLTAGE, topics.MOTOR_VOLTAGE)
#: the sampled streams, in table order
_STREAMS = tuple(row.name for row in topics.TOPICS_TABLE
                 if row.name not in (_TIME_BASE, *_VOLTAGES)
                 and any(f.record for f in row.fields))


#: the columns of a topic without messages
_NO_MESSAGES = np.empty((0, 3))


def _rig_names(namespace: str) -> dict[str, str]:
    """The absolute topic in ``namespace`` of every rig topic of the table (the nodes'
    private topics aside), by table name."""
    return {row.name: topic_name(row.name, namespace) for row in topics.TOPICS_TABLE
            if not row.private}


def _record_fields(key: str, msgtype: str | None = None) -> list[topics.Field]:
    """The record fields of row ``key``, as a bag holding it as ``msgtype`` (default:
    the row's type; an older one of :attr:`~drill_sim.io.topics.Topic.legacy`) has them."""
    row = topics.TOPICS[key]
    return [f for f in row.fields_of(msgtype or row.msgtype) if f.record]


def _check_topics(bag: Bag, path, name: dict[str, str]) -> None:
    """BagError unless the bag has the time base and a voltage, and every rig topic in it
    has the table's message type."""
    js, volts = name[_TIME_BASE], [name[v] for v in _VOLTAGES]
    missing = [js] if js not in bag.topics else []
    if not any(v in bag.topics for v in volts):
        missing.append(" or ".join(volts))
    if missing:
        raise BagError(f"bag {str(path)!r}: missing topic(s) {', '.join(missing)}; "
                       f"it has {sorted(bag.topics) or 'no topics'}")
    expected = {topic: topics.TOPICS[key].msgtypes() for key, topic in name.items()}
    for topic, msgtype in bag.topics.items():
        if topic in expected and msgtype not in expected[topic]:
            raise BagError(f"bag {str(path)!r}: topic {topic!r} has type "
                           f"{msgtype!r}, expected {' or '.join(map(repr, expected[topic]))}")


def _take_messages(bag: Bag, wanted: list[str], js: str, volts: list[str]):
    """The serialized messages of the ``wanted`` topics, as topic -> (log times in ns,
    datas), and per voltage topic the index of the joint_states message received just
    before each of its messages (-1: none)."""
    raw: dict[str, tuple[list, list]] = {topic: ([], []) for topic in wanted}
    after_js: dict[str, list[int]] = {topic: [] for topic in volts}
    n_js = 0
    for topic, _, log_ns, data in bag.messages(wanted):
        raw[topic][0].append(log_ns)
        raw[topic][1].append(data)
        if topic == js:
            n_js += 1
        elif topic in after_js:
            after_js[topic].append(n_js - 1)
    return raw, after_js


def _field_columns(store, key: str, topic: str, datas: list, stamp: bool = True,
                   msgtype: str | None = None) -> np.ndarray:
    """(n, k) array of the record fields of row ``key`` in the n messages ``datas`` of
    ``topic`` (of ``msgtype``, default the row's), after the header stamp (s) if
    ``stamp``; (0, 3) without messages. The joints of a JointState field are looked up in
    the names of the first message."""
    if not datas:
        return _NO_MESSAGES
    msgtype = msgtype or topics.TOPICS[key].msgtype
    paths = [f.path for f in _record_fields(key, msgtype)]
    if any(isinstance(p, tuple) for p in paths):
        names = store.deserialize_cdr(datas[0], msgtype).name
        paths = [(p[0], _joint_index(names, p[1], topic)) if isinstance(p, tuple) else p
                 for p in paths]
    return _columns(store, msgtype, datas, ["stamp", *paths] if stamp else paths, topic)


class _TimeBase:
    """joint_states as the record's clock: ``received`` its stamps (s) in the order they
    were written, ``t`` sorted (``order`` sorts them), and the map from log time to
    stamp time (the identity under simulated time; wall -> simulated time otherwise)."""

    def __init__(self, stamps: np.ndarray, log_ns: list[int]) -> None:
        self.received = stamps
        self.order = np.argsort(stamps, kind="stable")
        self.t = stamps[self.order]
        log_s = np.asarray(log_ns, dtype=float)[self.order] / NS_PER_S
        lo = np.argsort(log_s, kind="stable")
        self._log, self._stamp = log_s[lo], self.t[lo]
        self.same_base = (log_s.size < 2
                          or float(np.median(np.abs(log_s - self.t))) < SAME_TIME_BASE_S)

    def on_stamp_time(self, log_t: np.ndarray) -> np.ndarray:
        if self.same_base:
            return log_t
        # extrapolate beyond the joint_states span at unit slope
        inside = np.clip(log_t, self._log[0], self._log[-1])
        return np.interp(inside, self._log, self._stamp) + (log_t - inside)

    def voltage_times(self, log_ns: list[int], after_js: list[int], delay: float
                      ) -> np.ndarray:
        """Stamp time of each voltage message: the stamp of the joint_states message
        received just before it (the plant publishes applied_voltage right after the
        joint_states of the same tick), plus ``delay``; from the log time where there is
        none, or where that is more than VOLTAGE_MATCH_S later (a gap in joint_states).
        The log time alone is as coarse as the /clock period under simulated time."""
        by_log = self.on_stamp_time(np.asarray(log_ns, dtype=float) / NS_PER_S)
        idx = np.asarray(after_js, dtype=int)
        by_js = np.where(idx >= 0, self.received[np.clip(idx, 0, None)] + delay, by_log)
        return np.where(by_log - by_js > VOLTAGE_MATCH_S, by_log, by_js)


def _voltage(path, store, base: _TimeBase, raw: dict, after_js: dict, volts: list[str]
             ) -> np.ndarray:
    """u at base.t: a zero-order hold of applied_voltage; else of motor_voltage, 0 V
    before the first command."""
    applied, commanded = volts
    values = _field_columns(store, _VOLTAGES[0], applied, raw[applied][1], stamp=False)
    if values.size:
        times = base.voltage_times(raw[applied][0], after_js[applied], 0.0)
        return _hold(times, values[:, 0], base.t)
    values = _field_columns(store, _VOLTAGES[1], commanded, raw[commanded][1], stamp=False)
    if values.size:
        # a command received after the stamp-t tick is applied from the next tick on
        times = base.voltage_times(raw[commanded][0], after_js[commanded], 1e-9)
        return _hold(times, values[:, 0], base.t, before=0.0)
    raise BagError(f"bag {str(path)!r}: topics {volts} have no readable messages")


def _applied_effort(store, topic: str, datas: list) -> np.ndarray | None:
    """The voltage applied at each joint_states tick from its effort of upper_disc (the
    plant's layout since the closed-loop interface), in the order written; None for
    bags without it (older plants, other publishers): then u comes from the voltages."""
    msgtype = topics.TOPICS[_TIME_BASE].msgtype
    first = store.deserialize_cdr(datas[0], msgtype)
    try:
        i = list(first.name).index(topics.JOINTS[0])
    except ValueError:
        return None
    if len(first.effort) <= i:
        return None
    u = _columns(store, msgtype, datas, [("effort", i)], topic)[:, 0]
    return None if np.isnan(u).any() else u


def _held_streams(store, base: _TimeBase, raw: dict, name: dict[str, str],
                  types: dict[str, str]) -> dict:
    """The record fields of the sampled streams at base.t (RigRecord attribute -> array,
    None where a stream has no messages), NaN where a stream does not cover t. ``types``:
    the bag's message type of each topic (an old bag may hold a legacy one)."""
    out: dict[str, np.ndarray | None] = {}
    for key in _STREAMS:
        topic = name[key]
        msgtype = types.get(topic)
        a = _field_columns(store, key, topic, raw[topic][1], msgtype=msgtype)
        gap = _stream_gap(a[:, 0]) if a.size else None
        for j, f in enumerate(_record_fields(key, msgtype), start=1):
            out[f.record] = (_hold(a[:, 0], a[:, j], base.t, max_gap=gap) if a.size
                             else None)
    return out


def read_record(path, namespace: str = "") -> RigRecord:
    """The rig's record from a bag folder (see :class:`RigRecord`).

    Needs joint_states and applied_voltage or motor_voltage in ``namespace``; BagError
    names the missing topics (and lists the ones present). u is the effort of
    ``upper_disc`` in joint_states (the voltage applied at that tick) where the plant
    wrote it; in older bags it comes from the voltages. The voltages have no header:
    each is placed at the stamp of the joint_states message received just before it
    (see VOLTAGE_MATCH_S), else via its log time mapped through the log times of
    joint_states, so the record is right whether the recorder ran on simulated or wall
    time. Which topic fills which attribute is the topic table's (Field.record).
    """
    bag = open_bag(path)
    name = _rig_names(namespace)
    _check_topics(bag, path, name)
    js, volts = name[_TIME_BASE], [name[v] for v in _VOLTAGES]
    raw, after_js = _take_messages(bag, [js, *volts, *(name[s] for s in _STREAMS)], js,
                                   volts)
    store = bag.store
    stamped = _field_columns(store, _TIME_BASE, js, raw[js][1])
    if not stamped.size:
        raise BagError(f"bag {str(path)!r}: topic {js!r} has no readable messages")
    base = _TimeBase(stamped[:, 0], raw[js][0])
    own = {f.record: stamped[base.order, j]
           for j, f in enumerate(_record_fields(_TIME_BASE), start=1)}
    u = _applied_effort(store, js, raw[js][1])
    u = u[base.order] if u is not None else _voltage(path, store, base, raw, after_js, volts)
    return RigRecord(t=base.t, u=u, **own,
                     **_held_streams(store, base, raw, name, bag.topics),
                     notes=tuple(bag.notes))


def read_events(path, namespace: str = "") -> list[dict]:
    """The experiment's step events in the bag (JSON objects of ``<ns>/experiment_event``,
    in log-time order); [] if the topic was not recorded. BagError on a malformed one."""
    import json

    bag = open_bag(path)
    topic = topic_name(topics.EXPERIMENT_EVENT, namespace)
    if topic not in bag.topics:
        return []
    events = []
    for _, log_ns, msg in bag.decoded([topic]):
        try:
            ev = json.loads(msg.data)
        except ValueError as err:
            raise BagError(f"bag {str(path)!r}: {topic} at log time {log_ns / NS_PER_S:.3f} s "
                           f"is not JSON: {msg.data[:80]!r} ({err})") from None
        if isinstance(ev, dict):
            events.append(ev)
    return events


def write_record(path, record: RigRecord, namespace: str = "",
                 split_duration: float | None = None, compress: bool = True,
                 clock_period: float | None = None) -> dict[str, int]:
    """Write a :class:`RigRecord` as the rig's topics into a new recording folder.

    Log time = the sample time (as a recorder on simulated time writes it). joint_states
    carries theta_u, theta_l; applied_voltage is written at the first sample and at every
    change of u; the optional signals go to lateral_displacement, brake_force,
    joint_states_filtered (velocities) and lateral_filtered (x0, y0 and r; x0/y0 are
    the record's LVDT readings, NaN if absent). ``clock_period`` (s) adds /clock.
    Returns the message count per topic.
    """
    t = np.asarray(record.t, dtype=float)
    n = t.size
    for fname in ("u", "theta_u", "theta_l", "x0", "y0", "brake_force", "omega_u", "omega_l",
                  "r"):
        v = getattr(record, fname)
        if v is not None and np.shape(v) != (n,):
            raise BagError(f"record.{fname} has shape {np.shape(v)}, t has ({n},)")
    if (record.omega_u is None) != (record.omega_l is None):
        raise BagError("record.omega_u and record.omega_l must both be given or both None")
    if (record.x0 is None) != (record.y0 is None):
        raise BagError("record.x0 and record.y0 must both be given or both None")
    name = _rig_names(namespace)
    used = [topics.JOINT_STATES, topics.APPLIED_VOLTAGE]
    if record.x0 is not None:
        used.append(topics.LATERAL_DISPLACEMENT)
    if record.brake_force is not None:
        used.append(topics.BRAKE_FORCE)
    if record.omega_l is not None:
        used.append(topics.JOINT_STATES_FILTERED)
    if record.r is not None:
        used.append(topics.LATERAL_FILTERED)
    if clock_period is not None:
        used.append(topics.CLOCK)
    u = np.asarray(record.u, dtype=float)
    changes = np.flatnonzero(np.r_[True, u[1:] != u[:-1]])
    next_clock = t[0] if n else 0.0
    frame = {key: topics.TOPICS[key].layout.frame_id for key in used
             if topics.TOPICS[key].layout is not None}
    with BagWriter(path, split_duration=split_duration, compress=compress) as bag:
        store = bag.store
        for key in used:
            bag.add_topic(name[key], topics.TOPICS[key].msgtype)
        change_set = set(changes.tolist())
        for k in range(n):
            tk = float(t[k])
            ns = int(round(tk * NS_PER_S))
            if clock_period is not None and tk >= next_clock:
                bag.write_msg(name[topics.CLOCK], ns, clock(store, tk))
                next_clock = tk + clock_period
            bag.write_msg(name[topics.JOINT_STATES], ns, joint_state(
                store, tk, topics.JOINTS, (record.theta_u[k], record.theta_l[k]),
                effort=(u[k], 0.0), frame_id=frame[topics.JOINT_STATES]))   # as the plant
            if k in change_set:     # after joint_states of the same tick, as the plant
                bag.write_msg(name[topics.APPLIED_VOLTAGE], ns, float64(store, u[k]))
            if record.x0 is not None:
                bag.write_msg(name[topics.LATERAL_DISPLACEMENT], ns, vector3_stamped(
                    store, tk, record.x0[k], record.y0[k],
                    frame_id=frame[topics.LATERAL_DISPLACEMENT]))
            if record.brake_force is not None:
                bag.write_msg(name[topics.BRAKE_FORCE], ns, wrench_stamped(
                    store, tk, record.brake_force[k], record.brake_force[k] * R_BRAKE,
                    frame_id=frame[topics.BRAKE_FORCE]))
            if record.omega_l is not None:
                bag.write_msg(name[topics.JOINT_STATES_FILTERED], ns, joint_state(
                    store, tk, topics.JOINTS, (record.theta_u[k], record.theta_l[k]),
                    (record.omega_u[k], record.omega_l[k]),
                    frame_id=frame[topics.JOINT_STATES_FILTERED]))
            if record.r is not None:
                x0 = record.x0[k] if record.x0 is not None else np.nan
                y0 = record.y0[k] if record.y0 is not None else np.nan
                bag.write_msg(name[topics.LATERAL_FILTERED], ns, vector3_stamped(
                    store, tk, x0, y0, record.r[k], frame_id=frame[topics.LATERAL_FILTERED]))
        counts = dict(bag.counts)
    return counts


__all__ = ["BagError", "BagRecoveryWarning", "BagWriter", "Bag", "RigRecord",
           "open_bag", "read_record", "read_events", "write_record", "check_output_folder",
           "topic_name", "typestore", "offered_qos", "ROS_DISTRO"]
