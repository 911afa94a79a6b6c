"""Per-frame maps of observed cells and a static obstacle map, from streamed point clouds.

A cell is *observed* in a frame when it is no farther from the sensor than the farthest
return in its azimuth sector (free space up to what the beams hit). Returns between
``ground_max_z_m`` and ``obstacle_max_z_m`` above the ground (the 2nd percentile of the
scan's heights) are obstacle candidates; candidates within ``person_clearance_m`` of a
tracked person at that time are the person, not an obstacle. A cell hit in at least
``static_min_hit_ratio`` of the frames that observed it (and in two frames at least) is a
static obstacle.

Each scan is reduced at once (compiled loop, see ``scan.py``) to two bitmaps in a
sensor-centred stencil, which are spooled to a temporary file; the clouds themselves are
dropped. When the stream ends, the grid is laid over everything seen and the spool is
replayed into global per-frame masks. Memory stays flat however long the recording.
"""

from __future__ import annotations

import os
import tempfile
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from typing import Callable

import numpy as np

from ..config.ingest import VisibilityConfig
from ..flow.grid import Grid
from .scan import Stencil, replay_kernel, scan_kernel


_MAX_INFLIGHT = 8


class VisibilitySpool:
    """Reduce scans as they come; ``finish`` lays the grid and returns visibility.npz arrays."""

    def __init__(self, cfg: VisibilityConfig, max_frames: int, spool_dir: Path | None = None) -> None:
        self.cfg = cfg
        self.stencil = Stencil(cfg.resolution_m, cfg.max_range_m, cfg.azimuth_bins)
        nb = self.stencil.nbytes
        fd, name = tempfile.mkstemp(prefix=".fipp-tmp-scans.", suffix=".npy", dir=spool_dir)
        os.close(fd)
        self._path = Path(name)
        self._spool = np.lib.format.open_memmap(self._path, mode="w+", dtype=np.uint8, shape=(max(max_frames, 1), 2, nb))
        self._cells: list[tuple[int, int]] = []
        self._poses: list[tuple[float, float, float, float, float]] = []
        self._reach2 = np.zeros(cfg.azimuth_bins)
        self._wbuf = np.zeros((0, 3))
        self._out_path: Path | None = None
        # scans are reduced on a worker thread (the kernel releases the GIL) while the
        # main thread reads and decodes the next messages; at most ``_MAX_INFLIGHT`` wait
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fipp-scan")
        self._inflight: deque[Future] = deque()

    def __len__(self) -> int:
        return len(self._poses)

    def add(self, stamp_s: float, R: np.ndarray, t: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> None:
        """One scan: sensor-frame coordinates and the sensor pose (R, t) in the fixed frame."""
        k = len(self._poses)
        if k >= self._spool.shape[0]:
            raise RuntimeError("more point clouds than the recording announced")
        c = self.cfg
        while len(self._inflight) >= _MAX_INFLIGHT:
            self._inflight.popleft().result()
        self._inflight.append(self._pool.submit(self._reduce, k, R, t, x, y, z))
        res = c.resolution_m
        self._cells.append((int(np.floor(t[0] / res)), int(np.floor(t[1] / res))))
        self._poses.append((stamp_s, float(t[0]), float(t[1]), float(t[2]), float(np.arctan2(R[1, 0], R[0, 0]))))

    def _reduce(self, k: int, R: np.ndarray, t: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> None:
        if len(self._wbuf) < len(x):
            self._wbuf = np.zeros((max(len(x), 2 * len(self._wbuf)), 3))
        c, st = self.cfg, self.stencil
        scan_kernel(x, y, z, R, t, c.resolution_m, c.max_range_m, c.azimuth_bins, st.rc,
                    c.ground_max_z_m, c.obstacle_max_z_m, st.index, st.range, st.sector,
                    self._reach2, self._wbuf, self._spool[k, 0], self._spool[k, 1])

    def drain(self) -> None:
        """Wait for every submitted scan."""
        while self._inflight:
            self._inflight.popleft().result()

    @property
    def poses(self) -> np.ndarray:
        """(n, 5): t, x, y, z, yaw of the sensor per scan."""
        return np.asarray(self._poses, dtype=np.float64).reshape(-1, 5)

    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) covered by the stencils of every scan."""
        cells = np.asarray(self._cells, dtype=np.int64).reshape(-1, 2)
        res, rc = self.cfg.resolution_m, self.stencil.rc
        return ((cells[:, 0].min() - rc) * res, (cells[:, 0].max() + rc + 1) * res,
                (cells[:, 1].min() - rc) * res, (cells[:, 1].max() + rc + 1) * res)

    def finish(self, grid: Grid, people_at: Callable[[float], np.ndarray]) -> dict[str, np.ndarray]:
        """Replay the spool onto ``grid``; ``people_at(t)`` gives tracked (m, 2) positions.

        The returned ``observed`` is memory-mapped; write it before ``close()``.
        """
        self.drain()
        n = len(self._poses)
        side, rc = self.stencil.side, self.stencil.rc
        ncell = grid.nx * grid.ny
        fd, name = tempfile.mkstemp(prefix=".fipp-tmp-observed.", suffix=".npy", dir=self._path.parent)
        os.close(fd)
        self._out_path = Path(name)
        observed = np.lib.format.open_memmap(self._out_path, mode="w+", dtype=np.uint8,
                                             shape=(max(n, 1), (ncell + 7) // 8))
        obs_count = np.zeros(ncell, np.int32)
        hit_count = np.zeros(ncell, np.int32)
        gx0 = int(round(grid.x0 / grid.resolution))
        gy0 = int(round(grid.y0 / grid.resolution))
        clear2 = self.cfg.person_clearance_m ** 2
        hits_row = np.zeros((ncell + 7) // 8, np.uint8)
        hits_k = np.zeros(ncell, np.int32)
        for k in range(n):
            cx, cy = self._cells[k]
            sx0, sy0 = cx - rc - gx0, cy - rc - gy0
            replay_kernel(self._spool[k, 0], sx0, sy0, side, grid.nx, grid.ny, observed[k], obs_count)
            if not self._spool[k, 1].any():
                continue
            hits_row[:] = 0
            hits_k[:] = 0
            replay_kernel(self._spool[k, 1], sx0, sy0, side, grid.nx, grid.ny, hits_row, hits_k)
            cells = np.flatnonzero(hits_k)
            people = people_at(self._poses[k][0])
            if len(people) and len(cells):
                hx = grid.x0 + (cells % grid.nx + 0.5) * grid.resolution
                hy = grid.y0 + (cells // grid.nx + 0.5) * grid.resolution
                d2 = (hx[:, None] - people[None, :, 0]) ** 2 + (hy[:, None] - people[None, :, 1]) ** 2
                cells = cells[d2.min(axis=1) > clear2]
            hit_count[cells] += 1
        ratio = np.where(obs_count > 0, hit_count / np.maximum(obs_count, 1), 0.0)
        static = (ratio >= self.cfg.static_min_hit_ratio) & (hit_count >= 2)
        return {
            **grid.to_arrays(),
            "stamps": self.poses[:, 0].copy(),
            "observed": observed[:n],
            "observed_ever": (obs_count > 0).reshape(grid.shape),
            "obstacles": static.reshape(grid.shape),
            "obstacle_ratio": ratio.astype(np.float32).reshape(grid.shape),
        }

    def close(self) -> None:
        """Drop the spool files (call after the arrays from ``finish`` are written)."""
        for f in self._inflight:
            f.cancel()
        self._pool.shutdown(wait=True)
        self._inflight.clear()
        self.__dict__.pop("_spool", None)
        self._path.unlink(missing_ok=True)
        if self._out_path is not None:
            self._out_path.unlink(missing_ok=True)


def observed_mask(vis: dict[str, np.ndarray], k: int) -> np.ndarray:
    """Frame ``k``'s observed-cell mask (ny, nx) from visibility.npz arrays."""
    ny, nx = (int(v) for v in vis["grid_shape"])
    return np.unpackbits(vis["observed"][k])[: ny * nx].reshape(ny, nx).astype(bool)
