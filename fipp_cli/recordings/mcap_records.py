"""Strict MCAP record parsing shared by the MCAP reader (``mcap_file.py``) and salvage.

The mcap library trusts what a file says: a short read is accepted, an unknown record inside
a chunk is skipped, a chunk whose CRC field is 0 ("not computed") is taken as it
decompresses, and lengths read from the file are allocated before they are checked. Here
every length is checked against what holds it (the file, the record, the chunk's
uncompressed size) before anything is read or allocated, decompression never produces more
than the chunk declares, and a chunk without CRC is parsed strictly: only schema, channel and
message records, lengths that add up exactly, messages of known channels inside the chunk's
time range. Any violation raises :class:`Damage` naming the byte it was found at.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, BinaryIO

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_DATA_END = 0x07, 0x08, 0x0B, 0x0F
DEFINITION_OPS = frozenset({OP_SCHEMA, OP_CHANNEL})
SUMMARY_OPS = frozenset({0x08, 0x0A, 0x0B, 0x0D, 0x0E})  # records only a summary section holds
FOOTER_BYTES = 9 + 20
READ_PIECE = 1 << 22  # decompression output is read in pieces of at most this many bytes


class Damage(Exception):
    """A cut, malformed or CRC-failing record at byte ``offset`` of the file."""

    def __init__(self, cause: str, offset: int) -> None:
        super().__init__(f"{cause} (at byte {offset})")
        self.cause = cause
        self.offset = offset


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str


@dataclass(frozen=True)
class Message:
    """A message record; ``offset`` is its byte inside the (decompressed) chunk or the file."""

    channel_id: int
    log_time: int
    data: bytes
    offset: int


@dataclass(frozen=True)
class ChunkHead:
    """A chunk record's fixed fields; ``offset`` is the record's first byte in the file."""

    offset: int
    length: int
    start_ns: int
    end_ns: int
    uncompressed_size: int
    crc: int
    compression: str
    data_offset: int
    compressed_size: int


@dataclass(frozen=True)
class ChunkIndex:
    start_ns: int
    end_ns: int
    chunk_offset: int
    chunk_length: int
    index_offsets: dict[int, int]
    compression: str
    compressed_size: int
    uncompressed_size: int


@dataclass
class Parsed:
    """The records of one chunk."""

    schemas: list[Schema] = field(default_factory=list)
    channels: list[Channel] = field(default_factory=list)
    messages: list[Message] = field(default_factory=list)


class _Cursor:
    """Bounded reads from one record's content; running past its end is damage."""

    def __init__(self, buf: bytes, where: int, what: str) -> None:
        self.buf, self.pos, self.where, self.what = buf, 0, where, what

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > len(self.buf):
            raise Damage(f"{self.what} claims a field of {n} bytes beyond its {len(self.buf)}-byte record", self.where)
        out = self.buf[self.pos:self.pos + n]
        self.pos += n
        return out

    def u(self, fmt: str) -> int:
        size = struct.calcsize(fmt)
        return int(struct.unpack("<" + fmt, self.take(size))[0])

    def text(self) -> str:
        raw = self.take(self.u("I"))
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError:
            raise Damage(f"{self.what} holds a string that is not UTF-8", self.where) from None

    def blob(self, width: str = "I") -> bytes:
        return self.take(self.u(width))


def parse_schema(buf: bytes, where: int) -> Schema:
    c = _Cursor(buf, where, "a schema record")
    return Schema(c.u("H"), c.text(), c.text(), c.blob())


def parse_channel(buf: bytes, where: int) -> Channel:
    c = _Cursor(buf, where, "a channel record")
    cid, sid = c.u("H"), c.u("H")
    topic, enc = c.text(), c.text()
    c.blob()  # metadata map, unused
    return Channel(cid, sid, topic, enc)


def parse_message(buf: bytes, where: int) -> Message:
    if len(buf) < 22:
        raise Damage(f"a message record of {len(buf)} bytes (at least 22)", where)
    cid, _seq, log_time, _pub = struct.unpack_from("<HIQQ", buf)
    return Message(cid, log_time, buf[22:], where)


def parse_chunk_index(buf: bytes, where: int) -> ChunkIndex:
    c = _Cursor(buf, where, "a chunk index record")
    start, end, off, length = c.u("Q"), c.u("Q"), c.u("Q"), c.u("Q")
    raw = c.blob()
    if len(raw) % 10:
        raise Damage("a chunk index's message index offsets are not whole entries", where)
    offsets = {int(k): int(v) for k, v in struct.iter_unpack("<HQ", raw)}
    c.u("Q")  # message index length
    comp = c.text()
    return ChunkIndex(start, end, off, length, offsets, comp, c.u("Q"), c.u("Q"))


def parse_statistics(buf: bytes, where: int) -> tuple[int, int, int, dict[int, int]]:
    """(message count, start ns, end ns, messages per channel)."""
    c = _Cursor(buf, where, "a statistics record")
    count = c.u("Q")
    c.take(2 + 4 * 4)
    start, end = c.u("Q"), c.u("Q")
    raw = c.blob()
    if len(raw) % 10:
        raise Damage("a statistics record's channel counts are not whole entries", where)
    return count, start, end, {int(k): int(v) for k, v in struct.iter_unpack("<HQ", raw)}


