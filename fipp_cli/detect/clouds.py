"""People in 3D point clouds: ground, static background, clusters, the person test.

Per scan (all numpy, no loop over points):

1. ``prepare``: drop non-finite points (counted), keep points between ``min_range_m`` and
   ``max_range_m`` (horizontal) of the sensor.
2. ``ground_heights``: the lowest point of each coarse ``ground_cell_m`` cell is a ground
   sample; a plane ``z = a x + b y + c`` is fitted by trimmed least squares (refit on the
   samples within ``ground_inlier_m``, ``ground_fit_iterations`` times, keeping the lower
   side: obstacles only raise a cell's lowest point). A tilted sensor or a sloped floor
   is a plane in the fixed frame. Where a cell's lowest point lies within
   ``ground_local_m`` of the plane it is that cell's ground (gentle curvature).
3. Obstacle points: ``obstacle_min_height_m <= h <= obstacle_max_height_m`` above ground.
4. Background (pass 1 over the recording, ``background.BackgroundGrid``): points in
   static cells are removed.
5. ``cluster``: the remaining points are rasterised at ``cluster_cell_m`` and 8-connected
   cells are labelled with ``scipy.ndimage.label`` (measured faster than open3d's DBSCAN
   at equal quality, ``docs/detection.md``).
6. ``classify``: per cluster the point count, the top height above ground, the vertical
   extent, the footprint's principal-axis lengths; every person test must pass. Person-
   height clusters longer than ``split_size_m`` (people side by side) are split along
   their long axis into ~0.6 m parts. The centroid moves ``centre_offset_m`` away from
   the sensor (a body's visible side lies in front of its axis).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import ndimage

from ..config.detect import DEFAULT_CONFIG, CloudDetectConfig, DetectConfig
from ..errors import BadInputError
from .background import BackgroundGrid, StaticMask
from .types import CloudScan, DetectionTable, DetectStats, concat_detections, detections_frame

_EIGHT = np.ones((3, 3), dtype=bool)
PERSON_PART_M = 0.6  # length of one person's share of a split cluster


@dataclass(frozen=True)
class Obstacles:
    """One scan reduced to its obstacle points: fixed-frame x, y and height above ground."""

    t: float
    sensor_xy: tuple[float, float]
    xy: np.ndarray  # (m, 2) float64
    h: np.ndarray  # (m,) float64
    first: np.ndarray  # (azimuth bins,) first-return range, for the background's free space


def _checked(scan: CloudScan, stats: DetectStats) -> tuple[np.ndarray, tuple[float, float, float, float]] | None:
    """The scan's finite xyz (float64) and pose, or None when it must be dropped."""
    pose = tuple(float(v) for v in scan.sensor_pose)
    if len(pose) != 4 or not np.all(np.isfinite(pose)) or not np.isfinite(scan.t):
        stats.scans_dropped += 1
        return None
    pts = np.asarray(scan.points)
    if pts.ndim != 2 or (pts.size and pts.shape[1] < 3) or not np.issubdtype(pts.dtype, np.number):
        raise BadInputError(f"scan at t={scan.t}: points must be an (n, 3) numeric array, got shape {pts.shape}")
    pts = pts[:, :3].astype(np.float64, copy=False)
    finite = np.isfinite(pts).all(axis=1)
    if not finite.all():
        stats.points_dropped_nonfinite += int((~finite).sum())
        pts = pts[finite]
    if len(pts) == 0:
        stats.empty_scans += 1
    return pts, (pose[0], pose[1], pose[2], pose[3])


