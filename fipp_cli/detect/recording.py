"""People from a recording's raw sensor topic: its point clouds (or 2D laser scans) placed in
the fixed frame through the recording's tf, detected, tracked.

Used by ingest when there is no tracker output (``--tracker auto|clouds|scan``). The topic is
read twice (the background pass, then the detection pass: memory flat in the recording's
length); messages are decoded one at a time and never kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import notices
from ..config import FippConfig
from ..config.detect import DetectConfig
from ..config.ingest import IngestConfig
from ..errors import BadInputError, TransformError
from ..ingest.frames import TfBuffer
from ..recordings import door
from ..recordings.base import RecordingReader
from ..recordings.messages import stamp_ns
from ..recordings.pointcloud import CloudLayoutError, cloud_points, finite_xyz
from .clouds import detect_clouds
from .laser import detect_scans, scan_fault
from .legs import track_scans
from .sanity import Scene, TrackDoubts, scene_of_scans, track_doubts
from .track import track
from .types import CloudScan, DetectionTable, LaserScan2D


@dataclass(frozen=True)
class DetectedPeople:
    """What the detector made of one sensor topic: detections, tracks (fixed frame), counts."""

    kind: str  # "clouds" or "scan"
    topic: str
    sensor_frame: str
    detections: DetectionTable
    tracks: pd.DataFrame  # t, frame, id, x, y, vx, vy
    damaged_messages: int  # messages that could not be decoded or repeat a stamp (skipped, counted)
    snapshot: dict[str, np.ndarray] | None = None  # one scan's points for the report (detection_frame.npz)
    drops: dict[str, int] = field(default_factory=dict)  # those messages by reason
    doubts: TrackDoubts | None = None  # do the tracks look like clutter (``sanity.track_doubts``)

    def summary(self) -> dict[str, Any]:
        """What session.json records of the detector's work."""
        table = self.detections.table
        return {
            "kind": self.kind,
            "topic": self.topic,
            "sensor_frame": self.sensor_frame,
            "scans": int(len(self.detections.scan_times)),
            "detections": int(len(table)),
            "person_detections": int(table["is_person"].sum()) if len(table) else 0,
            "tracks": int(self.tracks["id"].nunique()) if len(self.tracks) else 0,
            "damaged_messages": self.damaged_messages,
            "dropped_messages": dict(self.drops),
            "stats": self.detections.stats.to_dict(),
            "model": self.detections.model,
            **({"doubts": self.doubts.to_dict()} if self.doubts is not None else {}),
        }


class _Placer:
    """Poses of the sensor frame in the fixed frame at message stamps (one lookup per message)."""

    def __init__(self, buf: TfBuffer, fixed: str, path: Path) -> None:
        self.buf, self.fixed, self.path = buf, fixed, path

    def pose(self, frame: str, ns: int) -> tuple[np.ndarray, np.ndarray]:
        if frame == self.fixed:
            return np.eye(3), np.zeros(3)
        try:
            R, t = self.buf.lookup(self.fixed, frame, np.array([ns], dtype=np.int64))
        except TransformError as exc:
            raise TransformError(f"cannot place sensor data in '{self.fixed}': {exc.message}", self.path) from None
        return R[0], t[0]


def _yaw(R: np.ndarray) -> float:
    return math.atan2(float(R[1, 0]), float(R[0, 0]))


