"""Bundled message definitions of the people trackers fipp reads, the typestores built from them,
and (re-exported from :mod:`.people`) the people decoders.

People families: see :mod:`.people` (tracks: hdl_people_tracking, spencer, people_msgs, leg_tracker,
pedsim, derived_object_msgs, Autoware; detections: vision_msgs Detection3DArray, leg_detector's
PositionMeasurementArray, spencer DetectedPersons). Definitions are registered into a typestore
whenever a recording does not carry its own; a package whose definitions differ between ROS 1 and
ROS 2 (vision_msgs) is bundled once per version and registered only into that version's store.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Iterator
from functools import lru_cache
from importlib import resources
from typing import Any, Literal

from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ..errors import BadInputError, cause_of
from .cloudmsgs import fast_decoder
from .people import (
    FAMILIES,
    PEOPLE_TYPES,
    PeopleKind,
    TrackBatch,
    decode_tracks,
    definition_problems,
    is_track_type,
    normalize_type,
    people_kind,
    person_id,
    refusal,
    stamp_ns,
)

__all__ = [
    "FAMILIES", "PEOPLE_TYPES", "PeopleKind", "TrackBatch", "decode_tracks", "definition_problems",
    "is_track_type", "normalize_type", "people_kind", "person_id", "refusal", "stamp_ns",
]

Dialect = Literal["ros1", "ros2"]

#: package folder under msg/ -> package names it is registered as
_PACKAGES: dict[str, tuple[str, ...]] = {
    "hdl_people_tracking": ("hdl_people_tracking", "hdl_people_tracking_msgs"),
    "spencer_tracking_msgs": ("spencer_tracking_msgs",),
    "people_msgs": ("people_msgs",),
    "leg_tracker": ("leg_tracker",),
    "pedsim_msgs": ("pedsim_msgs",),
    "derived_object_msgs": ("derived_object_msgs",),
    "vision_msgs": ("vision_msgs",),  # ROS 2 (4.x): results[].hypothesis.class_id, string id
    "vision_msgs_ros1": ("vision_msgs",),  # ROS 1 noetic (0.0.2): results[].id int64, no tracking id
    "autoware_perception_msgs": ("autoware_perception_msgs",),
    "autoware_auto_perception_msgs": ("autoware_auto_perception_msgs",),
    # LiDAR drivers whose clouds are not PointCloud2 (decoded in pointcloud.py)
    "livox_ros_driver": ("livox_ros_driver",),
    "livox_ros_driver2": ("livox_ros_driver2",),
}

#: package folders registered into one ROS version's typestore only (the rest go into both)
_DIALECTS: dict[str, Dialect] = {
    "vision_msgs": "ros2",
    "vision_msgs_ros1": "ros1",
    "autoware_perception_msgs": "ros2",  # ROS 2 only packages (unique_identifier_msgs is ROS 2)
    "autoware_auto_perception_msgs": "ros2",
}

#: names of the people message types fipp decodes (tracks and detections)
TRACK_TYPE_NAMES: tuple[str, ...] = tuple(f.name for f in FAMILIES if f.decode is not None)
POINTCLOUD_TYPES: tuple[str, ...] = (
    "sensor_msgs/msg/PointCloud2",
    "sensor_msgs/msg/PointCloud",
    "livox_ros_driver/msg/CustomMsg",
    "livox_ros_driver2/msg/CustomMsg",
)
LASERSCAN_TYPES: tuple[str, ...] = ("sensor_msgs/msg/LaserScan",)
TF_TYPES: tuple[str, ...] = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")
ODOMETRY_TYPES: tuple[str, ...] = ("nav_msgs/msg/Odometry",)


def bundled_definitions(dialect: Dialect = "ros2") -> dict[str, str]:
    """Message type name ('pkg/msg/Name') -> .msg text, for every type and alias bundled for ``dialect``."""
    out: dict[str, str] = {}
    root = resources.files(__package__) / "msg"
    for folder, aliases in _PACKAGES.items():
        if _DIALECTS.get(folder, dialect) != dialect:
            continue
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
    for name, text in bundled_definitions(dialect).items():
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
    bag writers store it (files joined by :data:`IDL_SEPARATOR` lines). Raises on bad text. An empty
    text declares nothing (writers that store no definitions leave it empty): the bundled definitions
    fill in for it, instead of a type without fields that no message fits."""
    if not text.strip():
        return {}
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
    fast = fast_decoder(store.fielddefs, normalize_type(msgtype))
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
