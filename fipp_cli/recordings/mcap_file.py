"""Bare ``.mcap`` files of any ROS profile, read with the mcap library.

rosbags reads only MCAP whose profile is ``ros2``; files made by ``mcap convert`` from
ROS1 bags, or by Foxglove, are ``ros1``-encoded. Both are read here: the mcap library
streams the records and a rosbags typestore, built from the schema text each file
carries (``ros1msg``, ``ros2msg`` or ``ros2idl``), deserializes them.
"""

from __future__ import annotations

import struct
from collections.abc import Collection, Iterator
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

from mcap.exceptions import McapError
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from ..errors import BadInputError
from .base import Message, TopicInfo
from .messages import normalize_type, typestore_for
from .salvage import SALVAGE_HINT, cause_of

_SEP = "=" * 80 + "\n"


class McapFileReader:
    """A bare MCAP file, encoded ros1 or ros2 (cdr)."""

    format = "mcap"
    storage = "mcap"

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.encoding = "unknown"
        self._fh: BinaryIO | None = None
        self._reader: Any = None
        self._summary: Any = None
        self._store: Any = None
        self._profile = ""

    def __enter__(self) -> McapFileReader:
        try:
            self._fh = open(self.path, "rb")
            self._reader = make_reader(self._fh, validate_crcs=True)
            self._profile = self._reader.get_header().profile
            self._summary = self._reader.get_summary()
        except Exception as exc:  # a cut or damaged file raises assorted kinds (struct.error, McapError, ...)
            self.__exit__(None, None, None)
            raise BadInputError(f"cannot read MCAP: {cause_of(exc)}; {SALVAGE_HINT}", self.path) from None
        if self._summary is None:
            self.__exit__(None, None, None)
            raise BadInputError(f"MCAP has no summary section (unfinished or truncated file); {SALVAGE_HINT}",
                                self.path)
        encs = {c.message_encoding for c in self._summary.channels.values()}
        if encs - {"ros1", "cdr"}:
            self.__exit__(None, None, None)
            raise BadInputError(
                f"MCAP channels use encoding(s) {', '.join(sorted(encs - {'ros1', 'cdr'}))}; fipp reads ros1 and cdr",
                self.path,
            )
        self.encoding = "ros1" if encs == {"ros1"} else "cdr" if encs == {"cdr"} else "mixed"
        self._store = self._build_typestore()
        return self

    def _build_typestore(self) -> Any:
        dialect = "ros1" if self.encoding == "ros1" else "ros2"
        types: dict[str, Any] = dict(typestore_for(dialect).fielddefs)
        for schema in self._summary.schemas.values():
            text = schema.data.decode("utf-8", errors="strict")
            name = normalize_type(schema.name)
            try:
                if schema.encoding in ("ros1msg", "ros2msg"):
                    types.update(get_types_from_msg(text, name))
                elif schema.encoding == "ros2idl":
                    if text.startswith(f"{_SEP}IDL: "):
                        for part in text.split(_SEP)[1:]:
                            types.update(get_types_from_idl(part.split("\n", 1)[1]))
                    else:
                        types.update(get_types_from_idl(text))
            except Exception as exc:  # the schema text is untrusted input
                raise BadInputError(f"bad schema for {schema.name}: {exc}", self.path) from None
        store = get_typestore(Stores.EMPTY)
        store.register(types)
        return store

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    @property
    def start_ns(self) -> int:
        st = self._summary.statistics
        return int(st.message_start_time) if st and st.message_count else 0

    @property
    def end_ns(self) -> int:
        st = self._summary.statistics
        return int(st.message_end_time) if st and st.message_count else 0

    def topics(self) -> list[TopicInfo]:
        st = self._summary.statistics
        counts = st.channel_message_counts if st else {}
        out: dict[str, TopicInfo] = {}
        for cid, ch in self._summary.channels.items():
            schema = self._summary.schemas.get(ch.schema_id)
            msgtype = normalize_type(schema.name) if schema else ""
            prev = out.get(ch.topic)
            out[ch.topic] = TopicInfo(ch.topic, msgtype, int(counts.get(cid, 0)) + (prev.count if prev else 0))
        return sorted(out.values(), key=lambda t: t.name)

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        assert self._reader is not None
        try:
            for schema, channel, message in self._reader.iter_messages(topics=list(topics), log_time_order=True):
                name = normalize_type(schema.name)
                if channel.message_encoding == "ros1":
                    obj = self._store.deserialize_ros1(message.data, name)
                else:
                    obj = self._store.deserialize_cdr(message.data, name)
                yield Message(channel.topic, name, int(message.log_time), obj)
        except (McapError, EOFError, ValueError, KeyError, struct.error) as exc:  # CRC mismatch is a ValueError
            raise BadInputError(f"cannot read MCAP: {cause_of(exc)}; {SALVAGE_HINT}", self.path) from None
        except Exception as exc:  # corrupt payloads surface as assorted deserializer errors
            if isinstance(exc, BadInputError):
                raise
            raise BadInputError(f"cannot decode MCAP message: {cause_of(exc)}; {SALVAGE_HINT}", self.path) from None
