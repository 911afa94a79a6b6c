"""``sensor_msgs/PointCloud2`` <-> numpy without copying where the layout allows.

Decoding builds a structured dtype from ``fields`` (offsets, datatypes, ``count``,
endianness, ``point_step`` padding) and views the data buffer; rows padded beyond
``width * point_step`` (``row_step``) are sliced, not copied point by point. Missing
``intensity`` is reported as absent, never invented. Big-endian clouds are converted to
native byte order (one copy: compiled code reads native numbers only).

A message whose declared layout does not describe its data is refused with the reason
(:class:`CloudLayoutError`), never decoded as if consistent: a field declared twice, of an
unknown datatype or reaching beyond ``point_step``; ``row_step < width * point_step``;
``data`` of another length than ``height * row_step`` (what the message definition
promises). ``x``, ``y`` and ``z`` must be one number each (``count`` 0 or 1, the ROS
meaning of a scalar; ``count`` 3 is an array per point, not a coordinate) that do not
overlap. Every check is per message (a few integers), never per point.
"""

from __future__ import annotations

import functools
import itertools
from typing import Any

import numpy as np

from ..errors import BadInputError

#: sensor_msgs/PointField datatype -> numpy type character
_DATATYPES: dict[int, str] = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
POINTFIELD_FLOAT32 = 7
XYZ = ("x", "y", "z")


class CloudLayoutError(ValueError):
    """A PointCloud2 whose layout does not describe its data; ``reason`` is the same for every
    message with the same fault (it groups the counts of a topic's dropped clouds)."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason} ({detail})" if detail else reason)
        self.reason = reason


def cloud_dtype(msg: Any) -> np.dtype:
    """The structured dtype of one point, from the message's fields (built once per layout:
    a stream's clouds share one). Raises :class:`CloudLayoutError` for an inconsistent layout."""
    fields = tuple((str(f.name), int(f.offset), int(f.datatype), int(f.count)) for f in msg.fields)
    return _dtype_of(bool(msg.is_bigendian), int(msg.point_step), fields)


@functools.lru_cache(maxsize=64)
def _dtype_of(bigendian: bool, point_step: int, fields: tuple[tuple[str, int, int, int], ...]) -> np.dtype:
    order = ">" if bigendian else "<"
    names: list[str] = []
    formats: list[Any] = []
    offsets: list[int] = []
    for name, offset, datatype, count in fields:
        if not name or name == "_":  # unnamed padding (PCL's "_"), never read
            continue
        if datatype not in _DATATYPES:
            raise CloudLayoutError(f"PointField {name!r} has unknown datatype {datatype}")
        if name in names:
            raise CloudLayoutError(f"PointField {name!r} is declared twice")
        base = np.dtype(order + _DATATYPES[datatype])
        size = base.itemsize * max(count, 1)
        if offset < 0 or offset + size > point_step:
            raise CloudLayoutError(f"PointField {name!r} (offset {offset}, {size} bytes) reaches beyond "
                                   f"point_step {point_step}")
        names.append(name)
        formats.append(base if count <= 1 else (base, (count,)))
        offsets.append(offset)
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": max(point_step, 1)})


def cloud_to_array(msg: Any) -> np.ndarray:
    """Structured array (height*width,) viewing the message data (a copy only if rows are padded
    or the cloud is big-endian); :class:`CloudLayoutError` when the layout does not fit the data."""
    height, width = int(msg.height), int(msg.width)
    step, row_step = int(msg.point_step), int(msg.row_step)
    dt = cloud_dtype(msg)
    n = height * width
    data = np.asarray(msg.data, dtype=np.uint8)
    row_bytes = width * step
    if row_step < row_bytes:
        raise CloudLayoutError("row_step is less than width * point_step",
                               f"row_step {row_step}, width {width}, point_step {step}")
    if data.size != height * row_step:
        few = "too few" if data.size < height * row_step else "more"
        raise CloudLayoutError("data holds another number of bytes than height * row_step",
                               f"{data.size} bytes, {few} for {height} x {row_step}")
    if n == 0:
        return np.zeros(0, dtype=dt)
    if row_step == row_bytes:
        arr = data[: n * step].view(dt)
    else:
        rows = np.lib.stride_tricks.as_strided(data, shape=(height, row_bytes), strides=(row_step, 1),
                                               writeable=False)
        arr = np.ascontiguousarray(rows).reshape(-1).view(dt)
    if msg.is_bigendian:
        arr = arr.astype(dt.newbyteorder("="))
        arr.flags.writeable = False  # like a view of the message: one compiled variant downstream
    return arr


@functools.lru_cache(maxsize=64)
def xyz_fault(dt: np.dtype) -> str | None:
    """Why a cloud of point dtype ``dt`` gives no coordinates (None when x, y, z are usable; once per layout)."""
    fields: dict[str, Any] = dict(dt.fields or {})
    if not set(XYZ) <= set(fields):
        return f"PointCloud2 lacks x/y/z fields (has {', '.join(fields) or 'none'})"
    spans = []
    for k in XYZ:
        sub, off = fields[k][0], int(fields[k][1])
        if sub.shape != ():
            return (f"PointField {k!r} has count {int(np.prod(sub.shape))}: x, y and z must be one number each "
                    "(count 1)")
        spans.append((off, off + sub.itemsize, k))
    spans.sort()
    for (_, end, a), (start, _, b) in itertools.pairwise(spans):
        if start < end:
            return f"PointFields {a!r} and {b!r} overlap"
    return None


def cloud_points(msg: Any) -> np.ndarray:
    """The message as a structured array with usable x, y, z fields, or :class:`CloudLayoutError`
    saying why not."""
    arr = cloud_to_array(msg)
    fault = xyz_fault(arr.dtype)
    if fault is not None:
        raise CloudLayoutError(fault)
    return arr


def cloud_xyz(msg: Any, where: str = "") -> tuple[np.ndarray, np.ndarray | None]:
    """Finite points (n, 3) float64 and their intensity (n,) or None when the cloud has none."""
    try:
        arr = cloud_points(msg)
    except CloudLayoutError as exc:
        raise BadInputError(str(exc), where or None) from None
    names = arr.dtype.names or ()
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=-1).astype(np.float64, copy=False)
    keep = np.isfinite(xyz).all(axis=1)
    inten = None
    if "intensity" in names and arr.dtype.fields is not None and arr.dtype.fields["intensity"][0].shape == ():
        inten = arr["intensity"].astype(np.float32)[keep]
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
