"""Bundled message definitions of the people trackers fipp reads, and their decoders.

Track families: ``hdl_people_tracking/TrackArray`` (the paper's tracker; the ROS2 port
publishes ``hdl_people_tracking_msgs/msg/TrackArray``), ``spencer_tracking_msgs/TrackedPersons``
and ``people_msgs/People``. Definitions are registered into a typestore whenever a
recording does not carry its own.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Collection, Iterable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from typing import Any, Literal

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ..errors import BadInputError, cause_of
from .cloudmsgs import FAST_DECODERS

Dialect = Literal["ros1", "ros2"]

#: package folder under msg/ -> package names it is registered as
_PACKAGES: dict[str, tuple[str, ...]] = {
    "hdl_people_tracking": ("hdl_people_tracking", "hdl_people_tracking_msgs"),
    "spencer_tracking_msgs": ("spencer_tracking_msgs",),
    "people_msgs": ("people_msgs",),
    # LiDAR drivers whose clouds are not PointCloud2 (decoded in pointcloud.py)
    "livox_ros_driver": ("livox_ros_driver",),
    "livox_ros_driver2": ("livox_ros_driver2",),
}

TRACK_TYPE_NAMES: tuple[str, ...] = (
    "TrackArray",
    "TrackedPersons",
    "People",
)
POINTCLOUD_TYPES: tuple[str, ...] = (
    "sensor_msgs/msg/PointCloud2",
    "sensor_msgs/msg/PointCloud",
    "livox_ros_driver/msg/CustomMsg",
    "livox_ros_driver2/msg/CustomMsg",
)
LASERSCAN_TYPES: tuple[str, ...] = ("sensor_msgs/msg/LaserScan",)
TF_TYPES: tuple[str, ...] = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
ODOMETRY_TYPES: tuple[str, ...] = ("nav_msgs/msg/Odometry",)


def normalize_type(name: str) -> str:
    """'pkg/Name' or 'pkg/msg/Name' -> 'pkg/msg/Name'."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


def bundled_definitions() -> dict[str, str]:
    """Message type name ('pkg/msg/Name') -> .msg text, for every bundled type and alias."""
    out: dict[str, str] = {}
    root = resources.files(__package__) / "msg"
    for folder, aliases in _PACKAGES.items():
        msgdir = root / folder / "msg"
        if not msgdir.is_dir():
            continue
        for entry in sorted(msgdir.iterdir(), key=lambda e: e.name):
            if not entry.name.endswith(".msg"):
                continue
            text = entry.read_text()
            for alias in aliases:
                out[f"{alias}/msg/{entry.name[:-4]}"] = text.replace(f"{folder}/", f"{alias}/")
    return out


#: standard types some stores lack (rosbags' ROS1 Noetic store has no tf2_msgs)
_STANDARD_FALLBACKS: dict[str, str] = {
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "tf/msg/tfMessage": "geometry_msgs/TransformStamped[] transforms\n",
}


@lru_cache(maxsize=2)
def typestore_for(dialect: Dialect) -> Typestore:
    """A typestore with the standard types of the dialect plus fipp's bundled tracker types."""
    store = get_typestore(Stores.ROS1_NOETIC if dialect == "ros1" else Stores.ROS2_HUMBLE)
    types: dict[str, Any] = {}
    for name, text in bundled_definitions().items():
        types.update(get_types_from_msg(text, name))
    for name, text in _STANDARD_FALLBACKS.items():
        if name not in store.fielddefs:
            types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


#: how ROS2 bag writers join several IDL files into one stored definition
IDL_SEPARATOR = "=" * 80 + "\n"


def definition_types(text: str, name: str, idl: bool) -> dict[str, Any]:
    """The types one stored definition declares: ``.msg`` text with its dependencies, or IDL as ROS2
    bag writers store it (files joined by :data:`IDL_SEPARATOR` lines). Raises on bad text."""
    if not idl:
        return dict(get_types_from_msg(text, name))
    sep = IDL_SEPARATOR
    parts = text.split(sep)[1:] if text.startswith(f"{sep}IDL: ") else [None]
    types: dict[str, Any] = {}
    for part in parts:
        types.update(get_types_from_idl(part.split("\n", 1)[1] if part is not None else text))
    return types


def with_dependencies(types: dict[str, Any], names: Collection[str], dialect: Dialect) -> dict[str, Any]:
    """``types`` plus the bundled definitions of ``names`` and of every type they refer to that ``types``
    lacks (a schema without its dependencies, a channel without a schema). Registering only these,
    not every bundled type, keeps opening a recording cheap (0.14 s for all of ROS2's)."""
    bundled = typestore_for(dialect).fielddefs
    out = dict(types)
    todo = [n for n in names if n not in out] + [r for d in types.values() for r in _references(d)]
    while todo:
        name = todo.pop()
        if name in out or name not in bundled:
            continue  # unknown everywhere: deserializing it fails later with a clear error
        out[name] = bundled[name]
        todo.extend(_references(out[name]))
    return out


def _references(fielddef: Any) -> Iterator[str]:
    """The message types one rosbags field definition ``(consts, fields)`` refers to."""
    for _, (kind, detail) in fielddef[1]:
        if kind == Nodetype.NAME:
            yield detail
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE) and detail[0][0] == Nodetype.NAME:
            yield detail[0][1]


#: the schema encodings of MCAP that hold ROS message definitions
ROS_SCHEMA_ENCODINGS = frozenset({"ros1msg", "ros2msg", "ros2idl"})


