"""The static background: cells occupied in most of the scans that observed them.

A fixed-frame grid keeps two counters per cell: ``observed`` (the cell was seen free or
occupied in a scan) and ``occupied`` (it held an obstacle return). Free space comes from
a polar first-return model per scan: for each world-azimuth bin, the nearest obstacle
return around the sensor; cells nearer than that (minus one cell) in that bin were seen
free, cells holding a return were seen occupied, cells behind are unobserved (occluded).
Each update touches only the square window of ``max_range`` around the sensor (dense
numpy, no loop over points or cells), and the grid grows in blocks as the sensor moves,
so memory depends on the area covered, not on the recording's length.

A cell is static when ``occupied / observed >= ratio`` and ``observed >= min_observed``:
walls, pillars, bins and people who stand still for most of the recording. Walking
people occupy a cell for a few scans out of the many that see it free.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..errors import BadInputError

_BLOCK = 128  # growth step (cells)
_MAX_CELLS = 60_000_000  # ~ 480 MB of counters: a sensor wandering over > 1.5 km x 1.5 km at 0.2 m


class BackgroundGrid:
    """Streaming occupancy-ratio accumulator over a growing fixed-frame grid."""

    def __init__(self, resolution_m: float, max_range_m: float, azimuth_bins: int) -> None:
        self.res = float(resolution_m)
        self.max_range = float(max_range_m)
        self.bins = int(azimuth_bins)
        self.half = int(np.ceil(self.max_range / self.res)) + 1
        w = 2 * self.half + 1
        off = (np.arange(w) - self.half) * self.res
        ox, oy = np.meshgrid(off, off, indexing="ij")
        self._win_range = np.hypot(ox, oy)
        self._win_az = np.arctan2(oy, ox)
        self._win_bin = self._az_bin(self._win_az)
        self._in_disc = self._win_range <= self.max_range
        self.origin: tuple[int, int] | None = None  # global cell index of array element [0, 0]
        self.occupied = np.zeros((0, 0), np.uint32)
        self.observed = np.zeros((0, 0), np.uint32)
        self.updates = 0

    def _az_bin(self, az: np.ndarray) -> np.ndarray:
        b = np.floor((az + np.pi) * (self.bins / (2 * np.pi))).astype(np.int64)
        return np.clip(b, 0, self.bins - 1)

    def cell_of(self, x: np.ndarray | float, y: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Global integer cell indices."""
        return np.floor(np.asarray(x) / self.res).astype(np.int64), np.floor(np.asarray(y) / self.res).astype(np.int64)

    def _ensure(self, ix_lo: int, ix_hi: int, iy_lo: int, iy_hi: int) -> None:
        """Grow the arrays (in blocks) so cells [lo, hi] are inside."""
        if self.origin is None:
            self.origin = (ix_lo - _BLOCK, iy_lo - _BLOCK)
            shape = (ix_hi - ix_lo + 1 + 2 * _BLOCK, iy_hi - iy_lo + 1 + 2 * _BLOCK)
            self.occupied = np.zeros(shape, np.uint32)
            self.observed = np.zeros(shape, np.uint32)
            return
        x0, y0 = self.origin
        nx, ny = self.occupied.shape
        new_x0 = min(x0, ix_lo - (_BLOCK if ix_lo < x0 else 0))
        new_y0 = min(y0, iy_lo - (_BLOCK if iy_lo < y0 else 0))
        new_x1 = max(x0 + nx - 1, ix_hi + (_BLOCK if ix_hi > x0 + nx - 1 else 0))
        new_y1 = max(y0 + ny - 1, iy_hi + (_BLOCK if iy_hi > y0 + ny - 1 else 0))
        if (new_x0, new_y0, new_x1, new_y1) == (x0, y0, x0 + nx - 1, y0 + ny - 1):
            return
        shape = (new_x1 - new_x0 + 1, new_y1 - new_y0 + 1)
        if shape[0] * shape[1] > _MAX_CELLS:
            raise BadInputError(
                f"the sensor covers more than {_MAX_CELLS} background cells of {self.res} m; "
                "raise background_cell_m or split the recording"
            )
        for name in ("occupied", "observed"):
            old = getattr(self, name)
            new = np.zeros(shape, np.uint32)
            new[x0 - new_x0:x0 - new_x0 + nx, y0 - new_y0:y0 - new_y0 + ny] = old
            setattr(self, name, new)
        self.origin = (new_x0, new_y0)

    def first_return(self, sensor_xy: tuple[float, float], xy: np.ndarray, seen_az: np.ndarray | None = None,
                     seen_range: np.ndarray | None = None) -> np.ndarray:
        """Per azimuth bin, the nearest obstacle return (m) around ``sensor_xy``.

        Bins with some return (``seen_az``: azimuths of every return, obstacle or not)
        but no obstacle return are free to ``max_range`` (or to ``seen_range``, the
        farthest return of that bin, when given); bins with no return at all are 0
        (unobserved)."""
        first = np.zeros(self.bins)
        if seen_az is not None and len(seen_az):
            b = self._az_bin(seen_az)
            if seen_range is None:
                first[np.unique(b)] = self.max_range
            else:
                np.maximum.at(first, b, np.minimum(seen_range, self.max_range))
        if len(xy):
            dx = xy[:, 0] - sensor_xy[0]
            dy = xy[:, 1] - sensor_xy[1]
            b = self._az_bin(np.arctan2(dy, dx))
            r = np.hypot(dx, dy)
            obst = np.full(self.bins, np.inf)
            np.minimum.at(obst, b, r)
            first = np.where(np.isfinite(obst), obst, first)
        return first

    def update(self, sensor_xy: tuple[float, float], obstacle_xy: np.ndarray, first: np.ndarray) -> None:
        """Count one scan: ``obstacle_xy`` (m, 2) returns, ``first`` from ``first_return``."""
        sx = int(np.floor(sensor_xy[0] / self.res))
        sy = int(np.floor(sensor_xy[1] / self.res))
        h = self.half
        self._ensure(sx - h, sx + h, sy - h, sy + h)
        assert self.origin is not None
        x0, y0 = self.origin
        w = 2 * h + 1
        occ = np.zeros((w, w), bool)
        if len(obstacle_xy):
            cx, cy = self.cell_of(obstacle_xy[:, 0], obstacle_xy[:, 1])
            lx, ly = cx - (sx - h), cy - (sy - h)
            ok = (lx >= 0) & (lx < w) & (ly >= 0) & (ly < w)
            occ[lx[ok], ly[ok]] = True
        free = self._in_disc & (self._win_range < first[self._win_bin] - self.res)
        sl = (slice(sx - h - x0, sx + h + 1 - x0), slice(sy - h - y0, sy + h + 1 - y0))
        self.occupied[sl] += occ
        self.observed[sl] += occ | free
        self.updates += 1

    def static_mask(self, ratio: float, min_observed: int, dilate: int) -> StaticMask:
        """The static cells (grown by ``dilate`` cells) as a lookup."""
        if self.origin is None:
            return StaticMask(self.res, (0, 0), np.zeros((0, 0), bool))
        obs = self.observed
        mask = (obs >= min_observed) & (self.occupied >= ratio * obs)
        if dilate > 0 and mask.any():
            mask = ndimage.binary_dilation(mask, structure=np.ones((3, 3), bool), iterations=dilate)
        return StaticMask(self.res, self.origin, mask)


class StaticMask:
    """Lookup of static cells by fixed-frame position (outside the grid: not static)."""

    def __init__(self, res: float, origin: tuple[int, int], mask: np.ndarray) -> None:
        self.res = res
        self.origin = origin
        self.mask = mask

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        if self.mask.size == 0:
            return np.zeros(len(x), bool)
        ix = np.floor(x / self.res).astype(np.int64) - self.origin[0]
        iy = np.floor(y / self.res).astype(np.int64) - self.origin[1]
        nx, ny = self.mask.shape
        ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        out = np.zeros(len(x), bool)
        out[ok] = self.mask[ix[ok], iy[ok]]
        return out

    @property
    def cells(self) -> int:
        return int(self.mask.sum())
