"""``FlowField``: a time-dependent 2D velocity field on a grid, as validate and plan use it.

Stored as ``flow.npz`` (plain numpy, no fipp needed to read it): ``u``, ``v`` (T, ny, nx)
float32 m/s, ``known`` (T, ny, nx) bool (cells with an estimate), ``times`` (T,) float64 s,
``grid_origin``, ``grid_resolution``, ``grid_shape``, ``model`` (str) and ``meta_json``
(the effective configuration and provenance as a JSON string).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BadInputError
from ..session import write_npz_atomic
from .grid import Grid


@dataclass(frozen=True)
class FlowField:
    """Velocity (m/s) per frame and cell; unknown cells hold 0."""

    grid: Grid
    times: np.ndarray  # (T,) float64, ascending
    u: np.ndarray  # (T, ny, nx) float32
    v: np.ndarray  # (T, ny, nx) float32
    known: np.ndarray  # (T, ny, nx) bool
    model: str = "unknown"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        T = len(self.times)
        want = (T, self.grid.ny, self.grid.nx)
        for name in ("u", "v", "known"):
            arr = getattr(self, name)
            if arr.shape != want:
                raise ValueError(f"FlowField.{name} has shape {arr.shape}, expected {want}")
        if T and np.any(np.diff(self.times) < 0):
            raise ValueError("FlowField.times must be ascending")

    # -- sampling ---------------------------------------------------------------------
    def _time_weights(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Indices k0, k1 and weight w of k1 for linear interpolation in time (clamped)."""
        T = len(self.times)
        if T == 1:
            z = np.zeros(t.shape, dtype=np.int64)
            return z, z, np.zeros(t.shape)
        k1 = np.clip(np.searchsorted(self.times, t, side="right"), 1, T - 1)
        k0 = k1 - 1
        span = self.times[k1] - self.times[k0]
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.where(span > 0, (t - self.times[k0]) / span, 0.0)
        return k0, k1, np.clip(w, 0.0, 1.0)

    def _bilinear(self, arr: np.ndarray, k: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        g = self.grid
        fx = (x - g.x0) / g.resolution - 0.5
        fy = (y - g.y0) / g.resolution - 0.5
        ix0 = np.floor(fx).astype(np.int64)
        iy0 = np.floor(fy).astype(np.int64)
        ax = fx - ix0
        ay = fy - iy0
        ix0c = np.clip(ix0, 0, g.nx - 1)
        ix1c = np.clip(ix0 + 1, 0, g.nx - 1)
        iy0c = np.clip(iy0, 0, g.ny - 1)
        iy1c = np.clip(iy0 + 1, 0, g.ny - 1)
        a = arr[k, iy0c, ix0c] * (1 - ax) * (1 - ay)
        a = a + arr[k, iy0c, ix1c] * ax * (1 - ay)
        a = a + arr[k, iy1c, ix0c] * (1 - ax) * ay
        a = a + arr[k, iy1c, ix1c] * ax * ay
        result: np.ndarray = a
        return result

    def sample(self, x: Any, y: Any, t: Any) -> tuple[np.ndarray, np.ndarray]:
        """Velocity (u, v) at points: bilinear between cell centres, linear between frames.

        Times outside the recorded span clamp to the first or last frame; points outside
        the grid get 0 (no estimate there).
        """
        x, y, t = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(t, float))
        if len(self.times) == 0:
            return np.zeros(x.shape), np.zeros(x.shape)
        k0, k1, w = self._time_weights(t)
        out = []
        for arr in (self.u, self.v):
            a0 = self._bilinear(arr, k0, x, y)
            a1 = self._bilinear(arr, k1, x, y)
            out.append((1 - w) * a0 + w * a1)
        g = self.grid
        inside = (x >= g.x0) & (x <= g.x0 + g.nx * g.resolution) & (y >= g.y0) & (y <= g.y0 + g.ny * g.resolution)
        return np.where(inside, out[0], 0.0), np.where(inside, out[1], 0.0)

    def frame_index(self, t: float) -> int:
        """Index of the frame nearest in time to ``t``."""
        if len(self.times) == 0:
            raise BadInputError("flow field has no frames")
        return int(np.argmin(np.abs(self.times - t)))

    def at(self, t: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, v, known) grids of the frame nearest ``t`` (default: the last frame)."""
        k = len(self.times) - 1 if t is None else self.frame_index(t)
        return self.u[k], self.v[k], self.known[k]

    def mean(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time average over the frames where each cell was known; (u, v, known-ever)."""
        cnt = self.known.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(cnt > 0, (self.u * self.known).sum(axis=0) / cnt, 0.0)
            v = np.where(cnt > 0, (self.v * self.known).sum(axis=0) / cnt, 0.0)
        return u.astype(np.float32), v.astype(np.float32), cnt > 0

    # -- storage ----------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write ``flow.npz`` atomically (float32, compressed)."""
        write_npz_atomic(
            path,
            u=self.u.astype(np.float32),
            v=self.v.astype(np.float32),
            known=self.known.astype(bool),
            times=np.asarray(self.times, dtype=np.float64),
            model=np.array(self.model),
            meta_json=np.array(json.dumps(self.meta, default=str)),
            **self.grid.to_arrays(),
        )

    @classmethod
    def load(cls, path: str | Path) -> FlowField:
        """Read a ``flow.npz`` written by :meth:`save`."""
        from ..schema import VisibilityMap
        from ..session import load_npz

        path = Path(path)
        d = load_npz(path, "flow field")
        missing = {"u", "v", "known", "times", "grid_origin", "grid_resolution", "grid_shape"} - set(d)
        if missing:
            raise BadInputError(f"flow field lacks {', '.join(sorted(missing))}", path)
        _check_geometry(d, path, VisibilityMap)
        try:
            return cls(
                Grid.from_arrays(d),
                d["times"].astype(np.float64),
                d["u"].astype(np.float32),
                d["v"].astype(np.float32),
                d["known"].astype(bool),
                str(d.get("model", "unknown")),
                json.loads(str(d["meta_json"])) if "meta_json" in d else {},
            )
        except (ValueError, TypeError) as exc:
            raise BadInputError(f"inconsistent flow field: {exc}", path) from None


