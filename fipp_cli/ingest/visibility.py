"""Per-frame maps of observed cells and a static obstacle map, from streamed point clouds.

A cell is *observed* in a frame when it is no farther from the sensor than the farthest
return in its azimuth sector (free space up to what the beams hit). Returns between
``ground_max_z_m`` and ``obstacle_max_z_m`` above the ground (the 2nd percentile of the
scan's heights) are obstacle candidates; candidates within ``person_clearance_m`` of a
tracked person at that time are the person, not an obstacle. A cell hit in at least
``static_min_hit_ratio`` of the frames that observed it (and in two frames at least) is a
static obstacle.

Each scan is reduced (compiled loop, see ``scan.py``) to the reach of each azimuth
sector and a bitmap of obstacle candidates in a sensor-centred stencil, which are spooled
to a temporary file; the clouds themselves are dropped. Scans are handed over in batches (views
of the messages' buffers) to a worker thread that packs a batch's coordinates into one array
(exact: float32 as they are, other types as float64) and reduces it in one call of a kernel
running without the GIL, while the reader decompresses the next chunk. When the stream ends,
the grid is laid over everything seen and the spool is replayed into global per-frame masks.
Memory stays flat however long the recording.
"""

from __future__ import annotations

import os
import queue
import tempfile
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..config.ingest import VisibilityConfig
from ..flow.grid import Grid
from .scan import Stencil, replay_kernel, scan_batch_kernel

Scan = tuple[np.ndarray, np.ndarray, np.ndarray]  # x, y, z: views of one message


def _pack(scans: list[Scan]) -> tuple[np.ndarray, np.ndarray]:
    """(3, n) coordinates of a batch of scans and the first column of each (n + 1 offsets):
    float32 when every coordinate is float32 (the kernel sees the values of the message), else
    float64, which holds float32, float64 and the integer types exactly."""
    sizes = np.array([len(x) for x, _, _ in scans], dtype=np.int64)
    off = np.zeros(len(scans) + 1, np.int64)
    np.cumsum(sizes, out=off[1:])
    f32 = all(a.dtype == np.float32 for scan in scans for a in scan)
    xyz = np.empty((3, int(off[-1])), np.float32 if f32 else np.float64)
    for k, scan in enumerate(scans):
        for row, a in zip(xyz, scan, strict=True):
            row[off[k] : off[k + 1]] = a
    return xyz, off


def _call_into(fn: Callable[..., object], args: tuple[Any, ...], failed: list[BaseException]) -> None:
    """``fn(*args)`` on a helper thread; an exception goes to ``failed``."""
    try:
        fn(*args)
    except BaseException as exc:  # re-raised by the caller
        failed.append(exc)