def ground_heights(pts: np.ndarray, sensor_xy: tuple[float, float], cfg: CloudDetectConfig) -> np.ndarray:
    """Height of each point above the estimated ground (m)."""
    n = len(pts)
    if n == 0:
        return np.zeros(0)
    g = cfg.ground_cell_m
    half = int(np.ceil(cfg.max_range_m / g)) + 1
    w = 2 * half + 1
    ix = np.clip(np.floor((pts[:, 0] - sensor_xy[0]) / g).astype(np.int64) + half, 0, w - 1)
    iy = np.clip(np.floor((pts[:, 1] - sensor_xy[1]) / g).astype(np.int64) + half, 0, w - 1)
    cell = ix * w + iy
    zmin = np.full(w * w, np.inf)
    np.minimum.at(zmin, cell, pts[:, 2])
    have = np.flatnonzero(np.isfinite(zmin))
    # the sample of a cell is its lowest point itself (not the cell centre: on a slope the
    # lowest point sits at the downhill edge)
    lowest = np.flatnonzero(pts[:, 2] == zmin[cell])
    sx = np.zeros(w * w)
    sy = np.zeros(w * w)
    sx[cell[lowest]] = pts[lowest, 0]
    sy[cell[lowest]] = pts[lowest, 1]
    cx, cy, cz = sx[have], sy[have], zmin[have]
    A = np.c_[cx - sensor_xy[0], cy - sensor_xy[1], np.ones(len(have))]
    keep = np.ones(len(have), bool)
    coef = np.array([0.0, 0.0, np.median(cz)]) if len(have) else np.zeros(3)
    for _ in range(cfg.ground_fit_iterations):
        if keep.sum() < 3:
            break
        coef = np.linalg.lstsq(A[keep], cz[keep], rcond=None)[0]
        res = cz - A @ coef
        # obstacles raise a cell's lowest point: keep the lower side, a band above
        keep = (res < cfg.ground_inlier_m) & (res > -3 * cfg.ground_inlier_m)
    plane = (pts[:, 0] - sensor_xy[0]) * coef[0] + (pts[:, 1] - sensor_xy[1]) * coef[1] + coef[2]
    local = np.full(w * w, np.nan)
    resid = cz - A @ coef
    near = np.abs(resid) <= cfg.ground_local_m
    local[have[near]] = resid[near]
    corr = local[cell]
    ground = plane + np.where(np.isfinite(corr), corr, 0.0)
    return np.asarray(pts[:, 2] - ground)


def obstacles_of(scan: CloudScan, cfg: CloudDetectConfig, grid: BackgroundGrid, stats: DetectStats) -> Obstacles | None:
    """Steps 1-3 of the module docstring, plus the first returns for the background."""
    checked = _checked(scan, stats)
    if checked is None:
        return None
    pts, pose = checked
    sxy = (pose[0], pose[1])
    dx = pts[:, 0] - sxy[0]
    dy = pts[:, 1] - sxy[1]
    r = np.hypot(dx, dy)
    inr = (r >= cfg.min_range_m) & (r <= cfg.max_range_m)
    pts, r, dx, dy = pts[inr], r[inr], dx[inr], dy[inr]
    h = ground_heights(pts, sxy, cfg)
    obst = (h >= cfg.obstacle_min_height_m) & (h <= cfg.obstacle_max_height_m)
    xy = pts[obst, :2]
    first = grid.first_return(sxy, xy, seen_az=np.arctan2(dy, dx))
    return Obstacles(float(scan.t), sxy, xy, h[obst], first)


def cluster(xy: np.ndarray, cell_m: float) -> tuple[np.ndarray, int]:
    """Label of each point (0..k-1): 8-connected cells of a ``cell_m`` raster."""
    if len(xy) == 0:
        return np.zeros(0, np.int64), 0
    ij = np.floor(xy / cell_m).astype(np.int64)
    lo = ij.min(axis=0)
    ij -= lo
    shape = ij.max(axis=0) + 1
    raster = np.zeros(shape, bool)
    raster[ij[:, 0], ij[:, 1]] = True
    lab, k = ndimage.label(raster, structure=_EIGHT)
    return lab[ij[:, 0], ij[:, 1]].astype(np.int64) - 1, int(k)


def _features(xy: np.ndarray, h: np.ndarray, lab: np.ndarray, k: int) -> dict[str, np.ndarray]:
    """Per-cluster statistics from bincounts (vectorised over points)."""
    n = np.bincount(lab, minlength=k).astype(np.float64)
    sx = np.bincount(lab, xy[:, 0], k) / n
    sy = np.bincount(lab, xy[:, 1], k) / n
    ddx = xy[:, 0] - sx[lab]
    ddy = xy[:, 1] - sy[lab]
    cxx = np.bincount(lab, ddx * ddx, k) / n
    cyy = np.bincount(lab, ddy * ddy, k) / n
    cxy = np.bincount(lab, ddx * ddy, k) / n
    tr = cxx + cyy
    disc = np.sqrt(np.maximum((cxx - cyy) ** 2 / 4 + cxy * cxy, 0.0))
    l1 = tr / 2 + disc
    l2 = np.maximum(tr / 2 - disc, 0.0)
    top = np.full(k, -np.inf)
    np.maximum.at(top, lab, h)
    bottom = np.full(k, np.inf)
    np.minimum.at(bottom, lab, h)
    theta = 0.5 * np.arctan2(2 * cxy, cxx - cyy)  # long axis
    return {"n": n, "x": sx, "y": sy, "size": np.sqrt(12 * l1), "width": np.sqrt(12 * l2), "top": top,
            "bottom": bottom, "theta": theta}


