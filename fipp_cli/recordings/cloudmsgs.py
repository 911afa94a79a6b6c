"""Cloud messages whose points are arrays of messages, read straight from their bytes into numpy.

rosbags deserialises ``livox_ros_driver/CustomMsg``, ``livox_ros_driver2/CustomMsg`` and the
legacy ``sensor_msgs/PointCloud`` into one Python object per point (seconds per cloud). Here
the header is read with ``struct`` and the points become one structured numpy view of the
message bytes (no copy, no loop over points): ROS1 serialisation is packed little-endian with
uint32 lengths; CDR (ROS2) has a 4-byte encapsulation header (byte 1: 1 little-, 0 big-endian)
and aligns every number to its size counted from the payload start, so a Livox point is
19 bytes packed in ROS1 and 20 (19 + 1 padding before the next ``offset_time``) in CDR.

The header must decode (else ``ValueError``: the reader names the message as damaged, as for
any other type). Points that disagree with the message (a count beyond the bytes, Livox
``point_num`` other than the points, channels of another length than the points, bytes left
after the last field) do not raise here: the message carries ``fault``, and
``pointcloud.cloud_points`` raises ``CloudLayoutError`` with it, so that ingest counts damaged
clouds per reason instead of refusing the recording.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from rosbags.interfaces import Nodetype

LIVOX_TYPES: tuple[str, ...] = ("livox_ros_driver/msg/CustomMsg", "livox_ros_driver2/msg/CustomMsg")
LEGACY_CLOUD_TYPE = "sensor_msgs/msg/PointCloud"


@dataclass(frozen=True, slots=True)
class Time:
    """``builtin_interfaces/Time`` (ROS1 ``secs/nsecs`` under the ROS2 names, as rosbags gives them)."""

    sec: int
    nanosec: int


@dataclass(frozen=True, slots=True)
class Header:
    """``std_msgs/Header`` (``seq`` is 0 in ROS2)."""

    stamp: Time
    frame_id: str
    seq: int = 0


@dataclass(frozen=True, slots=True)
class LivoxCloud:
    """A Livox ``CustomMsg``: ``points`` views the message bytes with the fields of ``CustomPoint``
    (``offset_time`` uint32 ns after ``timebase``, ``x y z`` float32, ``reflectivity tag line`` uint8)."""

    header: Header
    timebase: int
    point_num: int
    lidar_id: int
    points: np.ndarray
    fault: str | None = None  # why the points do not fit the message (a CloudLayoutError reason)
    detail: str = ""


@dataclass(frozen=True, slots=True)
class LegacyCloud:
    """A ``sensor_msgs/PointCloud``: ``points`` (n,) of float32 ``x y z`` viewing the message bytes,
    ``channels`` (name, float32 values) in message order."""

    header: Header
    points: np.ndarray
    channels: tuple[tuple[str, np.ndarray], ...]
    fault: str | None = None
    detail: str = ""


class _Reader:
    """A cursor over one message's bytes: bounds-checked numbers and strings, CDR alignment."""

    __slots__ = ("base", "buf", "cdr", "end", "order", "pos")

    def __init__(self, raw: bytes, is_ros1: bool) -> None:
        self.buf = raw
        self.end = len(raw)
        self.cdr = not is_ros1
        if is_ros1:
            self.order, self.base, self.pos = "<", 0, 0
            return
        if self.end < 4 or raw[0] != 0 or raw[1] not in (0, 1):
            raise ValueError("not a plain CDR message (encapsulation header)")
        self.order = "<" if raw[1] == 1 else ">"
        self.base = self.pos = 4

    def align(self, n: int) -> None:
        if self.cdr:
            self.pos += -(self.pos - self.base) % n

    def left(self) -> int:
        return self.end - self.pos

    def number(self, code: str) -> int:
        size = struct.calcsize(code)
        self.align(size)
        if self.pos + size > self.end:
            raise ValueError(f"message ends inside a field (byte {self.pos})")
        (value,) = struct.unpack_from(self.order + code, self.buf, self.pos)
        self.pos += size
        return int(value)

    def string(self) -> str:
        n = self.number("I")
        if n > self.left():
            raise ValueError(f"string of {n} bytes beyond the message (byte {self.pos})")
        text = bytes(self.buf[self.pos : self.pos + n])
        self.pos += n
        if self.cdr:  # the length counts the terminating NUL
            text = text[:-1] if text.endswith(b"\0") else text
        return text.decode("utf-8")

    def header(self) -> Header:
        if self.cdr:
            sec, nsec = self.number("i"), self.number("I")
            return Header(Time(sec, nsec), self.string())
        seq, sec, nsec = self.number("I"), self.number("I"), self.number("I")
        return Header(Time(sec, nsec), self.string(), seq)

    def array(self, dt: np.dtype, count: int, stride: int) -> np.ndarray:
        """``count`` records of ``dt`` every ``stride`` bytes from here (a read-only view)."""
        arr: np.ndarray = np.ndarray((count,), dtype=dt, buffer=self.buf, offset=self.pos, strides=(stride,))
        self.pos += stride * (count - 1) + dt.itemsize if count else 0
        return arr

    def trailing(self) -> str | None:
        """Why the bytes left after the last field are too many (CDR writers may pad to 4 bytes)."""
        extra = self.left()
        if extra > (3 if self.cdr else 0):
            return f"{extra} bytes after the last field"
        return None