def parse_message_index(buf: bytes, where: int) -> tuple[int, list[tuple[int, int]]]:
    """(channel id, [(log time, offset in chunk)])."""
    c = _Cursor(buf, where, "a message index record")
    cid = c.u("H")
    raw = c.blob()
    if len(raw) % 16:
        raise Damage("a message index's entries are not whole", where)
    return cid, [(int(t), int(o)) for t, o in struct.iter_unpack("<QQ", raw)]


def record_at(fh: BinaryIO, offset: int, limit: int, what: str = "a record") -> tuple[int, bytes]:
    """(opcode, content) of the record at ``offset``, its length checked against ``limit`` first."""
    fh.seek(offset)
    head = fh.read(9)
    if len(head) < 9:
        raise Damage(f"{what} is cut inside its header", offset)
    op, length = struct.unpack("<BQ", head)
    if offset + 9 + length > limit:
        raise Damage(f"{what} (opcode {op:#x}) claims {length} bytes, past the end of its section at byte {limit}",
                     offset)
    content = fh.read(length)
    if len(content) != length:
        raise Damage(f"{what} is cut ({len(content)} of {length} bytes)", offset)
    return op, content


def chunk_head(content: bytes, offset: int, length: int | None = None) -> ChunkHead:
    """The fixed fields of a chunk record whose content (without opcode and length) is ``content``,
    or begins with ``content`` when ``length`` (the record's content length) is given."""
    length = len(content) if length is None else length
    c = _Cursor(content, offset, "a chunk record")
    start, end, usize, crc = c.u("Q"), c.u("Q"), c.u("Q"), c.u("I")
    comp = c.text()
    csize = c.u("Q")
    if c.pos + csize > length:
        raise Damage(f"a chunk claims {csize} compressed bytes beyond its {length}-byte record", offset)
    if comp == "" and usize != csize:
        raise Damage(f"an uncompressed chunk declares {usize} bytes but holds {csize}", offset)
    return ChunkHead(offset, length, start, end, usize, crc, comp, offset + 9 + c.pos, csize)


def header_profile(content: bytes, offset: int) -> str:
    """The profile a header record names (``ros1``, ``ros2``, ...)."""
    return _Cursor(content, offset, "the header record").text()


def take_definition(op: int, content: bytes, where: int, schemas: dict[int, Schema],
                    channels: dict[int, Channel]) -> None:
    """Store a schema or channel record (``op`` in :data:`DEFINITION_OPS`) in its table."""
    if op == OP_SCHEMA:
        s = parse_schema(content, where)
        schemas[s.id] = s
    else:
        ch = parse_channel(content, where)
        channels[ch.id] = ch


def known_message(content: bytes, where: int, channels: Mapping[int, Any]) -> Message:
    """A message record outside chunks, whose channel must have been defined before it."""
    m = parse_message(content, where)
    if m.channel_id not in channels:
        raise Damage(f"a message of unknown channel {m.channel_id}", where)
    return m


def _bounded(read: Any, cap: int, offset: int) -> bytes:
    """Call ``read(n)`` until it returns nothing; more than ``cap`` bytes in all is damage."""
    parts: list[bytes] = []
    total = 0
    while True:
        piece = bytes(read(min(READ_PIECE, cap + 1 - total)))
        if not piece:
            return b"".join(parts)
        total += len(piece)
        if total > cap:
            raise Damage(f"a chunk decompresses to more than the {cap} bytes it declares", offset)
        parts.append(piece)


def decompress(head: ChunkHead, data: bytes) -> bytes:
    """The chunk's records, never more than it declares; its size and CRC (when not 0) checked."""
    cap = head.uncompressed_size
    try:
        if head.compression == "":
            raw = data
        elif head.compression == "zstd":
            import zstandard

            with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data), read_across_frames=True) as zr:
                raw = _bounded(zr.read, cap, head.offset)
        elif head.compression == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            dec = lz4.frame.LZ4FrameDecompressor()
            fed = [False]

            def lz4_read(n: int) -> bytes:
                if dec.eof:
                    return b""
                out = dec.decompress(b"" if fed[0] else data, max_length=n)
                fed[0] = True
                if not out and dec.needs_input:
                    raise Damage("the chunk's lz4 data ends early", head.offset)
                return bytes(out)

            raw = _bounded(lz4_read, cap, head.offset)
        else:
            raise Damage(f"a chunk with unknown compression {head.compression[:40]!r}", head.offset)
    except Damage:
        raise
    except Exception as exc:  # the codecs raise their own kinds on corrupt data
        raise Damage(f"the chunk does not decompress ({type(exc).__name__}: {exc})", head.offset) from None
    if len(raw) != cap:
        raise Damage(f"a chunk decompresses to {len(raw)} bytes, not the {cap} it declares", head.offset)
    if head.crc:
        crc = zlib.crc32(raw)
        if crc != head.crc:
            raise Damage(f"crc validation failed in chunk (expected {head.crc}, computed {crc})", head.offset)
    return raw


