"""People in recorded messages: every people-track and people-detection family fipp reads, decoded
into one :class:`TrackBatch` per message.

=======================================================  ==========  ======================================
type (ROS1 ``pkg/Name`` and ROS2 ``pkg/msg/Name`` alike)  kind        ids, labels
=======================================================  ==========  ======================================
``hdl_people_tracking(_msgs)/TrackArray``                tracks      ``id``
``spencer_tracking_msgs/TrackedPersons``                 tracks      ``track_id``
``people_msgs/People``                                   tracks      ``name`` (:func:`person_id`)
``leg_tracker/PersonArray``                              tracks      ``id``
``pedsim_msgs/AgentStates``                              tracks      ``id``; the robot (type 2) left out
``derived_object_msgs/ObjectArray``                      tracks      ``id``; labels ``PEDESTRIAN``, ``CAR``...
``autoware_(auto_)perception_msgs/TrackedObjects``       tracks      uuid (:func:`uuid_ids`); labels
``autoware_(auto_)perception_msgs/PredictedObjects``     tracks      ``PEDESTRIAN``, ``CAR``...
``vision_msgs/Detection3DArray``                         detections  tracking id if every detection has one;
                                                                     labels: best result's class id
``people_msgs/PositionMeasurementArray``                 detections  none (leg_detector output)
``spencer_tracking_msgs/DetectedPersons``                detections  none (``detection_id`` is per detection)
``vision_msgs/Detection2DArray``                         refused     image-plane boxes: no ground position
=======================================================  ==========  ======================================

Detections (``identified=False``) carry placeholder ids ``0..n-1``: ingest links them into tracks.
Labels are strings, one per entry, or None when every entry is a person by its message's definition;
the decoders do not filter by class (ingest keeps the person classes it is configured with).

A message whose definition lacks a field a decoder reads (a recording carrying its own, different
definition under a listed name) is refused with one line naming the recording, topic, type and the
missing fields (:func:`decode_tracks`; :func:`definition_problems` checks a typestore's definition
before any message is read). Extra fields are fine: the recording's own definition deserializes them,
and the decoders read only the fields they need.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from rosbags.interfaces import Nodetype

from ..errors import BadInputError

PeopleKind = Literal["tracks", "detections", "refused"]


def normalize_type(name: str) -> str:
    """'pkg/Name' or 'pkg/msg/Name' -> 'pkg/msg/Name'."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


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


def person_id(name: str) -> int:
    """people_msgs names are strings: a decimal name is its number, else a stable 31-bit hash."""
    s = name.strip()
    if s.lstrip("-").isdigit():
        return int(s)
    return int(zlib.crc32(s.encode()) & 0x7FFFFFFF) + (1 << 40)


def uuid_ids(uuids: Sequence[Any]) -> np.ndarray:
    """int64 ids of ``unique_identifier_msgs/UUID`` bytes (16 each): the two 8-byte halves xor-ed,
    kept to 62 bits (positive, and apart from :func:`person_id`'s small range only by chance, which
    for random uuids is 2^-62 per pair)."""
    if not len(uuids):
        return np.zeros(0, dtype=np.int64)
    raw = b"".join([np.asarray(u, dtype=np.uint8).tobytes() for u in uuids])
    if len(raw) != 16 * len(uuids):
        raise ValueError(f"uuids of {len(raw) / len(uuids):g} bytes, not 16")
    halves: np.ndarray = np.frombuffer(raw, dtype="<u8").reshape(-1, 2)
    mixed: np.ndarray = (halves[:, 0] ^ halves[:, 1]) & np.uint64((1 << 62) - 1)
    return mixed.astype(np.int64)


def _xyz(points: list[Any]) -> np.ndarray:
    if not points:
        return np.zeros((0, 3))
    return np.array([(p.x, p.y, p.z) for p in points], dtype=np.float64)


