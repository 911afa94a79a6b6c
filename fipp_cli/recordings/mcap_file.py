"""MCAP files of any ROS profile (a bare ``.mcap``, or the storage files of a ROS2 bag).

rosbags reads only MCAP whose profile is ``ros2``; files made by ``mcap convert`` from
ROS1 bags, or by Foxglove, are ``ros1``-encoded. Both are read here, record by record with
the strict parsing of ``mcap_records.py``, and a rosbags typestore built from the schema text
each file carries (``ros1msg``, ``ros2msg`` or ``ros2idl``) deserializes the messages.

Nothing is trusted that a check can confirm: the summary's CRC (when not 0) is verified and
its chunk index compared with each chunk's own header; a damaged summary is ignored, with a
warning, and the data section is read from start to end instead. Every chunk is checked
against its CRC, or, for a chunk without one (rosbags writes none), parsed strictly and
compared with its message index. At the end of a read, each topic must have yielded as many
messages as the summary lists. Damage is refused naming the byte; ``--salvage`` skips it.
"""

from __future__ import annotations

import heapq
import os
import struct
import zlib
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

from .. import notices
from ..errors import BadInputError, cause_of
from . import mcap_records as mr
from .base import Message, TopicInfo
from .messages import Dialect, deserialize, normalize_type, typestore_from_schemas
from .salvage import SALVAGE_HINT

_ENCODINGS = frozenset({"ros1", "cdr"})


@dataclass(frozen=True)
class _ChunkRef:
    """A chunk to read: where, its time range, the channels it holds (None: unknown)."""

    offset: int
    start_ns: int
    end_ns: int
    channels: frozenset[int] | None
    index_offsets: dict[int, int] = field(default_factory=dict)


class _SummaryDamaged(Exception):
    """The summary section cannot be used (the data section may still be fine)."""


class _NoDirectory(Exception):
    """A sound summary without statistics or chunk indexes: the data section is scanned (no warning)."""


