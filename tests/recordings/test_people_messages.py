"""People messages of other stacks (issue 21 item 1): vision_msgs Detection3DArray (ROS 1 and ROS 2
shapes), Autoware TrackedObjects/PredictedObjects (both packages), leg_tracker PersonArray, leg_detector's
PositionMeasurementArray, spencer DetectedPersons, pedsim AgentStates and derived_object_msgs ObjectArray.

Each is written with rosbags from its real definition (the bundled one, copied from the package's
repository) into a ROS1 bag, a ROS2 bag and an MCAP (ROS 2 only packages: ROS2 bag and MCAP), read back
through fipp's reader and decoded: positions within 1e-6 m, ids kept (tracks), labels and
``identified`` as the family defines them. Also recordings that carry no definitions (the bundled ones
fill in) and recordings whose own definition lacks or adds fields.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.writer import Writer as McapWriter
from rosbags.interfaces import Nodetype
from rosbags.rosbag1 import Writer as Bag1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Bag2Writer
from rosbags.typesys import get_types_from_msg

from fipp_cli.errors import BadInputError
from fipp_cli.recordings.messages import (
    decode_tracks,
    definition_problems,
    is_track_type,
    people_kind,
    person_id,
    refusal,
    registered,
    typestore_for,
    with_dependencies,
)
from fipp_cli.recordings.people import rotate
from fipp_cli.recordings.registry import open_recording
from fipp_cli.recordings.writers import RecordingWriter

POS_ATOL_M = 1e-6  # the target: positions read exactly (float64 through, no arithmetic)
VEL_ATOL = 1e-9  # velocities rotated by fipp (Autoware): float64 arithmetic only
T0 = 1_700_000_000_000_000_000
FRAMES = 4
DT_NS = 100_000_000
TOPIC = "/people"
P0 = np.array([[1.234567891, -2.345678912, 0.1], [5.5, 3.25, 0.0], [-0.75, 0.5, 0.2]])
V = np.array([[0.3, 0.1, 0.0], [-0.5, 0.2, 0.0], [0.0, -0.4, 0.0]])
IDS = np.array([7, 42, 1001])
UUIDS = [np.frombuffer(bytes(range(16 * i, 16 * i + 16)), dtype=np.uint8).copy() for i in range(1, 4)]


def pos_at(k: int) -> np.ndarray:
    return P0 + k * 0.1 * V


# -- building messages from a typestore's definitions ------------------------------------------------

_NUMPY = {"bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
          "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64,
          "uint64": np.uint64, "float32": np.float32, "float64": np.float64}


def make(store: Any, typename: str, /, **given: Any) -> Any:
    """A message of type ``typename`` with ``given`` fields and zero/empty defaults for the rest."""
    _, fields = store.fielddefs[typename]
    args = {f: given[f] if f in given else _default(store, kind, detail) for f, (kind, detail) in fields}
    unknown = set(given) - set(args)
    assert not unknown, unknown
    return store.types[typename](**args)


def _default(store: Any, kind: int, detail: Any) -> Any:
    if kind == Nodetype.BASE:
        t = detail[0]
        return "" if t == "string" else False if t == "bool" else 0.0 if t.startswith("float") else 0
    if kind == Nodetype.NAME:
        return make(store, detail)
    (sub_kind, sub), size = detail
    numeric = sub_kind == Nodetype.BASE and sub[0] != "string"
    if kind == Nodetype.ARRAY:
        return np.zeros(size, dtype=_NUMPY[sub[0]]) if numeric else [_default(store, sub_kind, sub)
                                                                       for _ in range(size)]
    return np.zeros(0, dtype=_NUMPY[sub[0]]) if numeric else []


def header(store: Any, k: int) -> Any:
    ns = T0 + k * DT_NS
    return make(store, "std_msgs/msg/Header", stamp=make(store, "builtin_interfaces/msg/Time", sec=ns // 10**9,
                                                         nanosec=ns % 10**9), frame_id="map")


def point(store: Any, xyz: np.ndarray, name: str = "geometry_msgs/msg/Point") -> Any:
    return make(store, name, x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


IDENTITY_Q = np.array([0.0, 0.0, 0.0, 1.0])


def pose(store: Any, xyz: np.ndarray, q: np.ndarray = IDENTITY_Q) -> Any:
    quat = make(store, "geometry_msgs/msg/Quaternion", x=q[0], y=q[1], z=q[2], w=q[3])
    return make(store, "geometry_msgs/msg/Pose", position=point(store, xyz), orientation=quat)


def twist(store: Any, v: np.ndarray) -> Any:
    return make(store, "geometry_msgs/msg/Twist", linear=point(store, v, "geometry_msgs/msg/Vector3"))


def pose_cov(store: Any, xyz: np.ndarray, q: np.ndarray = IDENTITY_Q) -> Any:
    return make(store, "geometry_msgs/msg/PoseWithCovariance", pose=pose(store, xyz, q))


def twist_cov(store: Any, v: np.ndarray) -> Any:
    return make(store, "geometry_msgs/msg/TwistWithCovariance", twist=twist(store, v))


# -- the families ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One family: how to build its message of frame k, and what fipp must read back."""

    name: str
    msgtype: str
    formats: tuple[str, ...]
    build: Callable[[Any, int], Any]
    identified: bool
    ids: np.ndarray | None = None  # None for detections (placeholders 0..n-1)
    labels: tuple[str, ...] | None = None
    velocity: bool = False  # the decoded velocities are V


