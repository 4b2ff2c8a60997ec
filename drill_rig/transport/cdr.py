"""Serialized CDR of the rig's fixed-layout messages, without rclpy's (de)serialisation.

The plant and the filter publish several messages per 1 ms sample; building rclpy message
objects costs tens of microseconds each. Here a message of a fixed layout (a header stamp,
a fixed frame_id, fixed joint names, float64 arrays of fixed lengths) is a byte template:
:class:`Template` fills the stamps and values of a whole batch with numpy and cuts it into
one ``bytes`` per message, which ``Publisher.publish`` sends as it is (``publish_raw``).
The decoders read the messages the rig publishes (``raw=True`` subscriptions, bag records).

Wire format (XCDR1 "plain CDR", what Fast DDS and ``rclpy.serialization`` use): a 4-byte
encapsulation header (0x00 0x01 = little endian, 0x00 0x00 = big endian, two option
bytes), then the fields, each aligned to its size relative to the end of that header; a
string is a uint32 length that counts the terminating NUL, the characters and the NUL; a
sequence is a uint32 count and its elements. No rclpy import here: bag readers share it.

:func:`template` gives the template of a topic from its row of the topic table
(``drill_sim.io.topics``, :attr:`~drill_sim.io.topics.Topic.layout`); a new layout is
one entry of :data:`CODECS`.
"""

from __future__ import annotations

import functools
import struct
from dataclasses import dataclass

import numpy as np

from drill_sim.io import topics

ENCAPSULATION_LE = b"\x00\x01\x00\x00"
_HEAD = 4   # the encapsulation header; alignment counts from its end


class CdrError(ValueError):
    """A serialized message that does not have the layout it should."""


# ---------------------------------------------------------------------- encoding
class _Writer:
    """Lays out a little-endian message and records where the variable slots are."""

    def __init__(self):
        self.buf = bytearray(ENCAPSULATION_LE)
        self.slots: list[tuple[str, str, int, tuple]] = []   # name, numpy format, offset
        self.padding: list[int] = []

    def align(self, n: int) -> None:
        pad = -(len(self.buf) - _HEAD) % n
        self.padding += range(len(self.buf), len(self.buf) + pad)
        self.buf += b"\x00" * pad

    def slot(self, name: str, fmt: str, size: int, shape: tuple = ()) -> None:
        self.align(size)
        self.slots.append((name, fmt, len(self.buf), shape))
        self.buf += b"\x00" * (size * (int(np.prod(shape)) if shape else 1))

    def uint32(self, value: int) -> None:
        self.align(4)
        self.buf += struct.pack("<I", value)

    def string(self, text: str) -> None:
        data = text.encode("utf-8")
        self.uint32(len(data) + 1)
        self.buf += data + b"\x00"

    def header(self, frame_id: str) -> None:
        self.slot("sec", "<i4", 4)
        self.slot("nanosec", "<u4", 4)
        self.string(frame_id)

    def doubles(self, name: str, n: int) -> None:
        """A float64 sequence of fixed length ``n`` (count, then the values)."""
        self.uint32(n)
        if n:
            self.slot(name, "<f8", 8, (n,))