def _split_long(xy: np.ndarray, h: np.ndarray, lab: np.ndarray, f: dict[str, np.ndarray], k: int,
                cfg: CloudDetectConfig) -> tuple[np.ndarray, int]:
    """Split person-height clusters longer than ``split_size_m`` along their long axis
    (1D k-means on the projection, k = round(size / 0.6)); loops over those few clusters."""
    long = np.flatnonzero((f["size"] > cfg.split_size_m) & (f["size"] < 4.0)
                          & (f["top"] >= cfg.person_min_height_m) & (f["top"] <= cfg.person_max_height_m))
    if len(long) == 0:
        return lab, k
    lab = lab.copy()
    order = np.argsort(lab, kind="stable")
    starts = np.searchsorted(lab[order], np.arange(k + 1))
    for c in long:
        idx = order[starts[c]:starts[c + 1]]
        parts = int(max(2, round(f["size"][c] / PERSON_PART_M)))
        u = (xy[idx, 0] - f["x"][c]) * np.cos(f["theta"][c]) + (xy[idx, 1] - f["y"][c]) * np.sin(f["theta"][c])
        centres = np.quantile(u, (np.arange(parts) + 0.5) / parts)
        for _ in range(8):
            a = np.argmin(np.abs(u[:, None] - centres[None]), axis=1)
            centres = np.array([u[a == j].mean() if (a == j).any() else centres[j] for j in range(parts)])
        a = np.argmin(np.abs(u[:, None] - centres[None]), axis=1)
        lab[idx] = np.where(a == 0, c, k + a - 1)
        k += parts - 1
    return lab, k


def classify(xy: np.ndarray, h: np.ndarray, sensor_xy: tuple[float, float], t: float,
             cfg: CloudDetectConfig) -> pd.DataFrame:
    """Cluster the non-background obstacle points of one scan and test each cluster."""
    lab, k = cluster(xy, cfg.cluster_cell_m)
    if k == 0:
        return detections_frame(t, *(np.zeros(0),) * 7)
    f = _features(xy, h, lab, k)
    lab, k2 = _split_long(xy, h, lab, f, k, cfg)
    if k2 != k:
        f = _features(xy, h, lab, k2)
    keep = f["n"] >= cfg.cluster_min_points
    f = {key: v[keep] for key, v in f.items()}
    vertical = f["top"] - f["bottom"]
    tests = np.stack([
        f["n"] >= cfg.person_min_points,
        (f["top"] >= cfg.person_min_height_m) & (f["top"] <= cfg.person_max_height_m),
        (f["size"] >= cfg.person_min_size_m) & (f["size"] <= cfg.person_max_size_m),
        f["width"] <= cfg.person_max_width_m,
        vertical >= cfg.person_min_vertical_m,
    ])
    is_person = np.asarray(tests.all(axis=0))
    score = tests.mean(axis=0) * np.minimum(1.0, f["n"] / (2.0 * cfg.person_min_points))
    dx = f["x"] - sensor_xy[0]
    dy = f["y"] - sensor_xy[1]
    r = np.maximum(np.hypot(dx, dy), 1e-6)
    x = f["x"] + cfg.centre_offset_m * dx / r
    y = f["y"] + cfg.centre_offset_m * dy / r
    return detections_frame(t, x, y, f["n"], f["size"], f["top"], score, is_person)


def detect_obstacles(obs: Obstacles, static: StaticMask, cfg: CloudDetectConfig) -> pd.DataFrame:
    """Step 4-6 for one reduced scan."""
    keep = ~static(obs.xy[:, 0], obs.xy[:, 1])
    return classify(obs.xy[keep], obs.h[keep], obs.sensor_xy, obs.t, cfg)