def _livox_dtype(order: str) -> np.dtype:
    names = ["offset_time", "x", "y", "z", "reflectivity", "tag", "line"]
    formats = [order + "u4", order + "f4", order + "f4", order + "f4", "u1", "u1", "u1"]
    return np.dtype({"names": names, "formats": formats, "offsets": [0, 4, 8, 12, 16, 17, 18], "itemsize": 19})


_LIVOX_DTYPES = {o: _livox_dtype(o) for o in "<>"}
_POINT32_DTYPES = {o: np.dtype([("x", o + "f4"), ("y", o + "f4"), ("z", o + "f4")]) for o in "<>"}
_LIVOX_STRIDE = {False: 19, True: 20}  # by CDR: offset_time is aligned to 4 bytes


def decode_livox(raw: bytes, is_ros1: bool) -> LivoxCloud:
    """A Livox ``CustomMsg`` (either package: the same fields) from its serialised bytes."""
    r = _Reader(raw, is_ros1)
    header = r.header()
    timebase, point_num, lidar_id = r.number("Q"), r.number("I"), r.number("B")
    if r.left() < 3:
        raise ValueError("message ends inside rsvd")
    r.pos += 3  # rsvd: uint8[3]
    count = r.number("I")
    dt, stride = _LIVOX_DTYPES[r.order], _LIVOX_STRIDE[r.cdr]
    r.align(4)
    need = stride * (count - 1) + dt.itemsize if count else 0
    empty = np.zeros(0, dtype=dt)
    if need > r.left():
        return LivoxCloud(header, timebase, point_num, lidar_id, empty, "Livox points reach beyond the message",
                          f"{count} points need {need} bytes, {r.left()} left")
    points = r.array(dt, count, stride)
    if point_num != count:
        return LivoxCloud(header, timebase, point_num, lidar_id, empty, "Livox point_num disagrees with its points",
                          f"point_num {point_num}, {count} points")
    extra = r.trailing()
    if extra is not None:
        return LivoxCloud(header, timebase, point_num, lidar_id, empty, "bytes after the last Livox point", extra)
    return LivoxCloud(header, timebase, point_num, lidar_id, points)