@dataclass
class _File:
    """One MCAP file: its records' directory (from the summary or a linear scan)."""

    path: Path
    fh: BinaryIO
    size: int
    data_end: int = 0
    profile: str = ""
    schemas: dict[int, mr.Schema] = field(default_factory=dict)
    channels: dict[int, mr.Channel] = field(default_factory=dict)
    chunks: list[_ChunkRef] = field(default_factory=list)
    loose: list[tuple[int, int]] = field(default_factory=list)  # (log time, record offset) outside chunks
    counts: dict[int, int] = field(default_factory=dict)
    span: tuple[int, int] = (0, 0)

    def open(self) -> None:
        """Header, footer, then the summary, else (absent or damaged) a scan of the data section."""
        fh = self.fh
        if self.size < 8 or fh.read(8) != mr.MAGIC:
            raise mr.Damage("no MCAP magic (not an MCAP file, or cut inside its first 8 bytes)", 0)
        op, content = mr.record_at(fh, 8, self.size, "the header record")
        if op != mr.OP_HEADER:
            raise mr.Damage(f"expected the header record, found opcode {op:#x}", 8)
        self.profile = mr.header_profile(content, 8)
        data_start = 8 + 9 + len(content)
        foot = self.size - 8 - mr.FOOTER_BYTES
        fh.seek(max(foot, 0))
        tail = fh.read()
        if foot < data_start or tail[-8:] != mr.MAGIC or tail[:9] != struct.pack("<BQ", mr.OP_FOOTER, 20):
            raise mr.Damage("no footer (the recording was not closed, or is cut)", self.size)
        summary_start, _, summary_crc = struct.unpack_from("<QQI", tail, 9)
        self.data_end = foot
        if summary_start:
            try:
                self._summary(summary_start, foot, summary_crc, tail[:25], data_start)
                return
            except _SummaryDamaged as exc:
                notices.warn(f"the MCAP summary section is damaged ({exc}); it is ignored and the data section "
                             "read from start to end", self.path)
            except _NoDirectory:
                pass
            self.schemas, self.channels, self.chunks, self.counts = {}, {}, [], {}
        self._scan(data_start)

    def _summary(self, start: int, foot: int, crc: int, footer_head: bytes, data_start: int) -> None:
        if not data_start <= start <= foot:
            raise _SummaryDamaged(f"the footer puts it at byte {start}, outside the file's {data_start}..{foot}")
        self.fh.seek(start)
        blob = self.fh.read(foot - start)
        if crc and zlib.crc32(footer_head, zlib.crc32(blob)) != crc:
            raise _SummaryDamaged("its CRC does not match")
        stats: tuple[int, int, int, dict[int, int]] | None = None
        indexes: list[mr.ChunkIndex] = []
        pos = 0
        try:
            while pos < len(blob):
                if pos + 9 > len(blob):
                    raise mr.Damage("a summary record is cut", start + pos)
                op, length = struct.unpack_from("<BQ", blob, pos)
                if pos + 9 + length > len(blob):
                    raise mr.Damage(f"a summary record claims {length} bytes, past the footer", start + pos)
                body, where = blob[pos + 9:pos + 9 + length], start + pos
                if op in mr.DEFINITION_OPS:
                    mr.take_definition(op, body, where, self.schemas, self.channels)
                elif op == mr.OP_CHUNK_INDEX:
                    indexes.append(mr.parse_chunk_index(body, where))
                elif op == mr.OP_STATISTICS:
                    stats = mr.parse_statistics(body, where)
                pos += 9 + length
        except mr.Damage as exc:
            raise _SummaryDamaged(str(exc)) from None
        for c in self.channels.values():
            if c.schema_id and c.schema_id not in self.schemas:
                raise _SummaryDamaged(f"channel {c.id} names schema {c.schema_id}, which it does not hold")
        for ix in indexes:
            self._check_index(ix, start, trusted=crc != 0)
        if stats is None or (stats[0] and not indexes):
            raise _NoDirectory
        _count, first, last, self.counts = stats
        self.span = (first, last) if _count else (0, 0)
        self.data_end = start
        self.chunks = [_ChunkRef(ix.chunk_offset, ix.start_ns, ix.end_ns,
                                 frozenset(ix.index_offsets) if ix.index_offsets else None, ix.index_offsets)
                       for ix in sorted(indexes, key=lambda ix: (ix.start_ns, ix.chunk_offset))]

    def _check_index(self, ix: mr.ChunkIndex, data_end: int, trusted: bool) -> None:
        """The chunk a chunk index points at must say what the index says."""
        try:
            if ix.chunk_offset + ix.chunk_length > data_end:
                raise mr.Damage(f"a chunk index points past the data section ({ix.chunk_offset}+{ix.chunk_length})",
                                ix.chunk_offset)
            head = _peek_chunk_head(self.fh, ix.chunk_offset, data_end)
            mine = (head.start_ns, head.end_ns, head.uncompressed_size, head.compression, head.compressed_size,
                    head.length + 9)
            theirs = (ix.start_ns, ix.end_ns, ix.uncompressed_size, ix.compression, ix.compressed_size,
                      ix.chunk_length)
            if mine != theirs:
                raise mr.Damage("the chunk's header disagrees with the summary's chunk index", ix.chunk_offset)
            for off in ix.index_offsets.values():
                if not ix.chunk_offset + ix.chunk_length <= off < data_end:
                    raise mr.Damage(f"a message index offset {off} lies outside the data after its chunk",
                                    ix.chunk_offset)
        except mr.Damage as exc:
            if trusted:  # the summary passed its CRC: the chunk is what is damaged
                raise
            raise _SummaryDamaged(str(exc)) from None

    def _scan(self, start: int) -> None:
        """Directory from a linear walk of the data section (every chunk decompressed and checked once)."""
        fh = self.fh
        fh.seek(0)
        crc = zlib.crc32(fh.read(start))
        pending: tuple[mr.ChunkHead, mr.Parsed, dict[int, list[tuple[int, int]]]] | None = None
        first: int | None = None
        last = 0
        pos = start
        while pos < self.data_end:
            op, content = mr.record_at(fh, pos, self.data_end)
            if op != mr.OP_MESSAGE_INDEX and pending is not None:
                if pending[2]:
                    mr.check_message_index(*pending)
                pending = None
            if op == mr.OP_DATA_END:
                (want,) = struct.unpack_from("<I", content) if len(content) >= 4 else (0,)
                if want and want != crc:
                    raise mr.Damage(f"the data section's CRC does not match (expected {want}, computed {crc})", pos)
                break
            if op in mr.SUMMARY_OPS or op == mr.OP_FOOTER:
                break
            if op in mr.DEFINITION_OPS:
                mr.take_definition(op, content, pos, self.schemas, self.channels)
            elif op == mr.OP_MESSAGE:
                m = mr.known_message(content, pos, self.channels)
                self.loose.append((m.log_time, pos))
                self.counts[m.channel_id] = self.counts.get(m.channel_id, 0) + 1
                first, last = m.log_time if first is None else min(first, m.log_time), max(last, m.log_time)
            elif op == mr.OP_CHUNK:
                head = mr.chunk_head(content, pos)
                begin = head.data_offset - pos - 9
                parsed = mr.chunk_records(head, mr.decompress(head, content[begin:begin + head.compressed_size]),
                                          self.channels)
                self.schemas.update((s.id, s) for s in parsed.schemas)
                self.channels.update((c.id, c) for c in parsed.channels)
                for m in parsed.messages:
                    self.counts[m.channel_id] = self.counts.get(m.channel_id, 0) + 1
                if parsed.messages:
                    times = [m.log_time for m in parsed.messages]
                    first = min(times) if first is None else min(first, *times)
                    last = max(last, *times)
                self.chunks.append(_ChunkRef(pos, head.start_ns, head.end_ns,
                                             frozenset(m.channel_id for m in parsed.messages)))
                if head.crc == 0:
                    pending = (head, mr.Parsed(messages=parsed.messages), {})
            elif op == mr.OP_MESSAGE_INDEX and pending is not None:
                cid, entries = mr.parse_message_index(content, pos)
                pending[2][cid] = entries
            crc = zlib.crc32(content, zlib.crc32(struct.pack("<BQ", op, len(content)), crc))
            pos += 9 + len(content)
        if pending is not None and pending[2]:
            mr.check_message_index(*pending)
        self.span = (first, last) if first is not None else (0, 0)
        self.chunks.sort(key=lambda c: (c.start_ns, c.offset))
        self.loose.sort()

    def chunk_messages(self, ref: _ChunkRef, want: set[int], order: tuple[int, int]) -> Iterator[tuple[Any, ...]]:
        """A chunk's wanted messages in log-time order, read only when the merge reaches its start."""
        yield (ref.start_ns, *order, -1, None)
        head, parsed = mr.read_chunk(self.fh, ref.offset, self.data_end, self.channels)
        if head.crc == 0 and ref.index_offsets:
            index = {}
            for off in ref.index_offsets.values():
                op, content = mr.record_at(self.fh, off, self.data_end, "a message index")
                if op != mr.OP_MESSAGE_INDEX:
                    raise mr.Damage(f"expected a message index record, found opcode {op:#x}", off)
                cid, entries = mr.parse_message_index(content, off)
                index[cid] = entries
            mr.check_message_index(head, parsed, index)
        picked = sorted((m.log_time, k, m) for k, m in enumerate(parsed.messages) if m.channel_id in want)
        for t, k, m in picked:
            yield (t, *order, k, m)

    def loose_messages(self, want: set[int], order: tuple[int, int]) -> Iterator[tuple[Any, ...]]:
        for k, (t, off) in enumerate(self.loose):
            op, content = mr.record_at(self.fh, off, self.data_end, "a message")
            m = mr.parse_message(content, off)
            if op != mr.OP_MESSAGE or m.log_time != t:
                raise mr.Damage("the message changed while it was read", off)
            if m.channel_id in want:
                yield (t, *order, k, m)


