"""Per-frame maps of observed cells and a static obstacle map, from streamed point clouds.

A cell is *observed* in a frame when it is no farther from the sensor than the farthest
return in its azimuth sector (free space up to what the beams hit). Returns between
``ground_max_z_m`` and ``obstacle_max_z_m`` above the ground (the 2nd percentile of the
scan's heights) are obstacle candidates; candidates within ``person_clearance_m`` of a
tracked person at that time are the person, not an obstacle. A cell hit in at least
``static_min_hit_ratio`` of the frames that observed it (and in two frames at least) is a
static obstacle.

Each scan is reduced at once (compiled loop, see ``scan.py``) to the reach of each azimuth
sector and a bitmap of obstacle candidates in a sensor-centred stencil, which are spooled
to a temporary file; the clouds themselves are dropped. When the stream ends, the grid is laid over everything
seen and the spool is
replayed into global per-frame masks. Memory stays flat however long the recording.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..config.ingest import VisibilityConfig
from ..flow.grid import Grid
from .scan import Stencil, replay_kernel, scan_kernel


class VisibilitySpool:
    """Reduce scans as they come; ``finish`` lays the grid and writes the per-frame masks.

    Spool and output masks live in plain temporary files written and read with positional
    I/O (no memory maps), so resident memory does not grow with the recording.
    """

    def __init__(self, cfg: VisibilityConfig, max_frames: int, spool_dir: Path | None = None) -> None:
        self.cfg = cfg
        self.stencil = Stencil(cfg.resolution_m, cfg.max_range_m, cfg.azimuth_bins)
        self._nb = self.stencil.nbytes
        self._rec = cfg.azimuth_bins * 4 + self._nb  # per scan: reach2 (float32) + hit bitmap
        fd, name = tempfile.mkstemp(prefix=".fipp-tmp-scans.", suffix=".bin", dir=spool_dir)
        self._fd = fd
        self._path = Path(name)
        self._max = max(max_frames, 1)
        self._cells: list[tuple[int, int]] = []
        self._poses: list[tuple[float, float, float, float, float]] = []
        self._reach2 = np.zeros(cfg.azimuth_bins)
        self._wbuf = np.zeros((0, 3))
        self._hits = np.zeros(self._nb, np.uint8)
        self._out_path: Path | None = None

    def __len__(self) -> int:
        return len(self._poses)

    def add(self, stamp_s: float, R: np.ndarray, t: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> None:
        """One scan: sensor-frame coordinates and the sensor pose (R, t) in the fixed frame."""
        k = len(self._poses)
        if k >= self._max:
            raise RuntimeError("more point clouds than the recording announced")
        self._reduce(k, R, t, x, y, z)
        res = self.cfg.resolution_m
        self._cells.append((int(np.floor(t[0] / res)), int(np.floor(t[1] / res))))
        self._poses.append((stamp_s, float(t[0]), float(t[1]), float(t[2]), float(np.arctan2(R[1, 0], R[0, 0]))))

    def _reduce(self, k: int, R: np.ndarray, t: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> None:
        """One scan -> its sector reach and hit bitmap, record ``k`` of the spool."""
        if len(self._wbuf) < len(x):
            self._wbuf = np.zeros((max(len(x), 2 * len(self._wbuf)), 3))
        c, st = self.cfg, self.stencil
        scan_kernel(
            x,
            y,
            z,
            R,
            t,
            c.resolution_m,
            c.max_range_m,
            c.azimuth_bins,
            st.rc,
            c.ground_max_z_m,
            c.obstacle_max_z_m,
            self._reach2,
            self._wbuf,
            self._hits,
        )
        os.pwrite(self._fd, self._reach2.astype(np.float32).tobytes() + self._hits.tobytes(), k * self._rec)

    @property
    def poses(self) -> np.ndarray:
        """(n, 5): t, x, y, z, yaw of the sensor per scan."""
        return np.asarray(self._poses, dtype=np.float64).reshape(-1, 5)

    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) covered by the stencils of every scan."""
        cells = np.asarray(self._cells, dtype=np.int64).reshape(-1, 2)
        res, rc = self.cfg.resolution_m, self.stencil.rc
        return (
            (cells[:, 0].min() - rc) * res,
            (cells[:, 0].max() + rc + 1) * res,
            (cells[:, 1].min() - rc) * res,
            (cells[:, 1].max() + rc + 1) * res,
        )

    def finish(
        self, grid: Grid, people_at: Callable[[float], np.ndarray]
    ) -> tuple[dict[str, np.ndarray], dict[str, tuple[Path, np.dtype[Any], tuple[int, ...]]]]:
        """Replay the spool onto ``grid``; ``people_at(t)`` gives tracked (m, 2) positions.

        Returns the small arrays of visibility.npz and, for ``write_npz_streamed``, the
        per-frame ``observed`` masks as a raw file (valid until ``close()``).
        """
        n = len(self._poses)
        st = self.stencil
        side, rc, bins = st.side, st.rc, st.bins
        ncell = grid.nx * grid.ny
        out_nb = (ncell + 7) // 8
        fd, name = tempfile.mkstemp(prefix=".fipp-tmp-observed.", suffix=".bin", dir=self._path.parent)
        self._out_path = Path(name)
        obs_count = np.zeros(ncell, np.int32)
        hit_count = np.zeros(ncell, np.int32)
        gx0 = int(round(grid.x0 / grid.resolution))
        gy0 = int(round(grid.y0 / grid.resolution))
        clear2 = self.cfg.person_clearance_m**2
        chunk = max(1, min(n, (8 << 20) // max(out_nb, self._rec)))  # about 8 MB per read and write
        try:
            for k0 in range(0, n, chunk):
                k1 = min(n, k0 + chunk)
                m = k1 - k0
                raw = np.frombuffer(os.pread(self._fd, m * self._rec, k0 * self._rec), np.uint8).reshape(m, self._rec)
                reach2 = np.ascontiguousarray(raw[:, : 4 * bins]).view(np.float32).astype(np.float64)
                hits = np.ascontiguousarray(raw[:, 4 * bins :])
                cells = np.asarray(self._cells[k0:k1], dtype=np.int64).reshape(m, 2)
                people = [people_at(self._poses[k][0]) for k in range(k0, k1)]
                off = np.zeros(m + 1, np.int64)
                off[1:] = np.cumsum([len(p) for p in people])
                pxy = np.concatenate(people).astype(np.float64) if off[-1] else np.zeros((0, 2))
                rows = np.zeros((m, out_nb), np.uint8)
                replay_kernel(
                    reach2,
                    hits,
                    st.index,
                    st.range,
                    st.sector,
                    st.resolution,
                    cells[:, 0] - rc - gx0,
                    cells[:, 1] - rc - gy0,
                    side,
                    grid.nx,
                    grid.ny,
                    grid.x0,
                    grid.y0,
                    off,
                    pxy,
                    clear2,
                    rows,
                    obs_count,
                    hit_count,
                )
                os.write(fd, rows.tobytes())
        finally:
            os.close(fd)
        ratio = np.where(obs_count > 0, hit_count / np.maximum(obs_count, 1), 0.0)
        static = (ratio >= self.cfg.static_min_hit_ratio) & (hit_count >= 2)
        small = {
            **grid.to_arrays(),
            "stamps": self.poses[:, 0].copy(),
            "observed_ever": (obs_count > 0).reshape(grid.shape),
            "obstacles": static.reshape(grid.shape),
            "obstacle_ratio": ratio.astype(np.float32).reshape(grid.shape),
        }
        return small, {"observed": (self._out_path, np.dtype(np.uint8), (n, out_nb))}

    def close(self) -> None:
        """Drop the spool files."""
        try:
            os.close(self._fd)
        except OSError:
            pass
        self._path.unlink(missing_ok=True)
        if self._out_path is not None:
            self._out_path.unlink(missing_ok=True)
