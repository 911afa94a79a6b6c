"""ROS1 ``.bag`` (plain, LZ4 or BZ2 chunks), ROS2 bag folders (sqlite3 or mcap storage)
and bare ROS2 ``.db3`` files, read with rosbags.

Types come from the definitions the recording carries; a recording without them (older
ROS2 bags) is decoded with the ROS2 Humble standard types plus fipp's bundled tracker types.
"""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Any, Collection, Iterator

from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from rosbags.interfaces import MessageDefinitionFormat

from ..errors import BadInputError
from .base import Message, TopicInfo
from .messages import normalize_type, typestore_for


def _bad(path: Path, exc: BaseException) -> BadInputError:
    text = " ".join(str(a) for a in exc.args) or type(exc).__name__
    return BadInputError(f"cannot read recording: {text}", path)


class RosbagReader:
    """ROS1 bag or ROS2 bag folder via rosbags' AnyReader."""

    def __init__(self, path: Path, fmt: str) -> None:
        self.path = Path(path)
        self.format = fmt
        self._reader: AnyReader | None = None
        if fmt == "rosbag1":
            self.storage, self.encoding = "bag", "ros1"
        else:
            self.storage, self.encoding = "unknown", "cdr"

    def __enter__(self) -> "RosbagReader":
        dialect = "ros1" if self.format == "rosbag1" else "ros2"
        try:
            self._reader = AnyReader([self.path], default_typestore=typestore_for(dialect))
            self._reader.open()
        except (AnyReaderError, OSError, ValueError, KeyError) as exc:
            raise _bad(self.path, exc) from None
        except Exception as exc:  # rosbags raises a handful of internal kinds on corrupt files
            raise _bad(self.path, exc) from None
        if self.format == "rosbag2":
            try:
                self.storage = str(self._reader.readers[0].metadata.get("storage_identifier", "unknown"))  # type: ignore[union-attr]
            except (AttributeError, IndexError):
                self.storage = _storage_of_folder(self.path)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    @property
    def start_ns(self) -> int:
        assert self._reader is not None
        return int(self._reader.start_time) if self._reader.message_count else 0

    @property
    def end_ns(self) -> int:
        assert self._reader is not None
        # rosbags reports the end as one past the last stamp
        return int(self._reader.end_time) - 1 if self._reader.message_count else 0

    def topics(self) -> list[TopicInfo]:
        assert self._reader is not None
        out: dict[str, TopicInfo] = {}
        for c in self._reader.connections:
            prev = out.get(c.topic)
            count = c.msgcount + (prev.count if prev else 0)
            out[c.topic] = TopicInfo(c.topic, normalize_type(c.msgtype), count)
        return sorted(out.values(), key=lambda t: t.name)

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        r = self._reader
        assert r is not None
        conns = [c for c in r.connections if c.topic in set(topics)]
        if not conns:
            return
        try:
            for conn, ts, raw in r.messages(connections=conns):
                yield Message(conn.topic, normalize_type(conn.msgtype), int(ts), r.deserialize(raw, conn.msgtype))
        except AnyReaderError as exc:
            raise _bad(self.path, exc) from None
        except Exception as exc:  # truncated chunks, bad CDR
            if isinstance(exc, BadInputError):
                raise
            raise _bad(self.path, exc) from None


def _storage_of_folder(path: Path) -> str:
    if any(path.glob("*.mcap")):
        return "mcap"
    if any(path.glob("*.db3")):
        return "sqlite3"
    return "unknown"


class Db3Reader:
    """A bare ROS2 ``.db3`` file (no metadata.yaml), via rosbags' sqlite3 storage."""

    format = "rosbag2"
    storage = "sqlite3"
    encoding = "cdr"

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._db: Sqlite3Reader | None = None
        self._store: Any = None

    def __enter__(self) -> "Db3Reader":
        try:
            db = Sqlite3Reader(self.path)
            db.open()
        except Exception as exc:
            raise _bad(self.path, exc) from None
        self._db = db
        defs = [c for c in db.connections if c.msgdef.format != MessageDefinitionFormat.NONE]
        if defs:
            store = get_typestore(Stores.EMPTY)
            types: dict[str, Any] = dict(typestore_for("ros2").fielddefs)
            for c in defs:
                if c.msgdef.format == MessageDefinitionFormat.MSG:
                    types.update(get_types_from_msg(c.msgdef.data, c.msgtype))
                else:
                    types.update(get_types_from_idl(c.msgdef.data))
            store.register(types)
            self._store = store
        else:
            self._store = typestore_for("ros2")
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None

    @property
    def start_ns(self) -> int:
        assert self._db is not None
        m = self._db.metadata
        return int(m.start_time) if m.message_count else 0

    @property
    def end_ns(self) -> int:
        assert self._db is not None
        m = self._db.metadata
        return int(m.end_time) - 1 if m.message_count else 0

    def topics(self) -> list[TopicInfo]:
        assert self._db is not None
        return sorted(
            (TopicInfo(c.topic, normalize_type(c.msgtype), c.msgcount) for c in self._db.connections),
            key=lambda t: t.name,
        )

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        assert self._db is not None
        conns = [c for c in self._db.connections if c.topic in set(topics)]
        if not conns:
            return
        try:
            for conn, ts, raw in self._db.messages(conns):
                yield Message(conn.topic, normalize_type(conn.msgtype), int(ts), self._store.deserialize_cdr(raw, conn.msgtype))
        except Exception as exc:
            raise _bad(self.path, exc) from None
