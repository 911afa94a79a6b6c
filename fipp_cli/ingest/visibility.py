"""Per-frame maps of observed cells and a static obstacle map, from point clouds.

A cell is *observed* in a frame when it lies no farther from the sensor than the farthest
return in its azimuth sector (free space up to what the beams hit). Returns between
``ground_max_z_m`` and ``obstacle_max_z_m`` above the ground that are not near a tracked
person are obstacle hits; a cell hit in at least ``static_min_hit_ratio`` of the frames
that observed it is a static obstacle. Work per frame is O(points + cells), vectorised.
Observed masks are packed to bits and spooled to a temporary file, so memory stays flat
however long the recording.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from ..config.ingest import VisibilityConfig
from ..flow.grid import Grid


class VisibilityAccumulator:
    """Feed one cloud per frame (already in the fixed frame); then ``arrays()``."""

    def __init__(self, grid: Grid, cfg: VisibilityConfig, max_frames: int, spool_dir: Path) -> None:
        self.grid = grid
        self.cfg = cfg
        n_cells = grid.nx * grid.ny
        self._nbytes = (n_cells + 7) // 8
        self._cx, self._cy = (a.reshape(-1) for a in grid.mesh())
        self._observed_count = np.zeros(n_cells, dtype=np.int32)
        self._hit_count = np.zeros(n_cells, dtype=np.int32)
        self._stamps: list[float] = []
        fd, name = tempfile.mkstemp(prefix=".fipp-tmp-observed.", suffix=".npy", dir=spool_dir)
        os.close(fd)
        self._spool_path = Path(name)
        self._spool = np.lib.format.open_memmap(
            self._spool_path, mode="w+", dtype=np.uint8, shape=(max(max_frames, 1), self._nbytes)
        )

    def add(self, stamp_s: float, sensor_xyz: np.ndarray, points: np.ndarray, people_xy: np.ndarray) -> None:
        """One frame: sensor position (3,), points (n, 3) in the fixed frame, tracked people (m, 2)."""
        k = len(self._stamps)
        if k >= self._spool.shape[0]:
            raise RuntimeError("more cloud frames than the recording announced")
        cfg = self.cfg
        g = self.grid
        d = points[:, :2] - sensor_xyz[None, :2]
        r = np.hypot(d[:, 0], d[:, 1])
        near = r <= cfg.max_range_m
        pts, d, r = points[near], d[near], r[near]
        bins = cfg.azimuth_bins
        sector = ((np.arctan2(d[:, 1], d[:, 0]) + np.pi) * (bins / (2 * np.pi))).astype(np.int64) % bins
        reach = np.zeros(bins)
        np.maximum.at(reach, sector, r)
        cdx, cdy = self._cx - sensor_xyz[0], self._cy - sensor_xyz[1]
        cr = np.hypot(cdx, cdy)
        csec = ((np.arctan2(cdy, cdx) + np.pi) * (bins / (2 * np.pi))).astype(np.int64) % bins
        observed = cr <= reach[csec] + 0.5 * g.resolution
        # obstacle candidates: above ground, below head height, not a tracked person
        if len(pts):
            ground = np.percentile(pts[:, 2], 2.0)
            h = pts[:, 2] - ground
            cand = (h > cfg.ground_max_z_m) & (h < cfg.obstacle_max_z_m)
            obs_pts = pts[cand]
            if len(obs_pts) and len(people_xy):
                dist, _ = cKDTree(people_xy).query(obs_pts[:, :2], k=1)
                obs_pts = obs_pts[dist > cfg.person_clearance_m]
            iy, ix, inside = g.index(obs_pts[:, 0], obs_pts[:, 1])
            hit = np.zeros(g.nx * g.ny, dtype=bool)
            hit[(iy * g.nx + ix)[inside]] = True
            observed |= hit
            self._hit_count += hit
        self._observed_count += observed
        self._spool[k] = np.packbits(observed)
        self._stamps.append(stamp_s)

    def arrays(self) -> dict[str, np.ndarray]:
        """The contents of visibility.npz (see fipp_cli/session.py)."""
        n = len(self._stamps)
        g = self.grid
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(self._observed_count > 0, self._hit_count / np.maximum(self._observed_count, 1), 0.0)
        static = (ratio >= self.cfg.static_min_hit_ratio) & (self._hit_count >= 2)
        return {
            **g.to_arrays(),
            "stamps": np.asarray(self._stamps, dtype=np.float64),
            "observed": self._spool[:n],
            "observed_ever": (self._observed_count > 0).reshape(g.shape),
            "obstacles": static.reshape(g.shape),
            "obstacle_ratio": ratio.astype(np.float32).reshape(g.shape),
        }

    def close(self) -> None:
        """Drop the spool file."""
        del self._spool
        try:
            self._spool_path.unlink()
        except FileNotFoundError:
            pass


def observed_mask(vis: dict[str, np.ndarray], k: int) -> np.ndarray:
    """Frame ``k``'s observed-cell mask (ny, nx) from visibility.npz arrays."""
    ny, nx = (int(v) for v in vis["grid_shape"])
    return np.unpackbits(vis["observed"][k])[: ny * nx].reshape(ny, nx).astype(bool)
