"""The chunked flow store: what is written is what is read, frame by frame and as summaries."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fipp_cli.errors import BadInputError, UsageError
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid
from fipp_cli.flow.store import FlowWriter, LazyFrames


def _field(T: int = 37) -> FlowField:
    rng = np.random.default_rng(3)
    g = Grid(-1.0, 2.0, 0.5, 12, 9)
    known = rng.random((T, 9, 12)) > 0.4
    u = (rng.normal(size=known.shape) * known).astype(np.float32)
    v = (rng.normal(size=known.shape) * known).astype(np.float32)
    return FlowField(g, np.arange(T) * 0.1, u, v, known, "kernel", {"a": 1})


def _write(f: FlowField, dest: Path, chunk: int, max_mb: float | None = None) -> FlowField:
    w = FlowWriter(dest, f.grid, max_mb=max_mb, chunk_frames=chunk)
    for k in range(len(f.times)):
        w.add(*f.frame(k))
    w.finish(f.times, f.model, f.meta)
    return FlowField.load(dest)


def test_a_chunked_store_reads_back_frames_samples_and_summaries(tmp_path: Path) -> None:
    f = _field()
    g = _write(f, tmp_path / "flow.npz", chunk=5)  # 8 chunks, the last one short
    assert isinstance(g.u, LazyFrames) and g.u.shape == f.u.shape
    for k in (0, 4, 5, 36, -1):
        for a, b in zip(g.frame(k), f.frame(k), strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(np.asarray(g.known), f.known)
    for a, b in zip(g.mean(), f.mean(), strict=True):
        np.testing.assert_array_equal(a, b)  # the same float32 sums
    np.testing.assert_array_equal(g.known_counts(), f.known.reshape(len(f.times), -1).sum(axis=1))
    assert g.known_share() == float(f.known.mean())
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-2, 6, 300), rng.uniform(1, 8, 300)
    for t in (0.0, 0.47, 3.6, 9.0, rng.uniform(0, 3.6, 300)):  # inside a chunk, across chunks, clamped, mixed
        for a, b in zip(g.sample(x, y, t), f.sample(x, y, t), strict=True):
            np.testing.assert_array_equal(a, b)
    assert g.meta == {"a": 1} and g.model == "kernel"
    z = np.load(tmp_path / "flow.npz", allow_pickle=False)  # numpy alone, as docs/flow-model.md shows
    c, k = int(z["chunk_frames"]), 12
    np.testing.assert_array_equal(z[f"u_{k // c:05d}"][k % c], f.u[k])


def test_an_old_single_array_flow_npz_is_still_read(tmp_path: Path) -> None:
    f = _field(6)
    p = tmp_path / "flow.npz"
    np.savez_compressed(p, u=f.u, v=f.v, known=f.known, times=f.times, model=np.array("kernel"),
                        **f.grid.to_arrays())
    g = FlowField.load(p)
    assert isinstance(g.u, np.ndarray)
    np.testing.assert_array_equal(g.v, f.v)


def test_the_disk_guard_stops_the_writer_and_leaves_nothing(tmp_path: Path) -> None:
    f = _field(200)
    with pytest.raises(UsageError, match="max_output_mb"):
        _write(f, tmp_path / "flow.npz", chunk=10, max_mb=0.01)
    assert list(tmp_path.iterdir()) == []


def test_a_damaged_chunk_is_refused_when_read(tmp_path: Path) -> None:
    f = _field(12)
    p = tmp_path / "flow.npz"
    _write(f, p, chunk=4)
    with np.load(p) as z:
        d = {k: z[k] for k in z.files}
    d["v_00001"] = np.full_like(d["v_00001"], np.inf)
    np.savez(p, **d)
    g = FlowField.load(p)
    g.frame(0)
    with pytest.raises(BadInputError, match="v_00001"):
        g.frame(5)