def decode_legacy_cloud(raw: bytes, is_ros1: bool) -> LegacyCloud:
    """A ``sensor_msgs/PointCloud`` (``Point32[] points``, ``ChannelFloat32[] channels``) from its bytes."""
    r = _Reader(raw, is_ros1)
    header = r.header()
    count = r.number("I")
    dt = _POINT32_DTYPES[r.order]
    empty = np.zeros(0, dtype=dt)
    if 12 * count > r.left():
        return LegacyCloud(header, empty, (), "PointCloud points reach beyond the message",
                           f"{count} points need {12 * count} bytes, {r.left()} left")
    points = r.array(dt, count, 12)
    n_channels = r.number("I") if r.left() else -1
    if n_channels < 0 or 8 * n_channels > r.left():  # each channel: at least a name length and a count
        return LegacyCloud(header, empty, (), "PointCloud channels reach beyond the message",
                           f"{max(n_channels, 0)} channels, {r.left()} bytes left")
    channels: list[tuple[str, np.ndarray]] = []
    f4 = np.dtype(r.order + "f4")
    for _ in range(n_channels):  # a few channels per message, never one per point
        try:
            name = r.string()
            k = r.number("I")
        except ValueError as exc:
            return LegacyCloud(header, empty, (), "PointCloud channels reach beyond the message", str(exc))
        if 4 * k > r.left():
            return LegacyCloud(header, empty, (), "PointCloud channels reach beyond the message",
                               f"channel {name!r}: {k} values, {r.left()} bytes left")
        values = r.array(f4, k, 4)
        if k != count:
            return LegacyCloud(header, empty, (), "a PointCloud channel holds another number of values than points",
                               f"channel {name!r}: {k} values, {count} points")
        channels.append((name, values))
    extra = r.trailing()
    if extra is not None:
        return LegacyCloud(header, empty, (), "bytes after the last PointCloud channel", extra)
    return LegacyCloud(header, points, tuple(channels))


#: normalised message type -> decoder(raw bytes, is_ros1) returning a message-like object
FAST_DECODERS: dict[str, Callable[[bytes, bool], Any]] = {
    **dict.fromkeys(LIVOX_TYPES, decode_livox),
    LEGACY_CLOUD_TYPE: decode_legacy_cloud,
}

#: the field layout each fast decoder assumes (``std_msgs/Header`` as one field: either dialect's)
_LAYOUTS: dict[str, str] = {
    **dict.fromkeys(LIVOX_TYPES, "header:Header timebase:uint64 point_num:uint32 lidar_id:uint8 rsvd:uint8[3] "
                                 "points:[offset_time:uint32 x:float32 y:float32 z:float32 reflectivity:uint8 "
                                 "tag:uint8 line:uint8][]"),
    LEGACY_CLOUD_TYPE: "header:Header points:[x:float32 y:float32 z:float32][] "
                       "channels:[name:string values:float32[]][]",
}


def _layout(fielddefs: Mapping[str, Any], name: str, depth: int = 0) -> str:
    """One type's fields as text (nested types inlined, ``std_msgs/Header`` as ``Header``)."""
    if name == "std_msgs/msg/Header":
        return "Header"
    if depth > 4 or name not in fielddefs:
        return "?"

    def one(node: Any) -> str:
        kind, detail = node
        if kind == Nodetype.BASE:
            return str(detail[0])
        if kind == Nodetype.NAME:
            inner = _layout(fielddefs, str(detail), depth + 1)
            return inner if inner == "Header" else f"[{inner}]"
        if kind == Nodetype.ARRAY:
            return f"{one(detail[0])}[{int(detail[1])}]"
        if kind == Nodetype.SEQUENCE:
            return f"{one(detail[0])}[]"
        return "?"

    return " ".join(f"{fname}:{one(node)}" for fname, node in fielddefs[name][1])