class _Fault(Exception):
    """A message that cannot be decoded as it declares itself; ``reason`` groups the counts."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def _decode_cloud(msg: Any) -> np.ndarray:
    """A cloud's finite points (n, 3) float64 in its own frame (``PointCloud2``, Livox ``CustomMsg``,
    ``PointCloud``: ``pointcloud.cloud_points``), or :class:`_Fault` saying why not. The NaN
    padding of organised clouds (Ouster, Hesai: a NaN for every beam without a return) is dropped."""
    try:
        cloud = cloud_points(msg)
    except CloudLayoutError as exc:
        raise _Fault(exc.reason) from None
    return finite_xyz(cloud)[0]


def _decode_laser(msg: Any) -> tuple[np.ndarray, float, float, float, float]:
    """A LaserScan's ranges, angle_min, angle_increment, range_min, range_max, or :class:`_Fault`
    (``laser.scan_fault``: the angles and ranges must agree)."""
    try:
        ranges = np.asarray(msg.ranges, dtype=np.float64)
        angle_min, angle_max, increment = float(msg.angle_min), float(msg.angle_max), float(msg.angle_increment)
        range_min, range_max = float(msg.range_min), float(msg.range_max)
    except (TypeError, ValueError, AttributeError):
        raise _Fault("fields of the wrong type") from None
    fault = scan_fault(angle_min, angle_max, increment, int(ranges.size), range_min, range_max)
    if fault is not None or ranges.ndim != 1:
        raise _Fault(fault or "ranges not a 1D array")
    return ranges, angle_min, increment, range_min, range_max


def _cloud_scan(points: np.ndarray, t: float, R: np.ndarray, origin: np.ndarray) -> CloudScan:
    """Decoded cloud points placed in the fixed frame."""
    return CloudScan(t, points @ R.T + origin, (float(origin[0]), float(origin[1]), float(origin[2]), _yaw(R)))


def _laser_scan(fields: tuple[np.ndarray, float, float, float, float], t: float, R: np.ndarray,
                origin: np.ndarray) -> LaserScan2D:
    """A decoded LaserScan with its frame's pose in the fixed frame."""
    ranges, angle_min, increment, range_min, range_max = fields
    return LaserScan2D(t, angle_min, increment, ranges, range_min, range_max,
                       (float(origin[0]), float(origin[1]), _yaw(R)))


class _SensorTopic:
    """The messages of one sensor topic as scans in the fixed frame, for the detector's passes.

    The first pass records every message's header stamp and log time and decodes it; messages
    that cannot be decoded are counted by reason. ``settle`` (after that pass) applies the
    checks ``recordings/door.py`` applies to track topics (``door.check_stamps``: stamps off
    their log time dropped, backward stamps sorted or refused), drops stamps repeating an earlier
    message's (two scans cannot be taken at one instant), warns with the counts per topic and
    refuses past ``ingest.max_dropped_share``; later passes read only the messages kept. A
    message that tf cannot place is an error only if it is kept."""

    def __init__(self, kind: str, reader: RecordingReader, topic: str, buf: TfBuffer, fixed: str,
                 icfg: IngestConfig, use_log: bool, path: Path) -> None:
        self.kind, self.reader, self.topic, self.icfg, self.use_log, self.path = \
            kind, reader, topic, icfg, use_log, path
        self.placer = _Placer(buf, fixed, path)
        self.frame = ""
        self.keep: np.ndarray | None = None
        self.stamps: list[int] = []
        self.logs: list[int] = []
        self.faults: dict[int, str] = {}
        self.unplaced: dict[int, TransformError] = {}
        self.drops: dict[str, int] = {}
        self.sorted = True

    @property
    def noun(self) -> str:
        return "clouds" if self.kind == "clouds" else "scans"

    def __call__(self) -> Iterator[Any]:
        keep = self.keep
        first = keep is None
        decode = _decode_cloud if self.kind == "clouds" else _decode_laser
        make: Callable[[Any, float, np.ndarray, np.ndarray], Any] = \
            _cloud_scan if self.kind == "clouds" else _laser_scan
        for i, message in enumerate(self.reader.messages([self.topic])):
            if keep is not None and (i >= len(keep) or not keep[i]):
                continue
            header = message.msg.header
            ns = stamp_ns(header)
            if first:
                self.stamps.append(ns)
                self.logs.append(message.log_ns)
            try:
                decoded = decode(message.msg)
            except _Fault as fault:
                self.faults[i] = fault.reason
                continue
            if self.use_log:
                ns = message.log_ns
            frame = str(header.frame_id).lstrip("/")
            try:
                R, origin = self.placer.pose(frame, ns)
            except TransformError as exc:
                if not first:
                    raise
                self.unplaced.setdefault(i, exc)  # an error unless the stamp check drops the message
                continue
            self.frame = self.frame or frame
            yield make(decoded, ns / 1e9, R, origin)

    def settle(self) -> bool:
        """The checks after the first pass (see the class); True when messages that pass used are
        dropped now, so that the background is built again without them."""
        if self.keep is not None:
            return False
        n = len(self.stamps)
        stamps = np.asarray(self.logs if self.use_log else self.stamps, dtype=np.int64)
        logs = None if self.use_log else np.asarray(self.logs, dtype=np.int64)
        in_time = door.check_stamps(stamps, logs, self.topic, self.path, self.icfg)
        faulty = np.zeros(n, bool)
        faulty[list(self.faults)] = True
        for i, reason in self.faults.items():
            if in_time[i]:  # counted once: under the stamp check when that dropped it already
                self.drops[reason] = self.drops.get(reason, 0) + 1
        keep = in_time & ~faulty
        kept = np.flatnonzero(keep)
        _, first_of = np.unique(stamps[kept], return_index=True)  # each stamp's first occurrence
        repeated = np.ones(len(kept), bool)
        repeated[first_of] = False
        if repeated.any():
            self.drops[f"a header stamp repeating an earlier {self.noun[:-1]}'s"] = int(repeated.sum())
            keep[kept[repeated]] = False
        self.sorted = bool(np.all(np.diff(stamps[keep]) >= 0))
        self._report(n, int((~in_time).sum()))
        for i, exc in self.unplaced.items():
            if keep[i]:
                raise exc
        used_first = ~faulty
        used_first[list(self.unplaced)] = False
        self.keep = keep
        return bool((used_first & ~keep).any())

    def _report(self, n: int, off_stamps: int) -> None:
        """One warning with the counts of the messages dropped for damage (or the refusal)."""
        line = door.dropped_by_reason(self.topic, self.drops, n, self.noun)
        if line is None:
            return
        hint = ("; if the sensor does not set its header stamps, use --time-source log"
                if any("repeating" in r for r in self.drops) and not self.use_log else "")
        door.refuse_past_share(line, sum(self.drops.values()) + off_stamps, n, self.path, self.icfg, hint)
        notices.warn(line, str(self.path))


