"""Damaged and hostile inputs derived from the sample recordings and tables, built in the test.

Nothing here is committed as a damaged file: every case is made in a temporary folder from
``sample_data/`` or ``tests/data/`` by :func:`rewrite` (message-level edits, re-serialized
into any container), :func:`truncate` and :func:`overwrite` (byte-level damage).
"""

from __future__ import annotations

import copy
import random
import shutil
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from fipp_cli.recordings.base import Message
from fipp_cli.recordings.registry import open_recording
from fipp_cli.recordings.writers import ContainerFormat, RecordingWriter

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_data"
TEST_DATA = ROOT / "tests" / "data"
ZARA = TEST_DATA / "zara01_head.txt"  # 879 rows, frames 0, 10, ..., 1200 (0.4 s per 10 frames)
EXTRACT = ("--model", "kernel", "--resolution", "0.5", "--no-figures")  # a coarse kernel field, fast
# moving robot: tracks in velodyne, /tf map->base_link, /tf_static base_link->velodyne
MOVING = SAMPLES / "chaotic.mcap"
STATIC_BAG = SAMPLES / "single_flow.bag"
ROS2_BAG = SAMPLES / "double_flow_ros2"

Edit = Callable[[Message], Iterable[Message] | None]


def keep(message: Message) -> Iterable[Message]:
    return (message,)


def rewrite(src: Path, dst: Path, fmt: ContainerFormat = "mcap", edit: Edit = keep, *, until_s: float | None = None,
            skip_topics: tuple[str, ...] = ("/fipp/config",), compress: bool = True) -> Path:
    """Copy the recording ``src`` into ``dst`` (container ``fmt``), message by message through ``edit``
    (return the messages to write, or None to drop), keeping the first ``until_s`` seconds."""
    with open_recording(src) as reader:
        start = reader.start_ns
        topics = [t.name for t in reader.topics() if t.name not in skip_topics]
        with RecordingWriter(dst, fmt, compress=compress) as w:
            for m in reader.messages(topics):
                if until_s is not None and m.log_ns - start > until_s * 1e9:
                    break
                out = edit(Message(m.topic, m.msgtype, m.log_ns, copy.deepcopy(m.msg)))
                for e in out or ():
                    w.write(e.topic, e.msgtype, e.log_ns, e.msg)
    return dst


def copy_input(src: Path, dst: Path) -> Path:
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copyfile(src, dst)
    return dst


def truncate(src: Path, dst: Path, size: int) -> Path:
    """The first ``size`` bytes of the file ``src``."""
    dst.write_bytes(src.read_bytes()[:size])
    return dst


def overwrite(src: Path, dst: Path, offset: int, length: int, seed: int) -> Path:
    """``src`` with ``length`` seeded random bytes written at ``offset``."""
    data = bytearray(src.read_bytes())
    rng = random.Random(seed)
    for i in range(offset, min(offset + length, len(data))):
        data[i] = rng.randrange(256)
    dst.write_bytes(bytes(data))
    return dst


def tracks_of(message: Message) -> list[Any]:
    return list(message.msg.tracks)
