"""Which topics fipp uses as people tracks and as point clouds, and why."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..errors import UsageError
from ..recordings.base import TopicInfo
from ..recordings.messages import POINTCLOUD_TYPES, is_track_type

_TRACK_PREFERENCE = ("hdl_people_tracking", "hdl_people_tracking_msgs", "spencer_tracking_msgs", "people_msgs")


@dataclass(frozen=True)
class TopicChoice:
    """The chosen topic (or None) and a sentence saying why."""

    topic: str | None
    msgtype: str | None
    why: str


def _pick(cands: list[TopicInfo], kind: str, score: Callable[[TopicInfo], Any]) -> TopicChoice:
    if not cands:
        return TopicChoice(None, None, f"no topic of a {kind} type")
    ranked = sorted(cands, key=score)
    best = ranked[0]
    why = f"the only {kind} topic" if len(cands) == 1 else (
        f"chosen among {len(cands)} {kind} topics ({', '.join(c.name for c in ranked)}): "
        "ground-truth topics last, then by message family and message count"
    )
    return TopicChoice(best.name, best.msgtype, f"{best.msgtype}: {why}")


def choose_tracks(topics: list[TopicInfo], override: str | None) -> TopicChoice:
    """The people-track topic: the named one, else auto-detected by message type."""
    if override:
        return _named(topics, override, "tracks", is_track_type)
    cands = [t for t in topics if is_track_type(t.msgtype)]

    def score(t: TopicInfo) -> tuple[bool, int, int, str]:
        gt = "ground_truth" in t.name or "groundtruth" in t.name
        pkg = t.msgtype.split("/")[0]
        fam = _TRACK_PREFERENCE.index(pkg) if pkg in _TRACK_PREFERENCE else len(_TRACK_PREFERENCE)
        return (gt, fam, -t.count, t.name)

    return _pick(cands, "people-track", score)


def choose_cloud(topics: list[TopicInfo], override: str | None) -> TopicChoice:
    """The point-cloud topic: the named one, else the PointCloud2 topic with most messages."""
    if override:
        return _named(topics, override, "point cloud", lambda m: m in POINTCLOUD_TYPES)
    cands = [t for t in topics if t.msgtype in POINTCLOUD_TYPES]
    return _pick(cands, "sensor_msgs/msg/PointCloud2", lambda t: (-t.count, t.name))


def _named(topics: list[TopicInfo], name: str, kind: str, ok: Callable[[str], bool]) -> TopicChoice:
    by = {t.name: t for t in topics}
    if name not in by:
        raise UsageError(f"no topic {name!r} in the recording; topics: {', '.join(sorted(by)) or 'none'}")
    t = by[name]
    if not ok(t.msgtype):
        raise UsageError(f"topic {name!r} is {t.msgtype}, not a {kind} type fipp reads")
    return TopicChoice(t.name, t.msgtype, f"{t.msgtype}: named on the command line")