#: m/s: a stored flow faster than this is damage, not a crowd
MAX_FLOW_SPEED_MPS = 100.0


def _check_geometry(d: dict[str, np.ndarray], path: Path, vis: Any) -> None:
    """Grid, times and velocities of a flow.npz as fipp writes them, else BadInputError naming the array."""
    origin = np.asarray(d["grid_origin"]).reshape(-1)
    res = np.asarray(d["grid_resolution"]).reshape(-1)
    shape = np.asarray(d["grid_shape"]).reshape(-1)
    if origin.dtype.kind not in "fiu" or origin.size != 2 or not np.isfinite(origin.astype(float)).all():
        raise BadInputError("grid_origin: expected two finite numbers", path)
    if res.dtype.kind not in "fiu" or res.size != 1 or not (np.isfinite(res[0]) and res[0] > 0):
        raise BadInputError("grid_resolution: expected one positive number", path)
    if shape.dtype.kind not in "iu" or shape.size != 2 or (shape <= 0).any():
        raise BadInputError("grid_shape: expected two positive integers", path)
    times = np.asarray(d["times"])
    if times.dtype.kind not in "fiu" or times.ndim != 1 or not np.isfinite(times.astype(float)).all():
        raise BadInputError("times: expected finite numbers", path)
    want = (len(times), int(shape[0]), int(shape[1]))
    for name in ("u", "v", "known"):
        arr = np.asarray(d[name])
        if arr.shape != want:
            raise BadInputError(f"{name}: expected shape {want}, got {arr.shape}", path)
        if name != "known":
            if arr.dtype.kind != "f":
                raise BadInputError(f"{name}: expected floats, got {arr.dtype}", path)
            with np.errstate(invalid="ignore"):
                if not (np.abs(arr) <= MAX_FLOW_SPEED_MPS).all():
                    raise BadInputError(f"{name}: holds non-finite values or speeds beyond {MAX_FLOW_SPEED_MPS:g} m/s",
                                        path)