class Template:
    """Byte template of one fixed-layout message type; see the module docstring."""

    def __init__(self, writer: _Writer):
        self.bytes = bytes(writer.buf)
        self.size = len(self.bytes)
        self.fields = tuple(name for name, *_ in writer.slots)
        #: offsets of the alignment bytes (zero here; rclpy leaves them uninitialised)
        self.padding = tuple(writer.padding)
        # decode_fixed: the bytes that are neither slots nor padding, and one struct
        var = np.zeros(self.size, bool)
        var[list(self.padding)] = True
        fmt, pos = "<", 0
        for _, nfmt, offset, shape in writer.slots:
            n = int(np.prod(shape)) if shape else 1
            size = np.dtype(nfmt).itemsize
            var[offset:offset + size * n] = True
            fmt += f"{offset - pos}x{n}{np.dtype(nfmt).char}"
            pos = offset + size * n
        self._struct = struct.Struct(fmt + f"{self.size - pos}x")
        # encode_one: a packer per slot (offset, struct, number of values)
        self._packers = {name: (offset, struct.Struct(
                             f"<{int(np.prod(shape)) if shape else 1}{np.dtype(nfmt).char}"),
                             int(np.prod(shape)) if shape else 1)
                         for name, nfmt, offset, shape in writer.slots}
        edges = np.flatnonzero(np.diff(np.concatenate(([True], var, [True])).astype(int)))
        self._fixed = [(int(a), int(b), self.bytes[a:b]) for a, b in zip(edges[::2], edges[1::2])]
        self.dtype = np.dtype({
            "names": list(self.fields),
            "formats": [(fmt, shape) if shape else fmt for _, fmt, _, shape in writer.slots],
            "offsets": [offset for _, _, offset, _ in writer.slots],
            "itemsize": self.size})

    def decode_fixed(self, data) -> tuple | None:
        """The slot values (flat, in field order) of a little-endian message of exactly
        this layout, or None if ``data`` has another (then use a ``decode_*``).

        Bytes past the template's end are ignored (rclpy's buffers can be longer)."""
        if len(data) < self.size:
            return None
        for a, b, seg in self._fixed:
            if data[a:b] != seg:
                return None
        return self._struct.unpack_from(data)

    def decode_block(self, datas) -> np.ndarray | None:
        """The messages ``datas`` (a sequence of ``bytes``) as one structured array (the
        template's fields, :attr:`dtype`), or None unless every one is a little-endian
        message of exactly this layout, all of one length (the batch form of
        :meth:`decode_fixed`; a filter takes hundreds of samples per poll)."""
        n = len(datas)
        if not n:
            return None
        length = len(datas[0])
        if length < self.size:
            return None
        buf = b"".join(datas)
        if len(buf) != n * length:
            return None
        raw = np.frombuffer(buf, np.uint8).reshape(n, length)
        for a, b, seg in self._fixed:
            if not np.array_equal(raw[:, a:b], np.broadcast_to(
                    np.frombuffer(seg, np.uint8), (n, b - a))):
                return None
        dtype = self.dtype if length == self.size else self._strided(length)
        return np.frombuffer(buf, dtype=dtype)

    def _strided(self, itemsize: int) -> np.dtype:
        """:attr:`dtype` with records ``itemsize`` bytes apart (padded messages)."""
        fields = self.dtype.fields
        return np.dtype({"names": list(self.fields),
                         "formats": [fields[f][0] for f in self.fields],
                         "offsets": [fields[f][1] for f in self.fields],
                         "itemsize": itemsize})

    def encode(self, **values) -> list[bytes]:
        """One serialized message per row: ``sec``/``nanosec`` (N,), arrays (N, n) or (N,).

        Every field of the template must be given (a scalar is broadcast)."""
        self._check_fields(values)
        n = max((np.shape(v)[0] for v in values.values() if np.ndim(v)), default=1)
        buf = bytearray(self.bytes * n)     # a view on it: a copy drops the fixed bytes
        rows = np.frombuffer(buf, dtype=self.dtype)
        for name, v in values.items():
            rows[name] = v
        buf = bytes(buf)
        size = self.size
        return [buf[i:i + size] for i in range(0, n * size, size)]


    def encode_one(self, **values) -> bytes:
        """One serialized message: :meth:`encode` of one row, in plain Python (a
        plant tick publishes one sample per topic, and the array path costs several
        times more for one row). Values: a number per scalar slot, a sequence of
        numbers (or one number, repeated) per array slot."""
        self._check_fields(values)
        buf = bytearray(self.bytes)
        for name, (offset, packer, n) in self._packers.items():
            v = values[name]
            scalar = isinstance(v, (int, float, np.number))
            packer.pack_into(buf, offset, *((v,) * n if scalar else v))
        return bytes(buf)

    def _check_fields(self, values: dict) -> None:
        if values.keys() != self._packers.keys():
            missing = set(self.fields) - set(values)
            extra = set(values) - set(self.fields)
            raise CdrError(f"template fields {list(self.fields)}: missing "
                           f"{sorted(missing)}, unknown {sorted(extra)}")


def joint_state_template(names, n_position: int, n_velocity: int = 0, n_effort: int = 0,
                         frame_id: str = "") -> Template:
    """sensor_msgs/JointState with fixed names and array lengths (fields sec, nanosec,
    position, velocity, effort; the empty arrays have no field)."""
    w = _Writer()
    w.header(frame_id)
    w.uint32(len(names))
    for name in names:
        w.string(name)
    w.doubles("position", n_position)
    w.doubles("velocity", n_velocity)
    w.doubles("effort", n_effort)
    return Template(w)


def vector3_stamped_template(frame_id: str = "") -> Template:
    """geometry_msgs/Vector3Stamped (fields sec, nanosec, vector (x, y, z))."""
    w = _Writer()
    w.header(frame_id)
    w.slot("vector", "<f8", 8, (3,))
    return Template(w)


def wrench_stamped_template(frame_id: str = "") -> Template:
    """geometry_msgs/WrenchStamped (fields sec, nanosec, wrench (fx, fy, fz, tx, ty, tz))."""
    w = _Writer()
    w.header(frame_id)
    w.slot("wrench", "<f8", 8, (6,))
    return Template(w)


