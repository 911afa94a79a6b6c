"""What every recording reader yields: topic summaries and deserialized messages."""

from __future__ import annotations

from collections.abc import Collection, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Protocol


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a recording; ``msgtype`` is normalised to 'pkg/msg/Name'."""

    name: str
    msgtype: str
    count: int
    frame_id: str | None = None


@dataclass(frozen=True)
class Message:
    """One deserialized message: topic, type, log time (ns) and the rosbags message object."""

    topic: str
    msgtype: str
    log_ns: int
    msg: Any


class RecordingReader(Protocol):
    """A recording opened as a context manager; messages stream in log-time order."""

    path: Path
    format: str
    storage: str
    encoding: str

    def __enter__(self) -> RecordingReader: ...

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None: ...

    @property
    def start_ns(self) -> int: ...

    @property
    def end_ns(self) -> int: ...

    def topics(self) -> list[TopicInfo]:
        """Every topic with its type and message count."""
        ...

    def messages(self, topics: Collection[str]) -> Iterator[Message]:
        """Deserialized messages of the given topics in log-time order."""
        ...
