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
6. ``classify``: person-height clusters longer than ``split_size_m`` (people side by
   side) are split along their long axis into ~0.6 m parts; clusters of fewer than
   ``cluster_min_points`` are dropped. With ``classifier: model`` (the default) the
   shape features of ``cloud_features.py`` go through the learned model
   (``DetectorModel``, the packaged ``models/cloud_people.npz`` or ``model_path``):
   ``score`` is its output and ``is_person`` is ``score >= threshold``. With
   ``classifier: rules`` the point count, the top height above ground, the vertical
   extent and the footprint's principal-axis lengths must pass every threshold. The
   centroid moves ``centre_offset_m`` away from the sensor (a body's visible side lies
   in front of its axis).

``cloud_samples`` turns labelled scans into training rows for the model (``fipp
train-detector --kind clouds``, ``scripts/train_cloud_detector.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import ndimage

from ..config.detect import DEFAULT_CONFIG, CloudDetectConfig, DetectConfig
from ..errors import BadInputError
from .background import BackgroundGrid, StaticMask
from .cloud_features import FEATURE_SET, FEATURES, cluster_features, footprint_moments
from .model import DetectorModel, resolve_model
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
    m = footprint_moments(xy, lab, k)
    n, sx, sy, cxx, cyy, cxy, l1, l2 = m.n, m.x, m.y, m.cxx, m.cyy, m.cxy, m.l1, m.l2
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


def cloud_model(cfg: DetectConfig) -> DetectorModel | None:
    """The learned classifier ``cfg`` asks for (None for ``cloud.classifier: rules``): the file
    ``detect.model_path`` or the packaged default; a file of another feature set or features is
    refused (ModelError)."""
    if cfg.cloud.classifier == "rules":
        return None
    return resolve_model(cfg.model_path, FEATURE_SET, FEATURES)


@dataclass(frozen=True)
class Clusters:
    """The clusters of one scan that are reported (at least ``cluster_min_points``): the
    statistics of ``_features``, their shape features (rows of ``cloud_features.FEATURES``)
    and their reported position (moved ``centre_offset_m`` away from the sensor)."""

    f: dict[str, np.ndarray]
    X: np.ndarray  # (k, len(FEATURES))
    x: np.ndarray
    y: np.ndarray


def clusters_of(xy: np.ndarray, h: np.ndarray, sensor_xy: tuple[float, float], cfg: CloudDetectConfig,
                with_features: bool = True) -> Clusters:
    """Steps 5-6 before the person test: cluster, split, drop the small ones, describe."""
    lab, k = cluster(xy, cfg.cluster_cell_m)
    if k == 0:
        z = np.zeros(0)
        return Clusters(dict.fromkeys(("n", "x", "y", "size", "width", "top", "bottom", "theta"), z),
                        np.zeros((0, len(FEATURES))), z, z)
    f = _features(xy, h, lab, k)
    lab, k2 = _split_long(xy, h, lab, f, k, cfg)
    if k2 != k:
        f = _features(xy, h, lab, k2)
    keep = f["n"] >= cfg.cluster_min_points
    X = cluster_features(xy, h, lab, k2, sensor_xy)[keep] if with_features else np.zeros((int(keep.sum()), 0))
    f = {key: v[keep] for key, v in f.items()}
    dx = f["x"] - sensor_xy[0]
    dy = f["y"] - sensor_xy[1]
    r = np.maximum(np.hypot(dx, dy), 1e-6)
    return Clusters(f, X, f["x"] + cfg.centre_offset_m * dx / r, f["y"] + cfg.centre_offset_m * dy / r)


def rules_test(f: dict[str, np.ndarray], cfg: CloudDetectConfig) -> tuple[np.ndarray, np.ndarray]:
    """``classifier: rules``: is_person (every threshold passes) and a score (share passed,
    times a point-count ramp)."""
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
    return is_person, np.asarray(score, np.float64)


def classify(xy: np.ndarray, h: np.ndarray, sensor_xy: tuple[float, float], t: float,
             cfg: CloudDetectConfig, model: DetectorModel | None = None) -> pd.DataFrame:
    """Cluster the non-background obstacle points of one scan and test each cluster: with
    ``model`` (see ``cloud_model``) its score, else the rules."""
    c = clusters_of(xy, h, sensor_xy, cfg, with_features=model is not None)
    if model is None:
        is_person, score = rules_test(c.f, cfg)
    else:
        score = model.predict(c.X)
        is_person = score >= model.threshold
    return detections_frame(t, c.x, c.y, c.f["n"], c.f["size"], c.f["top"], score, is_person)


def detect_obstacles(obs: Obstacles, static: StaticMask, cfg: CloudDetectConfig,
                     model: DetectorModel | None = None) -> pd.DataFrame:
    """Step 4-6 for one reduced scan (``model``: the learned classifier, None = the rules)."""
    keep = ~static(obs.xy[:, 0], obs.xy[:, 1])
    return classify(obs.xy[keep], obs.h[keep], obs.sensor_xy, obs.t, cfg, model)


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
    model = cloud_model(cfg)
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
            parts.append(detect_obstacles(o, static, c, model))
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
                                            o.first), static, c, model) for o in kept]
        stats.scans = len(times)
    table = concat_detections(parts)
    stats.clusters = len(table)
    stats.people = int(table["is_person"].sum())
    described = None if model is None else model.describe(cfg.model_path)
    return DetectionTable(table, np.asarray(times, np.float64), stats, described, static=static)