def _leg_tracker(st: Any, k: int) -> Any:
    people = [make(st, "leg_tracker/msg/Person", pose=pose(st, p), id=int(i)) for p, i in zip(pos_at(k), IDS,
                                                                                              strict=True)]
    return make(st, "leg_tracker/msg/PersonArray", header=header(st, k), people=people)


def _position_measurements(st: Any, k: int) -> Any:
    people = [make(st, "people_msgs/msg/PositionMeasurement", header=header(st, k), name="leg_detector",
                   object_id="", pos=point(st, p), reliability=0.8) for p in pos_at(k)]
    return make(st, "people_msgs/msg/PositionMeasurementArray", header=header(st, k), people=people)


def _detected_persons(st: Any, k: int) -> Any:
    dets = [make(st, "spencer_tracking_msgs/msg/DetectedPerson", detection_id=100 * k + j, confidence=0.9,
                 pose=pose_cov(st, p), modality="laser2d") for j, p in enumerate(pos_at(k))]
    return make(st, "spencer_tracking_msgs/msg/DetectedPersons", header=header(st, k), detections=dets)


def _pedsim(st: Any, k: int) -> Any:
    agents = [make(st, "pedsim_msgs/msg/AgentState", header=header(st, k), id=int(i), type=j % 2,
                   pose=pose(st, p), twist=twist(st, v))
              for j, (p, v, i) in enumerate(zip(pos_at(k), V, IDS, strict=True))]
    robot = make(st, "pedsim_msgs/msg/AgentState", header=header(st, k), id=99, type=2,
                 pose=pose(st, np.zeros(3)), twist=twist(st, np.array([1.0, 0, 0])))
    return make(st, "pedsim_msgs/msg/AgentStates", header=header(st, k), agent_states=[agents[0], robot, *agents[1:]])


_DERIVED_CLASSES = (4, 6, 4)  # CLASSIFICATION_PEDESTRIAN, _CAR, _PEDESTRIAN


def _derived_objects(st: Any, k: int) -> Any:
    objs = [make(st, "derived_object_msgs/msg/Object", header=header(st, k), id=int(i), pose=pose(st, p),
                 twist=twist(st, v), classification=c)
            for p, v, i, c in zip(pos_at(k), V, IDS, _DERIVED_CLASSES, strict=True)]
    return make(st, "derived_object_msgs/msg/ObjectArray", header=header(st, k), objects=objs)


def _autoware(pkg: str, predicted: bool) -> Callable[[Any, int], Any]:
    """Objects heading along their velocity with a body-frame twist (speed, 0, 0): fipp must rotate
    it back into V. The second object is more likely a CAR than a PEDESTRIAN."""

    def build(st: Any, k: int) -> Any:
        objs = []
        for j, (p, v) in enumerate(zip(pos_at(k), V, strict=True)):
            q = yaw_quat(math.atan2(v[1], v[0]))
            body = np.array([math.hypot(v[0], v[1]), 0.0, 0.0])
            probs = (0.3, 0.7) if j == 1 else (0.8, 0.2)
            cls = [make(st, f"{pkg}/msg/ObjectClassification", label=7, probability=probs[0]),
                   make(st, f"{pkg}/msg/ObjectClassification", label=1, probability=probs[1])]
            if predicted:
                kin = make(st, f"{pkg}/msg/PredictedObjectKinematics", initial_pose_with_covariance=pose_cov(st, p, q),
                           initial_twist_with_covariance=twist_cov(st, body))
            else:
                kin = make(st, f"{pkg}/msg/TrackedObjectKinematics", pose_with_covariance=pose_cov(st, p, q),
                           twist_with_covariance=twist_cov(st, body), orientation_availability=2)
            kind = "PredictedObject" if predicted else "TrackedObject"
            objs.append(make(st, f"{pkg}/msg/{kind}", object_id=make(st, "unique_identifier_msgs/msg/UUID",
                                                                     uuid=UUIDS[j]),
                             existence_probability=0.9, classification=cls, kinematics=kin))
        return make(st, f"{pkg}/msg/{'PredictedObjects' if predicted else 'TrackedObjects'}", header=header(st, k),
                    objects=objs)

    return build


