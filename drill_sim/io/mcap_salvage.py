"""Read a damaged MCAP file as far as it can be read, skipping what cannot.

A recorder killed mid-write leaves a split without summary or footer; a disk error or
a bad copy leaves a damaged region in the middle (4 KiB of zeros). The mcap stream
reader stops at the first bad byte and rosbags' indexed reader fails on it ("Python int
too large to convert to C ssize_t"); :func:`salvage` instead walks the records itself:

* a record is opcode (1 byte), length (uint64), content; a Chunk (opcode 0x06) holds
  Schema, Channel and Message records, compressed (zstd) or not, with a CRC-32 of its
  uncompressed records when the writer set one (:class:`drill_sim.io.bags.BagWriter`
  does);
* at a record that does not parse (unknown opcode, a length beyond the file, a chunk
  whose CRC, decompression or inner records fail), the bytes up to the next record
  that does parse are skipped: the scan resumes at the next chunk header that checks
  out (plausible lengths and times, a known compression). Inside a chunk whose CRC
  fails, every message record that checks out (a known channel, a log time within the
  chunk's time range, a length inside the chunk) is kept; in bytes skipped at the top
  level (a chunk whose header was hit), a message record must also carry a publish
  time equal to its log time, as this suite's writer and rosbags write them;
* what was skipped comes back as :class:`Skipped` (byte range, why).

Pure Python on the bytes (plus ``zstandard`` for compressed chunks); no ROS.
:func:`check` walks the same records without collecting messages: it is how
:func:`drill_sim.io.bags.open_bag` decides whether the indexed reader can be trusted.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
_KNOWN_OPS = set(range(1, 16))
_U8Q = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQI")
_MESSAGE_HEAD = struct.Struct("<HIQQ")
#: a chunk's uncompressed size beyond this is not believed (a damaged length field)
MAX_CHUNK_BYTES = 1 << 30


@dataclass(frozen=True)
class Skipped:
    """Bytes [start, end) of the file that were skipped, and why."""

    start: int
    end: int
    why: str

    def __str__(self) -> str:
        return f"bytes {self.start}..{self.end} ({self.end - self.start} B): {self.why}"


@dataclass
class Salvage:
    """What :func:`salvage` read: schemas id -> (name, encoding, data), channels id ->
    (topic, schema id, message encoding), messages (log_ns, channel id, data) in file
    order, the skipped regions, whether the footer was reached."""

    schemas: dict[int, tuple[str, str, bytes]] = field(default_factory=dict)
    channels: dict[int, tuple[str, int, str]] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)
    skipped: list[Skipped] = field(default_factory=list)
    complete: bool = False

    def topic_types(self) -> dict[str, str]:
        return {topic: self.schemas.get(sid, ("", "", b""))[0]
                for topic, sid, _ in self.channels.values()}


def _string(buf, o: int) -> tuple[str, int]:
    (n,) = struct.unpack_from("<I", buf, o)
    if o + 4 + n > len(buf):
        raise ValueError("string beyond its record")
    return bytes(buf[o + 4:o + 4 + n]).decode("utf-8"), o + 4 + n


def _schema(buf, out: Salvage) -> None:
    (sid,) = struct.unpack_from("<H", buf, 0)
    name, o = _string(buf, 2)
    enc, o = _string(buf, o)
    (n,) = struct.unpack_from("<I", buf, o)
    if o + 4 + n > len(buf):
        raise ValueError("schema data beyond its record")
    out.schemas[sid] = (name, enc, bytes(buf[o + 4:o + 4 + n]))


def _channel(buf, out: Salvage) -> None:
    cid, sid = struct.unpack_from("<HH", buf, 0)
    topic, o = _string(buf, 4)
    enc, o = _string(buf, o)
    out.channels[cid] = (topic, sid, enc)


def _record_at(data: bytes, o: int):
    """(opcode, body, end) of the record at offset ``o`` when its header is plausible (a
    known opcode, a length inside ``data``), else (None, None, o)."""
    if o + 9 > len(data):
        return None, None, o
    op, length = _U8Q.unpack_from(data, o)
    end = o + 9 + length
    if op not in _KNOWN_OPS or end > len(data):
        return None, None, o
    return op, memoryview(data)[o + 9:end], end


def _definition(op: int, body, out: Salvage) -> None:
    """A schema or channel record into ``out``; other records (indexes, statistics,
    attachments ...) carry nothing to salvage."""
    if op == OP_SCHEMA:
        _schema(body, out)
    elif op == OP_CHANNEL:
        _channel(body, out)


def _inner(data: bytes, out: Salvage, t_range: tuple[int, int] | None, strict: bool
           ) -> list[Skipped]:
    """The records of a chunk's uncompressed data into ``out``. ``strict``: stop at the
    first bad record (a chunk whose CRC held); else resynchronise on message records
    that check out (known channel, log time in ``t_range``)."""
    skipped: list[Skipped] = []
    o, n = 0, len(data)
    bad_from = None
    while o < n:
        ok = False
        op, body, end = _record_at(data, o)
        if op is not None:
            try:
                if op == OP_MESSAGE:
                    cid, _, log, pub = _MESSAGE_HEAD.unpack_from(body, 0)
                    if not strict and (cid not in out.channels or not (
                            t_range[0] <= log <= t_range[1] if t_range is not None
                            else log == pub)):
                        raise ValueError("implausible message")
                    out.messages.append((log, cid, bytes(body[22:])))
                else:
                    _definition(op, body, out)
                ok = True
            except (struct.error, ValueError, UnicodeDecodeError):
                ok = False
        if ok:
            if bad_from is not None:
                skipped.append(Skipped(bad_from, o, "damaged records inside a chunk"))
                bad_from = None
            o = end
            continue
        if strict:
            raise ValueError(f"bad record at chunk offset {o}")
        if bad_from is None:
            bad_from = o
        o += 1
    if bad_from is not None:
        skipped.append(Skipped(bad_from, n, "damaged records inside a chunk"))
    return skipped


def _chunk(buf, out: Salvage, strict_crc: bool = True) -> tuple[int, int, list[Skipped]]:
    """Read one Chunk record's content; (start, end) log times and what was skipped
    inside it (offsets relative to the uncompressed records). ValueError if it is not a
    chunk at all (bad header, compression, decompression)."""
    start, end, size, crc = _CHUNK_HEAD.unpack_from(buf, 0)
    if size > MAX_CHUNK_BYTES:      # (start > end: a chunk without messages)
        raise ValueError("implausible chunk header")
    comp, o = _string(buf, _CHUNK_HEAD.size)
    (n,) = struct.unpack_from("<Q", buf, o)
    if o + 8 + n != len(buf):
        raise ValueError("chunk records do not fill the chunk")
    raw = bytes(buf[o + 8:o + 8 + n])
    if comp == "zstd":
        import zstandard

        try:
            data = zstandard.ZstdDecompressor().decompress(raw, max_output_size=size)
        except zstandard.ZstdError as exc:
            raise ValueError(f"zstd: {exc}") from None
    elif comp == "":
        data = raw
    else:
        raise ValueError(f"unknown compression {comp!r}")
    if len(data) != size:
        raise ValueError("chunk size does not match")
    good = crc == 0 or zlib.crc32(data) == crc
    if good:
        try:
            trial = Salvage(dict(out.schemas), dict(out.channels))
            _inner(data, trial, None, strict=True)
            out.schemas, out.channels = trial.schemas, trial.channels
            out.messages += trial.messages
            return start, end, []
        except ValueError:
            if crc != 0:
                raise
    skipped = _inner(data, out, (start, end), strict=False)
    if not skipped and not good:
        skipped = [Skipped(0, len(data), "chunk CRC mismatch (records kept where they "
                           "check out)")]
    return start, end, skipped


def _plausible_chunk_at(data: bytes, o: int, limit: int) -> bool:
    if o + 9 + _CHUNK_HEAD.size + 4 > limit or data[o] != OP_CHUNK:
        return False
    (length,) = struct.unpack_from("<Q", data, o + 1)
    if o + 9 + length > limit:
        return False
    start, end, size, _ = _CHUNK_HEAD.unpack_from(data, o + 9)
    if (start > end and start != 2**63 - 1) or size > MAX_CHUNK_BYTES:
        return False
    (n,) = struct.unpack_from("<I", data, o + 9 + _CHUNK_HEAD.size)
    return n in (0, 4) and bytes(data[o + 13 + _CHUNK_HEAD.size:
                                    o + 13 + _CHUNK_HEAD.size + n]) in (b"", b"zstd")


def salvage(path) -> Salvage:
    """Every readable schema, channel and message of the MCAP file ``path``; see the
    module docstring. OSError if it cannot be read; a file without the MCAP magic gives
    one skipped region covering it."""
    data = Path(path).read_bytes()
    out = Salvage()
    n = len(data)
    o = len(MAGIC) if data[:len(MAGIC)] == MAGIC else 0
    if o == 0:
        out.skipped.append(Skipped(0, 0, "no MCAP magic at the start"))
    bad_from = None
    while o < n:
        ok = False
        op, body, end = _record_at(data, o)
        if op is not None:
            try:
                if op == OP_CHUNK:
                    try:
                        _, _, inner = _chunk(body, out)
                    except (struct.error, ValueError, UnicodeDecodeError) as exc:
                        # a damaged chunk header: its records, if stored uncompressed,
                        # are still there; keep the messages that check out
                        n_before = len(out.messages)
                        _inner(bytes(body), out, None, strict=False)
                        inner = [Skipped(0, len(body), f"damaged chunk ({exc}); "
                                         f"{len(out.messages) - n_before} messages "
                                         "kept from its records")]
                    for s in inner:
                        out.skipped.append(Skipped(o, end, f"in the chunk at {o}: {s.why}"))
                elif op == OP_FOOTER:
                    out.complete = True
                else:
                    _definition(op, body, out)
                ok = True
            except (struct.error, ValueError, UnicodeDecodeError):
                ok = False
        if ok:
            if bad_from is not None:
                _skip(data, bad_from, o, out)
                bad_from = None
            o = end
            if out.complete:
                break
            continue
        if bad_from is None:
            bad_from = o
        # resynchronise: the next chunk header that checks out
        nxt = data.find(bytes([OP_CHUNK]), o + 1)
        while nxt != -1 and not _plausible_chunk_at(data, nxt, n):
            nxt = data.find(bytes([OP_CHUNK]), nxt + 1)
        o = n if nxt == -1 else nxt
    if bad_from is not None:
        _skip(data, bad_from, n, out, "damaged or truncated to the end")
    return out


def _skip(data: bytes, start: int, end: int, out: Salvage,
          why: str = "damaged bytes (no record parses)") -> None:
    """Note [start, end) as skipped, keeping the message records in it that check out
    (the records of an uncompressed chunk whose header was hit)."""
    n_before = len(out.messages)
    if out.channels:
        _inner(bytes(data[start:end]), out, None, strict=False)
    kept = len(out.messages) - n_before
    out.skipped.append(Skipped(start, end, why + (f"; {kept} messages kept from its records"
                                                  if kept else "")))


def check(path) -> list[Skipped]:
    """What :func:`salvage` would skip in ``path`` (empty: every record reads, the
    footer is there)."""
    s = salvage(path)
    problems = list(s.skipped)
    if not s.complete:
        problems.append(Skipped(Path(path).stat().st_size, Path(path).stat().st_size,
                                "no footer (the file was not closed)"))
    return problems


__all__ = ["Salvage", "Skipped", "check", "salvage"]
