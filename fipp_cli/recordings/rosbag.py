"""ROS1 ``.bag`` (plain, LZ4 or BZ2 chunks), ROS2 bag folders (sqlite3 or mcap storage)
and bare ROS2 ``.db3`` files, read with rosbags' readers.

Types come from the definitions the recording carries; a recording without them (older
ROS2 bags) is decoded with the standard types of its ROS version plus fipp's bundled
tracker types. The format is decided by content (see ``registry.py``), not by suffix.
"""

from __future__ import annotations

import io
import os
import sqlite3
from collections.abc import Collection, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any
from urllib.parse import quote

import yaml
from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag2 import Reader as Reader2
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

from .. import notices
from ..errors import BadInputError, cause_of
from .base import Message, TopicInfo
from .messages import (
    Dialect,
    definition_types,
    deserialize,
    normalize_type,
    registered,
    typestore_for,
    with_dependencies,
)
from .salvage import SALVAGE_HINT


def ros2_storage_files(folder: Path) -> tuple[list[Path], bool]:
    """The storage files a ROS2 bag's ``metadata.yaml`` lists, in order, and whether fipp's own MCAP
    reader can read them (plain ``.mcap`` files, no per-message or per-file compression).

    A listing that is not a list of names, names a file twice or names one that is not there is
    refused naming metadata.yaml (rosbags would read a twice-listed file twice, or fail).
    """
    meta_path = folder / "metadata.yaml"
    try:
        meta = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
        info = meta["rosbag2_bagfile_information"]
        names = info["relative_file_paths"]
    except Exception as exc:  # YAML errors, wrong shapes, bad bytes
        raise BadInputError(f"cannot read recording: {cause_of(exc)}", meta_path) from None
    if not isinstance(names, list) or not names or not all(isinstance(n, str) and n for n in names):
        raise BadInputError("cannot read recording: relative_file_paths is not a list of file names", meta_path)
    files = [folder / n for n in names]
    seen: set[Path] = set()
    for name, f in zip(names, files, strict=True):
        key = f.resolve()
        if key in seen:
            raise BadInputError(f"relative_file_paths lists the storage file {name!r} twice; a bag holds each file "
                                "once (remove the duplicate line)", meta_path)
        seen.add(key)
        if not f.is_file():
            raise BadInputError(f"relative_file_paths lists {name!r}, which is not a file in the bag's folder",
                                meta_path)
    mode = str(info.get("compression_mode") or "").lower() if isinstance(info, dict) else ""
    plain = mode in ("", "none") and all(f.suffix == ".mcap" for f in files)
    return files, plain


def _bad(path: Path, exc: BaseException, r: Any = None) -> BadInputError:
    return BadInputError(f"cannot read recording: {cause_of(exc)}{_overrun_cause(r)}; {SALVAGE_HINT}", path)


def typestore_from_connections(conns: list[Any], dialect: Dialect, path: Path) -> Any:
    """The types the recording defines, and the bundled definitions of what a connection without
    a definition names or a definition lacks (registering only what is needed keeps start-up fast)."""
    with_defs = [c for c in conns if c.msgdef.format != MessageDefinitionFormat.NONE]
    if not with_defs:
        return typestore_for(dialect)
    types: dict[str, Any] = {}
    for c in with_defs:
        fmt = c.msgdef.format
        try:
            if fmt in (MessageDefinitionFormat.MSG, MessageDefinitionFormat.IDL):
                types.update(definition_types(c.msgdef.data, c.msgtype, idl=fmt == MessageDefinitionFormat.IDL))
        except Exception as exc:  # definitions are untrusted text
            raise BadInputError(f"bad message definition for {c.msgtype}: {exc}", path) from None
    return registered(with_dependencies(types, {c.msgtype for c in conns}, dialect))


def warn_unknown_topic_ids(db3: Path) -> int:
    """Warn about messages of a ``.db3`` whose ``topic_id`` its ``topics`` table does not hold.

    rosbags joins messages with topics, so such messages (a damaged row, an edited table) would
    vanish without a word; they cannot be decoded (no type), so they are counted and named.
    Returns their number.
    """
    try:
        con = sqlite3.connect(f"file:{quote(str(db3.resolve()))}?mode=ro", uri=True)
        try:
            unknown, total = con.execute(
                "SELECT SUM(topic_id IS NULL OR topic_id NOT IN (SELECT id FROM topics)), COUNT(*) FROM messages"
            ).fetchone()
        finally:
            con.close()
    except sqlite3.Error as exc:
        raise BadInputError(f"cannot read recording: {cause_of(exc)}", db3) from None
    if unknown:
        notices.warn(f"{int(unknown)} messages of unknown topic_id in {db3.name} (of {int(total)}; not in its "
                     "topics table) are not read", db3)
    return int(unknown or 0)