TIDS = ("ped-7", "42", "b5f1c2d0-0000-4000-8000-000000000001")


def _vision2(tracked: bool) -> Callable[[Any, int], Any]:
    def build(st: Any, k: int) -> Any:
        dets = []
        for j, p in enumerate(pos_at(k)):
            scores = (0.2, 0.7) if j == 1 else (0.9, 0.1)
            results = [make(st, "vision_msgs/msg/ObjectHypothesisWithPose", pose=pose_cov(st, p),
                            hypothesis=make(st, "vision_msgs/msg/ObjectHypothesis", class_id=c, score=s))
                       for c, s in zip(("person", "car"), scores, strict=True)]
            bbox = make(st, "vision_msgs/msg/BoundingBox3D", center=pose(st, p))
            dets.append(make(st, "vision_msgs/msg/Detection3D", header=header(st, k), results=results, bbox=bbox,
                             id=TIDS[j] if tracked else ""))
        return make(st, "vision_msgs/msg/Detection3DArray", header=header(st, k), detections=dets)

    return build


def _vision1(st: Any, k: int) -> Any:
    """noetic vision_msgs 0.0.2: int64 class ids (1 a person, 3 a car in this detector's table)."""
    dets = []
    for j, p in enumerate(pos_at(k)):
        scores = (0.2, 0.7) if j == 1 else (0.9, 0.1)
        results = [make(st, "vision_msgs/msg/ObjectHypothesisWithPose", id=c, score=s, pose=pose_cov(st, p))
                   for c, s in zip((1, 3), scores, strict=True)]
        bbox = make(st, "vision_msgs/msg/BoundingBox3D", center=pose(st, p))
        dets.append(make(st, "vision_msgs/msg/Detection3D", header=header(st, k), results=results, bbox=bbox))
    return make(st, "vision_msgs/msg/Detection3DArray", header=header(st, k), detections=dets)


ALL = ("bag", "ros2", "mcap")
ROS2 = ("ros2", "mcap")
CASES = (
    Case("leg_tracker", "leg_tracker/msg/PersonArray", ALL, _leg_tracker, True, IDS),
    Case("position_measurements", "people_msgs/msg/PositionMeasurementArray", ALL, _position_measurements, False),
    Case("spencer_detections", "spencer_tracking_msgs/msg/DetectedPersons", ALL, _detected_persons, False),
    Case("pedsim", "pedsim_msgs/msg/AgentStates", ALL, _pedsim, True, IDS, velocity=True),
    Case("derived_objects", "derived_object_msgs/msg/ObjectArray", ALL, _derived_objects, True, IDS,
         ("PEDESTRIAN", "CAR", "PEDESTRIAN"), velocity=True),
    *(Case(f"{pkg}_{kind}", f"{pkg}/msg/{kind}", ROS2, _autoware(pkg, kind == "PredictedObjects"), True, None,
           ("PEDESTRIAN", "CAR", "PEDESTRIAN"), velocity=True)
      for pkg in ("autoware_perception_msgs", "autoware_auto_perception_msgs")
      for kind in ("TrackedObjects", "PredictedObjects")),
    Case("vision_ros2_tracked", "vision_msgs/msg/Detection3DArray", ROS2, _vision2(True), True,
         np.array([person_id(t) for t in TIDS]), ("person", "car", "person")),
    Case("vision_ros2", "vision_msgs/msg/Detection3DArray", ROS2, _vision2(False), False, None,
         ("person", "car", "person")),
    Case("vision_ros1", "vision_msgs/msg/Detection3DArray", ("bag", "mcap-ros1"), _vision1, False, None,
         ("1", "3", "1")),
)


