"""People in 2D laser scans: segments, legs, pairs of legs.

Per scan (numpy over beams, a loop only over the few leg pairs):

1. Beams with NaN or inf ranges, or outside ``[range_min, min(range_max, max_range_m)]``,
   are ignored (NaN/inf counted in ``DetectStats.beams_dropped_nonfinite``); inf beams
   still tell the background that their bearing was free.
2. Returns in static background cells (pass 1, as for clouds) are removed.
3. Segments: consecutive remaining returns (one missing beam is bridged) split where the
   range jumps by more than ``jump_m + jump_ratio * r``.
4. Legs: segments of at least ``min_points`` beams, ``leg_min_width_m``-``leg_max_width_m``
   wide (first to last point) and at most ``leg_max_depth_m`` deep in range. The centroid
   moves ``leg_centre_offset_m`` away from the sensor (the visible arc lies in front of
   the leg's axis).
5. People: legs closer than ``pair_max_m`` are paired greedily, nearest first; a pair is
   a person at its midpoint (score 1), an unpaired leg a person at its centre (score 0.5)
   when ``single_leg_is_person``. ``size`` is the pair's extent, ``height`` NaN (a 2D
   scan has none).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import numpy as np
import pandas as pd

from ..config.detect import DEFAULT_CONFIG, DetectConfig, LaserDetectConfig
from ..errors import BadInputError
from .background import BackgroundGrid, StaticMask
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
    xy = np.c_[pose[0] + rv * np.cos(a), pose[1] + rv * np.sin(a)]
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


def detect_scan(b: _Beams, static: StaticMask, cfg: LaserDetectConfig) -> pd.DataFrame:
    """Steps 2-5 for one scan."""
    keep = ~static(b.xy[:, 0], b.xy[:, 1])
    starts, seg = _segments(b, keep, cfg)
    if len(starts) == 0:
        return detections_frame(b.t, *(np.zeros(0),) * 7)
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
    li = np.flatnonzero(leg)
    if len(li) == 0:
        return detections_frame(b.t, *(np.zeros(0),) * 7)
    dx, dy = cx[li] - b.sxy[0], cy[li] - b.sxy[1]
    rr = np.maximum(np.hypot(dx, dy), 1e-6)
    lx = cx[li] + cfg.leg_centre_offset_m * dx / rr
    ly = cy[li] + cfg.leg_centre_offset_m * dy / rr
    lw, ln = width[li], n[li]
    m = len(li)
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
    score = np.r_[np.ones(len(pa)), np.full(len(single), 0.5)]
    is_person = np.r_[np.ones(len(pa), bool), np.full(len(single), cfg.single_leg_is_person)]
    return detections_frame(b.t, x, y, npts, size, np.full(len(x), np.nan), score, is_person)


LaserSource = Iterable[LaserScan2D] | Callable[[], Iterable[LaserScan2D]]


def _grid(c: LaserDetectConfig) -> BackgroundGrid:
    return BackgroundGrid(c.background_cell_m, c.max_range_m, 1440)


def _count(grid: BackgroundGrid, b: _Beams) -> None:
    first = grid.first_return(b.sxy, b.xy, seen_az=b.free_az)
    grid.update(b.sxy, b.xy, first)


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
    stats = DetectStats()
    grid = _grid(c)
    parts: list[pd.DataFrame] = []
    times: list[float] = []
    if callable(scans):
        while True:
            for i, s in enumerate(scans()):
                b = _beams(s, c, stats)
                if b is not None:
                    _count(grid, b)
                if progress is not None:
                    progress(i + 1)
            if settle is None or not settle():
                break
            stats, grid = DetectStats(), _grid(c)
        static = grid.static_mask(c.background_ratio, c.background_min_observed, c.background_dilate_cells)
        second = DetectStats()
        for i, s in enumerate(scans()):
            b = _beams(s, c, second)
            if b is None:
                continue
            times.append(b.t)
            parts.append(detect_scan(b, static, c))
            if progress is not None:
                progress(i + 1)
    else:
        kept = []
        for i, s in enumerate(scans):
            b = _beams(s, c, stats)
            if b is None:
                continue
            _count(grid, b)
            b.free_az = np.zeros(0)
            kept.append(b)
            if progress is not None:
                progress(i + 1)
        static = grid.static_mask(c.background_ratio, c.background_min_observed, c.background_dilate_cells)
        for b in kept:
            times.append(b.t)
            parts.append(detect_scan(b, static, c))
    stats.scans = len(times)
    table = concat_detections(parts)
    stats.clusters = len(table)
    stats.people = int(table["is_person"].sum())
    return DetectionTable(table, np.asarray(times, np.float64), stats)
