"""The one registry of input formats: sniffed from the path and its first bytes, or named.

=========  =========================================================================
format     what it reads
=========  =========================================================================
rosbag1    ROS1 ``.bag`` (uncompressed, LZ4 or BZ2 chunks)
rosbag2    ROS2 bag folder (``metadata.yaml``; sqlite3 or mcap storage), or a bare ``.db3``
mcap       bare ``.mcap`` encoded ros2 (cdr) or ros1
eth-ucy    ETH/UCY ``frame ped_id x y`` table (needs ``--dt``)
hermes     HERMES ``ID FRAME X Y Z`` table (cm, 16 fps)
thor       THOR ``time_s,id,x,y,speed,angle`` CSV
csv        generic CSV with header ``t,id,x,y[,vx,vy]``
=========  =========================================================================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from ..errors import BadInputError, UsageError
from .base import RecordingReader
from .mcap_file import McapFileReader
from .rosbag import Db3Reader, Rosbag1Reader, Rosbag2Reader, ros2_storage_files
from .tables import TABLE_FORMATS, sniff_table

BAG1_MAGIC = b"#ROSBAG V2.0\n"
MCAP_MAGIC = b"\x89MCAP0\r\n"
SQLITE_MAGIC = b"SQLite format 3\x00"


def _head(path: Path, n: int = 16) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(n)
    except OSError:
        return b""


def _open_rosbag2(path: Path) -> RecordingReader:
    """A bare .db3, or a bag folder: plain .mcap storage through fipp's checked MCAP reader
    (CRCs, summary, message indexes), the rest (sqlite3, compressed files) through rosbags."""
    if path.is_file():
        return Db3Reader(path)
    files, plain_mcap = ros2_storage_files(path)
    if plain_mcap:
        return McapFileReader(path, files, fmt="rosbag2")
    return Rosbag2Reader(path)


@dataclass(frozen=True)
class Format:
    """One input format: how to recognise it and, for recordings, how to open it."""

    name: str
    kind: Literal["recording", "table"]
    description: str
    sniff: Callable[[Path], bool]
    opener: Callable[[Path], RecordingReader] | None = None


def _table_sniffer(name: str) -> Callable[[Path], bool]:
    """True for a file whose content sniffs as the table format ``name``."""

    def sniff(p: Path) -> bool:
        return p.is_file() and sniff_table(p) == name

    return sniff


FORMATS: dict[str, Format] = {
    f.name: f
    for f in (
        Format(
            "rosbag2",
            "recording",
            "ROS2 bag folder (sqlite3 or mcap storage) or bare .db3",
            lambda p: (p.is_dir() and (p / "metadata.yaml").is_file()) or _head(p).startswith(SQLITE_MAGIC),
            _open_rosbag2,
        ),
        Format("rosbag1", "recording", "ROS1 .bag", lambda p: _head(p).startswith(BAG1_MAGIC), Rosbag1Reader),
        Format(
            "mcap",
            "recording",
            "bare .mcap (ros1 or ros2 encoding)",
            lambda p: _head(p).startswith(MCAP_MAGIC),
            McapFileReader,
        ),
        *(
            Format(name, "table", f"{name} trajectory table", _table_sniffer(name))
            for name in TABLE_FORMATS
        ),
    )
}

FORMAT_NAMES: tuple[str, ...] = ("rosbag1", "rosbag2", "mcap", *TABLE_FORMATS)


def detect_format(path: str | Path, override: str | None = None) -> Format:
    """The format of ``path``: ``override`` if given, else sniffed from its content."""
    path = Path(path)
    if not path.exists():
        raise BadInputError("no such file or folder", path)
    if not (path.is_file() or path.is_dir()):  # a FIFO nobody writes to would block forever
        raise BadInputError("not a regular file or folder (a FIFO, socket or device); fipp reads files", path)
    if override is not None:
        if override not in FORMATS:
            raise UsageError(f"unknown format {override!r}; known: {', '.join(FORMAT_NAMES)}")
        return FORMATS[override]
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise BadInputError("folder is not a ROS2 bag (no metadata.yaml)", path)
    for name in FORMAT_NAMES:
        if FORMATS[name].sniff(path):
            return FORMATS[name]
    raise BadInputError(
        "unrecognised format (not a ROS1 bag, ROS2 bag, MCAP or known table); "
        f"name it with --format {'|'.join(FORMAT_NAMES)}",
        path,
    )


def open_recording(path: str | Path, override: str | None = None) -> RecordingReader:
    """An unopened reader for a recording (use it as a context manager)."""
    fmt = detect_format(path, override)
    if fmt.opener is None:
        raise UsageError(f"{path}: is a {fmt.name} table, not a recording with topics")
    return fmt.opener(Path(path))