class VisibilitySpool:
    """Reduce scans as they come; ``finish`` lays the grid and writes the per-frame masks.

    Spool and output masks live in plain temporary files written and read with positional
    I/O (no memory maps), so resident memory does not grow with the recording.
    """

    BATCH_SCANS = 16  # scans per hand-off to the worker thread
    BATCH_POINTS = 1 << 20  # and at most about this many points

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
        self._out_path: Path | None = None
        # the batch being filled: the scans' coordinate views, poses, first record
        self._scans: list[Scan] = []
        self._points = 0
        self._R: list[np.ndarray] = []
        self._t: list[np.ndarray] = []
        self._k0 = 0
        self._queue: queue.Queue[tuple[int, list[Scan], np.ndarray, np.ndarray] | None] = queue.Queue(2)
        self._worker: threading.Thread | None = None
        self._error: BaseException | None = None

    def __len__(self) -> int:
        return len(self._poses)

    def add(self, stamp_s: float, R: np.ndarray, t: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> None:
        """One scan: sensor-frame coordinates and the sensor pose (R, t) in the fixed frame."""
        k = len(self._poses)
        if k >= self._max:
            raise RuntimeError("more point clouds than the recording announced")
        self._queue_scan(R, t, x, y, z)
        res = self.cfg.resolution_m
        self._cells.append((int(np.floor(t[0] / res)), int(np.floor(t[1] / res))))
        self._poses.append((stamp_s, float(t[0]), float(t[1]), float(t[2]), float(np.arctan2(R[1, 0], R[0, 0]))))

    def _queue_scan(self, R: np.ndarray, t: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> None:
        """Add one scan to the batch as it is (views of the message, packed by the worker:
        :func:`_pack`); hand the batch over when full."""
        self._scans.append((x, y, z))
        self._R.append(R)
        self._t.append(t)
        self._points += len(x)
        if len(self._R) >= self.BATCH_SCANS or self._points >= self.BATCH_POINTS:
            self._submit()

    def _submit(self) -> None:
        """Hand the filled batch to the worker thread (started on first use)."""
        if not self._R:
            return
        if self._error is not None:
            raise self._error
        if self._worker is None:
            self._worker = threading.Thread(target=self._work, name="fipp-scan-reduce", daemon=True)
            self._worker.start()
        self._queue.put((self._k0, self._scans, np.stack(self._R).astype(np.float64),
                         np.stack(self._t).astype(np.float64)))
        self._k0 += len(self._R)
        self._scans, self._points = [], 0
        self._R, self._t = [], []

    def _work(self) -> None:
        """The worker: pack each batch, reduce it without the GIL, write its records at once."""
        c, st = self.cfg, self.stencil
        bins = c.azimuth_bins
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                if self._error is not None:
                    continue
                k0, scans, R, t = item
                xyz, off = _pack(scans)
                m = len(R)
                rec = np.empty((m, self._rec), np.uint8)
                reach32 = np.empty((m, bins), np.float32)
                hits = np.empty((m, self._nb), np.uint8)
                scan_batch_kernel(xyz, off, R, t, c.resolution_m, c.max_range_m, bins, st.rc, c.ground_max_z_m,
                                  c.obstacle_max_z_m, reach32, hits)
                rec[:, : 4 * bins] = reach32.view(np.uint8)
                rec[:, 4 * bins :] = hits
                os.pwrite(self._fd, rec.data, k0 * self._rec)
            except BaseException as exc:  # reported by the next add or by sync
                self._error = exc
            finally:
                self._queue.task_done()

    def sync(self) -> None:
        """Wait until every scan added so far is in the spool."""
        self._submit()
        if self._worker is not None:
            self._queue.join()
        if self._error is not None:
            raise self._error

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
        self.sync()
        n = len(self._poses)
        st = self.stencil
        rc, bins = st.rc, st.bins
        ncell = grid.nx * grid.ny
        out_nb = (ncell + 7) // 8
        fd, name = tempfile.mkstemp(prefix=".fipp-tmp-observed.", suffix=".bin", dir=self._path.parent)
        self._out_path = Path(name)
        obs_count = np.zeros(ncell, np.int32)
        hit_count = np.zeros(ncell, np.int32)
        # half of each chunk's frames are laid by a second thread (the kernel runs without the
        # GIL) into counts of its own, added at the end (integers: the same sums); not when the
        # grid is so large that a second pair of counts would weigh
        side_counts = (np.zeros(ncell, np.int32), np.zeros(ncell, np.int32)) if ncell <= 4_000_000 else None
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
                sx0, sy0 = cells[:, 0] - rc - gx0, cells[:, 1] - rc - gy0
                fixed = (st.index, st.gx, st.gy, st.reach2, st.sector, st.resolution)
                where = (grid.nx, grid.ny, grid.x0, grid.y0)
                h = m // 2 if side_counts is not None else 0  # frames [h:m] on a second thread
                helper: threading.Thread | None = None
                failed: list[BaseException] = []
                if h:
                    assert side_counts is not None
                    args = (reach2[h:], hits[h:], *fixed, sx0[h:], sy0[h:], *where, off[h:], pxy, clear2, rows[h:],
                            *side_counts)
                    helper = threading.Thread(target=_call_into, args=(replay_kernel, args, failed))
                    helper.start()
                try:
                    replay_kernel(reach2[: h or m], hits[: h or m], *fixed, sx0[: h or m], sy0[: h or m], *where,
                                  off, pxy, clear2, rows[: h or m], obs_count, hit_count)
                finally:
                    if helper is not None:
                        helper.join()
                if failed:
                    raise failed[0]
                os.write(fd, rows.tobytes())
        finally:
            os.close(fd)
        if side_counts is not None:
            obs_count += side_counts[0]
            hit_count += side_counts[1]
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
        """Stop the worker and drop the spool files."""
        if self._worker is not None:
            self._queue.put(None)
            self._worker.join()
            self._worker = None
        try:
            os.close(self._fd)
        except OSError:
            pass
        self._path.unlink(missing_ok=True)
        if self._out_path is not None:
            self._out_path.unlink(missing_ok=True)
