"""People from a recording's raw sensor topic: its point clouds (or 2D laser scans) placed in
the fixed frame through the recording's tf, detected, tracked.

Used by ingest when there is no tracker output (``--tracker auto|clouds|scan``). The topic is
read twice (the background pass, then the detection pass: memory flat in the recording's
length); messages are decoded one at a time and never kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..config import FippConfig
from ..config.detect import DetectConfig
from ..errors import BadInputError, TransformError
from ..ingest.frames import TfBuffer
from ..recordings.base import RecordingReader
from ..recordings.messages import stamp_ns
from ..recordings.pointcloud import cloud_to_array
from .clouds import detect_clouds
from .laser import detect_scans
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
    damaged_messages: int  # messages that could not be decoded (skipped, counted)
    snapshot: dict[str, np.ndarray] | None = None  # one scan's points for the report (detection_frame.npz)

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
            "stats": self.detections.stats.to_dict(),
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


def _cloud_scan(msg: Any, t: float, R: np.ndarray, origin: np.ndarray) -> CloudScan | None:
    """A PointCloud2 in the fixed frame (None when it cannot be decoded)."""
    try:
        cloud = cloud_to_array(msg)
    except ValueError:
        return None
    if cloud.dtype.names is None or not {"x", "y", "z"} <= set(cloud.dtype.names):
        return None
    xyz = np.stack([np.asarray(cloud[k], dtype=np.float64) for k in ("x", "y", "z")], axis=1)
    return CloudScan(t, xyz @ R.T + origin, (float(origin[0]), float(origin[1]), float(origin[2]), _yaw(R)))


def _laser_scan(msg: Any, t: float, R: np.ndarray, origin: np.ndarray) -> LaserScan2D | None:
    """A LaserScan with its frame's pose in the fixed frame (None when its fields are unusable)."""
    try:
        ranges = np.asarray(msg.ranges, dtype=np.float64)
        angle_min, increment = float(msg.angle_min), float(msg.angle_increment)
        range_min, range_max = float(msg.range_min), float(msg.range_max)
    except (TypeError, ValueError, AttributeError):
        return None
    if not (math.isfinite(angle_min) and math.isfinite(increment) and increment != 0.0):
        return None
    return LaserScan2D(t, angle_min, increment, ranges, range_min, range_max,
                       (float(origin[0]), float(origin[1]), _yaw(R)))


def _people(kind: str, reader: RecordingReader, topic: str, buf: TfBuffer, fixed: str, cfg: DetectConfig,
            use_log: bool, path: Path, progress: Callable[[int], None] | None) -> DetectedPeople:
    """The passes over ``topic``: each message placed through tf at its stamp and made a scan of
    ``kind`` (undecodable ones skipped and counted), detected, tracked, one snapshot kept."""
    placer = _Placer(buf, fixed, path)
    make = _cloud_scan if kind == "clouds" else _laser_scan
    state: dict[str, Any] = {"frame": "", "damaged": 0}

    def scans() -> Iterator[Any]:
        damaged = 0
        for message in reader.messages([topic]):
            frame = str(message.msg.header.frame_id).lstrip("/")
            ns = message.log_ns if use_log else stamp_ns(message.msg.header)
            R, origin = placer.pose(frame, ns)
            scan = make(message.msg, ns / 1e9, R, origin)
            if scan is None:
                damaged += 1
                continue
            state["frame"] = state["frame"] or frame
            yield scan
        state["damaged"] = damaged

    table = detect_clouds(scans, cfg, progress) if kind == "clouds" else detect_scans(scans, cfg, progress)
    people = _finish(kind, topic, str(state["frame"]), table, cfg, int(state["damaged"]), path)
    return replace(people, snapshot=_snapshot(scans, people.tracks))


def people_from_clouds(reader: RecordingReader, topic: str, buf: TfBuffer, fixed: str, cfg: DetectConfig,
                       use_log: bool, path: Path, progress: Callable[[int], None] | None = None) -> DetectedPeople:
    """Detect and track people in every PointCloud2 of ``topic`` (two passes over the topic)."""
    return _people("clouds", reader, topic, buf, fixed, cfg, use_log, path, progress)


def people_from_scans(reader: RecordingReader, topic: str, buf: TfBuffer, fixed: str, cfg: DetectConfig,
                      use_log: bool, path: Path, progress: Callable[[int], None] | None = None) -> DetectedPeople:
    """Detect (legs, paired) and track people in every LaserScan of ``topic`` (two passes)."""
    return _people("scan", reader, topic, buf, fixed, cfg, use_log, path, progress)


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
            path: Path) -> DetectedPeople:
    if not len(table.scan_times):
        raise BadInputError(f"{topic}: no usable {'point cloud' if kind == 'clouds' else 'laser scan'} "
                            f"({damaged} damaged messages)", path)
    tracks = track(table, cfg)
    if not len(tracks):
        raise BadInputError(
            f"{topic}: no person was tracked in {len(table.scan_times)} scans "
            f"({int(table.table['is_person'].sum()) if len(table.table) else 0} person detections); "
            "see docs/detection.md for the detector's settings", path)
    return DetectedPeople(kind, topic, frame, table, tracks, damaged)


def detect_people(reader: RecordingReader, source: str, topic: str, buf: TfBuffer, fixed: str, cfg: FippConfig,
                  use_log: bool, path: Path) -> DetectedPeople:
    """People in ``topic`` of ``source`` ``clouds`` or ``scan``, in ``fixed``, with ``cfg.detect``."""
    if source == "clouds":
        return people_from_clouds(reader, topic, buf, fixed, cfg.detect, use_log, path)
    if source == "scan":
        return people_from_scans(reader, topic, buf, fixed, cfg.detect, use_log, path)
    raise ValueError(f"not a detection source: {source}")