def chunk_records(head: ChunkHead, raw: bytes, known: Mapping[int, Any]) -> Parsed:
    """The schema, channel and message records of a decompressed chunk.

    Lengths must add up exactly and every message must name a channel defined before it
    (``known``, or earlier in the chunk). A chunk without CRC must also hold only those three
    kinds of records, and messages inside its declared time range.
    """
    strict = head.crc == 0
    out = Parsed()
    channels = set(known)
    pos = 0
    while pos < len(raw):
        if pos + 9 > len(raw):
            raise Damage(f"a record inside the chunk is cut at chunk byte {pos} of {len(raw)}", head.offset)
        op, length = struct.unpack_from("<BQ", raw, pos)
        if pos + 9 + length > len(raw):
            raise Damage(f"a record inside the chunk claims {length} bytes at chunk byte {pos}, past the chunk's "
                         f"{len(raw)} bytes", head.offset)
        body = raw[pos + 9:pos + 9 + length]
        if op == OP_SCHEMA:
            out.schemas.append(parse_schema(body, head.offset))
        elif op == OP_CHANNEL:
            ch = parse_channel(body, head.offset)
            out.channels.append(ch)
            channels.add(ch.id)
        elif op == OP_MESSAGE:
            m = parse_message(body, pos)
            if m.channel_id not in channels:
                raise Damage(f"a message of unknown channel {m.channel_id} at chunk byte {pos}", head.offset)
            if strict and not head.start_ns <= m.log_time <= head.end_ns:
                raise Damage(f"a message at chunk byte {pos} has log time {m.log_time}, outside the chunk's "
                             f"{head.start_ns}..{head.end_ns} (the chunk has no CRC)", head.offset)
            out.messages.append(m)
        elif strict:
            raise Damage(f"a record of opcode {op:#x} inside a chunk without CRC, at chunk byte {pos}", head.offset)
        pos += 9 + length
    return out


def check_message_index(head: ChunkHead, parsed: Parsed, index: Mapping[int, Iterable[tuple[int, int]]]) -> None:
    """A chunk without CRC must agree with its message index records (``index``: channel -> entries)."""
    mine: dict[int, list[tuple[int, int]]] = {}
    for m in parsed.messages:
        mine.setdefault(m.channel_id, []).append((m.log_time, m.offset))
    theirs = {cid: sorted(v) for cid, v in index.items() if v}
    if {cid: sorted(v) for cid, v in mine.items()} != theirs:
        have = sum(len(v) for v in mine.values())
        listed = sum(len(v) for v in theirs.values())
        raise Damage(f"the chunk (no CRC) disagrees with its message index ({have} messages, {listed} listed)",
                     head.offset)


def read_chunk(fh: BinaryIO, offset: int, limit: int, known: Mapping[int, Any]) -> tuple[ChunkHead, Parsed]:
    """Read, decompress and parse the chunk record at ``offset`` of a file whose data ends at ``limit``."""
    op, content = record_at(fh, offset, limit, "a chunk")
    if op != OP_CHUNK:
        raise Damage(f"expected a chunk record, found opcode {op:#x}", offset)
    head = chunk_head(content, offset)
    start = head.data_offset - offset - 9
    return head, chunk_records(head, decompress(head, content[start:start + head.compressed_size]), known)


def add_crcs(path: Any) -> None:
    """Write the CRCs an MCAP file lacks (chunks, data section, summary) in place.

    Only CRC fields that are 0 change; every other byte stays, so indexes stay valid and
    the messages are the same bytes. Used on what rosbags' MCAP writer leaves (it writes no CRC).
    """
    with open(path, "r+b") as fh:
        size = fh.seek(0, io.SEEK_END)
        fh.seek(0)
        if fh.read(8) != MAGIC:
            raise Damage("no MCAP magic", 0)
        data_crc = zlib.crc32(MAGIC)
        pos = 8
        while True:
            op, content = record_at(fh, pos, size)
            if op == OP_DATA_END:
                if struct.unpack_from("<I", content)[0] == 0:
                    fh.seek(pos + 9)
                    fh.write(struct.pack("<I", data_crc))
                break
            if op == OP_CHUNK:
                head = chunk_head(content, pos)
                if head.crc == 0:
                    start = head.data_offset - pos - 9
                    raw = decompress(head, content[start:start + head.compressed_size])
                    crc = zlib.crc32(raw)
                    content = content[:24] + struct.pack("<I", crc) + content[28:]
                    fh.seek(pos + 9 + 24)
                    fh.write(struct.pack("<I", crc))
            data_crc = zlib.crc32(content, zlib.crc32(struct.pack("<BQ", op, len(content)), data_crc))
            pos += 9 + len(content)
        foot = size - 8 - FOOTER_BYTES
        fh.seek(foot)
        footer = fh.read(FOOTER_BYTES)
        summary_start, _, summary_crc = struct.unpack_from("<QQI", footer, 9)
        if summary_start and summary_crc == 0:
            fh.seek(summary_start)
            crc = zlib.crc32(fh.read(foot + 25 - summary_start))
            fh.seek(foot + 25)
            fh.write(struct.pack("<I", crc))
