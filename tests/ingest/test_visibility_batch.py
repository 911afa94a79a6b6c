"""The spool reduces a batch of scans of mixed coordinate types (packed into one array by the worker)
to the same records as the scan kernel on each scan's own values."""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np

from fipp_cli.config.ingest import VisibilityConfig
from fipp_cli.ingest.scan import Stencil, scan_kernel
from fipp_cli.ingest.visibility import VisibilitySpool, _pack


def _scans(rng: np.random.Generator) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Scans as messages give them: strided float32 views, float64, int16 (millimetres, as
    integers: exact), big-endian float32; NaN returns among them."""
    out = []
    for k in range(7):
        n = int(rng.integers(500, 3000))
        pts = rng.uniform(-12, 12, (n, 3))
        pts[:, 2] = rng.uniform(-1.0, 2.5, n)
        pts[rng.random(n) < 0.05] = np.nan
        kind = k % 4
        if kind == 0:
            rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
            rec["x"], rec["y"], rec["z"] = pts.T
            out.append((rec["x"], rec["y"], rec["z"]))
        elif kind == 1:
            out.append(tuple(np.ascontiguousarray(pts.T)))
        elif kind == 2:
            mm = np.nan_to_num(pts, nan=0.0).round(2)
            out.append(tuple(mm.T.astype(np.float32).astype(np.int16)))
        else:
            out.append(tuple(pts.T.astype(">f4")))
    return out  # type: ignore[return-value]


def test_pack_keeps_every_value_exactly() -> None:
    scans = _scans(np.random.default_rng(0))
    xyz, off = _pack(scans)
    assert xyz.dtype == np.float64  # mixed types: float64 holds all of them
    for k, scan in enumerate(scans):
        for row, a in zip(xyz, scan, strict=True):
            np.testing.assert_array_equal(row[off[k]:off[k + 1]], a.astype(np.float64))
    f32 = [s for s in scans if s[0].dtype == np.dtype("<f4")]
    xyz32, _ = _pack(f32)
    assert xyz32.dtype == np.float32


def test_a_mixed_batch_gives_the_records_of_the_kernel_scan_by_scan() -> None:
    rng = np.random.default_rng(1)
    cfg = replace(VisibilityConfig(), max_range_m=10.0, azimuth_bins=360)
    st = Stencil(cfg.resolution_m, cfg.max_range_m, cfg.azimuth_bins)
    scans = _scans(rng)
    poses = [(np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]]),
              np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), 0.8])) for a in rng.uniform(-np.pi, np.pi, len(scans))]
    spool = VisibilitySpool(cfg, len(scans))
    spool.BATCH_SCANS = 4  # two batches, each of mixed types
    try:
        for k, ((x, y, z), (R, t)) in enumerate(zip(scans, poses, strict=True)):
            spool.add(k * 0.1, R, t, x, y, z)
        spool.sync()
        rec = spool._rec
        raw = np.frombuffer(os.pread(spool._fd, rec * len(scans), 0), np.uint8).reshape(len(scans), rec)
    finally:
        spool.close()
    for k, ((x, y, z), (R, t)) in enumerate(zip(scans, poses, strict=True)):
        reach = np.zeros(cfg.azimuth_bins)
        hits = np.zeros(st.nbytes, np.uint8)
        xs, ys, zs = (np.asarray(a, np.float64) for a in (x, y, z))
        scan_kernel(xs, ys, zs, R, t, cfg.resolution_m, cfg.max_range_m, cfg.azimuth_bins, st.rc,
                    cfg.ground_max_z_m, cfg.obstacle_max_z_m, reach, np.empty((len(xs), 3)), hits)
        np.testing.assert_array_equal(raw[k, : 4 * cfg.azimuth_bins].view(np.float32), reach.astype(np.float32))
        np.testing.assert_array_equal(raw[k, 4 * cfg.azimuth_bins :], hits)
        assert hits.any() and (reach > 0).any()  # the scans reach and hit something: the comparison has content