def deserialize(store: Typestore, encoding: str, raw: bytes, msgtype: str) -> Any:
    """One message's bytes as a message object, by its serialisation (``ros1``, else CDR). Cloud
    types whose points are arrays of messages (Livox, ``sensor_msgs/PointCloud``) are read straight
    into numpy by :mod:`.cloudmsgs`: rosbags would build one Python object per point."""
    fast = FAST_DECODERS.get(normalize_type(msgtype))
    if fast is not None:
        return fast(raw, encoding == "ros1")
    if encoding == "ros1":
        return store.deserialize_ros1(raw, msgtype)
    return store.deserialize_cdr(raw, msgtype)


def typestore_from_schemas(schemas: Iterable[tuple[Any, object]], dialect: Dialect) -> Typestore:
    """A typestore of the types a recording's MCAP schemas define, completed with the bundled
    definitions they lack (:func:`with_dependencies`). ``schemas``: (schema, the file it is in);
    a schema whose text does not parse is refused naming that file."""
    types: dict[str, Any] = {}
    names: set[str] = set()
    for schema, path in schemas:
        name = normalize_type(schema.name)
        names.add(name)
        if schema.encoding not in ROS_SCHEMA_ENCODINGS:
            continue
        try:
            text = schema.data.decode("utf-8", errors="strict")
            types.update(definition_types(text, name, idl=schema.encoding == "ros2idl"))
        except Exception as exc:  # the schema text is untrusted input
            raise BadInputError(f"bad schema for {schema.name[:80]}: {cause_of(exc)}", str(path)) from None
    return registered(with_dependencies(types, names, dialect))


def registered(types: dict[str, Any]) -> Typestore:
    """A typestore holding exactly ``types``."""
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    return store


def is_track_type(msgtype: str) -> bool:
    """True for a message type fipp decodes as people tracks."""
    return _decoder_for(normalize_type(msgtype)) is not None


@dataclass(frozen=True)
class TrackBatch:
    """People in one track message: positions and velocities in ``frame_id``."""

    stamp_ns: int
    frame_id: str
    ids: np.ndarray  # int64 (n,)
    pos: np.ndarray  # float64 (n, 3)
    vel: np.ndarray | None  # float64 (n, 3) or None when the message has none
    log_ns: int = 0  # the recording's log time of the message (set by ingest)
    #: False for detections: ``ids`` are placeholders (0..n-1) and ingest links them into tracks itself
    identified: bool = True
    #: per entry, the class label the message gives it (object array of str), or None when every entry
    #: is a person by the message's definition; ingest keeps the entries whose label is a person class
    labels: np.ndarray | None = None


def stamp_ns(header: Any) -> int:
    """ROS header stamp (ROS1 ``secs/nsecs`` is normalised to ``sec/nanosec`` by rosbags)."""
    st = header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _xyz(points: list[Any]) -> np.ndarray:
    if not points:
        return np.zeros((0, 3))
    return np.array([(p.x, p.y, p.z) for p in points], dtype=np.float64)


def _decode_hdl(msg: Any) -> TrackBatch:
    tr = msg.tracks
    return TrackBatch(
        stamp_ns(msg.header),
        msg.header.frame_id,
        np.array([t.id for t in tr], dtype=np.int64),
        _xyz([t.pos for t in tr]),
        _xyz([t.vel for t in tr]),
    )


def _decode_spencer(msg: Any) -> TrackBatch:
    tr = msg.tracks
    return TrackBatch(
        stamp_ns(msg.header),
        msg.header.frame_id,
        np.array([t.track_id for t in tr], dtype=np.uint64).astype(np.int64),
        _xyz([t.pose.pose.position for t in tr]),
        _xyz([t.twist.twist.linear for t in tr]),
    )


def person_id(name: str) -> int:
    """people_msgs names are strings: a decimal name is its number, else a stable 31-bit hash."""
    s = name.strip()
    if s.lstrip("-").isdigit():
        return int(s)
    return int(zlib.crc32(s.encode()) & 0x7FFFFFFF) + (1 << 40)


def _decode_people(msg: Any) -> TrackBatch:
    pp = msg.people
    return TrackBatch(
        stamp_ns(msg.header),
        msg.header.frame_id,
        np.array([person_id(p.name) for p in pp], dtype=np.int64),
        _xyz([p.position for p in pp]),
        _xyz([p.velocity for p in pp]),
    )


_DECODERS: dict[str, Callable[[Any], TrackBatch]] = {
    "TrackArray": _decode_hdl,
    "TrackedPersons": _decode_spencer,
    "People": _decode_people,
}
_PKG_OF: dict[str, tuple[str, ...]] = {
    "TrackArray": ("hdl_people_tracking", "hdl_people_tracking_msgs"),
    "TrackedPersons": ("spencer_tracking_msgs",),
    "People": ("people_msgs",),
}


def _decoder_for(msgtype: str) -> Callable[[Any], TrackBatch] | None:
    parts = msgtype.split("/")
    if len(parts) != 3:
        return None
    pkg, _, name = parts
    if name in _DECODERS and pkg in _PKG_OF[name]:
        return _DECODERS[name]
    return None


def decode_tracks(msgtype: str, msg: Any) -> TrackBatch:
    """Decode one deserialized track message of any supported family."""
    dec = _decoder_for(normalize_type(msgtype))
    if dec is None:
        raise ValueError(f"not a track message type: {msgtype}")
    return dec(msg)
