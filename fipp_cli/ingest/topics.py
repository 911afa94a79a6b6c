"""Which topics fipp uses as people tracks and as point clouds, and why.

A topic named by a setting (``--tracks-topic``, ``--cloud-topic``, ``--scan-topic`` or their
``ingest.*_topic`` keys) that the recording lacks, or whose type fipp cannot read, is a
:class:`~fipp_cli.config.SettingError` naming the recording, the setting and the nearest
topics (``did you mean /velodyne_points?``), so that the CLI can name the option typed.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import notices
from ..config import SettingError
from ..errors import UsageError
from ..recordings.base import TopicInfo
from ..recordings.messages import (
    LASERSCAN_TYPES,
    POINTCLOUD_TYPES,
    PeopleKind,
    normalize_type,
    people_kind,
    refusal,
)

#: people-message packages in the order auto mode prefers them (after tracks before detections, ground truth
#: last): the paper's tracker, the people trackers, the driving stacks, the detectors, then the simulators'
#: agent lists (pedsim, CARLA's derived_object_msgs), which usually hold a simulator's truth, not a tracker's output
_TRACK_PREFERENCE = (
    "hdl_people_tracking", "hdl_people_tracking_msgs", "spencer_tracking_msgs", "people_msgs", "leg_tracker",
    "autoware_perception_msgs", "autoware_auto_perception_msgs", "vision_msgs", "pedsim_msgs",
    "derived_object_msgs",
)



def refused_why(msgtype: str) -> str:
    """Why fipp does not read people from a refused type (one sentence, naming the type)."""
    return refusal(msgtype) or f"{msgtype} is a people type fipp does not read"


class TopicError(SettingError, UsageError):
    """A topic setting names no topic of the recording, or one of a type fipp cannot read (exit 2)."""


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


def is_people_type(msgtype: str) -> bool:
    """A type fipp reads people from: tracks or detections (not a refused one)."""
    return people_kind(msgtype) in ("tracks", "detections")


@dataclass(frozen=True)
class PeopleTopic:
    """One topic of a people message type: what it holds and how many messages."""

    name: str
    msgtype: str
    kind: PeopleKind
    count: int
    ground_truth: bool

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "type": self.msgtype, "kind": self.kind, "count": self.count,
                "ground_truth": self.ground_truth}


def people_topics(topics: list[TopicInfo]) -> list[PeopleTopic]:
    """Every topic of a people type (refused ones too), in the order auto mode prefers them
    (:func:`choose_tracks`; refused ones last)."""
    found = []
    for t in topics:
        kind = people_kind(t.msgtype)
        if kind is not None:
            found.append(PeopleTopic(t.name, t.msgtype, kind, t.count, is_ground_truth(t.name)))
    return sorted(found, key=lambda p: (p.kind == "refused", *_rank(p)))


def _rank(p: PeopleTopic) -> tuple[bool, bool, int, int, str]:
    """Ground truth last, tracks before detections, then by message family and message count."""
    pkg = normalize_type(p.msgtype).split("/")[0]
    fam = _TRACK_PREFERENCE.index(pkg) if pkg in _TRACK_PREFERENCE else len(_TRACK_PREFERENCE)
    return (p.ground_truth, p.kind != "tracks", fam, -p.count, p.name)


def choose_tracks(topics: list[TopicInfo], override: str | None, path: str | Path | None = None) -> TopicChoice:
    """The people topic (tracks or detections): the named one, else auto-detected by message type
    (tracks before detections, then by family, ground truth last). A refused type named by the setting
    is a :class:`TopicError` saying why; in auto mode it is passed over, and the why says so."""
    if override:
        by = {t.name: t for t in topics}
        if override in by and people_kind(by[override].msgtype) == "refused":
            where = path if path is not None else notices.current_input()
            detail = refused_why(by[override].msgtype)
            raise TopicError("ingest.tracks_topic", detail, where, override, f"ingest.tracks_topic {override!r}: "
                             f"{detail}")
        return _named(topics, override, "tracks", is_people_type, "ingest.tracks_topic", path)
    found = people_topics(topics)
    usable = [p for p in found if p.kind != "refused"]
    refused = [p for p in found if p.kind == "refused"]
    unused = (f"; not used: {', '.join(p.name for p in refused)} ({refused_why(refused[0].msgtype)})"
              if refused else "")
    if not usable:
        return TopicChoice(None, None, f"no topic of a people-track type{unused}")
    best = usable[0]
    if len(usable) == 1:
        why = f"the only people-track topic ({best.kind})"
    else:
        why = (f"chosen among {len(usable)} people-track topics ({', '.join(p.name for p in usable)}): "
               "ground-truth topics last, tracks before detections, then by message family and message count")
    return TopicChoice(best.name, best.msgtype, f"{best.msgtype}: {why}{unused}")


def choose_cloud(topics: list[TopicInfo], override: str | None, path: str | Path | None = None) -> TopicChoice:
    """The point-cloud topic: the named one, else the point-cloud topic (PointCloud2, PointCloud, Livox
    CustomMsg) with most messages."""
    if override:
        return _named(topics, override, "point cloud", lambda m: m in POINTCLOUD_TYPES, "ingest.cloud_topic", path)
    cands = [t for t in topics if t.msgtype in POINTCLOUD_TYPES]
    return _pick(cands, "point cloud", lambda t: (-t.count, t.name))


def _named(topics: list[TopicInfo], name: str, kind: str, ok: Callable[[str], bool], setting: str,
           path: str | Path | None) -> TopicChoice:
    """The topic a setting names, or a refusal naming the recording, the setting and the near matches."""
    where = path if path is not None else notices.current_input()
    by = {t.name: t for t in topics}
    fitting = sorted(t.name for t in topics if ok(t.msgtype))
    listing = f"{kind} topics: {', '.join(fitting)}" if fitting else f"the recording has no {kind} topic"
    if name not in by:
        near = _near(name, fitting) or _near(name, sorted(by))
        hint = f"; did you mean {' or '.join(near)}?" if near else ""
        detail = f"no such topic{hint} ({listing})"
        raise TopicError(setting, detail, where, name, f"{setting} {name!r}: {detail}")
    t = by[name]
    if not ok(t.msgtype):
        detail = f"is {t.msgtype}, not a {kind} type fipp reads ({listing})"
        raise TopicError(setting, detail, where, name, f"{setting} {name!r}: {detail}")
    return TopicChoice(t.name, t.msgtype, f"{t.msgtype}: named on the command line")


def _near(name: str, names: list[str]) -> list[str]:
    """Up to two topics spelled like ``name`` (a missing leading slash first)."""
    slashed = [n for n in names if n.strip("/") == name.strip("/")]
    return (slashed or difflib.get_close_matches(name, names, n=2, cutoff=0.6))[:2]


def choose_scan(topics: list[TopicInfo], override: str | None, path: str | Path | None = None) -> TopicChoice:
    """The 2D laser topic: the named one, else the LaserScan topic with most messages."""
    if override:
        return _named(topics, override, "laser scan", lambda m: m in LASERSCAN_TYPES, "ingest.scan_topic", path)
    cands = [t for t in topics if t.msgtype in LASERSCAN_TYPES]
    return _pick(cands, "sensor_msgs/msg/LaserScan", lambda t: (-t.count, t.name))


def is_ground_truth(topic: str) -> bool:
    """A topic that holds a simulator's ground truth, not a tracker's output."""
    name = topic.lower()
    return "ground_truth" in name or "groundtruth" in name


@dataclass(frozen=True)
class TrackerChoice:
    """Where the people come from: a recorded track topic, or detection in clouds or scans, and why."""

    source: str  # "topic", "clouds" or "scan"
    tracks: TopicChoice  # the track topic (source "topic")
    sensor: TopicChoice | None  # the cloud or scan topic detection reads (source "clouds" or "scan")
    why: str


def choose_tracker(topics: list[TopicInfo], tracker: str, tracks_topic: str | None, cloud_topic: str | None,
                   scan_topic: str | None, path: str | Path | None = None) -> TrackerChoice:
    """Resolve ``--tracker``: auto = the recorded people topic (tracks or detections) when there is one
    (a named one, or one that is not a simulator's ground truth), else the point-cloud topic, else a
    LaserScan topic; a refused type (Detection2DArray) is never used, and the why says so.
    ``path`` (default: the CLI's current input) is the recording a refusal names."""
    tracks = choose_tracks(topics, tracks_topic, path)
    if tracker == "topic":
        return TrackerChoice("topic", tracks, None, "tracker output (--tracker topic)")
    if tracker == "clouds":
        cloud = choose_cloud(topics, cloud_topic, path)
        return TrackerChoice("clouds", tracks, cloud, "people detected in point clouds (--tracker clouds)")
    if tracker == "scan":
        scan = choose_scan(topics, scan_topic, path)
        return TrackerChoice("scan", tracks, scan, "people detected in 2D laser scans (--tracker scan)")
    if tracks.topic is not None and (tracks_topic or not is_ground_truth(tracks.topic)):
        if tracks.msgtype is not None and people_kind(tracks.msgtype) == "detections":
            return TrackerChoice("topic", tracks, None, "recorded detections, tracked by fipp (unless every "
                                 "detection carries a tracking id): the recording has a people-detection topic and "
                                 "no tracker output")
        return TrackerChoice("topic", tracks, None, "tracker output: the recording has a people-track topic")
    gt = " (only a ground-truth track topic, which is not tracker output)" if tracks.topic else ""
    refused = [p for p in people_topics(topics) if p.kind == "refused"]
    if refused:
        gt += f" ({', '.join(p.name for p in refused)} not used: {refused_why(refused[0].msgtype)})"
    cloud = choose_cloud(topics, cloud_topic, path)
    if cloud.topic is not None:
        return TrackerChoice("clouds", tracks, cloud, f"people detected in point clouds: no tracker output{gt}")
    scan = choose_scan(topics, scan_topic, path)
    if scan.topic is not None:
        return TrackerChoice("scan", tracks, scan, f"people detected in 2D laser scans: no tracker output "
                                                   f"and no point clouds{gt}")
    return TrackerChoice("topic", tracks, None, "no tracker output, point clouds or laser scans")