def _peek_chunk_head(fh: BinaryIO, offset: int, limit: int) -> mr.ChunkHead:
    """A chunk's fixed fields without reading its data."""
    fh.seek(offset)
    head = fh.read(9 + 32)
    if len(head) < 9 + 32:
        raise mr.Damage("a chunk is cut inside its header", offset)
    op, length = struct.unpack_from("<BQ", head)
    if op != mr.OP_CHUNK:
        raise mr.Damage(f"expected a chunk record, found opcode {op:#x}", offset)
    if offset + 9 + length > limit:
        raise mr.Damage(f"a chunk claims {length} bytes, past the end of the data section at byte {limit}", offset)
    (comp_len,) = struct.unpack_from("<I", head, 9 + 28)
    if comp_len > 64:
        raise mr.Damage(f"a chunk names a compression of {comp_len} bytes", offset)
    return mr.chunk_head(head[9:] + fh.read(comp_len + 8), offset, length)


class McapFileReader:
    """MCAP files encoded ros1 or ros2 (cdr): one bare file, or the storage files of a ROS2 bag."""

    storage = "mcap"

    def __init__(self, path: Path, files: list[Path] | None = None, fmt: str = "mcap") -> None:
        self.path = Path(path)
        self.paths = [Path(f) for f in files] if files else [self.path]
        self.format = fmt
        self.encoding = "unknown"
        self._files: list[_File] = []
        self._store: Any = None

    def __enter__(self) -> McapFileReader:
        try:
            for p in self.paths:
                fh = open(p, "rb")
                f = _File(p, fh, os.fstat(fh.fileno()).st_size)
                self._files.append(f)
                f.open()
        except mr.Damage as exc:
            self.__exit__(None, None, None)
            raise BadInputError(f"cannot read MCAP: {exc}; {SALVAGE_HINT}", self._files[-1].path if self._files
                                else self.path) from None
        except OSError as exc:
            self.__exit__(None, None, None)
            raise BadInputError(f"cannot read MCAP: {cause_of(exc)}", self.path) from None
        except BaseException:
            self.__exit__(None, None, None)
            raise
        encs = {c.message_encoding for f in self._files for c in f.channels.values()}
        if encs - _ENCODINGS:
            self.__exit__(None, None, None)
            raise BadInputError(
                f"MCAP channels use encoding(s) {', '.join(sorted(encs - _ENCODINGS))[:200]}; fipp reads ros1 and cdr",
                self.path,
            )
        self.encoding = "ros1" if encs == {"ros1"} else "cdr" if encs == {"cdr"} else "mixed"
        try:
            self._store = self._build_typestore()
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _build_typestore(self) -> Any:
        dialect: Dialect = "ros1" if self.encoding == "ros1" else "ros2"
        return typestore_from_schemas(((sc, f.path) for f in self._files for sc in f.schemas.values()), dialect)

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        for f in self._files:
            f.fh.close()
        self._files = []

    @property
    def start_ns(self) -> int:
        spans = [f.span for f in self._files if f.span != (0, 0)]
        return int(min(s[0] for s in spans)) if spans else 0

    @property
    def end_ns(self) -> int:
        spans = [f.span for f in self._files if f.span != (0, 0)]
        return int(max(s[1] for s in spans)) if spans else 0

    def topics(self) -> list[TopicInfo]:
        out: dict[str, TopicInfo] = {}
        for f in self._files:
            for cid, ch in f.channels.items():
                schema = f.schemas.get(ch.schema_id)
                msgtype = normalize_type(schema.name) if schema else ""
                prev = out.get(ch.topic)
                out[ch.topic] = TopicInfo(ch.topic, msgtype, int(f.counts.get(cid, 0)) + (prev.count if prev else 0))
        return sorted(out.values(), key=lambda t: t.name)

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        wanted = set(topics)
        sources: list[Iterator[tuple[Any, ...]]] = []
        want: list[set[int]] = []
        for fi, f in enumerate(self._files):
            w = {cid for cid, ch in f.channels.items() if ch.topic in wanted}
            want.append(w)
            if not w:
                continue
            sources += [f.chunk_messages(ref, w, (fi, k)) for k, ref in enumerate(f.chunks)
                        if ref.channels is None or ref.channels & w]
            if f.loose:
                sources.append(f.loose_messages(w, (fi, len(f.chunks))))
        seen = [dict.fromkeys(w, 0) for w in want]
        fi = 0
        try:
            for item in heapq.merge(*sources):
                m = item[-1]
                if m is None:
                    continue
                fi = item[1]
                f = self._files[fi]
                seen[fi][m.channel_id] += 1
                yield self._decode(f, m)
        except mr.Damage as exc:
            raise BadInputError(f"cannot read MCAP: {exc}; {SALVAGE_HINT}", self._files[fi].path) from None
        for f, w, got in zip(self._files, want, seen, strict=True):
            for cid in sorted(w):
                listed = f.counts.get(cid)
                if listed is not None and listed != got[cid]:
                    raise BadInputError(
                        f"cannot read MCAP: the summary lists {listed} messages on {f.channels[cid].topic}, the "
                        f"chunks hold {got[cid]} (a damaged chunk or index); {SALVAGE_HINT}", f.path)

    def _decode(self, f: _File, m: mr.Message) -> Message:
        ch = f.channels[m.channel_id]
        schema = f.schemas.get(ch.schema_id)
        if schema is None:
            raise BadInputError(f"channel {ch.topic} has no schema, so its messages cannot be decoded", f.path)
        name = normalize_type(schema.name)
        try:
            obj = deserialize(self._store, ch.message_encoding, m.data, name)
        except Exception as exc:  # corrupt payloads surface as assorted deserializer errors
            raise BadInputError(f"cannot decode MCAP message on {ch.topic} at {m.log_time / 1e9:.3f} s: "
                                f"{cause_of(exc)}; {SALVAGE_HINT}", f.path) from None
        return Message(ch.topic, name, int(m.log_time), obj)