def _uuid_expected() -> np.ndarray:
    mask = (1 << 62) - 1
    return np.array([(int.from_bytes(u[:8].tobytes(), "little") ^ int.from_bytes(u[8:].tobytes(), "little")) & mask
                     for u in UUIDS], dtype=np.int64)


def _write(path: Path, fmt: str, case: Case) -> None:
    with RecordingWriter(path, fmt) as w:  # type: ignore[arg-type]
        for k in range(FRAMES):
            w.write(TOPIC, case.msgtype, T0 + k * DT_NS, case.build(w.store, k))


def _read(path: Path) -> list[Any]:
    with open_recording(path) as r:
        assert {t.name: t.msgtype for t in r.topics()}[TOPIC]
        return [decode_tracks(m.msgtype, m.msg, topic=m.topic, source=path) for m in r.messages([TOPIC])]


def _check(case: Case, batches: list[Any]) -> None:
    assert len(batches) == FRAMES
    for k, b in enumerate(batches):
        assert b.stamp_ns == T0 + k * DT_NS and b.frame_id == "map"
        np.testing.assert_allclose(b.pos, pos_at(k), atol=POS_ATOL_M, rtol=0)
        assert b.identified is case.identified
        if not case.identified:
            assert b.ids.tolist() == [0, 1, 2]
        elif case.ids is not None:
            assert b.ids.tolist() == case.ids.tolist()
        else:
            assert b.ids.tolist() == _uuid_expected().tolist()
        assert b.ids.dtype == np.int64
        assert (b.labels is None) if case.labels is None else (list(b.labels) == list(case.labels))
        if case.velocity:
            assert b.vel is not None
            np.testing.assert_allclose(b.vel, V, atol=VEL_ATOL, rtol=0)
        else:
            assert b.vel is None


@pytest.mark.parametrize(("case", "fmt"), [(c, f) for c in CASES for f in c.formats],
                         ids=[f"{c.name}-{f}" for c in CASES for f in c.formats])
def test_each_family_reads_back_exactly_from_each_container(tmp_path: Path, case: Case, fmt: str) -> None:
    path = tmp_path / f"rec.{fmt}"
    _write(path, fmt, case)
    _check(case, _read(path))


# -- recordings without stored definitions ----------------------------------------------------------

#: ROS 2 containers for every family written in ROS 2; a ROS1 bag always carries its definitions, so
#: ROS 1 ones go without them only in ros1-encoded MCAP
NO_DEFINITION = [(c, f) for c in CASES
                 for f in (("ros2-sqlite3", "ros2", "mcap") if "ros2" in c.formats else ()) + (
                     ("mcap-ros1",) if "bag" in c.formats else ())]


def _write_without_definitions(path: Path, fmt: str, case: Case) -> None:
    """The messages with an empty stored definition (ROS2 bags of writers that store none, MCAP schemas
    without text), so fipp must decode them with its bundled definitions."""
    ros1 = fmt == "mcap-ros1"
    st = typestore_for("ros1" if ros1 else "ros2")
    raws = [(T0 + k * DT_NS, bytes(st.serialize_ros1(m, case.msgtype) if ros1 else st.serialize_cdr(m, case.msgtype)))
            for k in range(FRAMES) for m in [case.build(st, k)]]
    if fmt.startswith("ros2"):
        plugin = StoragePlugin.SQLITE3 if fmt == "ros2-sqlite3" else StoragePlugin.MCAP
        w = Bag2Writer(path, version=9, storage_plugin=plugin)
        w.open()
        conn = w.add_connection(TOPIC, case.msgtype, msgdef="", rihs01="RIHS01_" + "0" * 64)
        for ns, raw in raws:
            w.write(conn, ns, raw)
        w.close()
        return
    with open(path, "wb") as fh:
        mw = McapWriter(fh)
        mw.start(profile="ros1" if ros1 else "ros2", library="test")
        name = case.msgtype.replace("/msg/", "/") if ros1 else case.msgtype
        sid = mw.register_schema(name=name, encoding="ros1msg" if ros1 else "ros2msg", data=b"")
        cid = mw.register_channel(topic=TOPIC, message_encoding="ros1" if ros1 else "cdr", schema_id=sid)
        for ns, raw in raws:
            mw.add_message(channel_id=cid, log_time=ns, data=raw, publish_time=ns)
        mw.finish()