def iter_detect_clouds(scans: Iterable[CloudScan], static: StaticMask, cfg: DetectConfig) -> Iterator[pd.DataFrame]:
    """The detection pass alone, one frame of detections per scan, for a pipeline that
    built the background itself (``build_background``)."""
    c = cfg.cloud
    model = cloud_model(cfg)
    grid = _background(c)
    stats = DetectStats()
    for scan in scans:
        o = obstacles_of(scan, c, grid, stats)
        if o is not None:
            yield detect_obstacles(o, static, c, model)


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


#: a cluster within this of a true person at its scan's stamp is a person sample (m) ...
PERSON_MATCH_M = 0.4
#: ... and one farther than this from every true person a clutter sample; those between are left out
CLUTTER_MIN_M = 1.0


def truth_stamp_index(times: np.ndarray, stamps: np.ndarray) -> np.ndarray:
    """For each scan time, the index of the truth stamp that labels it (the nearest, within half the
    median scan spacing; 0.05 s with one scan), or -1 when none does. ``stamps`` sorted, unique."""
    times = np.asarray(times, np.float64)
    out = np.full(len(times), -1, np.int64)
    if len(stamps) == 0 or len(times) == 0:
        return out
    tol = 0.5 * float(np.median(np.diff(np.sort(times)))) if len(times) > 1 else 0.05
    j = np.clip(np.searchsorted(stamps, times), 1, len(stamps) - 1) if len(stamps) > 1 else np.zeros(len(times),
                                                                                                     np.int64)
    if len(stamps) > 1:
        j = np.where(np.abs(stamps[j - 1] - times) < np.abs(stamps[j] - times), j - 1, j)
    near = np.abs(stamps[j] - times) <= tol
    out[near] = j[near]
    return out


