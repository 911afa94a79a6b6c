"""Grid geometry shared by visibility maps, flow fields and planners.

Cell ``(iy, ix)`` covers ``[x0 + ix*res, x0 + (ix+1)*res) x [y0 + iy*res, y0 + (iy+1)*res)``;
arrays are indexed ``[iy, ix]`` (row = y). Centres are at ``x0 + (ix + 0.5) * res``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grid:
    """An axis-aligned 2D grid in the fixed frame (metres)."""

    x0: float
    y0: float
    resolution: float
    nx: int
    ny: int

    @property
    def shape(self) -> tuple[int, int]:
        return (self.ny, self.nx)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the covered area, for matplotlib's ``extent``."""
        return (self.x0, self.x0 + self.nx * self.resolution, self.y0, self.y0 + self.ny * self.resolution)

    def centers(self) -> tuple[np.ndarray, np.ndarray]:
        """1D arrays of cell-centre x (nx,) and y (ny,)."""
        r = self.resolution
        return self.x0 + (np.arange(self.nx) + 0.5) * r, self.y0 + (np.arange(self.ny) + 0.5) * r

    def mesh(self) -> tuple[np.ndarray, np.ndarray]:
        """2D arrays (ny, nx) of cell-centre x and y."""
        xs, ys = self.centers()
        return np.meshgrid(xs, ys)

    def index(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cell indices (iy, ix) of points and a mask of those inside the grid."""
        ix = np.floor((np.asarray(x) - self.x0) / self.resolution).astype(np.int64)
        iy = np.floor((np.asarray(y) - self.y0) / self.resolution).astype(np.int64)
        inside = (ix >= 0) & (ix < self.nx) & (iy >= 0) & (iy < self.ny)
        return iy, ix, inside

    def contains(self, x: float, y: float) -> bool:
        _, _, inside = self.index(np.array([x]), np.array([y]))
        return bool(inside[0])

    @classmethod
    def covering(cls, xmin: float, xmax: float, ymin: float, ymax: float, resolution: float) -> Grid:
        """The smallest grid of this resolution, aligned to multiples of it, covering the box."""
        x0 = np.floor(xmin / resolution) * resolution
        y0 = np.floor(ymin / resolution) * resolution
        nx = max(1, int(np.ceil((xmax - x0) / resolution - 1e-9)))
        ny = max(1, int(np.ceil((ymax - y0) / resolution - 1e-9)))
        return cls(float(x0), float(y0), float(resolution), nx, ny)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Arrays for an .npz: ``grid_origin`` (x0, y0), ``grid_resolution``, ``grid_shape`` (ny, nx)."""
        return {
            "grid_origin": np.array([self.x0, self.y0], dtype=np.float64),
            "grid_resolution": np.array(self.resolution, dtype=np.float64),
            "grid_shape": np.array([self.ny, self.nx], dtype=np.int64),
        }

    @classmethod
    def from_arrays(cls, z: dict[str, np.ndarray]) -> Grid:
        ny, nx = (int(v) for v in z["grid_shape"])
        x0, y0 = (float(v) for v in z["grid_origin"])
        return cls(x0, y0, float(z["grid_resolution"]), nx, ny)