@pytest.mark.parametrize(("case", "fmt"), NO_DEFINITION, ids=[f"{c.name}-{f}" for c, f in NO_DEFINITION])
def test_a_recording_without_definitions_is_read_with_the_bundled_ones(tmp_path: Path, case: Case,
                                                                        fmt: str) -> None:
    path = tmp_path / ("rec" if fmt.startswith("ros2") else "rec.mcap")
    _write_without_definitions(path, fmt, case)
    _check(case, _read(path))


def test_bundled_vision_msgs_differ_by_ros_version() -> None:
    """ROS 1 (noetic 0.0.2) results carry an int64 class id; ROS 2 (4.x) nests a string class id."""
    r1 = dict(typestore_for("ros1").fielddefs["vision_msgs/msg/ObjectHypothesisWithPose"][1])
    r2 = dict(typestore_for("ros2").fielddefs["vision_msgs/msg/ObjectHypothesisWithPose"][1])
    assert r1["id"] == (Nodetype.BASE, ("int64", 0)) and "hypothesis" not in r1
    assert r2["hypothesis"] == (Nodetype.NAME, "vision_msgs/msg/ObjectHypothesis") and "id" not in r2
    assert "id" in dict(typestore_for("ros2").fielddefs["vision_msgs/msg/Detection3D"][1])
    assert "autoware_perception_msgs/msg/TrackedObjects" not in typestore_for("ros1").fielddefs


# -- kinds, refusals ----------------------------------------------------------------------------------

def test_kinds_for_ros1_and_ros2_names() -> None:
    assert people_kind("leg_tracker/PersonArray") == people_kind("leg_tracker/msg/PersonArray") == "tracks"
    assert people_kind("autoware_auto_perception_msgs/msg/PredictedObjects") == "tracks"
    assert people_kind("people_msgs/PositionMeasurementArray") == "detections"
    assert people_kind("spencer_tracking_msgs/DetectedPersons") == "detections"
    assert people_kind("vision_msgs/Detection3DArray") == "detections"
    assert people_kind("hdl_people_tracking/TrackArray") == "tracks"
    assert people_kind("sensor_msgs/msg/PointCloud2") is None and people_kind("other_msgs/PersonArray") is None
    assert people_kind("vision_msgs/Detection2DArray") == "refused"
    assert not is_track_type("vision_msgs/msg/Detection2DArray") and is_track_type("pedsim_msgs/AgentStates")
    why = refusal("vision_msgs/Detection2DArray")
    assert why is not None and "image-plane" in why and "\n" not in why
    assert refusal("vision_msgs/Detection3DArray") is None
    with pytest.raises(ValueError, match="not a track message type"):
        decode_tracks("vision_msgs/msg/Detection2DArray", object())


def test_autoware_twist_is_rotated_from_the_object_frame() -> None:
    """A body-frame forward speed of 1 m/s, heading 90 degrees, is 1 m/s along +y of the message frame;
    an unset (zero) orientation leaves the vector as it is."""
    q = np.array([yaw_quat(math.pi / 2), [0.0, 0.0, 0.0, 0.0]])
    out = rotate(q, np.array([[1.0, 0.0, 0.5], [1.0, 2.0, 0.0]]))
    np.testing.assert_allclose(out, [[0.0, 1.0, 0.5], [1.0, 2.0, 0.0]], atol=1e-12)


def test_vision_detections_with_mixed_tracking_ids_are_detections(tmp_path: Path) -> None:
    st = typestore_for("ros2")
    msg = _vision2(True)(st, 0)
    msg.detections[1].id = ""
    b = decode_tracks("vision_msgs/msg/Detection3DArray", msg)
    assert not b.identified and b.ids.tolist() == [0, 1, 2]
    empty = make(st, "vision_msgs/msg/Detection3DArray", header=header(st, 0), detections=[])
    e = decode_tracks("vision_msgs/Detection3DArray", empty)
    assert e.pos.shape == (0, 3) and e.labels is not None and len(e.labels) == 0


# -- a recording's own definition lacks or adds fields -----------------------------------------------

_PERSON_NO_ID = "geometry_msgs/Pose pose\n"
_PERSON_EXTRA = "geometry_msgs/Pose pose\nuint32 id\nfloat64 confidence\nstring note\n"
_ARRAY = "std_msgs/Header header\nPerson[] people\n"
_ARRAY_EXTRA = "std_msgs/Header header\nPerson[] people\nuint32 tracker_version\n"


