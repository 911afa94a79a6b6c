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

The cloud types whose points are arrays of messages (Livox ``CustomMsg`` of
``livox_ros_driver`` and ``livox_ros_driver2``, the legacy ``sensor_msgs/PointCloud``) arrive
as :mod:`.cloudmsgs` objects (decoded from their bytes); :func:`cloud_points` gives them as the
same kind of structured array: Livox points keep their fields (``reflectivity`` named
``intensity``, ``offset_time`` kept), a ``PointCloud``'s channels become float32 fields (an
``intensity`` channel is ``intensity``). Organised clouds (``height > 1``) padded with NaN keep
their NaN points here; every consumer drops non-finite points (:func:`cloud_xyz`, the
visibility kernel, the detector's ``_decode_cloud``). :func:`point_times` reads the per-point
times of the common layouts (Ouster ``t``, Velodyne ``time``, Hesai/Livox ``timestamp``,
Livox ``offset_time``); clouds are not deskewed.
"""

from __future__ import annotations

import functools
import itertools
from typing import Any

import numba
import numpy as np

from ..errors import BadInputError
from .cloudmsgs import LegacyCloud, LivoxCloud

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
    saying why not (a ``PointCloud2``, or a Livox or ``PointCloud`` message of :mod:`.cloudmsgs`)."""
    kind = type(msg)
    if kind is LivoxCloud:
        return _livox_points(msg)
    if kind is LegacyCloud:
        return _legacy_points(msg)
    if not hasattr(msg, "data") and hasattr(msg, "points"):
        return _object_points(msg)
    arr = cloud_to_array(msg)
    fault = xyz_fault(arr.dtype)
    if fault is not None:
        raise CloudLayoutError(fault)
    return arr


@functools.lru_cache(maxsize=4)
def _livox_view(dt: np.dtype) -> np.dtype:
    """Livox's point dtype with ``reflectivity`` named ``intensity`` (the same bytes)."""
    fields: dict[str, Any] = dict(dt.fields or {})
    names = ["intensity" if n == "reflectivity" else n for n in fields]
    return np.dtype({"names": names, "formats": [f[0] for f in fields.values()],
                     "offsets": [f[1] for f in fields.values()], "itemsize": dt.itemsize})


def _native(arr: np.ndarray) -> np.ndarray:
    """``arr`` in native byte order (a copy only for big-endian messages), read-only like a view."""
    fields: dict[str, Any] = dict(arr.dtype.fields or {})
    if all(f[0].isnative for f in fields.values()):
        return arr
    out = arr.astype(arr.dtype.newbyteorder("="))
    out.flags.writeable = False
    return out


def _livox_points(msg: LivoxCloud) -> np.ndarray:
    if msg.fault is not None:
        raise CloudLayoutError(msg.fault, msg.detail)
    return _native(msg.points.view(_livox_view(msg.points.dtype)))


def _channel_field(name: str, taken: set[str]) -> str | None:
    """The field a ``PointCloud`` channel becomes: ``intensity`` for an intensity channel, else its
    own name; None for a name that is empty or already taken (the channel is left out)."""
    field = "intensity" if name.strip().lower() in ("intensity", "intensities") else name
    if not field or field in taken:
        return None
    taken.add(field)
    return field


@numba.njit(cache=True, nogil=True)
def _interleave(xyz: np.ndarray, columns: np.ndarray, out: np.ndarray) -> None:
    """``out[i] = (x, y, z, column values...)`` of point ``i`` (numpy's strided copies of rows of 3
    and 4 numbers take 5x longer)."""
    k = columns.shape[0]
    for i in range(xyz.shape[0]):
        out[i, 0] = xyz[i, 0]
        out[i, 1] = xyz[i, 1]
        out[i, 2] = xyz[i, 2]
        for c in range(k):
            out[i, 3 + c] = columns[c, i]


def _legacy_points(msg: LegacyCloud) -> np.ndarray:
    if msg.fault is not None:
        raise CloudLayoutError(msg.fault, msg.detail)
    pts = _native(msg.points)
    if not msg.channels:
        return pts
    taken = set(XYZ)
    chans = [(f, v) for f, v in ((_channel_field(n, taken), v) for n, v in msg.channels) if f is not None]
    dt = np.dtype([(k, "f4") for k in XYZ] + [(f, "f4") for f, _ in chans])
    block = np.empty((len(pts), 3 + len(chans)), dtype=np.float32)  # one row per point: x y z channels
    columns = np.array([v for _, v in chans], dtype=np.float32).reshape(len(chans), len(pts))  # native order
    _interleave(pts.view(np.float32).reshape(-1, 3), columns, block)  # the points: contiguous 12-byte records
    out = block.view(dt).reshape(-1)
    out.flags.writeable = False
    return out


_LIVOX_FIELDS = {"offset_time": "u4", "x": "f4", "y": "f4", "z": "f4", "reflectivity": "u1", "tag": "u1", "line": "u1"}


def _object_points(msg: Any) -> np.ndarray:
    """A Livox or ``PointCloud`` message that rosbags deserialised into one object per point (a
    layout the fast decoders do not read, such as the first Livox driver's without ``offset_time``;
    the salvage reader of ROS1 bags): its points copied one by one. Slow, and rare."""
    pts = list(msg.points)
    if hasattr(msg, "timebase"):  # Livox CustomMsg
        if int(getattr(msg, "point_num", len(pts))) != len(pts):
            raise CloudLayoutError("Livox point_num disagrees with its points",
                                   f"point_num {int(msg.point_num)}, {len(pts)} points")
        have = [k for k in _LIVOX_FIELDS if not pts or hasattr(pts[0], k)]
        out = np.zeros(len(pts), dtype=[("intensity" if k == "reflectivity" else k, _LIVOX_FIELDS[k]) for k in have])
        for k in have:
            out["intensity" if k == "reflectivity" else k] = [getattr(p, k) for p in pts]
        return out
    xyz = np.array([(p.x, p.y, p.z) for p in pts], dtype=np.float32).reshape(-1, 3)
    taken = set(XYZ)
    chans = []
    for c in getattr(msg, "channels", []):
        values = np.asarray(c.values, dtype=np.float32)
        if len(values) != len(pts):
            raise CloudLayoutError("a PointCloud channel holds another number of values than points",
                                   f"channel {c.name!r}: {len(values)} values, {len(pts)} points")
        field = _channel_field(str(c.name), taken)
        if field is not None:
            chans.append((field, values))
    out = np.zeros(len(pts), dtype=[(k, "f4") for k in XYZ] + [(f, "f4") for f, _ in chans])
    for i, k in enumerate(XYZ):
        out[k] = xyz[:, i]
    for f, v in chans:
        out[f] = v
    return out


#: per-point time fields, in the order looked for: name -> seconds per unit when relative to the
#: header stamp (None: an absolute time, seconds or nanoseconds since the epoch by its magnitude)
_TIME_FIELDS: tuple[tuple[str, float | None], ...] = (
    ("offset_time", 1e-9),  # Livox CustomMsg: ns after timebase (handled with it)
    ("t", 1e-9),  # Ouster: uint32 ns after the scan's stamp
    ("time", 1.0),  # Velodyne: float32 s relative to the stamp
    ("time_stamp", 1.0),  # RoboSense (relative s in some drivers, absolute in others: by magnitude)
    ("timestamp", None),  # Hesai: float64 s since the epoch; livox_ros_driver2 PointCloud2: float64 ns
)


def point_times(msg: Any, arr: np.ndarray) -> np.ndarray | None:
    """Each point's time (float64 s) after the message's header stamp, from the per-point time
    field of the cloud ``arr`` (:func:`cloud_points` of ``msg``), or None when it has none.
    Seconds fields holding absolute times (a value above 1e6 s) are taken as seconds since the
    epoch, above 1e12 as nanoseconds. For a scan's motion compensation; fipp does not deskew clouds."""
    names = arr.dtype.names or ()
    stamp = msg.header.stamp
    stamp_s = int(stamp.sec) + int(stamp.nanosec) * 1e-9
    for name, unit in _TIME_FIELDS:
        if name not in names or arr.dtype.fields is None or arr.dtype.fields[name][0].shape != ():
            continue
        v = np.asarray(arr[name], dtype=np.float64)
        if isinstance(msg, LivoxCloud) and name == "offset_time":
            base_ns = int(msg.timebase) - (int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec))
            return (v + base_ns) * 1e-9
        if unit is not None and unit < 1.0:  # integer nanoseconds after the stamp
            return v * unit
        big = float(np.nanmax(np.abs(v))) if len(v) and np.isfinite(v).any() else 0.0
        if unit is None or big > 1e6:
            scale = 1e-9 if big > 1e12 else 1.0
            return v * scale - stamp_s
        return v * unit
    return None