def float64_template() -> Template:
    """std_msgs/Float64 (field data)."""
    w = _Writer()
    w.slot("data", "<f8", 8)
    return Template(w)


#: the byte template of each codec of the topic table (drill_sim.io.topics.Layout.codec)
#: (the header carries the layout's frame_id, drill_sim.io.topics.FRAMES)
CODECS = {
    "joint_state": lambda layout: joint_state_template(layout.names, layout.position,
                                                       layout.velocity, layout.effort,
                                                       frame_id=layout.frame_id),
    "vector3_stamped": lambda layout: vector3_stamped_template(layout.frame_id),
    "wrench_stamped": lambda layout: wrench_stamped_template(layout.frame_id),
    "float64": lambda layout: float64_template(),
}


@functools.cache
def template(topic: str) -> Template:
    """The byte template of the rig topic ``topic`` (a name of the topic table, e.g.
    ``interface.JOINT_STATES``), built from its :class:`~drill_sim.io.topics.Layout`.

    CdrError if the topic is not in the table or has no fixed layout."""
    row = topics.TOPICS.get(topic)
    if row is None:
        raise CdrError(f"topic {topic!r} is not in the topic table (drill_sim.io.topics)")
    if row.layout is None:
        raise CdrError(f"topic {topic!r} ({row.msgtype}) has no fixed CDR layout")
    try:
        build = CODECS[row.layout.codec]
    except KeyError:
        raise CdrError(f"topic {topic!r}: no codec {row.layout.codec!r} "
                       f"(known: {sorted(CODECS)})") from None
    return build(row.layout)


def stamps(t, epoch_ns: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(sec, nanosec) of times ``t`` in s, rounded to the nearest nanosecond, after
    ``epoch_ns`` (the plant's real-time stamps: epoch + t, see stamp_ns)."""
    ns = np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64) + int(epoch_ns)
    return ns // 1_000_000_000, ns % 1_000_000_000


# ---------------------------------------------------------------------- decoding
class _Reader:
    def __init__(self, data):
        data = bytes(data)
        if len(data) < _HEAD or data[0] != 0 or data[1] not in (0, 1):
            raise CdrError(f"not a plain CDR message: encapsulation {data[:4].hex()!r}")
        self.data = data
        self.end = "<" if data[1] == 1 else ">"
        self.pos = _HEAD

    def unpack(self, fmt: str, size: int, count: int = 1):
        self.pos += -(self.pos - _HEAD) % size
        if self.pos + size * count > len(self.data):
            raise CdrError(f"message truncated at byte {self.pos} of {len(self.data)}")
        out = struct.unpack_from(f"{self.end}{count}{fmt}", self.data, self.pos)
        self.pos += size * count
        return out

    def string(self) -> str:
        (n,) = self.unpack("I", 4)
        if n == 0 or self.pos + n > len(self.data):
            raise CdrError(f"string of length {n} at byte {self.pos} of {len(self.data)}")
        text = self.data[self.pos:self.pos + n - 1].decode("utf-8")
        self.pos += n
        return text

    def doubles(self) -> tuple:
        (n,) = self.unpack("I", 4)
        return self.unpack("d", 8, n) if n else ()


@dataclass(frozen=True)
class Header:
    sec: int
    nanosec: int
    frame_id: str

    @property
    def seconds(self) -> float:
        return self.sec + self.nanosec * 1e-9


def _header(r: _Reader) -> Header:
    sec, nanosec = r.unpack("i", 4)[0], r.unpack("I", 4)[0]
    return Header(sec, nanosec, r.string())


def read_stamp(data) -> tuple[int, int]:
    """(sec, nanosec) of a serialized message that starts with a std_msgs/Header."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrError(f"not a stamped CDR message ({len(data)} bytes)")
    return struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, _HEAD)


def decode_joint_state(data) -> tuple[Header, tuple, tuple, tuple, tuple]:
    """(header, names, position, velocity, effort) of a serialized sensor_msgs/JointState."""
    r = _Reader(data)
    head = _header(r)
    (n,) = r.unpack("I", 4)
    if n > len(r.data):
        raise CdrError(f"JointState with {n} names in {len(r.data)} bytes")
    names = tuple(r.string() for _ in range(n))
    return head, names, r.doubles(), r.doubles(), r.doubles()


def decode_vector3_stamped(data) -> tuple[Header, tuple[float, float, float]]:
    """(header, (x, y, z)) of a serialized geometry_msgs/Vector3Stamped."""
    r = _Reader(data)
    head = _header(r)
    return head, r.unpack("d", 8, 3)
