"""Write recordings in every container fipp reads: ROS1 bag, ROS2 bag (mcap or sqlite3
storage), bare MCAP encoded ros2 (cdr) or ros1.

Used by ``fipp simulate`` and by the tests, which make tiny recordings in ``tmp_path``.
Messages are rosbags message objects built with ``writer.types[...]``; ``writer.header()``
and ``writer.stamp()`` hide the ROS1/ROS2 differences of ``Header`` and ``Time``.
Every container is written to a temporary path and renamed when complete. Every MCAP
(bare, or a ROS2 bag's storage file) carries CRCs of its chunks, data section and summary:
the mcap library computes them; rosbags' writer leaves them 0, so :func:`mcap_records.add_crcs`
fills them in before the rename (a chunk without CRC cannot show a damaged byte).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer

from ..errors import BadInputError
from .mcap_records import add_crcs
from .messages import Dialect, typestore_for

ContainerFormat = Literal["bag", "ros2", "ros2-sqlite3", "mcap", "mcap-ros1"]
CONTAINER_FORMATS: tuple[str, ...] = ("bag", "ros2", "ros2-sqlite3", "mcap", "mcap-ros1")


def dialect_of(fmt: ContainerFormat) -> Dialect:
    """ROS1 serialization for ROS1 bags and ros1-encoded MCAP, CDR for the rest."""
    return "ros1" if fmt in ("bag", "mcap-ros1") else "ros2"


class RecordingWriter:
    """Context manager writing one recording; ``write(topic, msgtype, log_ns, msg)``."""

    def __init__(self, path: str | Path, fmt: ContainerFormat, *, compress: bool = True,
                 bag_compression: Literal["lz4", "bz2"] = "lz4") -> None:
        if fmt not in CONTAINER_FORMATS:
            raise BadInputError(f"unknown container format {fmt!r}; known: {', '.join(CONTAINER_FORMATS)}")
        self.path = Path(path)
        self.fmt = fmt
        self.compress = compress
        self.bag_compression = bag_compression
        self.dialect: Dialect = dialect_of(fmt)
        self.store = typestore_for(self.dialect)
        self.types = self.store.types
        # a ROS2 bag folder names its storage file after the folder: build it under its
        # final name inside a temporary parent, so the renamed folder holds <name>/<name>.mcap
        self._tmp_root = self.path.with_name(f".fipp-tmp-{self.path.name}")
        self._tmp = self._tmp_root / self.path.name if fmt in ("ros2", "ros2-sqlite3") else self._tmp_root
        self._conns: dict[str, Any] = {}
        self._impl: Any = None
        self._fh: Any = None

    # -- message helpers --------------------------------------------------------------
    def stamp(self, ns: int) -> Any:
        """A ``builtin_interfaces/Time`` for ``ns`` nanoseconds."""
        return self.types["builtin_interfaces/msg/Time"](sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))

    def header(self, ns: int, frame_id: str, seq: int = 0) -> Any:
        """A ``std_msgs/Header`` (with ``seq`` in ROS1)."""
        cls = self.types["std_msgs/msg/Header"]
        if self.dialect == "ros1":
            return cls(seq=seq, stamp=self.stamp(ns), frame_id=frame_id)
        return cls(stamp=self.stamp(ns), frame_id=frame_id)

    def serialize(self, msg: Any, msgtype: str) -> bytes:
        if self.dialect == "ros1":
            return bytes(self.store.serialize_ros1(msg, msgtype))
        return bytes(self.store.serialize_cdr(msg, msgtype))

    # -- lifecycle --------------------------------------------------------------------
    def __enter__(self) -> RecordingWriter:
        if self.path.exists():
            raise BadInputError("output exists already; remove it or choose another path", self.path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        _remove(self._tmp_root)
        if self._tmp != self._tmp_root:
            self._tmp_root.mkdir()
        if self.fmt == "bag":
            w = Bag1Writer(self._tmp)
            if self.compress:
                w.set_compression(Bag1Writer.CompressionFormat.BZ2 if self.bag_compression == "bz2"
                                  else Bag1Writer.CompressionFormat.LZ4)
            w.open()
            self._impl = w
        elif self.fmt in ("ros2", "ros2-sqlite3"):
            plugin = StoragePlugin.MCAP if self.fmt == "ros2" else StoragePlugin.SQLITE3
            w2 = Bag2Writer(self._tmp, version=9, storage_plugin=plugin)
            if self.compress and plugin == StoragePlugin.MCAP:
                # zstd chunks inside the .mcap: still readable by the mcap library alone
                w2.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            w2.open()
            self._impl = w2
        else:
            self._fh = open(self._tmp, "wb")
            mw = McapWriter(self._fh, compression=CompressionType.ZSTD if self.compress else CompressionType.NONE,
                            enable_crcs=True, enable_data_crcs=True)
            mw.start(profile="ros1" if self.dialect == "ros1" else "ros2", library="fipp")
            self._impl = mw
        return self

    def _connection(self, topic: str, msgtype: str) -> Any:
        key = topic
        if key in self._conns:
            return self._conns[key]
        if self.fmt in ("bag", "ros2", "ros2-sqlite3"):
            conn = self._impl.add_connection(topic, msgtype, typestore=self.store)
        else:
            text, _ = self.store.generate_msgdef(msgtype, ros_version=1 if self.dialect == "ros1" else 2)
            schema_name = msgtype.replace("/msg/", "/") if self.dialect == "ros1" else msgtype
            sid = self._impl.register_schema(
                name=schema_name,
                encoding="ros1msg" if self.dialect == "ros1" else "ros2msg",
                data=text.encode(),
            )
            conn = self._impl.register_channel(
                topic=topic, message_encoding="ros1" if self.dialect == "ros1" else "cdr", schema_id=sid
            )
        self._conns[key] = conn
        return conn

    def write(self, topic: str, msgtype: str, log_ns: int, msg: Any) -> None:
        """Serialize ``msg`` of ``msgtype`` ('pkg/msg/Name') onto ``topic`` at ``log_ns``."""
        conn = self._connection(topic, msgtype)
        data = self.serialize(msg, msgtype)
        if self.fmt in ("bag", "ros2", "ros2-sqlite3"):
            self._impl.write(conn, int(log_ns), data)
        else:
            self._impl.add_message(channel_id=conn, log_time=int(log_ns), data=data, publish_time=int(log_ns))

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            if self.fmt in ("mcap", "mcap-ros1"):
                self._impl.finish()
                self._fh.close()
            else:
                self._impl.close()
                if exc_type is None and self.fmt == "ros2":
                    for storage in sorted(self._tmp.glob("*.mcap")):
                        add_crcs(storage)
        finally:
            if exc_type is None:
                os.replace(self._tmp, self.path)
                if self._tmp != self._tmp_root:
                    self._tmp_root.rmdir()
            else:
                _remove(self._tmp_root)


def _remove(p: Path) -> None:
    if p.is_dir():
        shutil.rmtree(p)
    elif p.exists():
        p.unlink()