@numba.njit(cache=True, nogil=True)
def _finite_rows(x: np.ndarray, y: np.ndarray, z: np.ndarray, out: np.ndarray, keep: np.ndarray) -> int:
    """The finite points of ``x, y, z`` (any number type, any stride) into the first rows of ``out``
    (float64), in order; ``keep`` marks them; their count. One pass and no branch: NaN padding
    scattered over an organised cloud would mispredict every other branch, and numpy's column
    copies, sum and row selection read a cloud of float64 records three times (measured 3x slower
    for float64 clouds, 1.8x for organised ones, the same for dense float32)."""
    m = 0
    for i in range(x.shape[0]):
        a = np.float64(x[i])
        b = np.float64(y[i])
        c = np.float64(z[i])
        out[m, 0] = a
        out[m, 1] = b
        out[m, 2] = c
        ok = np.isfinite(a) & np.isfinite(b) & np.isfinite(c)  # no short circuit: no branch
        keep[i] = ok
        m += ok
    return m


@numba.njit(cache=True, nogil=True)
def _select(values: np.ndarray, keep: np.ndarray, out: np.ndarray) -> int:
    """``values[keep]`` into the front of ``out`` (float32) without a branch (numpy's boolean
    selection mispredicts on scattered NaN padding: 5x slower); the count."""
    m = 0
    for i in range(values.shape[0]):
        out[m] = np.float32(values[i])
        m += keep[i]
    return m


