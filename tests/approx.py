"""Comparisons of computed values across machines: floats within a stated tolerance, the rest exactly.

Floating-point results may differ in their last bits between CPUs and library builds (another
instruction set, another libm or BLAS kernel). A test that compares what fipp *computes* with
something computed elsewhere (a committed file, a baseline) uses these, with a tolerance that says
what it protects; what fipp *copies* (ids, names, counts, byte payloads it does not compute) is
still compared exactly.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Positions and velocities of simulated people and the robot after tens of seconds of integration:
#: differences between machines were measured at 9e-15 m after 20 s; 1e-9 m is far below anything
#: a pedestrian or a grid cell could notice, and far above rounding.
POSITION_ATOL_M = 1e-9
#: What the simulated LiDAR gives: open3d's raycasting (Embree) takes other SIMD paths on other
#: CPUs, so a ray grazing a body's edge may end a little elsewhere. Measured between the machine that
#: committed the samples and an AMD EPYC: points up to 1.8 mm apart, the tracker's positions (centroids
#: of those points, filtered) up to 0.13 mm, the same point counts. 1 cm is a fifth of the simulated
#: tracker's position noise and far below any cell of a flow grid.
SENSOR_ATOL_M = 0.01
#: float32 point-cloud coordinates computed the same way: one float32 ulp at 100 m is 7.6e-6 m.
CLOUD_ATOL_M = 2e-5


def _fields(msg: Any) -> dict[str, Any] | None:
    """The named fields of a decoded ROS message (rosbags dataclasses), or None for a leaf."""
    slots = getattr(type(msg), "__dataclass_fields__", None)
    if slots is None:
        return None
    return {name: getattr(msg, name) for name in slots}


def _is_cloud(fields: dict[str, Any]) -> bool:
    return {"fields", "point_step", "data", "is_bigendian"} <= fields.keys()


def _cloud_values(fields: dict[str, Any]) -> np.ndarray:
    """The float32 fields of a little-endian PointCloud2 as an (N, k) array (what the bytes mean)."""
    step = int(fields["point_step"])
    names = [f for f in fields["fields"] if int(f.datatype) == 7]  # FLOAT32
    dtype = np.dtype({"names": [f.name for f in names], "formats": ["<f4"] * len(names),
                      "offsets": [int(f.offset) for f in names], "itemsize": step})
    data = np.asarray(fields["data"], dtype=np.uint8)
    rec = data[: len(data) // step * step].view(dtype)
    return np.stack([rec[f.name] for f in names], axis=-1).astype(np.float64)


def messages_differ(a: Any, b: Any, *, atol: float = POSITION_ATOL_M, cloud_atol: float = CLOUD_ATOL_M,
                    where: str = "") -> str | None:
    """Where two decoded messages differ beyond the tolerances (None when they agree).

    Floats compare within ``atol``; a PointCloud2's ``data`` is decoded to its float32 fields and
    compared within ``cloud_atol``; integers, strings, booleans and every other byte array exactly.
    """
    fa, fb = _fields(a), _fields(b)
    if fa is not None or fb is not None:
        if fa is None or fb is None or type(a).__name__ != type(b).__name__ or fa.keys() != fb.keys():
            return f"{where}: {type(a).__name__} vs {type(b).__name__}"
        if _is_cloud(fa):
            rest = {k: v for k, v in fa.items() if k != "data"}
            other = {k: v for k, v in fb.items() if k != "data"}
            for k in rest:
                d = messages_differ(rest[k], other[k], atol=atol, cloud_atol=cloud_atol, where=f"{where}.{k}")
                if d:
                    return d
            va, vb = _cloud_values(fa), _cloud_values(fb)
            if va.shape != vb.shape:
                return f"{where}.data: {va.shape} vs {vb.shape} points"
            if not np.allclose(va, vb, rtol=0.0, atol=cloud_atol, equal_nan=True):
                return f"{where}.data: points differ by up to {np.nanmax(np.abs(va - vb)):.3g}"
            return None
        for k in fa:
            d = messages_differ(fa[k], fb[k], atol=atol, cloud_atol=cloud_atol, where=f"{where}.{k}")
            if d:
                return d
        return None
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        if not isinstance(a, (list, tuple)) or not isinstance(b, (list, tuple)) or len(a) != len(b):
            na, nb = (len(x) if hasattr(x, "__len__") else x for x in (a, b))
            return f"{where}: lengths {na} vs {nb}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = messages_differ(x, y, atol=atol, cloud_atol=cloud_atol, where=f"{where}[{i}]")
            if d:
                return d
        return None
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        xa, xb = np.asarray(a), np.asarray(b)
        if xa.shape != xb.shape or xa.dtype != xb.dtype:
            return f"{where}: array {xa.dtype}{xa.shape} vs {xb.dtype}{xb.shape}"
        if np.issubdtype(xa.dtype, np.floating):
            ok = np.allclose(xa, xb, rtol=0.0, atol=atol, equal_nan=True)
        else:
            ok = bool(np.array_equal(xa, xb))
        return None if ok else f"{where}: arrays differ"
    if isinstance(a, float) or isinstance(b, float):
        if not isinstance(a, (int, float)) or not isinstance(b, (int, float)) or isinstance(a, bool):
            return f"{where}: {a!r} vs {b!r}"
        if (a != a) and (b != b):
            return None
        return None if abs(a - b) <= atol else f"{where}: {a!r} vs {b!r} (tolerance {atol})"
    return None if a == b else f"{where}: {a!r} vs {b!r}"