def fast_decoder(fielddefs: Mapping[str, Any], msgtype: str) -> Callable[[bytes, bool], Any] | None:
    """The fast decoder of ``msgtype`` when the recording's definition of it (``fielddefs``: a
    typestore's) has the layout the decoder reads; None otherwise (an older Livox driver's layout,
    a look-alike type): rosbags decodes those from their own definition."""
    dec = FAST_DECODERS.get(msgtype)
    if dec is None:
        return None
    key = (id(fielddefs), msgtype)
    seen = _FITS.get(key)
    if seen is None or seen[0] is not fielddefs:  # once per typestore and type (a reader keeps one store)
        if len(_FITS) > 256:
            _FITS.clear()
        seen = _FITS[key] = (fielddefs, _layout(fielddefs, msgtype) == _LAYOUTS[msgtype])
    return dec if seen[1] else None


_FITS: dict[tuple[int, str], tuple[Mapping[str, Any], bool]] = {}


def _header_bytes(stamp_ns: int, frame_id: str, seq: int, is_ros1: bool) -> bytes:
    """A serialised ``std_msgs/Header`` (ROS1 with ``seq``; CDR with its encapsulation header)."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    name = frame_id.encode("utf-8")
    if is_ros1:
        return struct.pack("<IIII", seq, sec, nsec, len(name)) + name
    return b"\x00\x01\x00\x00" + struct.pack("<iII", sec, nsec, len(name) + 1) + name + b"\0"


def _pad(out: bytearray, n: int, is_ros1: bool) -> None:
    """CDR: pad ``out`` so that the next field is aligned to ``n`` bytes from the payload start."""
    if not is_ros1:
        out.extend(b"\0" * (-(len(out) - 4) % n))


def encode_livox(stamp_ns: int, frame_id: str, points: np.ndarray, is_ros1: bool, *, timebase: int | None = None,
                 lidar_id: int = 0, seq: int = 0, point_num: int | None = None) -> bytes:
    """A Livox ``CustomMsg`` serialised as rosbags does (ROS1 or CDR) from a structured array with
    the fields of ``CustomPoint`` (missing ones are 0): for writing recordings without one
    Python object per point. ``point_num`` other than ``len(points)`` writes a damaged message."""
    n = len(points)
    rec = np.zeros(n, dtype=_LIVOX_DTYPES["<"])
    for name in rec.dtype.names or ():
        if name in (points.dtype.names or ()):
            rec[name] = points[name]
    out = bytearray(_header_bytes(stamp_ns, frame_id, seq, is_ros1))
    _pad(out, 8, is_ros1)
    out += struct.pack("<Q", stamp_ns if timebase is None else timebase)
    out += struct.pack("<IB3x", n if point_num is None else point_num, lidar_id)
    out += struct.pack("<I", n)
    if n:
        stride = _LIVOX_STRIDE[not is_ros1]
        body = np.zeros((n, stride), dtype=np.uint8)
        body[:, :19] = rec.view(np.uint8).reshape(n, 19)
        out += body.reshape(-1)[: stride * (n - 1) + 19].tobytes()
    return bytes(out)


def encode_legacy_cloud(stamp_ns: int, frame_id: str, xyz: np.ndarray, is_ros1: bool,
                        channels: Mapping[str, np.ndarray] | None = None, seq: int = 0) -> bytes:
    """A ``sensor_msgs/PointCloud`` serialised as rosbags does (ROS1 or CDR), from (n, 3) points
    and named float32 channels."""
    pts = np.ascontiguousarray(np.asarray(xyz, dtype="<f4").reshape(-1, 3))
    out = bytearray(_header_bytes(stamp_ns, frame_id, seq, is_ros1))
    _pad(out, 4, is_ros1)
    out += struct.pack("<I", len(pts)) + pts.tobytes()
    chans = dict(channels or {})
    out += struct.pack("<I", len(chans))
    for name, values in chans.items():
        raw = name.encode("utf-8")
        _pad(out, 4, is_ros1)
        out += struct.pack("<I", len(raw) + (0 if is_ros1 else 1)) + raw + (b"" if is_ros1 else b"\0")
        v = np.ascontiguousarray(np.asarray(values, dtype="<f4").reshape(-1))
        _pad(out, 4, is_ros1)
        out += struct.pack("<I", len(v)) + v.tobytes()
    return bytes(out)