def _people(kind: str, reader: RecordingReader, topic: str, buf: TfBuffer, fixed: str, cfg: DetectConfig,
            use_log: bool, path: Path, progress: Callable[[int], None] | None,
            icfg: IngestConfig | None = None) -> DetectedPeople:
    """The passes over ``topic``: each message decoded (damaged ones dropped and counted), placed
    through tf at its stamp, checked at the door (``_SensorTopic``), detected, tracked, one
    snapshot kept."""
    source = _SensorTopic(kind, reader, topic, buf, fixed, icfg or IngestConfig(), use_log, path)
    if kind == "clouds":
        table = detect_clouds(source, cfg, progress, settle=source.settle)
    else:
        table = detect_scans(source, cfg, progress, settle=source.settle)
    if not source.sorted:  # door.check_stamps warned: "sorted by stamp"
        order = np.argsort(table.scan_times, kind="stable")
        table = DetectionTable(table.table.sort_values("t", kind="stable").reset_index(drop=True),
                               table.scan_times[order], table.stats, table.model, table.legs, table.static)
    # the scene's stillness and a map of every return (2D scans: one more cheap pass; clouds: not measured)
    scene = scene_of_scans(source(), source.frame == fixed) if kind == "scan" else None
    people = _finish(kind, topic, source.frame, table, cfg, sum(source.drops.values()), path, scene)
    people = replace(people, drops=dict(source.drops))
    return replace(people, snapshot=_snapshot(source, people.tracks))


def people_from_clouds(reader: RecordingReader, topic: str, buf: TfBuffer, fixed: str, cfg: DetectConfig,
                       use_log: bool, path: Path, progress: Callable[[int], None] | None = None,
                       icfg: IngestConfig | None = None) -> DetectedPeople:
    """Detect and track people in every PointCloud2 of ``topic`` (two passes over the topic);
    ``icfg`` holds the door's settings (stamps, ``max_dropped_share``)."""
    return _people("clouds", reader, topic, buf, fixed, cfg, use_log, path, progress, icfg)