def _quat(qs: list[Any]) -> np.ndarray:
    if not qs:
        return np.zeros((0, 4))
    return np.array([(q.x, q.y, q.z, q.w) for q in qs], dtype=np.float64)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v`` (n, 3) rotated by unit quaternions ``q`` (n, 4, x y z w): from each object's own
    frame into its message's frame. A zero quaternion (unset orientation) leaves its vector as it is."""
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    unit = np.where(norm > 0, q / np.where(norm > 0, norm, 1.0), np.array([0.0, 0.0, 0.0, 1.0]))
    u, w = unit[:, :3], unit[:, 3:4]
    t = 2.0 * np.cross(u, v)
    return np.asarray(v + w * t + np.cross(u, t), dtype=np.float64)


def _int_ids(values: list[Any]) -> np.ndarray:
    """Integer ids as int64 (uint64 wrapped as spencer's are); string ids through :func:`person_id`."""
    if all(isinstance(v, (int, np.integer)) for v in values):
        return np.array(values, dtype=np.uint64).astype(np.int64)
    return np.array([person_id(str(v)) for v in values], dtype=np.int64)


def _labels(names: list[str]) -> np.ndarray:
    out = np.empty(len(names), dtype=object)
    out[:] = names
    return out


# -- the families ---------------------------------------------------------------------------------

def _decode_hdl(msg: Any) -> TrackBatch:
    tr = msg.tracks
    return TrackBatch(stamp_ns(msg.header), msg.header.frame_id, np.array([t.id for t in tr], dtype=np.int64),
                      _xyz([t.pos for t in tr]), _xyz([t.vel for t in tr]))


def _decode_spencer(msg: Any) -> TrackBatch:
    tr = msg.tracks
    return TrackBatch(stamp_ns(msg.header), msg.header.frame_id,
                      np.array([t.track_id for t in tr], dtype=np.uint64).astype(np.int64),
                      _xyz([t.pose.pose.position for t in tr]), _xyz([t.twist.twist.linear for t in tr]))


def _decode_people(msg: Any) -> TrackBatch:
    pp = msg.people
    return TrackBatch(stamp_ns(msg.header), msg.header.frame_id,
                      np.array([person_id(p.name) for p in pp], dtype=np.int64),
                      _xyz([p.position for p in pp]), _xyz([p.velocity for p in pp]))


def _decode_leg_tracker(msg: Any) -> TrackBatch:
    pp = msg.people
    return TrackBatch(stamp_ns(msg.header), msg.header.frame_id, _int_ids([p.id for p in pp]),
                      _xyz([p.pose.position for p in pp]), None)


def _detections(msg: Any, points: list[Any]) -> TrackBatch:
    return TrackBatch(stamp_ns(msg.header), msg.header.frame_id, np.arange(len(points), dtype=np.int64),
                      _xyz(points), None, identified=False)


def _decode_position_measurements(msg: Any) -> TrackBatch:
    """leg_detector's output: ``name`` is the detector's name and ``object_id`` an association made
    downstream (often empty), so these are detections without identities."""
    return _detections(msg, [p.pos for p in msg.people])


def _decode_detected_persons(msg: Any) -> TrackBatch:
    """spencer detections: ``detection_id`` numbers detections, not people."""
    return _detections(msg, [d.pose.pose.position for d in msg.detections])


#: pedsim agent types: 0, 1 ordinary agents, 2 the robot, 3 standing/elderly agents
PEDSIM_ROBOT_TYPE = 2


def _decode_pedsim(msg: Any) -> TrackBatch:
    """Simulated pedestrians; the robot pedsim may list among them (type 2) is not a person."""
    agents = [a for a in msg.agent_states if str(a.type).strip() != str(PEDSIM_ROBOT_TYPE)]
    return TrackBatch(stamp_ns(msg.header), msg.header.frame_id, _int_ids([a.id for a in agents]),
                      _xyz([a.pose.position for a in agents]), _xyz([a.twist.linear for a in agents]))


#: derived_object_msgs/Object classification constants (CLASSIFICATION_ prefix dropped)
DERIVED_OBJECT_CLASSES: dict[int, str] = dict(enumerate((
    "UNKNOWN", "UNKNOWN_SMALL", "UNKNOWN_MEDIUM", "UNKNOWN_BIG", "PEDESTRIAN", "BIKE", "CAR", "TRUCK",
    "MOTORCYCLE", "OTHER_VEHICLE", "BARRIER", "SIGN")))