def cloud_samples(scans: Sequence[CloudScan] | Callable[[], Iterable[CloudScan]], truth: pd.DataFrame | None,
                  cfg: DetectConfig = DEFAULT_CONFIG, background: bool = True, nobody: bool = False,
                  settle: Callable[[], bool] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Training rows from labelled scans: the shape features ``X`` (n, len(FEATURES)) of every
    reported cluster (the same clustering as detection, after the static background unless
    ``background`` is False), its label ``y`` (1 person, 0 clutter) and its scan's stamp ``t``.

    ``truth`` has columns ``t, id, x, y`` in the fixed frame (the people present, e.g. a
    simulator's ground truth); a scan is labelled by the truth rows of the nearest stamp
    within half the median scan spacing (``truth_stamp_index``; scans with none are skipped).
    A cluster within ``PERSON_MATCH_M`` of a true person is a person, one farther than
    ``CLUTTER_MIN_M`` from all of them clutter, the others are left out (a cluster beside a
    person is ambiguous). ``nobody``: a recording with nobody in it; ``truth`` is ignored,
    every scan counts and every cluster is clutter.

    ``scans`` is a sequence (kept reduced to obstacle points between the passes) or, as for
    ``detect_clouds``, a callable returning a fresh iterator: two passes, memory flat in the
    recording's length; ``settle`` is called after the first pass as there.
    """
    if not nobody:
        if truth is None:
            raise ValueError("cloud_samples needs a truth table unless nobody=True")
        missing = {"t", "x", "y"} - set(truth.columns)
        if missing:
            raise BadInputError(f"truth table lacks column(s) {', '.join(sorted(missing))} (want t, id, x, y)")
    c = cfg.cloud
    reduced, times, grid = _sample_passes(scans, c, settle)
    if background:
        static = grid.static_mask(c.background_ratio, c.background_min_observed, c.background_dilate_cells)
    else:
        static = StaticMask(c.background_cell_m, (0, 0), np.zeros((0, 0), bool))
    if nobody or truth is None:
        tt, txy, stamps = np.zeros(0), np.zeros((0, 2)), np.zeros(0)
    else:
        tt = truth["t"].to_numpy(np.float64)
        txy = truth[["x", "y"]].to_numpy(np.float64)
        stamps = np.unique(tt)
    stamp_of = dict(zip(times.tolist(), truth_stamp_index(times, stamps).tolist(), strict=True))
    Xs, ys, ts = [], [], []
    for o in reduced:  # one iteration per scan (clusters and points are vectorised inside)
        j = stamp_of.get(o.t, -1)
        if not nobody and j < 0:
            continue
        keep = ~static(o.xy[:, 0], o.xy[:, 1])
        cl = clusters_of(o.xy[keep], o.h[keep], o.sensor_xy, c)
        if len(cl.x) == 0:
            continue
        label = _cluster_labels(cl.x, cl.y, np.zeros((0, 2)) if nobody else txy[tt == stamps[j]])
        use = label >= 0
        Xs.append(cl.X[use])
        ys.append(label[use])
        ts.append(np.full(int(use.sum()), o.t))
    if not Xs:
        return np.zeros((0, len(FEATURES))), np.zeros(0, np.int64), np.zeros(0)
    return np.concatenate(Xs), np.concatenate(ys).astype(np.int64), np.concatenate(ts)


def _sample_passes(scans: Sequence[CloudScan] | Callable[[], Iterable[CloudScan]], c: CloudDetectConfig,
                   settle: Callable[[], bool] | None) -> tuple[Iterable[Obstacles], np.ndarray, BackgroundGrid]:
    """The first pass of :func:`cloud_samples` (the background grid, and the stamps of the scans with
    obstacle points) and what its second pass iterates: the scans reduced to their obstacle points."""
    stats = DetectStats()
    grid = _background(c)
    if callable(scans):
        source = scans
        while True:
            times_l = []
            for scan in source():
                o = obstacles_of(scan, c, grid, stats)
                if o is not None:
                    grid.update(o.sensor_xy, o.xy, o.first)
                    times_l.append(o.t)
            if settle is None or not settle():
                break
            stats, grid = DetectStats(), _background(c)
        final = grid

        def second() -> Iterator[Obstacles]:
            again = DetectStats()
            for scan in source():
                o = obstacles_of(scan, c, final, again)
                if o is not None:
                    yield o

        return second(), np.asarray(times_l, np.float64), grid
    kept: list[Obstacles] = []
    for scan in scans:
        o = obstacles_of(scan, c, grid, stats)
        if o is not None:
            grid.update(o.sensor_xy, o.xy, o.first)
            kept.append(o)
    return kept, np.array([o.t for o in kept], np.float64), grid


def _cluster_labels(x: np.ndarray, y: np.ndarray, people: np.ndarray) -> np.ndarray:
    """1 (person) for a cluster within ``PERSON_MATCH_M`` of a true person, 0 (clutter) for one farther than
    ``CLUTTER_MIN_M`` from all of them, -1 (left out) between."""
    if len(people):
        d = np.hypot(x[:, None] - people[None, :, 0], y[:, None] - people[None, :, 1]).min(axis=1)
    else:
        d = np.full(len(x), np.inf)
    return np.where(d <= PERSON_MATCH_M, 1, np.where(d > CLUTTER_MIN_M, 0, -1))