def finite_xyz(arr: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """The x, y, z fields of a cloud array (native byte order, as :func:`cloud_points` gives it) as
    (n, 3) float64 without its non-finite points (NaN padding of organised clouds, inf), and the
    mask kept (None when every point is finite)."""
    n = len(arr)
    out = np.empty((n, 3), dtype=np.float64)
    keep = np.empty(n, dtype=np.bool_)
    m = _finite_rows(arr["x"], arr["y"], arr["z"], out, keep)
    if m == n:
        return out, None
    return out[:m], keep


def cloud_xyz(msg: Any, where: str = "") -> tuple[np.ndarray, np.ndarray | None]:
    """Finite points (n, 3) float64 and their intensity (n,) or None when the cloud has none."""
    try:
        arr = cloud_points(msg)
    except CloudLayoutError as exc:
        raise BadInputError(str(exc), where or None) from None
    names = arr.dtype.names or ()
    xyz, keep = finite_xyz(arr)
    inten = None
    if "intensity" in names and arr.dtype.fields is not None and arr.dtype.fields["intensity"][0].shape == ():
        if keep is None:
            inten = arr["intensity"].astype(np.float32)
        else:
            inten = np.empty(len(arr), dtype=np.float32)
            inten = inten[: _select(arr["intensity"], keep, inten)]
    return xyz, inten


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