def people_from_scans(reader: RecordingReader, topic: str, buf: TfBuffer, fixed: str, cfg: DetectConfig,
                      use_log: bool, path: Path, progress: Callable[[int], None] | None = None,
                      icfg: IngestConfig | None = None) -> DetectedPeople:
    """Detect (legs, paired) and track people in every LaserScan of ``topic`` (two passes)."""
    return _people("scan", reader, topic, buf, fixed, cfg, use_log, path, progress, icfg)


def busiest_stamp(tracks: pd.DataFrame) -> float:
    """The stamp with the most tracked people (the earliest of equals)."""
    counts = tracks.groupby("t").size()
    return float(counts.index[int(np.argmax(counts.to_numpy()))])


def _snapshot(scans: Callable[[], Iterator[CloudScan]] | Callable[[], Iterator[LaserScan2D]],
              tracks: pd.DataFrame, max_points: int = 40_000) -> dict[str, np.ndarray] | None:
    """The points (fixed frame, float32) of the scan where the most people are tracked, read once
    more up to that scan; at most ``max_points`` (evenly thinned) for the report's figure."""
    target = busiest_stamp(tracks)
    for scan in scans():
        if abs(scan.t - target) > 1e-6:
            continue
        if isinstance(scan, CloudScan):
            pts = np.asarray(scan.points, dtype=np.float64)[:, :3]
            pose = np.asarray(scan.sensor_pose, dtype=np.float64)
        else:
            ang = scan.angle_min + scan.angle_increment * np.arange(len(scan.ranges))
            r = np.asarray(scan.ranges, dtype=np.float64)
            ok = np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max)
            x0, y0, yaw = scan.sensor_pose
            pts = np.stack([x0 + r[ok] * np.cos(yaw + ang[ok]), y0 + r[ok] * np.sin(yaw + ang[ok]),
                            np.zeros(int(ok.sum()))], axis=1)
            pose = np.array([x0, y0, 0.0, yaw])
        pts = pts[np.isfinite(pts).all(axis=1)]
        if len(pts) > max_points:
            pts = pts[:: int(np.ceil(len(pts) / max_points))]
        return {"t": np.array(scan.t), "points": pts.astype(np.float32), "sensor_pose": pose}
    return None


def _finish(kind: str, topic: str, frame: str, table: DetectionTable, cfg: DetectConfig, damaged: int,
            path: Path, scene: Scene | None = None) -> DetectedPeople:
    if not len(table.scan_times):
        raise BadInputError(f"{topic}: no usable {'point cloud' if kind == 'clouds' else 'laser scan'} "
                            f"({damaged} damaged messages)", path)
    tracks = track_scans(table, cfg) if kind == "scan" else track(table, cfg)
    if not len(tracks):
        raise BadInputError(
            f"{topic}: no person was tracked in {len(table.scan_times)} scans "
            f"({int(table.table['is_person'].sum()) if len(table.table) else 0} person detections); "
            "see docs/detection.md for the detector's settings", path)
    doubts = track_doubts(tracks, table.scan_times, table.static, scene=scene)  # the detector's own map
    for line in doubts.warnings:  # one line each, with the numbers (docs/detection.md: When tracks look wrong)
        notices.warn(f"{topic}: {line}", str(path))
    return DetectedPeople(kind, topic, frame, table, tracks, damaged, doubts=doubts)


def detect_people(reader: RecordingReader, source: str, topic: str, buf: TfBuffer, fixed: str, cfg: FippConfig,
                  use_log: bool, path: Path) -> DetectedPeople:
    """People in ``topic`` of ``source`` ``clouds`` or ``scan``, in ``fixed``, with ``cfg.detect``."""
    if source == "clouds":
        return people_from_clouds(reader, topic, buf, fixed, cfg.detect, use_log, path, icfg=cfg.ingest)
    if source == "scan":
        return people_from_scans(reader, topic, buf, fixed, cfg.detect, use_log, path, icfg=cfg.ingest)
    raise ValueError(f"not a detection source: {source}")
