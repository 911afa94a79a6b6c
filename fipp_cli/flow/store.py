"""The chunked flow store: ``flow.npz`` holding a flow field in chunks of frames, read lazily.

One ordinary ``.npz`` (a zip of ``.npy`` members, readable by ``np.load`` alone) whose large
arrays are split into chunks of ``chunk_frames`` frames: ``u_00000``, ``v_00000``, ``known_00000``,
``u_00001``, ... each ``(c, ny, nx)`` (float32, float32, bool; the last chunk may be shorter).
The index members: ``format`` (``fipp-flow-chunked/1``), ``times`` (T,), ``chunk_frames``,
``grid_origin``, ``grid_resolution``, ``grid_shape``, ``model``, ``meta_json``, and what the
writer computed while the frames streamed past, so that no reader has to read every frame
for them: ``known_count`` and ``moving_count`` (T,) (known cells, known cells with a non-zero
velocity, per frame), ``mean_u``, ``mean_v`` (ny, nx) float32 and ``known_ever`` (ny, nx)
bool (``FlowField.mean()``).

:class:`FlowWriter` appends frames as extract computes them (one chunk in memory) into a
temporary file renamed into place on success; the disk it may take is capped. A reader
(:class:`FlowStore`) decompresses a chunk only when a frame of it is asked for and keeps the
last few; :class:`LazyFrames` is the ``(T, ny, nx)`` array-like that ``FlowField.u``, ``.v``
and ``.known`` are when loaded from a store.
"""

from __future__ import annotations

import contextlib
import json
import re
import zipfile
from collections import OrderedDict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import BadInputError, UsageError
from ..session import atomic_path, zip_member
from .grid import Grid

FORMAT = "fipp-flow-chunked/1"
#: raw bytes (u + v + known) a chunk aims at: a few MB, so a reader holds little and seeks fast
CHUNK_BYTES = 4 << 20
#: deflate level of the members: 1 writes several times faster than 6 for 5-10 % more bytes (benchmarks/bench_store.py)
COMPRESSLEVEL = 1
#: decoded chunks a reader keeps (sampling between two frames may straddle a chunk boundary)
CACHE_CHUNKS = 2
#: m/s: a stored flow faster than this is damage, not a crowd
MAX_FLOW_SPEED_MPS = 100.0
#: bytes an index member may claim (times of 10^7 frames; a grid of max_cells float32 twice over)
_MAX_INDEX_BYTES = 256 << 20

_ARRAYS = ("u", "v", "known")
_CHUNK = re.compile(r"^(u|v|known)_\d{5,}\.npy$")