ScanSource = Iterable[CloudScan] | Callable[[], Iterable[CloudScan]]


def _background(c: CloudDetectConfig) -> BackgroundGrid:
    return BackgroundGrid(c.background_cell_m, c.max_range_m, c.background_azimuth_bins)


def detect_clouds(scans: ScanSource, cfg: DetectConfig = DEFAULT_CONFIG,
                  progress: Callable[[int], None] | None = None,
                  settle: Callable[[], bool] | None = None) -> DetectionTable:
    """Person detections in every scan of a recording.

    ``scans`` is either a callable returning a fresh iterator over the scans (two passes:
    the background pass, then the detection pass; memory flat in the recording's length)
    or a plain iterable, read once: each scan is then kept reduced to its obstacle points
    that are not already in the running background estimate (pruned every 50 scans), a
    few percent of the cloud; memory grows with the recording, so prefer the callable.
    ``progress`` (if given) is called with the number of scans done in each pass.
    ``settle`` (callable source only) is called after the background pass; when it returns
    True the source dropped scans that pass used, and the background is built again
    without them.
    """
    c = cfg.cloud
    stats = DetectStats()
    grid = _background(c)
    times: list[float] = []
    if callable(scans):
        while True:
            for i, scan in enumerate(scans()):
                o = obstacles_of(scan, c, grid, stats)
                if o is not None:
                    grid.update(o.sensor_xy, o.xy, o.first)
                if progress is not None:
                    progress(i + 1)
            if settle is None or not settle():
                break
            stats, grid = DetectStats(), _background(c)
        static = grid.static_mask(c.background_ratio, c.background_min_observed, c.background_dilate_cells)
        second = DetectStats()
        parts = []
        for i, scan in enumerate(scans()):
            o = obstacles_of(scan, c, grid, second)
            if o is None:
                continue
            times.append(o.t)
            parts.append(detect_obstacles(o, static, c))
            if progress is not None:
                progress(i + 1)
        stats.scans = len(times)
    else:
        kept: list[Obstacles] = []
        running = StaticMask(c.background_cell_m, (0, 0), np.zeros((0, 0), bool))
        for i, scan in enumerate(scans):
            o = obstacles_of(scan, c, grid, stats)
            if o is None:
                continue
            grid.update(o.sensor_xy, o.xy, o.first)
            if i % 50 == 49:
                running = grid.static_mask(c.background_ratio, max(c.background_min_observed, 10),
                                           c.background_dilate_cells)
            keep = ~running(o.xy[:, 0], o.xy[:, 1])
            kept.append(Obstacles(o.t, o.sensor_xy, o.xy[keep].astype(np.float32), o.h[keep].astype(np.float32),
                                  np.zeros(0)))
            times.append(o.t)
            if progress is not None:
                progress(i + 1)
        static = grid.static_mask(c.background_ratio, c.background_min_observed, c.background_dilate_cells)
        parts = [detect_obstacles(Obstacles(o.t, o.sensor_xy, o.xy.astype(np.float64), o.h.astype(np.float64),
                                            o.first), static, c) for o in kept]
        stats.scans = len(times)
    table = concat_detections(parts)
    stats.clusters = len(table)
    stats.people = int(table["is_person"].sum())
    return DetectionTable(table, np.asarray(times, np.float64), stats)


def iter_detect_clouds(scans: Iterable[CloudScan], static: StaticMask, cfg: DetectConfig) -> Iterator[pd.DataFrame]:
    """The detection pass alone, one frame of detections per scan, for a pipeline that
    built the background itself (``build_background``)."""
    c = cfg.cloud
    grid = _background(c)
    stats = DetectStats()
    for scan in scans:
        o = obstacles_of(scan, c, grid, stats)
        if o is not None:
            yield detect_obstacles(o, static, c)


def build_background(scans: Iterable[CloudScan], cfg: DetectConfig) -> StaticMask:
    """The background pass alone: the static cells of a recording."""
    c = cfg.cloud
    grid = _background(c)
    stats = DetectStats()
    for scan in scans:
        o = obstacles_of(scan, c, grid, stats)
        if o is not None:
            grid.update(o.sensor_xy, o.xy, o.first)
    return grid.static_mask(c.background_ratio, c.background_min_observed, c.background_dilate_cells)