class _RosbagsReader:
    """Shared logic over a rosbags reader object with ``connections`` and ``messages``."""

    format = "rosbag2"
    storage = "unknown"
    encoding = "cdr"
    dialect: Dialect = "ros2"

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._r: Any = None
        self._store: Any = None

    def _make(self) -> Any:  # pragma: no cover - overridden
        raise NotImplementedError

    def __enter__(self) -> _RosbagsReader:
        r = None
        try:
            r = self._make()
            r.open()
        except BadInputError:
            raise
        except Exception as exc:  # rosbags raises assorted kinds on corrupt files
            raise _bad(self.path, exc, r) from None
        self._r = r
        try:
            self._store = typestore_from_connections(list(r.connections), self.dialect, self.path)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._r is not None:
            try:
                self._r.close()
            finally:
                self._r = None

    def _span(self) -> tuple[int, int]:
        raise NotImplementedError  # pragma: no cover

    @property
    def start_ns(self) -> int:
        return self._span()[0]

    @property
    def end_ns(self) -> int:
        return self._span()[1]

    def topics(self) -> list[TopicInfo]:
        out: dict[str, TopicInfo] = {}
        for c in self._r.connections:
            prev = out.get(c.topic)
            out[c.topic] = TopicInfo(c.topic, normalize_type(c.msgtype), c.msgcount + (prev.count if prev else 0))
        return sorted(out.values(), key=lambda t: t.name)

    def _deserialize(self, raw: bytes, msgtype: str) -> Any:
        if msgtype not in self._store.fielddefs:
            raise BadInputError(f"message type {msgtype} has no definition in the recording or in fipp", self.path)
        return deserialize(self._store, self.dialect, raw, msgtype)

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        wanted = set(topics)
        conns = [c for c in self._r.connections if c.topic in wanted]
        if not conns:
            return
        try:
            for conn, ts, raw in self._r.messages(connections=conns):
                yield Message(conn.topic, normalize_type(conn.msgtype), int(ts), self._deserialize(raw, conn.msgtype))
        except BadInputError:
            raise
        except Exception as exc:  # truncated chunks, bad payloads
            raise _bad(self.path, exc, self._r) from None


class _BoundedFile(io.BufferedReader):
    """A file whose ``read(n)`` never asks for more than what is left of it.

    rosbags reads a length from the bag and then that many bytes: a damaged length of up to
    4 GiB would be allocated before the short read is noticed (``MemoryError`` under a memory
    limit). Capped here, the read comes back short and rosbags says so ("Got only ...").
    """

    overrun: tuple[int, int] | None = None  # (byte, bytes asked) of the first read past the end

    def __init__(self, path: Path) -> None:
        super().__init__(io.FileIO(path, "rb"))
        self.size = os.fstat(self.fileno()).st_size

    def read(self, size: int | None = -1, /) -> bytes:
        if size is not None and size > 0:
            at = self.tell()
            if at + size > self.size:
                if self.overrun is None:
                    self.overrun = (at, size)
                size = max(0, self.size - at)
                if size == 0:
                    return b""
        return super().read(size)


class _BoundedPath(type(Path())):  # type: ignore[misc]  # the concrete class of this platform
    """A path whose ``open('rb')`` is a :class:`_BoundedFile` (rosbags' ROS1 reader opens it so)."""

    opened: list[_BoundedFile]

    def open(self, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        if mode == "rb":
            f = _BoundedFile(Path(self))
            if not hasattr(self, "opened"):
                self.opened = []
            self.opened.append(f)
            return f
        return super().open(mode, *args, **kwargs)


def _overrun_cause(r: Any) -> str:
    """' (a length at byte B claims N bytes, past the end of the S-byte file)' when a read ran over."""
    path = getattr(r, "path", None)
    for f in getattr(path, "opened", ()):
        if f.overrun is not None:
            at, n = f.overrun
            return f" (a length read before byte {at} claims {n} bytes, past the end of the {f.size}-byte file)"
    return ""


class Rosbag1Reader(_RosbagsReader):
    """A ROS1 bag (any suffix)."""

    format = "rosbag1"
    storage = "bag"
    encoding = "ros1"
    dialect: Dialect = "ros1"

    def _make(self) -> Any:
        return Reader1(_BoundedPath(self.path))

    def _span(self) -> tuple[int, int]:
        r = self._r
        if not r.message_count:
            return 0, 0
        return int(r.start_time), int(r.end_time) - 1  # rosbags' end is one past the last stamp


class Rosbag2Reader(_RosbagsReader):
    """A ROS2 bag folder with metadata.yaml (sqlite3 or mcap storage)."""

    def _make(self) -> Any:
        return Reader2(self.path)

    def __enter__(self) -> Rosbag2Reader:
        super().__enter__()
        self.storage = _storage_of_folder(self.path)
        try:
            for f in ros2_storage_files(self.path)[0]:
                if f.suffix == ".db3":
                    warn_unknown_topic_ids(f)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _span(self) -> tuple[int, int]:
        r = self._r
        if not r.message_count:
            return 0, 0
        return int(r.start_time), int(r.end_time) - 1


class Db3Reader(_RosbagsReader):
    """A bare ROS2 ``.db3`` file (no metadata.yaml), via rosbags' sqlite3 storage."""

    storage = "sqlite3"

    def _make(self) -> Any:
        return Sqlite3Reader(self.path)

    def __enter__(self) -> Db3Reader:
        super().__enter__()
        try:
            warn_unknown_topic_ids(self.path)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _span(self) -> tuple[int, int]:
        m = self._r.metadata
        if not m.message_count:
            return 0, 0
        return int(m.start_time), int(m.end_time) - 1


def _storage_of_folder(path: Path) -> str:
    if any(path.glob("*.mcap")):
        return "mcap"
    if any(path.glob("*.db3")):
        return "sqlite3"
    return "unknown"
