"""People in 2D laser scans: segments, legs (learned or by rules), pairs of legs.

Per scan (numpy over beams and segments, a loop only over the few leg pairs):

1. Beams with NaN or inf ranges, or outside ``[range_min, min(range_max, max_range_m)]``,
   are ignored (NaN/inf counted in ``DetectStats.beams_dropped_nonfinite``); inf beams
   still tell the maps that their bearing was free.
2. ``classifier: model`` (the default): every return in segments as leg_tracker splits them
   (``segment_scan``: gaps over ``segment_dist_m``), each segment's features
   (``laser_features``) scored by the learned model (``model.DetectorModel``, the packaged
   one unless ``detect.model_path``); a segment of at least ``min_points`` beams scoring at
   least the threshold is a leg, unless it lies in an occupied cell of the occupancy map
   (pass 1: the returns of segments scoring below ``occupancy_max_score``).
   ``classifier: rules``: returns in static background cells (pass 1, as for clouds) are
   removed; segments split where the range jumps by more than ``jump_m + jump_ratio * r``;
   legs are segments of at least ``min_points`` beams, ``leg_min_width_m``-``leg_max_width_m``
   wide and at most ``leg_max_depth_m`` deep in range.
3. A leg's centroid moves ``leg_centre_offset_m`` away from the sensor (the visible arc lies
   in front of the leg's axis).
4. People: legs closer than ``pair_max_m`` are paired greedily, nearest first; a pair is
   a person at its midpoint (score: its legs' mean; the rules' legs score 1), an unpaired
   leg a person at its centre (its score times ``single_leg_weight``) when
   ``single_leg_is_person``. ``size`` is the pair's extent, ``height`` NaN (a 2D scan has
   none). docs/detection.md gives the measurements behind each choice.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
import pandas as pd

from ..config.detect import DEFAULT_CONFIG, DetectConfig, LaserDetectConfig
from ..errors import BadInputError
from .background import BackgroundGrid, StaticMask
from .laser_features import FEATURE_SET, FEATURES, segment_features
from .legs import leg_detections
from .model import DetectorModel, resolve_model
from .types import DetectionTable, DetectStats, LaserScan2D, concat_detections, detections_frame

#: how far ``angle_max`` may sit from ``angle_min + (len(ranges) - 1) * angle_increment``, in increments:
#: one beam either way (``pointcloud_to_laserscan`` sizes ``ranges`` as ``ceil((angle_max - angle_min) /
#: angle_increment)``, one beam short of the convention; some of its forks one beam more), plus 1 % for
#: float32 rounding (real Hokuyo scans of 768 beams sit 2e-5 increments off)
ANGLE_TOLERANCE_INCREMENTS = 1.01


def scan_fault(angle_min: float, angle_max: float, angle_increment: float, n: int, range_min: float,
               range_max: float) -> str | None:
    """Why one ``sensor_msgs/LaserScan`` cannot be decoded as it declares itself (None when it can).

    The ROS convention: beam ``i`` points at ``angle_min + i * angle_increment`` and
    ``angle_max = angle_min + (len(ranges) - 1) * angle_increment`` (within
    ``ANGLE_TOLERANCE_INCREMENTS``): an increment of the wrong sign, doubled, or ``ranges`` of
    another length than the angles imply are refused, never decoded as if consistent. ``range_min``
    must be finite and at least 0, ``range_max`` above it (``inf``: no limit). Per message, a few
    floats: never per beam."""
    if not (math.isfinite(angle_min) and math.isfinite(angle_max) and math.isfinite(angle_increment)) \
            or (angle_increment == 0.0 and n > 1):
        return "angle_min, angle_max or angle_increment not finite, or angle_increment 0"
    if n > 0:
        beams = (angle_max - angle_min) / angle_increment if angle_increment != 0.0 else 0.0
        if not abs(beams - (n - 1)) <= ANGLE_TOLERANCE_INCREMENTS:
            return "angle_increment disagrees with angle_min..angle_max and len(ranges)"
    if not (math.isfinite(range_min) and range_min >= 0.0 and range_max > range_min) or math.isnan(range_max):
        return "range_min/range_max not finite, negative or inverted"
    return None


class _Beams:
    """One scan's valid returns in the fixed frame."""

    __slots__ = ("az", "free_az", "idx", "r", "sxy", "t", "xy")

    def __init__(self, t: float, sxy: tuple[float, float], idx: np.ndarray, r: np.ndarray, xy: np.ndarray,
                 az: np.ndarray, free_az: np.ndarray) -> None:
        self.t, self.sxy, self.idx, self.r, self.xy, self.az, self.free_az = t, sxy, idx, r, xy, az, free_az