def _own_store(person: str, array: str, dialect: str) -> Any:
    types = {**get_types_from_msg(person, "leg_tracker/msg/Person"),
             **get_types_from_msg(array, "leg_tracker/msg/PersonArray")}
    return registered(with_dependencies(types, set(types), dialect))  # type: ignore[arg-type]


def _write_own(path: Path, fmt: str, st: Any, people: list[dict[str, Any]]) -> None:
    """A ROS1 or ROS2 bag carrying ``st``'s definition of leg_tracker/PersonArray."""
    name = "leg_tracker/msg/PersonArray"
    hdr = header(st, 0)
    msg = make(st, name, header=hdr, people=[make(st, "leg_tracker/msg/Person", **p) for p in people])
    if fmt == "bag":
        w1 = Bag1Writer(path)
        w1.open()
        c1 = w1.add_connection(TOPIC, name, typestore=st)
        w1.write(c1, T0, bytes(st.serialize_ros1(msg, name)))
        w1.close()
    else:
        w2 = Bag2Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        w2.open()
        c2 = w2.add_connection(TOPIC, name, typestore=st)
        w2.write(c2, T0, bytes(st.serialize_cdr(msg, name)))
        w2.close()


@pytest.mark.parametrize("fmt", ["bag", "ros2"])
def test_a_definition_missing_a_field_is_refused_naming_topic_type_and_field(tmp_path: Path, fmt: str) -> None:
    st = _own_store(_PERSON_NO_ID, _ARRAY, "ros1" if fmt == "bag" else "ros2")
    assert definition_problems(st.fielddefs, "leg_tracker/PersonArray") == ["people[].id"]
    path = tmp_path / ("rec.bag" if fmt == "bag" else "rec")
    _write_own(path, fmt, st, [{"pose": pose(st, P0[0])}])
    with pytest.raises(BadInputError) as err:
        _read(path)
    text = str(err.value)
    assert "\n" not in text and str(path) in text and TOPIC in text
    assert "leg_tracker/msg/PersonArray" in text and "people[].id" in text


@pytest.mark.parametrize("fmt", ["bag", "ros2"])
def test_extra_fields_are_fine_when_the_needed_ones_are_there(tmp_path: Path, fmt: str) -> None:
    st = _own_store(_PERSON_EXTRA, _ARRAY_EXTRA, "ros1" if fmt == "bag" else "ros2")
    assert definition_problems(st.fielddefs, "leg_tracker/msg/PersonArray") == []
    path = tmp_path / ("rec.bag" if fmt == "bag" else "rec")
    _write_own(path, fmt, st, [{"pose": pose(st, P0[0]), "id": 5, "confidence": 0.5, "note": "x"},
                               {"pose": pose(st, P0[1]), "id": 6, "confidence": 0.7, "note": "y"}])
    (b,) = _read(path)
    assert b.ids.tolist() == [5, 6] and b.identified
    np.testing.assert_allclose(b.pos, P0[:2], atol=POS_ATOL_M, rtol=0)


def test_missing_alternatives_are_named_together() -> None:
    """A Detection3D result with neither ROS2's hypothesis nor ROS1's id/score: both ways are named."""
    types = {**get_types_from_msg("std_msgs/Header header\nDetection3D[] detections\n",
                                  "vision_msgs/msg/Detection3DArray"),
             **get_types_from_msg("std_msgs/Header header\nResult[] results\nBoundingBox3D bbox\n",
                                  "vision_msgs/msg/Detection3D"),
             **get_types_from_msg("float64 confidence\n", "vision_msgs/msg/Result")}
    st = registered(with_dependencies(types, set(types), "ros2"))
    problems = definition_problems(st.fielddefs, "vision_msgs/msg/Detection3DArray")
    assert problems == ["detections[].results[].hypothesis.class_id or detections[].results[].id",
                        "detections[].results[].hypothesis.score or detections[].results[].score"]
    det = make(st, "vision_msgs/msg/Detection3D", results=[make(st, "vision_msgs/msg/Result", confidence=1.0)])
    msg = make(st, "vision_msgs/msg/Detection3DArray", header=header(st, 0), detections=[det])
    wanted = r"topic /d: .*lacks the field\(s\) detections\[\]\.results\[\]\.hypothesis"
    with pytest.raises(BadInputError, match=wanted) as err:
        decode_tracks("vision_msgs/msg/Detection3DArray", msg, topic="/d", source="x.mcap")
    assert str(err.value).startswith("x.mcap: ")