def _class_name(table: Mapping[int, str], value: Any) -> str:
    return table.get(int(value), str(int(value)))


def _decode_derived_objects(msg: Any) -> TrackBatch:
    """CARLA's and A-stuff's objects: ids are the objects' (tracked by the publisher); velocities as
    published, in the message's frame."""
    ob = msg.objects
    return TrackBatch(stamp_ns(msg.header), msg.header.frame_id, _int_ids([o.id for o in ob]),
                      _xyz([o.pose.position for o in ob]), _xyz([o.twist.linear for o in ob]),
                      labels=_labels([_class_name(DERIVED_OBJECT_CLASSES, o.classification) for o in ob]))


#: Autoware ObjectClassification labels (autoware_perception_msgs; autoware_auto_ has 0..7 alike)
AUTOWARE_CLASSES: dict[int, str] = dict(enumerate((
    "UNKNOWN", "CAR", "TRUCK", "BUS", "TRAILER", "MOTORCYCLE", "BICYCLE", "PEDESTRIAN", "ANIMAL", "HAZARD",
    "OVER_DRIVABLE", "UNDER_DRIVABLE")))


def _autoware_label(classes: list[Any]) -> str:
    """The most probable classification's constant name ('UNKNOWN' when there is none)."""
    if not classes:
        return "UNKNOWN"
    return _class_name(AUTOWARE_CLASSES, max(classes, key=lambda c: c.probability).label)


def _autoware(msg: Any, poses: list[Any], twists: list[Any]) -> TrackBatch:
    ob = msg.objects
    vel = rotate(_quat([p.orientation for p in poses]), _xyz([t.linear for t in twists]))
    return TrackBatch(stamp_ns(msg.header), msg.header.frame_id, uuid_ids([o.object_id.uuid for o in ob]),
                      _xyz([p.position for p in poses]), vel,
                      labels=_labels([_autoware_label(o.classification) for o in ob]))


def _decode_autoware_tracked(msg: Any) -> TrackBatch:
    """Autoware tracks. Their twist is in the object's own frame (x along its heading), so it is
    rotated by the object's orientation into the message's frame."""
    kin = [o.kinematics for o in msg.objects]
    return _autoware(msg, [k.pose_with_covariance.pose for k in kin], [k.twist_with_covariance.twist for k in kin])


def _decode_autoware_predicted(msg: Any) -> TrackBatch:
    """Autoware predictions: the initial pose and twist (object frame, rotated as for tracks)."""
    kin = [o.kinematics for o in msg.objects]
    return _autoware(msg, [k.initial_pose_with_covariance.pose for k in kin],
                     [k.initial_twist_with_covariance.twist for k in kin])


def _best_class(results: list[Any]) -> str:
    """The class id of a detection's best-scoring result ('' when it has none): ROS2 vision_msgs
    (3.x and later) nest it as ``hypothesis.class_id``; ROS1 and ROS2 2.x give ``id`` (int64 in
    ROS1: its decimal string)."""
    if not results:
        return ""
    if hasattr(results[0], "hypothesis"):
        return str(max(results, key=lambda r: r.hypothesis.score).hypothesis.class_id)
    return str(max(results, key=lambda r: r.score).id)


def _tracking_id(det: Any) -> str:
    """A detection's tracking id: ``id`` (vision_msgs 3.x+), ``tracking_id`` when ``is_tracking``
    (2.x), none in ROS1's 0.0.x."""
    if hasattr(det, "id"):
        return str(det.id).strip()
    if hasattr(det, "tracking_id") and getattr(det, "is_tracking", True):
        return str(det.tracking_id).strip()
    return ""


def _decode_detection3d(msg: Any) -> TrackBatch:
    """3D detections at their box centres, labelled by their best result. A message whose detections
    all carry a tracking id is tracks (ids by :func:`person_id`); otherwise, and when empty, detections."""
    dets = msg.detections
    tids = [_tracking_id(d) for d in dets]
    identified = bool(tids) and all(tids)
    ids = np.array([person_id(t) for t in tids], dtype=np.int64) if identified else np.arange(len(dets))
    return TrackBatch(stamp_ns(msg.header), msg.header.frame_id, ids.astype(np.int64),
                      _xyz([d.bbox.center.position for d in dets]), None, identified=identified,
                      labels=_labels([_best_class(d.results) for d in dets]))