def _beams(scan: LaserScan2D, cfg: LaserDetectConfig, stats: DetectStats) -> _Beams | None:
    pose = tuple(float(v) for v in scan.sensor_pose)
    if len(pose) != 3 or not np.all(np.isfinite(pose)) or not np.isfinite(scan.t) \
            or not np.isfinite(scan.angle_min) or not np.isfinite(scan.angle_increment) or scan.angle_increment == 0:
        stats.scans_dropped += 1
        return None
    r = np.asarray(scan.ranges)
    if r.ndim != 1 or not np.issubdtype(r.dtype, np.number):
        raise BadInputError(f"laser scan at t={scan.t}: ranges must be a 1D numeric array, got shape {r.shape}")
    r = r.astype(np.float64, copy=False)
    finite = np.isfinite(r)
    stats.beams_dropped_nonfinite += int((~finite).sum())
    hi = min(float(scan.range_max), cfg.max_range_m) if np.isfinite(scan.range_max) else cfg.max_range_m
    lo = float(scan.range_min) if np.isfinite(scan.range_min) else 0.0
    valid = finite & (r >= lo) & (r <= hi)
    idx = np.flatnonzero(valid)
    ang = scan.angle_min + scan.angle_increment * np.arange(len(r)) + pose[2]
    free_az = ang[np.isposinf(r) | (finite & (r > hi))]
    rv = r[idx]
    a = ang[idx]
    xy = np.stack([pose[0] + rv * np.cos(a), pose[1] + rv * np.sin(a)], axis=1)
    if len(idx) == 0:
        stats.empty_scans += 1
    return _Beams(float(scan.t), (pose[0], pose[1]), idx, rv, xy, a, free_az)


def _segments(b: _Beams, keep: np.ndarray, cfg: LaserDetectConfig) -> tuple[np.ndarray, np.ndarray]:
    """Start indices (into the kept returns) and segment id of each kept return."""
    idx, r = b.idx[keep], b.r[keep]
    if len(idx) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    brk = np.r_[True, (np.diff(idx) > 2) | (np.abs(np.diff(r)) > cfg.jump_m + cfg.jump_ratio * r[1:])]
    starts = np.flatnonzero(brk)
    return starts, np.cumsum(brk) - 1


def _rule_legs(b: _Beams, static: StaticMask, cfg: LaserDetectConfig) -> _Legs:
    """Legs by thresholds (``classifier: rules``): static returns removed, segments split at range
    jumps, legs by point count, width and depth."""
    keep = ~static(b.xy[:, 0], b.xy[:, 1])
    starts, seg = _segments(b, keep, cfg)
    if len(starts) == 0:
        return _Legs.none()
    xy, r = b.xy[keep], b.r[keep]
    k = len(starts)
    n = np.bincount(seg, minlength=k)
    cx = np.bincount(seg, xy[:, 0], k) / n
    cy = np.bincount(seg, xy[:, 1], k) / n
    ends = np.r_[starts[1:], len(seg)] - 1
    width = np.hypot(*(xy[ends] - xy[starts]).T)
    depth = np.maximum.reduceat(r, starts) - np.minimum.reduceat(r, starts)
    leg = (n >= cfg.min_points) & (width >= cfg.leg_min_width_m) & (width <= cfg.leg_max_width_m) \
        & (depth <= cfg.leg_max_depth_m)
    return _Legs(cx[leg], cy[leg], width[leg], n[leg], np.ones(int(leg.sum())))


