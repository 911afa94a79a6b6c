"""Grid geometry shared by visibility maps, flow fields and planners.

It lives a floor below the stages, beside ``schema`` (whose ``VisibilityMap.grid`` is one);
``fipp_cli.flow.grid`` re-exports it.

Cell ``(iy, ix)`` covers ``[x0 + ix*res, x0 + (ix+1)*res) x [y0 + iy*res, y0 + (iy+1)*res)``;
arrays are indexed ``[iy, ix]`` (row = y). Centres are at ``x0 + (ix + 0.5) * res``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .config import SettingError

#: a grid must be at least this many cells across the narrower side of its area: a coarser one
#: (``--resolution 1e308``: one cell over everything) is no field of the crowd, only its mean
MIN_CELLS_ACROSS = 4

#: m: a grid laid with ``local=True`` is aligned to multiples of its resolution counted from the multiple of
#: this nearest its corner (0 for an area within 500 m of the frame's origin: the same grid as ``local=False``),
#: so an area moved by whole kilometres (UTM-scale coordinates) gets the same cells, moved with it
LOCAL_ORIGIN_UNIT_M = 1000.0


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
    def covering(cls, xmin: float, xmax: float, ymin: float, ymax: float, resolution: float,
                 local: bool = False) -> Grid:
        """The smallest grid of this resolution, aligned to multiples of it, covering the box; counted
        from a local origin when ``local`` (see :data:`LOCAL_ORIGIN_UNIT_M`), else from 0."""
        u = LOCAL_ORIGIN_UNIT_M
        ox, oy = (round(xmin / u) * u, round(ymin / u) * u) if local else (0.0, 0.0)
        x0 = ox + np.floor((xmin - ox) / resolution) * resolution
        y0 = oy + np.floor((ymin - oy) / resolution) * resolution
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


def check_cell_size(box: tuple[float, float, float, float], resolution: float, setting: str,
                    path: str | Path | None = None, max_cells: int | None = None, max_setting: str = "") -> None:
    """Refuse a cell size for the area ``box = (xmin, xmax, ymin, ymax)`` before a grid is allocated:
    too coarse (fewer than :data:`MIN_CELLS_ACROSS` cells across its narrower side) or, with
    ``max_cells``, too fine (more cells than that); the refusal names ``setting`` and the limit."""
    width, height = box[1] - box[0], box[3] - box[2]
    narrow = min(width, height)
    area = f"the {width:.4g} x {height:.4g} m area"
    if not (np.isfinite(resolution) and resolution > 0):
        raise SettingError(setting, f"must be a finite cell size > 0 m, got {resolution!r}", path, resolution)
    if resolution * MIN_CELLS_ACROSS > narrow:
        raise SettingError(setting, f"cells of {resolution:.4g} m leave fewer than {MIN_CELLS_ACROSS} cells across "
                           f"{area}; use at most {narrow / MIN_CELLS_ACROSS:.4g} m", path, resolution)
    cells = np.ceil(width / resolution + 1) * np.ceil(height / resolution + 1)  # in floats: no overflow
    if max_cells is not None and cells > max_cells:
        raise SettingError(setting, f"cells of {resolution:.4g} m give about {cells:.4g} cells over {area}, more "
                           f"than {max_setting} = {max_cells}; use a coarser cell", path, resolution)
