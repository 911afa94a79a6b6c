"""``FlowField``: a time-dependent 2D velocity field on a grid, as validate and plan use it.

Stored as ``flow.npz``, a chunked store (``fipp_cli.flow.store``; plain numpy, no fipp needed
to read it): the frames in chunks ``u_00000``, ``v_00000``, ``known_00000``, ... of
``chunk_frames`` frames each, and ``times`` (T,) float64 s, ``grid_origin``,
``grid_resolution``, ``grid_shape``, ``model`` (str), ``meta_json`` (the effective
configuration and provenance as a JSON string) and per-frame counts and the time average.
:meth:`FlowField.load` reads it lazily (a chunk when a frame of it is asked for), and reads
an old single-array ``flow.npz`` (``u``, ``v``, ``known`` (T, ny, nx)) whole.

``u``, ``v`` and ``known`` are numpy arrays (a field computed in memory) or
``store.LazyFrames`` (a loaded one): both give frame ``k`` as ``field.u[k]``; whole-field
summaries go through :meth:`FlowField.mean`, :meth:`known_counts`, :meth:`moving_counts`
and :meth:`known_share`, which never hold more than a chunk.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeAlias

import numpy as np

from ..errors import BadInputError
from .grid import Grid
from .store import MAX_FLOW_SPEED_MPS, FlowStore, FlowWriter, LazyFrames, check_grid, is_chunked

#: what ``FlowField.u`` / ``.v`` / ``.known`` are: an array in memory or a store's lazy frames
Frames: TypeAlias = np.ndarray | LazyFrames

__all__ = ["MAX_FLOW_SPEED_MPS", "FlowField", "Frames", "check_grid"]


@dataclass(frozen=True)
class FlowField:
    """Velocity (m/s) per frame and cell; unknown cells hold 0."""

    grid: Grid
    times: np.ndarray  # (T,) float64, ascending
    u: Frames  # (T, ny, nx) float32
    v: Frames  # (T, ny, nx) float32
    known: Frames  # (T, ny, nx) bool
    model: str = "unknown"
    meta: dict[str, Any] = field(default_factory=dict)
    #: what a store's writer computed (``known_count``, ``moving_count``, ``mean_u``, ``mean_v``, ``known_ever``)
    stats: dict[str, np.ndarray] = field(default_factory=dict, compare=False, repr=False)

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

    @staticmethod
    def _frames_at(arr: Frames, k0: np.ndarray, k1: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray]:
        """``arr`` restricted to the frames ``k0``/``k1`` name, and the indices into it: a lazy
        field reads only those (an in-memory one is indexed as it is)."""
        if isinstance(arr, np.ndarray):
            return arr, k0, k1
        ks, inv = np.unique(np.concatenate([k0.ravel(), k1.ravel()]), return_inverse=True)
        sub = np.stack([arr.frame(int(k)) for k in ks])
        inv = inv.reshape(2, -1)
        return sub, inv[0].reshape(k0.shape), inv[1].reshape(k1.shape)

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
            sub, j0, j1 = self._frames_at(arr, k0, k1)
            a0 = self._bilinear(sub, j0, x, y)
            a1 = self._bilinear(sub, j1, x, y)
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
        return self.frame(k)

    def frame(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, v, known) grids of frame ``k``."""
        return self.u[k], self.v[k], self.known[k]

    def chunks(self) -> Iterator[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """(first frame, u, v, known) blocks ``(c, ny, nx)`` covering every frame in order: a
        store's chunks (one decoded at a time), or the whole in-memory arrays."""
        u, v, known = self.u, self.v, self.known
        if isinstance(u, LazyFrames) and isinstance(v, LazyFrames) and isinstance(known, LazyFrames):
            for (k0, bu), (_, bv), (_, bk) in zip(u.chunks(), v.chunks(), known.chunks(), strict=True):
                yield k0, bu, bv, bk
            return
        yield 0, np.asarray(u), np.asarray(v), np.asarray(known)

    def known_counts(self) -> np.ndarray:
        """Known cells per frame, (T,) int64."""
        if "known_count" in self.stats:
            return self.stats["known_count"]
        parts = [bk.reshape(len(bk), -1).sum(axis=1) for _, _, _, bk in self.chunks()]
        return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)

    def moving_counts(self) -> np.ndarray:
        """Known cells with a non-zero velocity per frame, (T,) int64."""
        if "moving_count" in self.stats:
            return self.stats["moving_count"]
        parts = [(bk & ((bu != 0) | (bv != 0))).reshape(len(bk), -1).sum(axis=1) for _, bu, bv, bk in self.chunks()]
        return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)

    def known_share(self) -> float:
        """Share of known cells over every frame and cell (``known.mean()``)."""
        size = len(self.times) * self.grid.nx * self.grid.ny
        return float(self.known_counts().sum() / size) if size else float("nan")

    def mean(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Time average over the frames where each cell was known; (u, v, known-ever)."""
        if "mean_u" in self.stats:
            return self.stats["mean_u"], self.stats["mean_v"], self.stats["known_ever"]
        if isinstance(self.u, np.ndarray) and isinstance(self.v, np.ndarray) and isinstance(self.known, np.ndarray):
            cnt = self.known.sum(axis=0)
            su = (self.u * self.known).sum(axis=0)
            sv = (self.v * self.known).sum(axis=0)
        else:  # frame after frame: the same float32 sums as numpy's over axis 0
            cnt = np.zeros(self.grid.shape, np.int64)
            su = np.zeros(self.grid.shape, np.float32)
            sv = np.zeros(self.grid.shape, np.float32)
            for _, bu, bv, bk in self.chunks():
                for k in range(len(bk)):
                    su += bu[k] * bk[k]
                    sv += bv[k] * bk[k]
                    cnt += bk[k]
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.where(cnt > 0, su / cnt, 0.0)
            v = np.where(cnt > 0, sv / cnt, 0.0)
        return u.astype(np.float32), v.astype(np.float32), cnt > 0

    # -- storage ----------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write ``flow.npz`` atomically as a chunked store (float32, compressed)."""
        writer = FlowWriter(path, self.grid)
        try:
            for _, bu, bv, bk in self.chunks():
                writer.add_block(bu, bv, bk)
        except BaseException:
            writer.abort()
            raise
        writer.finish(np.asarray(self.times, dtype=np.float64), self.model, self.meta)

    @classmethod
    def load(cls, path: str | Path) -> FlowField:
        """Read a ``flow.npz``: a chunked store lazily, an old single-array one whole."""
        path = Path(path)
        if is_chunked(path):
            store = FlowStore(path)
            try:
                return cls(store.grid, store.times, LazyFrames(store, "u"), LazyFrames(store, "v"),
                           LazyFrames(store, "known"), store.model, store.meta, store.stats)
            except (ValueError, TypeError) as exc:
                raise BadInputError(f"inconsistent flow field: {exc}", path) from None
        from ..session import load_npz

        d = load_npz(path, "flow field")
        missing = {"u", "v", "known", "times", "grid_origin", "grid_resolution", "grid_shape"} - set(d)
        if missing:
            raise BadInputError(f"flow field lacks {', '.join(sorted(missing))}", path)
        _check_geometry(d, path)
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


def frame_of(arr: Frames, k: int) -> np.ndarray:
    """Frame ``k`` of an in-memory array or of a store's lazy frames (``FlowField.u`` etc.)."""
    frame: np.ndarray = arr[k] if isinstance(arr, np.ndarray) else arr.frame(k)
    return frame


def bilinear_rows(take: Callable[[np.ndarray], np.ndarray], geom: tuple[float, float, float, int, int],
                  x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(m, c) values at points ``x, y`` (m,), bilinear between cell centres exactly as
    ``FlowField.sample`` computes it (same weights, same order of operations, 0 outside the
    grid); ``take(flat_cells)`` gives the (m, c) values of those cells, ``geom`` is
    ``(x0, y0, resolution, nx, ny)``. Shared by the samplers that cache frames as flat arrays."""
    x0, y0, res, nx, ny = geom
    fx = (x - x0) / res - 0.5
    fy = (y - y0) / res - 0.5
    ix0 = np.floor(fx).astype(np.int64)
    iy0 = np.floor(fy).astype(np.int64)
    ax = (fx - ix0)[:, None]
    ay = (fy - iy0)[:, None]
    ix0c = np.clip(ix0, 0, nx - 1)
    ix1c = np.clip(ix0 + 1, 0, nx - 1)
    iy0c = np.clip(iy0, 0, ny - 1) * nx
    iy1c = np.clip(iy0 + 1, 0, ny - 1) * nx
    a = take(iy0c + ix0c) * (1 - ax) * (1 - ay)
    a = a + take(iy0c + ix1c) * ax * (1 - ay)
    a = a + take(iy1c + ix0c) * (1 - ax) * ay
    a = a + take(iy1c + ix1c) * ax * ay
    inside = (x >= x0) & (x <= x0 + nx * res) & (y >= y0) & (y <= y0 + ny * res)
    result: np.ndarray = np.where(inside[:, None], a, 0.0)
    return result


def _check_geometry(d: dict[str, np.ndarray], path: Path) -> None:
    """Grid, times and velocities of an old flow.npz as fipp wrote them, else BadInputError naming the array."""
    check_grid(d, path)
    times = np.asarray(d["times"])
    shape = np.asarray(d["grid_shape"]).reshape(-1)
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