def segment_scan(b: _Beams, cfg: LaserDetectConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every return of a scan (at least one) in segments as leg_tracker splits them: a new segment
    where consecutive returns lie more than ``segment_dist_m`` apart or more than one beam is
    missing. Returns each return's segment, the segments' features (``laser_features``) and their
    centroids (fixed frame)."""
    rel = b.xy - np.asarray(b.sxy)
    brk = np.concatenate(([True], (np.diff(b.idx) > 2) | (np.hypot(*np.diff(rel, axis=0).T) > cfg.segment_dist_m)))
    seg = np.cumsum(brk) - 1
    k = int(seg[-1]) + 1
    feats = segment_features(rel, b.r, seg, k, b.idx)
    n = np.bincount(seg, minlength=k)
    return seg, feats, np.bincount(seg, b.xy[:, 0], k) / n, np.bincount(seg, b.xy[:, 1], k) / n


class _Segments:
    """One scan's returns split into segments, with their features and the model's scores."""

    __slots__ = ("cx", "cy", "n", "score", "seg", "width")

    def __init__(self, b: _Beams, cfg: LaserDetectConfig, model: DetectorModel) -> None:
        if len(b.idx) == 0:
            self.seg = np.zeros(0, np.int64)
            self.cx = self.cy = self.width = self.score = np.zeros(0)
            self.n = np.zeros(0, np.int64)
            return
        self.seg, feats, self.cx, self.cy = segment_scan(b, cfg)
        self.n = np.bincount(self.seg, minlength=len(feats))
        self.width = feats[:, FEATURES.index("width")]
        self.score = np.zeros(len(feats))
        scored = self.n >= cfg.min_points  # fewer beams are never a leg: not worth the trees' walk
        self.score[scored] = model.predict(feats[scored])

    def legs(self, cfg: LaserDetectConfig, threshold: float) -> np.ndarray:
        """Which segments are legs by score (and point count)."""
        out: np.ndarray = (self.score >= threshold) & (self.n >= cfg.min_points)
        return out


def _model_legs(b: _Beams, static: StaticMask, cfg: LaserDetectConfig, model: DetectorModel,
                threshold: float) -> _Legs:
    """Legs by the learned classifier (``classifier: model``) over every segment of the scan; with
    ``occupancy``, a leg whose centre lies in an occupied cell of the map of returns that are not
    legs is none."""
    segs = _Segments(b, cfg, model)
    leg = segs.legs(cfg, threshold)
    if cfg.occupancy and leg.any():
        leg &= ~static(segs.cx, segs.cy)
    return _Legs(segs.cx[leg], segs.cy[leg], segs.width[leg], segs.n[leg], segs.score[leg])


class _Legs:
    """The legs found in one scan: centres (fixed frame), widths, beam counts, scores."""

    __slots__ = ("n", "score", "w", "x", "y")

    def __init__(self, x: np.ndarray, y: np.ndarray, w: np.ndarray, n: np.ndarray, score: np.ndarray) -> None:
        self.x, self.y, self.w, self.n, self.score = x, y, w, n, score

    @classmethod
    def none(cls) -> _Legs:
        return cls(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, np.int64), np.zeros(0))


def _people(b: _Beams, legs: _Legs, cfg: LaserDetectConfig) -> pd.DataFrame:
    """Legs paired into people (step 5): nearest pairs first; a pair's score is its legs' mean, a
    single leg's its own times ``single_leg_weight`` (the rules score legs 1: pairs 1, single 0.5)."""
    if len(legs.x) == 0:
        return detections_frame(b.t, *(np.zeros(0),) * 7)
    dx, dy = legs.x - b.sxy[0], legs.y - b.sxy[1]
    rr = np.maximum(np.hypot(dx, dy), 1e-6)
    lx = legs.x + cfg.leg_centre_offset_m * dx / rr
    ly = legs.y + cfg.leg_centre_offset_m * dy / rr
    lw, ln, ls = legs.w, legs.n, legs.score
    m = len(lx)
    d = np.hypot(lx[:, None] - lx[None], ly[:, None] - ly[None])
    iu, ju = np.nonzero(np.triu(d <= cfg.pair_max_m, 1))
    order = np.argsort(d[iu, ju], kind="stable")
    used = np.zeros(m, bool)
    pairs = []
    for a, c in zip(iu[order], ju[order], strict=True):  # greedy, nearest first (few candidate pairs)
        if not used[a] and not used[c]:
            used[a] = used[c] = True
            pairs.append((a, c))
    pa = np.array([p[0] for p in pairs], np.int64)
    pc = np.array([p[1] for p in pairs], np.int64)
    single = np.flatnonzero(~used)
    x = np.r_[(lx[pa] + lx[pc]) / 2, lx[single]]
    y = np.r_[(ly[pa] + ly[pc]) / 2, ly[single]]
    npts = np.r_[ln[pa] + ln[pc], ln[single]]
    size = np.r_[d[pa, pc] + (lw[pa] + lw[pc]) / 2, lw[single]]
    score = np.r_[(ls[pa] + ls[pc]) / 2, ls[single] * cfg.single_leg_weight]
    is_person = np.r_[np.ones(len(pa), bool), np.full(len(single), cfg.single_leg_is_person)]
    return detections_frame(b.t, x, y, npts, size, np.full(len(x), np.nan), score, is_person)


class _Detector:
    """One recording's leg detector: the rules or a model with its threshold."""

    def __init__(self, cfg: DetectConfig) -> None:
        self.cfg = cfg.laser
        self.path = cfg.model_path
        self.model: DetectorModel | None = None
        self.threshold = 0.0
        if self.cfg.classifier == "model":
            self.model = resolve_model(cfg.model_path, FEATURE_SET, FEATURES)
            self.threshold = self.cfg.leg_threshold or self.model.threshold

    @property
    def dilate(self) -> int:
        """Cells the static map grows by: the rules' background, or the occupancy map's."""
        return self.cfg.background_dilate_cells if self.model is None else self.cfg.occupancy_dilate_cells

    def legs(self, b: _Beams, static: StaticMask) -> _Legs:
        if self.model is None:
            return _rule_legs(b, static, self.cfg)
        return _model_legs(b, static, self.cfg, self.model, self.threshold)

    def background(self, grid: BackgroundGrid, b: _Beams) -> None:
        """Count one scan into the map: with a model, only the returns of segments scoring below
        ``occupancy_max_score`` (surely not legs) are occupied: the occupancy map of the returns that
        are not people; every return blocks the view."""
        first = grid.first_return(b.sxy, b.xy, seen_az=b.free_az)
        if self.model is None or not self.cfg.occupancy or len(b.idx) == 0:
            grid.update(b.sxy, b.xy, first)
            return
        segs = _Segments(b, self.cfg, self.model)
        grid.update(b.sxy, b.xy[segs.score[segs.seg] < self.cfg.occupancy_max_score], first)

    def describe(self) -> dict[str, Any] | None:
        if self.model is None:
            return None
        return self.model.describe(self.path, self.threshold)


def _scan_people(b: _Beams, legs: _Legs, cfg: LaserDetectConfig, leg_parts: list[pd.DataFrame] | None) -> pd.DataFrame:
    """One scan's people (``_people``); its legs kept in ``leg_parts`` too (``people_from: leg_tracks``)."""
    if leg_parts is not None:
        leg_parts.append(leg_detections(b.t, b.sxy, legs.x, legs.y, legs.w, legs.n, legs.score, cfg))
    return _people(b, legs, cfg)


LaserSource = Iterable[LaserScan2D] | Callable[[], Iterable[LaserScan2D]]


def _grid(c: LaserDetectConfig) -> BackgroundGrid:
    return BackgroundGrid(c.background_cell_m, c.max_range_m, 1440)


def detect_scans(scans: LaserSource, cfg: DetectConfig = DEFAULT_CONFIG,
                 progress: Callable[[int], None] | None = None,
                 settle: Callable[[], bool] | None = None) -> DetectionTable:
    """Person detections in every 2D laser scan of a recording.

    ``scans`` is a callable returning a fresh iterator (two passes, memory flat) or a
    plain iterable read once (each scan's valid returns are kept until the background is
    known; a 2D scan is small, ~16 bytes per beam). ``settle`` (callable source only) is
    called after the background pass; when it returns True the source dropped scans that
    pass used, and the background is built again without them."""
    c = cfg.laser
    det = _Detector(cfg)
    stats = DetectStats()
    grid = _grid(c)
    parts: list[pd.DataFrame] = []
    leg_parts: list[pd.DataFrame] | None = [] if c.people_from == "leg_tracks" else None
    times: list[float] = []
    if callable(scans):
        while True:
            for i, s in enumerate(scans()):
                b = _beams(s, c, stats)
                if b is not None:
                    det.background(grid, b)
                if progress is not None:
                    progress(i + 1)
            if settle is None or not settle():
                break
            stats, grid = DetectStats(), _grid(c)
        static = grid.static_mask(c.background_ratio, c.background_min_observed, det.dilate)
        second = DetectStats()
        for i, s in enumerate(scans()):
            b = _beams(s, c, second)
            if b is None:
                continue
            times.append(b.t)
            parts.append(_scan_people(b, det.legs(b, static), c, leg_parts))
            if progress is not None:
                progress(i + 1)
    else:
        kept = []
        for i, s in enumerate(scans):
            b = _beams(s, c, stats)
            if b is None:
                continue
            det.background(grid, b)
            b.free_az = np.zeros(0)
            kept.append(b)
            if progress is not None:
                progress(i + 1)
        static = grid.static_mask(c.background_ratio, c.background_min_observed, det.dilate)
        for b in kept:
            times.append(b.t)
            parts.append(_scan_people(b, det.legs(b, static), c, leg_parts))
    stats.scans = len(times)
    table = concat_detections(parts)
    stats.clusters = len(table)
    stats.people = int(table["is_person"].sum())
    legs = concat_detections(leg_parts) if leg_parts is not None else None
    return DetectionTable(table, np.asarray(times, np.float64), stats, det.describe(), legs, static)
