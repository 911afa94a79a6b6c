"""Salvage of cut recordings: every complete message up to the damage (``fipp ingest --salvage``).

A robot that loses power while recording leaves a file without its end: a ROS1 bag without
its index (what ``rosbag reindex`` repairs), an MCAP without its summary and footer, a ROS2
bag whose last file is cut. The readers here walk the file record by record from its start
(never trusting an index), keep every complete record, and stop at the first that is cut
or malformed. MCAP chunks are checked against their CRC; a damaged chunk (or a ROS1 chunk
that does not decompress) is skipped and counted. :attr:`SalvageReader.report` says how many
messages and seconds were recovered and where the file ends; ingest warns with it and
records it in ``session.json`` (the ingest stage's summary, key ``salvage``).

Without ``--salvage`` the ordinary readers refuse such files; their error names the option.
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

import yaml
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from ..errors import BadInputError, cause_of
from .base import Message, RecordingReader, TopicInfo
from .messages import Dialect, deserialize, normalize_type, typestore_for, typestore_from_schemas

MCAP_MAGIC = b"\x89MCAP0\r\n"
BAG1_MAGIC = b"#ROSBAG V2.0\n"

SALVAGE_HINT = "fipp ingest --salvage reads every complete message before the damage"


@dataclass
class SalvageReport:
    """What a salvage pass found: complete messages, their time span, where the file ends."""

    file: str
    size_bytes: int = 0
    ends_at_byte: int = 0
    cause: str = "complete"
    messages: int = 0
    first_ns: int = 0
    last_ns: int = 0
    skipped_chunks: int = 0
    skipped_messages: int = 0
    chunk_causes: list[str] = field(default_factory=list)

    @property
    def seconds(self) -> float:
        return (self.last_ns - self.first_ns) / 1e9 if self.messages else 0.0

    @property
    def damaged(self) -> bool:
        return self.cause != "complete" or self.skipped_chunks > 0

    def to_json(self) -> dict[str, Any]:
        return {"file": self.file, "size_bytes": self.size_bytes, "ends_at_byte": self.ends_at_byte,
                "cause": self.cause, "messages": self.messages, "seconds": round(self.seconds, 3),
                "skipped_chunks": self.skipped_chunks, "chunk_causes": self.chunk_causes[:5]}

    def line(self) -> str:
        where = ("the file is complete" if self.cause == "complete" else
                 f"the file ends in damage at byte {self.ends_at_byte} of {self.size_bytes} ({self.cause})")
        skipped = (f"; {self.skipped_chunks} damaged chunk(s) skipped ({'; '.join(self.chunk_causes[:2])})"
                   if self.skipped_chunks else "")
        return (f"salvaged {self.messages} complete messages covering {self.seconds:.3f} s; {where}{skipped}")


class _Cut(Exception):
    """The walk reached the damage."""


def _read_exact(fh: BinaryIO, n: int, what: str) -> bytes:
    data = fh.read(n)
    if len(data) != n:
        raise _Cut(f"cut inside {what}")
    return data


# -- MCAP ---------------------------------------------------------------------------------

@dataclass
class _McapState:
    schemas: dict[int, Any] = field(default_factory=dict)
    channels: dict[int, Any] = field(default_factory=dict)


def _walk_mcap(path: Path, report: SalvageReport, state: _McapState) -> Iterator[Any]:
    """Top-level MCAP records, chunks broken up after their checks; stops at the damage.

    A chunk that fails its CRC, does not decompress, or (having no CRC) fails the strict parse
    of ``mcap_records.chunk_records`` or disagrees with the message index that follows it is
    skipped and counted; its messages are held back until that index has been compared.
    """
    from . import mcap_records as mr

    report.size_bytes = path.stat().st_size
    pending: list[Any] = []  # [chunk head, parsed records, {channel: index entries}]

    def skip(offset: int, exc: BaseException) -> None:
        report.skipped_chunks += 1
        report.chunk_causes.append(f"chunk at byte {offset}: {exc}"[:160])

    def flush() -> Iterator[Any]:
        if not pending:
            return
        head, parsed, index = pending
        pending.clear()
        if head.crc == 0 and index:
            try:
                mr.check_message_index(head, parsed, index)
            except mr.Damage as exc:
                skip(head.offset, exc)
                return
        yield from parsed.messages

    with open(path, "rb") as fh:
        try:
            if fh.read(8) != MCAP_MAGIC:
                raise _Cut("no MCAP magic")
            report.ends_at_byte = 8
            while True:
                head = fh.read(9)
                if not head:
                    raise _Cut("no footer (the recording was not closed)")
                if len(head) < 9:
                    raise _Cut("cut inside a record header")
                opcode, length = struct.unpack("<BQ", head)
                if report.ends_at_byte + 9 + length > report.size_bytes:
                    raise _Cut(f"a record claims {length} bytes, past the end of the file")
                content = _read_exact(fh, length, f"a record of {length} bytes")
                where = report.ends_at_byte
                if opcode != mr.OP_MESSAGE_INDEX:
                    yield from flush()
                try:
                    if opcode in mr.DEFINITION_OPS:
                        mr.take_definition(opcode, content, where, state.schemas, state.channels)
                    elif opcode == mr.OP_MESSAGE:
                        yield mr.known_message(content, where, state.channels)
                    elif opcode == mr.OP_CHUNK:
                        chunk = mr.chunk_head(content, where)
                        begin = chunk.data_offset - where - 9
                        try:
                            raw = mr.decompress(chunk, content[begin:begin + chunk.compressed_size])
                            parsed = mr.chunk_records(chunk, raw, state.channels)
                        except mr.Damage as exc:  # CRC mismatch, undecompressible or malformed content
                            skip(where, exc)
                        else:
                            state.schemas.update((r.id, r) for r in parsed.schemas)
                            state.channels.update((r.id, r) for r in parsed.channels)
                            pending[:] = [chunk, parsed, {}]
                    elif opcode == mr.OP_MESSAGE_INDEX and pending:
                        cid, entries = mr.parse_message_index(content, where)
                        pending[2][cid] = entries
                    elif opcode == mr.OP_FOOTER:
                        report.ends_at_byte += 9 + length
                        return
                except mr.Damage as exc:
                    raise _Cut(f"malformed record (opcode {opcode:#x}): {exc}") from None
                report.ends_at_byte += 9 + length
        except _Cut as cut:
            yield from flush()
            report.cause = str(cut)[:200]


class McapSalvageReader:
    """Bare MCAP files (one, or the storage files of a ROS2 bag) read record by record."""

    storage = "mcap"

    def __init__(self, path: Path, files: list[Path] | None = None, fmt: str = "mcap") -> None:
        self.path = Path(path)
        self.files = files or [self.path]
        self.format = fmt
        self.encoding = "unknown"
        self.reports: list[SalvageReport] = []
        self._counts: dict[int, int] = {}
        self._span = (0, 0)
        self._state = _McapState()
        self._store: Any = None

    def __enter__(self) -> McapSalvageReader:
        first, last = None, None
        for f in self.files:
            report = SalvageReport(str(f))
            for m in _walk_mcap(f, report, self._state):
                self._counts[m.channel_id] = self._counts.get(m.channel_id, 0) + 1
                first = m.log_time if first is None else min(first, m.log_time)
                last = m.log_time if last is None else max(last, m.log_time)
                report.messages += 1
                report.first_ns = m.log_time if report.messages == 1 else min(report.first_ns, m.log_time)
                report.last_ns = max(report.last_ns, m.log_time)
            self.reports.append(report)
        self._span = (first or 0, last or 0)
        encs = {c.message_encoding for c in self._state.channels.values()}
        if encs - {"ros1", "cdr"}:
            raise BadInputError(f"MCAP channels use encoding(s) {', '.join(sorted(encs - {'ros1', 'cdr'}))}; "
                                "fipp reads ros1 and cdr", self.path)
        self.encoding = "ros1" if encs == {"ros1"} else "cdr"
        self._store = self._typestore()
        return self

    def _typestore(self) -> Any:
        dialect: Dialect = "ros1" if self.encoding == "ros1" else "ros2"
        return typestore_from_schemas(((sc, self.path) for sc in self._state.schemas.values()), dialect)

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        return None

    @property
    def start_ns(self) -> int:
        return int(self._span[0])

    @property
    def end_ns(self) -> int:
        return int(self._span[1])

    def topics(self) -> list[TopicInfo]:
        out: dict[str, TopicInfo] = {}
        for cid, ch in self._state.channels.items():
            schema = self._state.schemas.get(ch.schema_id)
            msgtype = normalize_type(schema.name) if schema else ""
            prev = out.get(ch.topic)
            out[ch.topic] = TopicInfo(ch.topic, msgtype, self._counts.get(cid, 0) + (prev.count if prev else 0))
        return sorted(out.values(), key=lambda t: t.name)

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        wanted = set(topics)
        for f in self.files:
            for m in _walk_mcap(f, SalvageReport(str(f)), self._state):
                ch = self._state.channels.get(m.channel_id)
                if ch is None or ch.topic not in wanted:
                    continue
                schema = self._state.schemas.get(ch.schema_id)
                if schema is None:
                    continue
                name = normalize_type(schema.name)
                try:
                    obj = deserialize(self._store, ch.message_encoding, m.data, name)
                except Exception as exc:
                    raise BadInputError(f"cannot decode a message on {ch.topic} at {m.log_time / 1e9:.3f} s: "
                                        f"{cause_of(exc)}", f) from None
                yield Message(ch.topic, name, int(m.log_time), obj)


# -- ROS1 bag -----------------------------------------------------------------------------

def _fields(blob: bytes) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    pos = 0
    while pos < len(blob):
        if pos + 4 > len(blob):
            raise ValueError("header field size cut")
        (size,) = struct.unpack_from("<I", blob, pos)
        pos += 4
        if pos + size > len(blob):
            raise ValueError("header field larger than its header")
        name, sep, value = blob[pos:pos + size].partition(b"=")
        if not sep:
            raise ValueError("header field without '='")
        out[name.decode("latin-1")] = value
        pos += size
    return out


def _records(buf: bytes) -> Iterator[tuple[dict[str, bytes], bytes]]:
    """(header, data) records of a decompressed ROS1 chunk; stops at a cut record."""
    pos = 0
    while pos + 4 <= len(buf):
        (hlen,) = struct.unpack_from("<I", buf, pos)
        if pos + 4 + hlen + 4 > len(buf):
            return
        header = _fields(buf[pos + 4:pos + 4 + hlen])
        (dlen,) = struct.unpack_from("<I", buf, pos + 4 + hlen)
        start = pos + 8 + hlen
        if start + dlen > len(buf):
            return
        yield header, buf[start:start + dlen]
        pos = start + dlen


def _decompress(kind: bytes, data: bytes, complete: bool) -> bytes:
    if kind == b"none":
        return data
    if kind == b"bz2":
        return bz2.BZ2Decompressor().decompress(data) if not complete else bz2.decompress(data)
    if kind == b"lz4":
        import lz4.frame  # type: ignore[import-untyped]

        if complete:
            return bytes(lz4.frame.decompress(data))
        return bytes(lz4.frame.LZ4FrameDecompressor().decompress(data))
    raise ValueError(f"unknown chunk compression {kind!r}")


@dataclass
class _Conn:
    id: int
    topic: str
    msgtype: str
    msgdef: str


class Bag1SalvageReader:
    """A ROS1 bag read record by record from its start (its index, if any, is not used)."""

    format = "rosbag1"
    storage = "bag"
    encoding = "ros1"

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.report = SalvageReport(str(path))
        self.reports = [self.report]
        self._conns: dict[int, _Conn] = {}
        self._counts: dict[int, int] = {}
        self._store: Any = None

    def _walk(self, report: SalvageReport) -> Iterator[tuple[int, int, bytes]]:
        """(connection id, time ns, raw message) of every complete message."""
        report.size_bytes = self.path.stat().st_size
        with open(self.path, "rb") as fh:
            try:
                if fh.read(len(BAG1_MAGIC)) != BAG1_MAGIC:
                    raise _Cut("no ROS1 bag magic")
                report.ends_at_byte = len(BAG1_MAGIC)
                while True:
                    head = fh.read(4)
                    if not head:
                        return  # the end of the records: complete (an index, if any, was walked over)
                    if len(head) < 4:
                        raise _Cut("cut inside a record header")
                    (hlen,) = struct.unpack("<I", head)
                    left = report.size_bytes - report.ends_at_byte - 4  # lengths are checked before reading
                    if hlen > left:
                        raise _Cut(f"a record header claims {hlen} bytes, past the end of the file")
                    try:
                        header = _fields(_read_exact(fh, hlen, "a record header"))
                    except ValueError as exc:
                        raise _Cut(f"malformed record header: {exc}") from None
                    (dlen,) = struct.unpack("<I", _read_exact(fh, 4, "a record header"))
                    op = header.get("op", b"\xff")[:1]
                    data = fh.read(min(dlen, max(left - hlen - 4, 0)))
                    complete = len(data) == dlen
                    if not complete and op != b"\x05":
                        raise _Cut(f"cut inside a record of {dlen} bytes")
                    if op == b"\x05":
                        yield from self._chunk(header, data, complete, report)
                        if not complete:
                            raise _Cut(f"cut inside a chunk of {dlen} bytes")
                    elif op == b"\x07":
                        self._connection(header, data)
                    elif op == b"\x02":
                        yield self._message(header, data)
                    report.ends_at_byte += 8 + hlen + dlen
            except _Cut as cut:
                report.cause = str(cut)[:200]

    def _chunk(self, header: dict[str, bytes], data: bytes, complete: bool,
               report: SalvageReport) -> Iterator[tuple[int, int, bytes]]:
        try:
            raw = _decompress(header.get("compression", b"none"), data, complete)
            records = list(_records(raw))
        except Exception as exc:  # a damaged chunk: skipped, counted
            if complete:
                report.skipped_chunks += 1
                report.chunk_causes.append(f"chunk at byte {report.ends_at_byte}: {cause_of(exc)}"[:160])
            return
        for h, d in records:
            op = h.get("op", b"\xff")[:1]
            if op == b"\x07":
                self._connection(h, d)
            elif op == b"\x02":
                try:
                    yield self._message(h, d)
                except (KeyError, struct.error):
                    report.skipped_messages += 1

    def _connection(self, header: dict[str, bytes], data: bytes) -> None:
        try:
            cid = struct.unpack("<I", header["conn"])[0]
            topic = header["topic"].decode()
            fields = _fields(data)
            self._conns[cid] = _Conn(cid, topic, normalize_type(fields["type"].decode()),
                                     fields.get("message_definition", b"").decode())
        except (KeyError, ValueError, struct.error, UnicodeDecodeError) as exc:
            raise _Cut(f"malformed connection record: {cause_of(exc)}") from None

    @staticmethod
    def _message(header: dict[str, bytes], data: bytes) -> tuple[int, int, bytes]:
        cid = struct.unpack("<I", header["conn"])[0]
        sec, nsec = struct.unpack("<II", header["time"])
        return cid, sec * 1_000_000_000 + nsec, data

    def __enter__(self) -> Bag1SalvageReader:
        for cid, ns, _ in self._walk(self.report):
            self._counts[cid] = self._counts.get(cid, 0) + 1
            r = self.report
            r.messages += 1
            r.first_ns = ns if r.messages == 1 else min(r.first_ns, ns)
            r.last_ns = max(r.last_ns, ns)
        types: dict[str, Any] = {}
        missing = False
        for c in self._conns.values():
            if not c.msgdef:
                missing = True
                continue
            try:
                types.update(get_types_from_msg(c.msgdef, c.msgtype))
            except Exception as exc:  # definitions are untrusted text
                raise BadInputError(f"bad message definition for {c.msgtype}: {cause_of(exc)}", self.path) from None
        if missing:
            types = {**typestore_for("ros1").fielddefs, **types}
        store = get_typestore(Stores.EMPTY)
        store.register(types)
        self._store = store
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        return None

    @property
    def start_ns(self) -> int:
        return self.report.first_ns

    @property
    def end_ns(self) -> int:
        return self.report.last_ns

    def topics(self) -> list[TopicInfo]:
        out: dict[str, TopicInfo] = {}
        for cid, c in self._conns.items():
            prev = out.get(c.topic)
            out[c.topic] = TopicInfo(c.topic, c.msgtype, self._counts.get(cid, 0) + (prev.count if prev else 0))
        return sorted(out.values(), key=lambda t: t.name)

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        wanted = set(topics)
        for cid, ns, raw in self._walk(SalvageReport(str(self.path))):
            c = self._conns.get(cid)
            if c is None or c.topic not in wanted:
                continue
            try:
                obj = deserialize(self._store, "ros1", raw, c.msgtype)
            except Exception as exc:
                raise BadInputError(f"cannot decode a message on {c.topic} at {ns / 1e9:.3f} s: {cause_of(exc)}",
                                    self.path) from None
            yield Message(c.topic, c.msgtype, ns, obj)


# -- which reader ---------------------------------------------------------------------------

def _ros2_files(folder: Path) -> list[Path]:
    """The storage files of a ROS2 bag folder, in metadata.yaml's order (else by name)."""
    try:
        meta = yaml.safe_load((folder / "metadata.yaml").read_text())
        names = meta["rosbag2_bagfile_information"]["relative_file_paths"]
        files = list(dict.fromkeys(folder / str(n) for n in names if (folder / str(n)).is_file()))
    except Exception:  # a damaged metadata.yaml: the files there are
        files = []
    return files or sorted(folder.glob("*.mcap"))


def salvage_reader(fmt: str, path: Path) -> RecordingReader | None:
    """A salvage reader for ``path`` of format ``fmt`` (None when fipp has none for it)."""
    if fmt == "mcap":
        return McapSalvageReader(path)
    if fmt == "rosbag1":
        return Bag1SalvageReader(path)
    if fmt == "rosbag2" and path.is_dir():
        files = _ros2_files(path)
        if files and all(f.suffix == ".mcap" for f in files):
            reader = McapSalvageReader(path, files, fmt="rosbag2")
            return reader
    return None


def salvage_reports(reader: Any) -> list[SalvageReport]:
    """The reports of a salvage reader (empty for an ordinary one)."""
    reports = getattr(reader, "reports", None)
    return list(reports) if isinstance(reports, list) else []