def chunk_frames_for(ncells: int) -> int:
    """Frames per chunk for a grid of ``ncells`` cells (9 bytes a cell and frame)."""
    return max(1, int(CHUNK_BYTES // max(9 * ncells, 1)))


def member(name: str, chunk: int) -> str:
    """The npz key of chunk ``chunk`` of array ``name`` (``u``, ``v``, ``known``)."""
    return f"{name}_{chunk:05d}"


def is_chunked(path: str | Path) -> bool:
    """True when ``path`` is a zip holding a chunked flow store (False for an old ``flow.npz``)."""
    try:
        with zipfile.ZipFile(path) as zf:
            return "chunk_frames.npy" in zf.namelist()
    except (OSError, zipfile.BadZipFile, EOFError, ValueError):
        return False


class FlowWriter:
    """Streams frames into a chunked ``flow.npz`` at ``dest`` (atomically: nothing at ``dest``
    until :meth:`finish`; :meth:`abort`, or an error, leaves nothing).

    ``max_mb`` caps the bytes written (a disk guard: UsageError once the compressed file
    grows past it). ``extra_meta()`` is merged into ``meta_json`` when the store is finished.
    """

    def __init__(self, dest: str | Path, grid: Grid, max_mb: float | None = None,
                 extra_meta: Callable[[], dict[str, Any]] | None = None, chunk_frames: int | None = None,
                 compresslevel: int = COMPRESSLEVEL) -> None:
        self.dest = Path(dest)
        self.grid = grid
        self.max_mb = max_mb
        self._level = compresslevel
        self.extra_meta = extra_meta
        n = grid.nx * grid.ny
        self.c = int(chunk_frames) if chunk_frames else chunk_frames_for(n)
        self._stack = contextlib.ExitStack()
        tmp = self._stack.enter_context(atomic_path(self.dest))
        self._raw = self._stack.enter_context(open(tmp, "wb"))
        self._zf = self._stack.enter_context(
            zipfile.ZipFile(self._raw, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=compresslevel,
                            allowZip64=True))
        shape = (self.c, grid.ny, grid.nx)
        self._buf = {"u": np.zeros(shape, np.float32), "v": np.zeros(shape, np.float32),
                     "known": np.zeros(shape, bool)}
        self._fill = 0
        self.frames = 0
        self._chunks = 0
        self._known_count: list[int] = []
        self._moving_count: list[int] = []
        self._sum_u = np.zeros(grid.shape, np.float32)
        self._sum_v = np.zeros(grid.shape, np.float32)
        self._count = np.zeros(grid.shape, np.int64)
        self._closed = False

    # -- writing ----------------------------------------------------------------------
    def add(self, u: np.ndarray, v: np.ndarray, known: np.ndarray) -> None:
        """Append one frame (``(ny, nx)`` or flat arrays of the grid's cells)."""
        shape = self.grid.shape
        u = np.asarray(u, np.float32).reshape(shape)
        v = np.asarray(v, np.float32).reshape(shape)
        known = np.asarray(known, bool).reshape(shape)
        i = self._fill
        self._buf["u"][i] = u
        self._buf["v"][i] = v
        self._buf["known"][i] = known
        # the same float32 sums, frame after frame, as FlowField.mean() over an in-memory field
        self._sum_u += u * known
        self._sum_v += v * known
        self._count += known
        self._known_count.append(int(np.count_nonzero(known)))
        self._moving_count.append(int(np.count_nonzero(known & ((u != 0) | (v != 0)))))
        self._fill += 1
        self.frames += 1
        if self._fill == self.c:
            self._flush()

    def add_block(self, u: np.ndarray, v: np.ndarray, known: np.ndarray) -> None:
        """Append several frames ``(c, ny, nx)``."""
        for k in range(len(u)):
            self.add(u[k], v[k], known[k])

    def _flush(self) -> None:
        if self._fill == 0:
            return
        for name in _ARRAYS:
            self._write(member(name, self._chunks), self._buf[name][: self._fill])
        self._chunks += 1
        self._fill = 0
        if self.max_mb is not None and self._raw.tell() > self.max_mb * 1e6:
            raise UsageError(
                f"the flow store grew past extract.max_output_mb={self.max_mb:g} MB on disk after {self.frames} "
                "frames; lower extract.output_rate_hz, use a coarser --resolution or raise extract.max_output_mb",
                self.dest)

    def _write(self, name: str, arr: np.ndarray) -> None:
        with self._zf.open(zip_member(f"{name}.npy", self._level), "w", force_zip64=True) as fh:
            np.lib.format.write_array(fh, np.asarray(arr), allow_pickle=False)

    def finish(self, times: np.ndarray, model: str, meta: dict[str, Any]) -> None:
        """Write the index and move the file into place."""
        try:
            times = np.asarray(times, np.float64)
            if len(times) != self.frames:
                raise ValueError(f"{self.frames} frames written, {len(times)} times given")
            self._flush()
            meta = dict(meta)
            if self.extra_meta is not None:
                meta.update(self.extra_meta())
            with np.errstate(invalid="ignore", divide="ignore"):
                cnt = self._count
                mean_u = np.where(cnt > 0, self._sum_u / cnt, 0.0).astype(np.float32)
                mean_v = np.where(cnt > 0, self._sum_v / cnt, 0.0).astype(np.float32)
            index = {
                "format": np.array(FORMAT), "times": times, "chunk_frames": np.array(self.c, np.int64),
                **self.grid.to_arrays(), "model": np.array(model),
                "meta_json": np.array(json.dumps(meta, default=str)),
                "known_count": np.array(self._known_count, np.int64),
                "moving_count": np.array(self._moving_count, np.int64),
                "mean_u": mean_u, "mean_v": mean_v, "known_ever": cnt > 0,
            }
            for name, arr in index.items():
                self._write(name, arr)
        except BaseException:
            self.abort()
            raise
        self._closed = True
        self._stack.close()  # closes the zip and renames it onto dest

    def abort(self) -> None:
        """Drop what was written (nothing appears at ``dest``)."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(Exception):
            self._stack.__exit__(RuntimeError, RuntimeError("aborted"), None)


class FlowStore:
    """A chunked ``flow.npz`` opened for reading: its index at once, chunks on demand."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._zf = zipfile.ZipFile(self.path)
            infos = {i.filename: i for i in self._zf.infolist()}
        except (OSError, zipfile.BadZipFile, EOFError, ValueError) as exc:
            raise BadInputError(f"cannot read flow field: not a complete .npz ({type(exc).__name__}: {exc})"[:300],
                                self.path) from None
        self._infos = infos
        want = {"times", "chunk_frames", "grid_origin", "grid_resolution", "grid_shape", "known_count",
                "moving_count", "mean_u", "mean_v", "known_ever"}
        missing = sorted(n for n in want if f"{n}.npy" not in infos)
        if missing:
            raise BadInputError(f"flow field lacks {', '.join(missing)}", self.path)
        d = {n[:-4]: self._read_index(n[:-4]) for n in infos if n.endswith(".npy") and not _CHUNK.match(n)}
        check_grid(d, self.path)
        self.grid = Grid.from_arrays(d)
        self.times = np.asarray(d["times"], np.float64)
        c = np.asarray(d["chunk_frames"]).reshape(-1)
        if c.dtype.kind not in "iu" or c.size != 1 or c[0] < 1:
            raise BadInputError("chunk_frames: expected one positive integer", self.path)
        self.c = int(c[0])
        T = len(self.times)
        self.nchunks = -(-T // self.c)
        self.model = str(d.get("model", "unknown"))
        try:
            self.meta = json.loads(str(d["meta_json"])) if "meta_json" in d else {}
        except ValueError:
            raise BadInputError("meta_json: not JSON", self.path) from None
        if not isinstance(self.meta, dict):
            self.meta = {}
        for name, shape in (("known_count", (T,)), ("moving_count", (T,)), ("mean_u", self.grid.shape),
                            ("mean_v", self.grid.shape), ("known_ever", self.grid.shape)):
            if np.shape(d[name]) != shape:
                raise BadInputError(f"{name}: expected shape {shape}, got {np.shape(d[name])}", self.path)
        self.stats = {n: np.asarray(d[n]) for n in ("known_count", "moving_count", "mean_u", "mean_v", "known_ever")}
        self.stats["known_ever"] = self.stats["known_ever"].astype(bool)
        n = self.grid.nx * self.grid.ny
        for j in range(self.nchunks):  # present, and not claiming more than their frames (an inflating member)
            frames = min(self.c, T - j * self.c)
            for name, size in (("u", 4), ("v", 4), ("known", 1)):
                info = infos.get(f"{member(name, j)}.npy")
                if info is None:
                    raise BadInputError(f"flow field lacks {member(name, j)} (frames {j * self.c}-"
                                        f"{j * self.c + frames - 1})", self.path)
                if info.file_size > frames * n * size + 4096:
                    raise BadInputError(f"{member(name, j)}: claims {info.file_size} bytes, more than "
                                        f"{frames} frames of {n} cells hold", self.path)
        self._cache: OrderedDict[int, dict[str, np.ndarray]] = OrderedDict()

    def _read_index(self, name: str) -> np.ndarray:
        info = self._infos[f"{name}.npy"]
        if info.file_size > _MAX_INDEX_BYTES:
            raise BadInputError(f"{name}: claims {info.file_size} bytes", self.path)
        return self._read(f"{name}.npy")

    def _read(self, name: str) -> np.ndarray:
        try:
            with self._zf.open(name) as fh:
                arr: np.ndarray = np.lib.format.read_array(fh, allow_pickle=False)
            return arr
        except ValueError as exc:
            if "allow_pickle" in str(exc) or "Object arrays" in str(exc):
                raise BadInputError(f"{name[:-4]}: holds a Python object array, which fipp never loads",
                                    self.path) from None
            raise BadInputError(f"cannot read flow field member {name[:-4]}: {exc}"[:300], self.path) from None
        except Exception as exc:  # zlib.error, BadZipFile (CRC), EOFError: a damaged member
            raise BadInputError(f"cannot read flow field member {name[:-4]}: damaged ({type(exc).__name__}: "
                                f"{exc})"[:300], self.path) from None

    def chunk(self, j: int) -> dict[str, np.ndarray]:
        """Arrays ``u``, ``v``, ``known`` of chunk ``j`` (decoded once, the last few kept), checked."""
        got = self._cache.get(j)
        if got is not None:
            self._cache.move_to_end(j)
            return got
        frames = min(self.c, len(self.times) - j * self.c)
        want = (frames, self.grid.ny, self.grid.nx)
        out: dict[str, np.ndarray] = {}
        for name in _ARRAYS:
            key = member(name, j)
            arr = self._read(f"{key}.npy")
            if arr.shape != want:
                raise BadInputError(f"{key}: expected shape {want}, got {arr.shape}", self.path)
            if name == "known":
                if arr.dtype != bool:
                    raise BadInputError(f"{key}: expected bool, got {arr.dtype}", self.path)
            else:
                if arr.dtype.kind != "f":
                    raise BadInputError(f"{key}: expected floats, got {arr.dtype}", self.path)
                with np.errstate(invalid="ignore"):
                    if not (np.abs(arr) <= MAX_FLOW_SPEED_MPS).all():
                        raise BadInputError(f"{key}: holds non-finite values or speeds beyond "
                                            f"{MAX_FLOW_SPEED_MPS:g} m/s", self.path)
                arr = arr.astype(np.float32, copy=False)
            out[name] = arr
        self._cache[j] = out
        while len(self._cache) > CACHE_CHUNKS:
            self._cache.popitem(last=False)
        return out

    def frame(self, name: str, k: int) -> np.ndarray:
        """Frame ``k`` of array ``name``, ``(ny, nx)``."""
        T = len(self.times)
        if not -T <= k < T:
            raise IndexError(f"frame {k} of a field of {T} frames")
        k %= T
        arr: np.ndarray = self.chunk(k // self.c)[name][k % self.c]
        return arr


class LazyFrames:
    """A ``(T, ny, nx)`` array of a store, read a chunk at a time.

    ``a[k]`` is frame ``k``; ``a[k, iy, ix]`` with integer arrays gathers from the few frames
    asked for; any other index, and ``np.asarray(a)``, reads every frame (tests, small fields).
    ``astype`` is lazy too (a per-frame cast).
    """

    def __init__(self, store: FlowStore, name: str, dtype: Any = None) -> None:
        self.store = store
        self.name = name
        self.dtype = np.dtype(dtype) if dtype is not None else np.dtype(bool if name == "known" else np.float32)
        g = store.grid
        self.shape = (len(store.times), g.ny, g.nx)
        self.ndim = 3
        self.size = int(np.prod(self.shape))

    def __len__(self) -> int:
        return self.shape[0]

    def frame(self, k: int) -> np.ndarray:
        arr = self.store.frame(self.name, int(k))
        return arr if arr.dtype == self.dtype else arr.astype(self.dtype)

    def astype(self, dtype: Any) -> LazyFrames:
        return LazyFrames(self.store, self.name, dtype)

    def chunks(self) -> Iterator[tuple[int, np.ndarray]]:
        """(first frame, ``(c, ny, nx)`` block) of every chunk, in order."""
        for j in range(self.store.nchunks):
            arr = self.store.chunk(j)[self.name]
            yield j * self.store.c, arr if arr.dtype == self.dtype else arr.astype(self.dtype)

    def gather(self, k: np.ndarray, iy: np.ndarray, ix: np.ndarray) -> np.ndarray:
        """``a[k, iy, ix]`` for integer arrays, frame by distinct frame."""
        k, iy, ix = np.broadcast_arrays(np.asarray(k), np.asarray(iy), np.asarray(ix))
        out = np.empty(k.shape, dtype=self.dtype)
        if k.size == 0:
            return out
        first = int(k.flat[0])
        if (k == first).all():
            out[...] = self.frame(first)[iy, ix]
            return out
        for kk in np.unique(k):
            sel = k == kk
            out[sel] = self.frame(int(kk))[iy[sel], ix[sel]]
        return out

    def __getitem__(self, key: Any) -> np.ndarray:
        if isinstance(key, (int, np.integer)):
            return self.frame(int(key))
        if isinstance(key, tuple) and key and isinstance(key[0], (int, np.integer)):
            return self.frame(int(key[0]))[key[1:]]
        if (isinstance(key, tuple) and len(key) == 3
                and all(isinstance(a, np.ndarray) and a.dtype.kind in "iu" for a in key)):
            return self.gather(*key)
        out: np.ndarray = np.asarray(self)[key]
        return out

    def __array__(self, dtype: Any = None, copy: Any = None) -> np.ndarray:
        out = np.empty(self.shape, dtype=self.dtype)
        for k0, block in self.chunks():
            out[k0:k0 + len(block)] = block
        return out if dtype is None else out.astype(dtype)

    def __repr__(self) -> str:
        return f"LazyFrames({self.name}, shape={self.shape}, dtype={self.dtype}, store={self.store.path})"


def check_grid(d: dict[str, np.ndarray], path: Path) -> None:
    """Grid and times of a flow store as fipp writes them, else BadInputError naming the array."""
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
