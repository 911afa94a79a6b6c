"""Flow store formats compared: write speed, size on disk, random access to one frame.

The field: a crowd of 60 people wandering in a 30 x 20 m hall at 10 Hz
(``bench_memory.crowd_table``), extracted on the default grid (0.15 m, 200 x 134 cells),
``--seconds`` long (default 60: 600 frames, 145 MB raw). Formats, each in chunks of the same
frames (``store.chunk_frames_for``: about 4 MB raw a chunk):

- ``npz-chunked-l1`` / ``-l6``: what fipp writes (``flow.npz``, one zip, a member per chunk
  and array, deflate level 1 / 6), numpy alone reads it;
- ``folder-npz``: a folder with one compressed ``.npz`` per chunk (``np.savez_compressed``);
- ``folder-npy``: a folder of raw ``.npy`` per chunk (no compression; memory-mappable);
- ``zarr``: a zarr v3 group with u, v, known arrays chunked by frames (default codecs:
  zstd), when zarr is installed (``pip install zarr``; fipp does not depend on it).

Random access: the mean time to read one random frame (u, v and known) from a freshly
opened store, over 30 frames. Times are wall clock on a shared machine (best of 2).
Last line: one JSON object, format -> {write_s, mb, frame_ms}.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_memory import crowd_table

from fipp_cli.config.extract import ExtractConfig
from fipp_cli.flow.extract import compute_field, grid_for
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.store import FlowWriter, chunk_frames_for
from fipp_cli.tracks import Tracks, make_table


def field_of(seconds: float) -> FlowField:
    df = crowd_table(seconds / 60.0)
    table, src = make_table(df["t"], df["id"], df["x"], df["y"], df["vx"], df["vy"], given="table")
    tracks = Tracks(table, "world", src)
    cfg = ExtractConfig(velocities="tracks")
    return compute_field(tracks, grid_for(tracks, cfg), cfg)


def size_mb(p: Path) -> float:
    files = [p] if p.is_file() else [f for f in p.rglob("*") if f.is_file()]
    return sum(f.stat().st_size for f in files) / 1e6


def write_npz_chunked(f: FlowField, dest: Path, level: int) -> None:
    w = FlowWriter(dest, f.grid, compresslevel=level)
    w.add_block(np.asarray(f.u), np.asarray(f.v), np.asarray(f.known))
    w.finish(f.times, f.model, f.meta)


def read_npz_chunked(dest: Path, k: int) -> Any:
    z = np.load(dest)
    c = int(z["chunk_frames"])
    return [z[f"{n}_{k // c:05d}"][k % c] for n in ("u", "v", "known")]


def write_folder(f: FlowField, dest: Path, compressed: bool) -> None:
    dest.mkdir()
    c = chunk_frames_for(f.grid.nx * f.grid.ny)
    np.save(dest / "times.npy", f.times)
    for j, k0 in enumerate(range(0, len(f.times), c)):
        part = {n: np.asarray(getattr(f, n)[k0:k0 + c]) for n in ("u", "v", "known")}
        if compressed:
            np.savez_compressed(dest / f"chunk_{j:05d}.npz", **part)
        else:
            for n, a in part.items():
                np.save(dest / f"{n}_{j:05d}.npy", a)


def read_folder(dest: Path, k: int, compressed: bool) -> Any:
    c = chunk_frames_for(int(np.prod(np.load(dest / "u_00000.npy", mmap_mode="r").shape[1:]))
                         if not compressed else 0) if not compressed else None
    if compressed:
        files = sorted(dest.glob("chunk_*.npz"))
        with np.load(files[0]) as z0:
            c = len(z0["known"])
        with np.load(dest / f"chunk_{k // c:05d}.npz") as z:
            return [z[n][k % c] for n in ("u", "v", "known")]
    assert c is not None
    return [np.load(dest / f"{n}_{k // c:05d}.npy", mmap_mode="r")[k % c].copy() for n in ("u", "v", "known")]


def write_zarr(f: FlowField, dest: Path) -> None:
    import zarr

    c = chunk_frames_for(f.grid.nx * f.grid.ny)
    g = zarr.open_group(str(dest), mode="w")
    g.create_array("times", data=f.times)
    for n in ("u", "v", "known"):
        a = np.asarray(getattr(f, n))
        arr = g.create_array(n, shape=a.shape, dtype=a.dtype, chunks=(c, *a.shape[1:]))
        arr[:] = a


def read_zarr(dest: Path, k: int) -> Any:
    import zarr

    g = zarr.open_group(str(dest), mode="r")
    return [g[n][k] for n in ("u", "v", "known")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    args = ap.parse_args()
    f = field_of(args.seconds)
    f = FlowField(f.grid, f.times, np.asarray(f.u), np.asarray(f.v), np.asarray(f.known), f.model, f.meta)
    T = len(f.times)
    print(f"field: {T} frames x {f.grid.ny} x {f.grid.nx} cells, {T * f.grid.nx * f.grid.ny * 9 / 1e6:.0f} MB raw",
          flush=True)
    formats: dict[str, tuple[Any, Any]] = {
        "npz-chunked-l1": (lambda d: write_npz_chunked(f, d, 1), read_npz_chunked),
        "npz-chunked-l6": (lambda d: write_npz_chunked(f, d, 6), read_npz_chunked),
        "folder-npz": (lambda d: write_folder(f, d, True), lambda d, k: read_folder(d, k, True)),
        "folder-npy": (lambda d: write_folder(f, d, False), lambda d, k: read_folder(d, k, False)),
    }
    try:
        import zarr  # noqa: F401

        formats["zarr"] = (lambda d: write_zarr(f, d), read_zarr)
    except ImportError:
        print("zarr not installed: skipped", flush=True)
    rng = np.random.default_rng(1)
    ks = rng.integers(0, T, 30)
    out: dict[str, dict[str, float]] = {}
    work = Path(tempfile.mkdtemp(prefix="fipp-bench-store-"))
    try:
        for name, (write, read) in formats.items():
            best_w = np.inf
            for rep in range(2):
                dest = work / f"{name}-{rep}"
                t0 = time.perf_counter()
                write(dest)
                best_w = min(best_w, time.perf_counter() - t0)
            t0 = time.perf_counter()
            for k in ks:
                got = read(dest, int(k))
                assert np.array_equal(got[0], f.u[int(k)]) and np.array_equal(got[2], f.known[int(k)])
            frame_ms = (time.perf_counter() - t0) / len(ks) * 1e3
            out[name] = {"write_s": round(best_w, 2), "mb": round(size_mb(dest), 1), "frame_ms": round(frame_ms, 1)}
            print(f"{name:16s} write {best_w:6.2f} s  {out[name]['mb']:7.1f} MB  one frame {frame_ms:6.1f} ms",
                  flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
