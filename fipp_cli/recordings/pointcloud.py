"""``sensor_msgs/PointCloud2`` <-> numpy without copying where the layout allows.

Decoding builds a structured dtype from ``fields`` (offsets, datatypes, ``count``,
endianness, ``point_step`` padding) and views the data buffer; rows padded beyond
``width * point_step`` (``row_step``) are sliced, not copied point by point. Missing
``intensity`` is reported as absent, never invented.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from ..errors import BadInputError

#: sensor_msgs/PointField datatype -> numpy type character
_DATATYPES: dict[int, str] = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
POINTFIELD_FLOAT32 = 7


def cloud_dtype(msg: Any) -> np.dtype:
    """The structured dtype of one point, from the message's fields (built once per layout:
    a stream's clouds share one)."""
    fields = tuple((f.name, int(f.offset), int(f.datatype), int(f.count)) for f in msg.fields)
    return _dtype_of(bool(msg.is_bigendian), int(msg.point_step), fields)


@functools.lru_cache(maxsize=64)
def _dtype_of(bigendian: bool, point_step: int, fields: tuple[tuple[str, int, int, int], ...]) -> np.dtype:
    order = ">" if bigendian else "<"
    names, formats, offsets = [], [], []
    for name, offset, datatype, count in fields:
        if datatype not in _DATATYPES:
            raise ValueError(f"PointField {name!r} has unknown datatype {datatype}")
        if name in names or not name:
            continue
        base = np.dtype(order + _DATATYPES[datatype])
        names.append(name)
        formats.append(base if count <= 1 else (base, (count,)))
        offsets.append(offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})


def cloud_to_array(msg: Any) -> np.ndarray:
    """Structured array (height*width,) viewing the message data (a copy only if rows are padded)."""
    n = int(msg.height) * int(msg.width)
    dt = cloud_dtype(msg)
    if n == 0:
        return np.zeros(0, dtype=dt)
    data = np.asarray(msg.data, dtype=np.uint8)
    row_bytes = int(msg.width) * int(msg.point_step)
    if int(msg.row_step) < row_bytes or data.size < int(msg.row_step) * (int(msg.height) - 1) + row_bytes:
        raise ValueError(
            f"PointCloud2 data holds {data.size} bytes, too few for {msg.height}x{msg.width} points "
            f"of {msg.point_step} bytes (row_step {msg.row_step})"
        )
    if int(msg.row_step) == row_bytes:
        return data[: n * int(msg.point_step)].view(dt)
    rows = np.lib.stride_tricks.as_strided(
        data, shape=(int(msg.height), row_bytes), strides=(int(msg.row_step), 1), writeable=False
    )
    return np.ascontiguousarray(rows).reshape(-1).view(dt)


def cloud_xyz(msg: Any, where: str = "") -> tuple[np.ndarray, np.ndarray | None]:
    """Finite points (n, 3) float64 and their intensity (n,) or None when the cloud has none."""
    try:
        arr = cloud_to_array(msg)
    except ValueError as exc:
        raise BadInputError(str(exc), where or None) from None
    names = arr.dtype.names or ()
    if not {"x", "y", "z"} <= set(names):
        raise BadInputError(f"PointCloud2 lacks x/y/z fields (has {', '.join(names) or 'none'})", where or None)
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=-1).astype(np.float64, copy=False)
    keep = np.isfinite(xyz).all(axis=1)
    inten = arr["intensity"].astype(np.float32)[keep] if "intensity" in names else None
    return xyz[keep], inten


def array_to_cloud(types: Any, header: Any, points: np.ndarray, intensity: np.ndarray | None = None) -> Any:
    """A dense ``PointCloud2`` of float32 ``x y z [intensity]`` (little-endian, 1 x n)."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    names = ["x", "y", "z"] + (["intensity"] if intensity is not None else [])
    buf = np.empty((len(pts), len(names)), dtype="<f4")
    buf[:, :3] = pts
    if intensity is not None:
        buf[:, 3] = np.asarray(intensity, dtype=np.float32)
    PF = types["sensor_msgs/msg/PointField"]
    fields = [PF(name=nm, offset=4 * i, datatype=POINTFIELD_FLOAT32, count=1) for i, nm in enumerate(names)]
    step = 4 * len(names)
    return types["sensor_msgs/msg/PointCloud2"](
        header=header,
        height=1,
        width=len(pts),
        fields=fields,
        is_bigendian=False,
        point_step=step,
        row_step=step * len(pts),
        data=buf.reshape(-1).view(np.uint8),
        is_dense=bool(np.isfinite(pts).all()),
    )