@dataclass(frozen=True)
class Family:
    """One people message type: its packages, kind, decoder and the fields the decoder reads
    (dotted paths, ``[]`` after an array; each requirement a tuple of alternatives)."""

    name: str
    packages: tuple[str, ...]
    kind: PeopleKind
    decode: Callable[[Any], TrackBatch] | None
    needs: tuple[tuple[str, ...], ...] = ()
    refusal: str = ""


_HEADER = (("header.stamp",), ("header.frame_id",))
_AUTOWARE = ("autoware_perception_msgs", "autoware_auto_perception_msgs")
_VISION = ("vision_msgs",)

FAMILIES: tuple[Family, ...] = (
    Family("TrackArray", ("hdl_people_tracking", "hdl_people_tracking_msgs"), "tracks", _decode_hdl,
           (*_HEADER, ("tracks[].id",), ("tracks[].pos.x",), ("tracks[].vel.x",))),
    Family("TrackedPersons", ("spencer_tracking_msgs",), "tracks", _decode_spencer,
           (*_HEADER, ("tracks[].track_id",), ("tracks[].pose.pose.position.x",), ("tracks[].twist.twist.linear.x",))),
    Family("People", ("people_msgs",), "tracks", _decode_people,
           (*_HEADER, ("people[].name",), ("people[].position.x",), ("people[].velocity.x",))),
    Family("PersonArray", ("leg_tracker",), "tracks", _decode_leg_tracker,
           (*_HEADER, ("people[].id",), ("people[].pose.position.x",))),
    Family("AgentStates", ("pedsim_msgs",), "tracks", _decode_pedsim,
           (*_HEADER, ("agent_states[].id",), ("agent_states[].type",), ("agent_states[].pose.position.x",),
            ("agent_states[].twist.linear.x",))),
    Family("ObjectArray", ("derived_object_msgs",), "tracks", _decode_derived_objects,
           (*_HEADER, ("objects[].id",), ("objects[].pose.position.x",), ("objects[].twist.linear.x",),
            ("objects[].classification",))),
    Family("TrackedObjects", _AUTOWARE, "tracks", _decode_autoware_tracked,
           (*_HEADER, ("objects[].object_id.uuid",), ("objects[].classification[].label",),
            ("objects[].classification[].probability",),
            ("objects[].kinematics.pose_with_covariance.pose.position.x",),
            ("objects[].kinematics.pose_with_covariance.pose.orientation.w",),
            ("objects[].kinematics.twist_with_covariance.twist.linear.x",))),
    Family("PredictedObjects", _AUTOWARE, "tracks", _decode_autoware_predicted,
           (*_HEADER, ("objects[].object_id.uuid",), ("objects[].classification[].label",),
            ("objects[].classification[].probability",),
            ("objects[].kinematics.initial_pose_with_covariance.pose.position.x",),
            ("objects[].kinematics.initial_pose_with_covariance.pose.orientation.w",),
            ("objects[].kinematics.initial_twist_with_covariance.twist.linear.x",))),
    Family("Detection3DArray", _VISION, "detections", _decode_detection3d,
           (*_HEADER, ("detections[].bbox.center.position.x",),
            ("detections[].results[].hypothesis.class_id", "detections[].results[].id"),
            ("detections[].results[].hypothesis.score", "detections[].results[].score"))),
    Family("PositionMeasurementArray", ("people_msgs",), "detections", _decode_position_measurements,
           (*_HEADER, ("people[].pos.x",))),
    Family("DetectedPersons", ("spencer_tracking_msgs",), "detections", _decode_detected_persons,
           (*_HEADER, ("detections[].pose.pose.position.x",))),
    Family("Detection2DArray", _VISION, "refused", None,
           refusal="vision_msgs/Detection2DArray holds image-plane boxes (pixels) with no position on the ground, "
                   "so fipp cannot take people from it; record vision_msgs/Detection3DArray or a people tracker's "
                   "output instead"),
)

_BY_TYPE: dict[str, Family] = {f"{pkg}/msg/{f.name}": f for f in FAMILIES for pkg in f.packages}
#: every normalised people type fipp knows -> its kind
PEOPLE_TYPES: dict[str, PeopleKind] = {name: f.kind for name, f in _BY_TYPE.items()}


def family_of(msgtype: str) -> Family | None:
    """The people family of a message type, or None."""
    return _BY_TYPE.get(normalize_type(msgtype))


def people_kind(msgtype: str) -> PeopleKind | None:
    """'tracks' (ids kept), 'detections' (fipp tracks them; Detection3DArray is listed here and
    decodes as tracks when its detections carry tracking ids), 'refused' (a people type fipp cannot
    use: :func:`refusal` says why) or None (not a people type)."""
    fam = family_of(msgtype)
    return fam.kind if fam is not None else None


def refusal(msgtype: str) -> str | None:
    """Why fipp refuses a people type it recognises (one line), or None."""
    fam = family_of(msgtype)
    return fam.refusal if fam is not None and fam.kind == "refused" else None


def is_track_type(msgtype: str) -> bool:
    """True for a message type fipp decodes as people (tracks or detections)."""
    fam = family_of(msgtype)
    return fam is not None and fam.decode is not None


def _follows(obj: Any, path: str) -> bool:
    """Whether ``path`` can be followed in a message object (arrays: through their first element;
    an empty array ends the walk as followed)."""
    objs = [obj]
    for part in path.split("."):
        name = part.removesuffix("[]")
        nxt = []
        for o in objs:
            if not hasattr(o, name):
                return False
            v = getattr(o, name)
            nxt.extend(list(v)[:1] if part.endswith("[]") else [v])
        if not nxt:
            return True
        objs = nxt
    return True


def _unmet(needs: tuple[tuple[str, ...], ...], follows: Callable[[str], bool]) -> list[str]:
    return [" or ".join(alts) for alts in needs if not any(follows(p) for p in alts)]


def definition_problems(fielddefs: Mapping[str, Any], msgtype: str) -> list[str]:
    """The fields fipp's decoder of ``msgtype`` reads that the definition in ``fielddefs`` (a rosbags
    typestore's) lacks, as dotted paths; empty when it has them all (extra fields are fine) or when
    ``msgtype`` is no people type. Lets a reader refuse a topic before reading its messages."""
    fam = family_of(msgtype)
    if fam is None:
        return []
    return _unmet(fam.needs, lambda p: _defines(fielddefs, normalize_type(msgtype), p))


def _defines(fielddefs: Mapping[str, Any], typename: str, path: str) -> bool:
    cur: str | None = typename
    for part in path.split("."):
        if cur is None or cur not in fielddefs:
            return False
        fields = dict(fielddefs[cur][1])
        name = part.removesuffix("[]")
        if name not in fields:
            return False
        kind, detail = fields[name]
        if kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            kind, detail = detail[0]
        cur = detail if kind == Nodetype.NAME else None
    return True


def decode_tracks(msgtype: str, msg: Any, *, topic: str = "", source: str | Path | None = None) -> TrackBatch:
    """Decode one deserialized people message of any supported family (see the module's table).

    ``topic`` and ``source`` (the recording) name the message in the error raised when its definition
    lacks a field the decoder reads: a BadInputError listing the missing fields. A type that is no
    people type, or a refused one, raises ValueError (callers choose topics by :func:`is_track_type`).
    """
    fam = family_of(msgtype)
    if fam is None or fam.decode is None:
        raise ValueError(f"not a track message type: {msgtype}")
    try:
        return fam.decode(msg)
    except (AttributeError, TypeError, ValueError) as exc:
        missing = _unmet(fam.needs, lambda p: _follows(msg, p))
        where = f"topic {topic}: " if topic else ""
        name = normalize_type(msgtype)
        if missing:
            raise BadInputError(f"{where}{name} message lacks the field(s) {', '.join(missing)} that fipp reads "
                                f"(the recording's definition of {name} differs from the published one)",
                                source) from None
        raise BadInputError(f"{where}cannot decode {name} message: {type(exc).__name__}: {exc}", source) from None
