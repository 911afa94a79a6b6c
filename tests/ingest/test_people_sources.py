"""People from every kind of people topic: recorded detections (no identities) become tracks through
fipp's own tracker, entries of other classes are dropped, the topic choice prefers tracks over
detections, and a people type fipp cannot place (image-plane boxes) is refused with the reason.

Until the decoders of the new families exist, detections are made from the hdl TrackArray of
``tests/recfactory.py``: its decoder is wrapped to give what a detection decoder gives (placeholder ids,
entries shuffled, labels), so ingest sees exactly the ``TrackBatch`` contract of ``recordings/messages.py``.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.config import FippConfig, replace_path
from fipp_cli.errors import BadInputError
from fipp_cli.ingest import ingest as ingest_module
from fipp_cli.ingest import topics as topics_module
from fipp_cli.ingest.ingest import ingest, person_entries
from fipp_cli.ingest.topics import TopicError, choose_tracker, choose_tracks, people_topics
from fipp_cli.recordings import messages
from fipp_cli.recordings.base import TopicInfo
from fipp_cli.recordings.messages import TrackBatch
from tests.recfactory import make_recording

CFG = FippConfig()
#: m: fipp's tracker (Kalman filter + RTS smoother) on exact straight walks at 1 m/s; the constant-velocity
#: model fits them, so the error is what a track's first steps (born with zero velocity) leave: measured
#: 0.026 m at most, 2.6 mm on average; 0.05 m is a third of detect.tracking.meas_sigma_m (0.15 m)
TRACKED_ATOL_M = 0.05


def _as_detections(labels: str | None = None, extra: str | None = None):
    """A decode_tracks that turns each hdl TrackArray into a detection batch: ids 0..n-1 in a shuffled
    order (identified=False), no velocities, and optionally every entry labelled ``labels`` plus one more
    entry labelled ``extra`` standing at (5, 5) in the message's frame."""
    real = messages.decode_tracks
    rng = np.random.default_rng(7)

    def decode(msgtype: str, msg: Any, **where: Any) -> TrackBatch:
        b = real(msgtype, msg, **where)
        order = rng.permutation(len(b.ids))
        pos = b.pos[order]
        lab = None if labels is None else np.array([labels] * len(pos), dtype=object)
        if extra is not None:
            pos = np.r_[pos, [[5.0, 5.0, 0.0]]]
            lab = np.r_[lab if lab is not None else np.array(["person"] * (len(pos) - 1), dtype=object),
                        np.array([extra], dtype=object)]
        return replace(b, ids=np.zeros(len(pos), np.int64), pos=pos, vel=None, identified=False, labels=lab)

    return decode


def _with_labels(labels: list[str]):
    """A decode_tracks keeping the hdl ids (tracks) but labelling entry k with ``labels[k]``."""
    real = messages.decode_tracks

    def decode(msgtype: str, msg: Any, **where: Any) -> TrackBatch:
        b = real(msgtype, msg, **where)
        return replace(b, labels=np.array(labels[: len(b.ids)], dtype=object))

    return decode


def _match_truth(df, truth) -> dict[int, int]:
    """track id -> the walker (0..2) its positions are nearest to, asserting one walker per track."""
    out = {}
    t0 = df["t"].min()  # the first message's stamp: the recording's time 0
    for tid, g in df.groupby("id"):
        k = np.round((g["t"].to_numpy() - t0) / (truth.stamps_s[1] - truth.stamps_s[0])).astype(int)
        d = np.linalg.norm(truth.people_xy[k] - g[["x", "y"]].to_numpy()[:, None, :], axis=2)  # (rows, walkers)
        walker = np.argmin(d, axis=1)
        assert len(set(walker.tolist())) == 1, f"track {tid} jumps between walkers {set(walker.tolist())}"
        out[int(tid)] = int(walker[0])
    return out


@pytest.mark.parametrize("fmt", ["bag", "mcap"])
def test_detections_without_ids_become_tracks_at_the_walkers(tmp_path: Path, fmt: str,
                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    truth = make_recording(tmp_path / "rec", fmt, clouds=False, frames=30)  # moving sensor, tracks in velodyne
    monkeypatch.setattr(ingest_module, "decode_tracks", _as_detections())
    res = ingest(tmp_path / "rec", tmp_path / "s", CFG)
    df = res.session.read_tracks().table
    assert df["id"].nunique() == 3
    walkers = _match_truth(df, truth)
    assert sorted(walkers.values()) == [0, 1, 2]  # one track per walker: ids stable over the whole walk
    t0 = df["t"].min()
    for tid, walker in walkers.items():
        g = df[df["id"] == tid].sort_values("t")
        k = np.round((g["t"].to_numpy() - t0) * 10).astype(int)
        np.testing.assert_allclose(g[["x", "y"]].to_numpy(), truth.people_xy[k, walker], atol=TRACKED_ATOL_M)
        assert len(g) == 30  # every message's detection kept (confirmed tracks keep their tentative rows)
    assert res.info.tracks.velocity_source == "detector"
    assert "detections tracked by fipp" in res.info.tracks.why
    det = res.info.detection
    assert det is not None and det["kind"] == "detections" and det["source"] == "detections tracked by fipp"
    assert det["topic"] == "/tracks" and det["scans"] == 30 and det["detections"] == 90 and det["tracks"] == 3
    on_disk = json.loads((tmp_path / "s" / "session.json").read_text())
    assert on_disk["detection"]["source"] == "detections tracked by fipp"


def test_entries_of_other_classes_are_dropped_before_placing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    truth = make_recording(tmp_path / "rec.mcap", "mcap", tracks_frame="map", clouds=False, frames=12)
    monkeypatch.setattr(ingest_module, "decode_tracks", _as_detections(labels="PEDESTRIAN", extra="car"))
    res = ingest(tmp_path / "rec.mcap", tmp_path / "s", CFG)
    df = res.session.read_tracks().table
    assert df["id"].nunique() == 3  # the parked car at (5, 5) is gone (it would also be too still to track)
    assert np.hypot(df["x"] - 5.0, df["y"] - 5.0).min() > 1.0
    assert sorted(_match_truth(df, truth).values()) == [0, 1, 2]
    assert "36 of 48 entries of a person class (PEDESTRIAN; ingest.person_classes) dropped: car (12)" \
        in res.info.tracks.why
    assert res.info.detection is not None and res.info.detection["labels"] == {"PEDESTRIAN": 36, "car": 12}


def test_labelled_tracks_keep_their_ids_and_lose_other_classes(tmp_path: Path,
                                                               monkeypatch: pytest.MonkeyPatch) -> None:
    truth = make_recording(tmp_path / "rec.mcap", "mcap", tracks_frame="map", clouds=False, frames=6)
    monkeypatch.setattr(ingest_module, "decode_tracks", _with_labels(["Person", "bicycle", "person"]))
    res = ingest(tmp_path / "rec.mcap", tmp_path / "s", CFG)
    df = res.session.read_tracks().table
    assert sorted(df["id"].unique().tolist()) == [1, 3]  # the recording's ids, the bicycle (id 2) dropped
    g = df[df["id"] == 3].sort_values("t")
    np.testing.assert_allclose(g[["x", "y"]].to_numpy(), truth.people_xy[:, 2], atol=1e-6)
    assert res.info.detection is None and res.info.tracks.velocity_source == "message"
    assert "dropped: bicycle (6)" in res.info.tracks.why


def test_person_classes_are_a_setting(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    make_recording(tmp_path / "rec.mcap", "mcap", tracks_frame="map", clouds=False, frames=6)
    monkeypatch.setattr(ingest_module, "decode_tracks", _with_labels(["0", "2", "0"]))
    with pytest.raises(BadInputError) as err:
        ingest(tmp_path / "rec.mcap", tmp_path / "s", CFG)
    msg = str(err.value)
    assert "/tracks: no entry is a person: labels seen 0 (12), 2 (6)" in msg
    assert "ingest.person_classes" in msg and "--person-class" in msg and str(tmp_path / "rec.mcap") in msg
    assert not (tmp_path / "s").exists()
    cfg = replace_path(CFG, "ingest.person_classes", ("0",))
    df = ingest(tmp_path / "rec.mcap", tmp_path / "s", cfg).session.read_tracks().table
    assert sorted(df["id"].unique().tolist()) == [1, 3]


def test_no_person_class_is_one_line_exit_2_and_the_option_fixes_it(tmp_path: Path,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    make_recording(tmp_path / "rec.mcap", "mcap", tracks_frame="map", clouds=False, frames=6)
    monkeypatch.setattr(ingest_module, "decode_tracks", _with_labels(["car", "car", "truck"]))
    res = CliRunner().invoke(cli, ["ingest", str(tmp_path / "rec.mcap"), "-o", str(tmp_path / "s")])
    assert res.exit_code == 2 and res.stdout == ""
    assert res.stderr.strip().count("\n") == 0
    assert "no entry is a person: labels seen car (12), truck (6)" in res.stderr
    res = CliRunner().invoke(cli, ["ingest", str(tmp_path / "rec.mcap"), "-o", str(tmp_path / "s"),
                                   "--person-class", "TRUCK", "--json"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["people"] == 1


def test_detections_in_ingest_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    make_recording(tmp_path / "rec.mcap", "mcap", tracks_frame="map", clouds=False, frames=12)
    monkeypatch.setattr(ingest_module, "decode_tracks", _as_detections())
    res = CliRunner().invoke(cli, ["ingest", str(tmp_path / "rec.mcap"), "-o", str(tmp_path / "s"), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["tracker"] == "detections" and doc["detection"]["source"] == "detections tracked by fipp"
    assert doc["velocity_source"] == "detector" and doc["people"] == 3
    res = CliRunner().invoke(cli, ["ingest", str(tmp_path / "rec.mcap"), "-o", str(tmp_path / "s")])
    assert "tracked  36 person detections in 12 messages of /tracks -> 3 tracks: detections tracked by fipp" \
        in res.stdout


def test_person_entries_counts_every_label_and_keeps_unlabelled_batches() -> None:
    def batch(labels: list[str] | None, n: int) -> TrackBatch:
        return TrackBatch(0, "map", np.arange(n), np.arange(3 * n, dtype=float).reshape(n, 3), None,
                          labels=None if labels is None else np.array(labels, dtype=object))

    kept, seen = person_entries([batch(["car", "Human", "walker"], 3), batch([], 0)], ("human", "WALKER"), "/d",
                                Path("r.mcap"))
    assert seen == {"car": 1, "Human": 1, "walker": 1}
    assert kept[0].ids.tolist() == [1, 2] and kept[0].pos[:, 0].tolist() == [3.0, 6.0] and len(kept[1].ids) == 0
    plain = [batch(None, 2)]
    assert person_entries(plain, ("person",), "/d", Path("r.mcap")) == (plain, {})


# -- the topic choice --------------------------------------------------------------------------------------

def _t(name: str, msgtype: str, count: int = 10) -> TopicInfo:
    return TopicInfo(name, msgtype, count)


def test_tracks_before_detections_then_family_ground_truth_last() -> None:
    topics = [_t("/legs", "people_msgs/msg/PositionMeasurementArray", 500),
              _t("/det3d", "vision_msgs/msg/Detection3DArray", 900),
              _t("/objects", "autoware_perception_msgs/msg/TrackedObjects", 50),
              _t("/people", "people_msgs/msg/People", 40),
              _t("/fipp/ground_truth", "hdl_people_tracking/msg/TrackArray", 999),
              _t("/cam", "vision_msgs/msg/Detection2DArray", 999)]
    assert [p.name for p in people_topics(topics)] == ["/people", "/objects", "/legs", "/det3d",
                                                       "/fipp/ground_truth", "/cam"]
    choice = choose_tracks(topics, None)
    assert choice.topic == "/people"
    assert "tracks before detections" in choice.why and "not used: /cam" in choice.why
    only_det = [t for t in topics if t.name in ("/legs", "/det3d", "/fipp/ground_truth")]
    assert choose_tracks(only_det, None).topic == "/legs"
    tracker = choose_tracker(only_det, "auto", None, None, None)
    assert tracker.source == "topic" and "recorded detections, tracked by fipp" in tracker.why


def test_tracks_topic_picks_a_detection_topic_and_refuses_image_boxes() -> None:
    topics = [_t("/people", "people_msgs/msg/People"), _t("/det3d", "vision_msgs/msg/Detection3DArray"),
              _t("/cam", "vision_msgs/msg/Detection2DArray")]
    assert choose_tracks(topics, "/det3d").topic == "/det3d"
    with pytest.raises(TopicError, match=r"'/cam': vision_msgs/Detection2DArray holds image-plane boxes"):
        choose_tracks(topics, "/cam", "rec.mcap")


def test_only_image_boxes_fall_back_to_clouds_and_say_why() -> None:
    topics = [_t("/cam", "vision_msgs/msg/Detection2DArray"), _t("/velodyne_points", "sensor_msgs/msg/PointCloud2")]
    choice = choose_tracker(topics, "auto", None, None, None)
    assert choice.source == "clouds" and choice.sensor is not None and choice.sensor.topic == "/velodyne_points"
    assert "/cam not used: vision_msgs/Detection2DArray holds image-plane boxes" in choice.why
    assert topics_module.people_kind("vision_msgs/Detection2DArray") == "refused"


# -- end to end, with the decoders of the real message definitions -----------------------------------------

def _write_walkers(path: Path, fmt: str, topic: str, msgtype: str, make, frames: int = 20) -> np.ndarray:
    """tf (map -> base_link moving along +x at 0.5 m/s, base_link -> velodyne 0.5 m up) and one people message
    per frame on ``topic``, built by ``make(w, ns, xyz_in_velodyne, k)``. Returns the walkers in map (frames, 3, 2)."""
    from fipp_cli.recordings.writers import RecordingWriter
    from tests.recfactory import MOUNT_Z, PEOPLE_P0, PEOPLE_V, T0

    ts = np.arange(frames) / 10.0
    people = PEOPLE_P0[None] + ts[:, None, None] * PEOPLE_V[None]
    with RecordingWriter(path, fmt) as w:  # type: ignore[arg-type]
        T = w.types

        def tf(parent: str, child: str, ns: int, x: float, z: float) -> Any:
            tr = T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=x, y=0.0, z=z),
                                                  rotation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1))
            return T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
                header=w.header(ns, parent), child_frame_id=child, transform=tr)])

        w.write("/tf_static", "tf2_msgs/msg/TFMessage", T0, tf("base_link", "velodyne", T0, 0.0, MOUNT_Z))
        for k, t in enumerate(ts):
            ns = T0 + int(round(t * 1e9))
            w.write("/tf", "tf2_msgs/msg/TFMessage", ns, tf("map", "base_link", ns, 0.5 * t, 0.0))
            xyz = np.c_[people[k] - [0.5 * t, 0.0], np.full(3, -MOUNT_Z)]
            w.write(topic, msgtype, ns, make(w, ns, xyz[::-1] if k % 2 else xyz, k))  # order changes
    return people


def _position_measurements(w: Any, ns: int, xyz: np.ndarray, k: int) -> Any:
    T = w.types
    point = T["geometry_msgs/msg/Point"]
    people = [T["people_msgs/msg/PositionMeasurement"](header=w.header(ns, "velodyne"), name="", object_id="",
                                                        pos=point(x=p[0], y=p[1], z=p[2]), reliability=0.9,
                                                        covariance=np.zeros(9), initialization=0) for p in xyz]
    return T["people_msgs/msg/PositionMeasurementArray"](header=w.header(ns, "velodyne"), people=people,
                                                          cooccurrence=np.zeros(0, np.float32))


def _detections_3d(tracking_ids: bool):
    def make(w: Any, ns: int, xyz: np.ndarray, k: int) -> Any:
        T = w.types

        def det(p: np.ndarray, label: str, tid: str) -> Any:
            pose = T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                                               orientation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1))
            hyp = T["vision_msgs/msg/ObjectHypothesisWithPose"](
                hypothesis=T["vision_msgs/msg/ObjectHypothesis"](class_id=label, score=0.9),
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)))
            box = T["vision_msgs/msg/BoundingBox3D"](center=pose, size=T["geometry_msgs/msg/Vector3"](x=0.5, y=0.5,
                                                                                                     z=1.7))
            return T["vision_msgs/msg/Detection3D"](header=w.header(ns, "velodyne"), results=[hyp], bbox=box, id=tid)

        # walkers keep their tracking id across frames however they are ordered (xyz is reversed every other frame)
        order = [2, 1, 0] if k % 2 else [0, 1, 2]
        dets = [det(p, "person", f"walker-{j}" if tracking_ids else "") for p, j in zip(xyz, order, strict=True)]
        dets.append(det(np.array([5.0 - 0.05 * k, 5.0, -0.5]), "car", "car-1" if tracking_ids else ""))
        return T["vision_msgs/msg/Detection3DArray"](header=w.header(ns, "velodyne"), detections=dets)

    return make


def test_position_measurements_of_a_leg_detector_become_tracks(tmp_path: Path) -> None:
    people = _write_walkers(tmp_path / "legs.bag", "bag", "/leg_tracker_measurements",
                            "people_msgs/msg/PositionMeasurementArray", _position_measurements)
    res = ingest(tmp_path / "legs.bag", tmp_path / "s", CFG)
    assert res.info.tracks.type == "people_msgs/msg/PositionMeasurementArray" and res.info.fixed_frame == "map"
    assert res.info.detection is not None and res.info.detection["kind"] == "detections"
    df = res.session.read_tracks().table
    assert df["id"].nunique() == 3
    t0 = df["t"].min()
    walkers = set()
    for _, g in df.groupby("id"):
        k = np.round((g["t"].to_numpy() - t0) * 10).astype(int)
        d = np.linalg.norm(people[k] - g[["x", "y"]].to_numpy()[:, None, :], axis=2)
        walker = int(np.argmin(d[0]))
        assert (np.argmin(d, axis=1) == walker).all()  # one walker all along: the ids are stable
        np.testing.assert_allclose(g[["x", "y"]].to_numpy(), people[k, walker], atol=TRACKED_ATOL_M)
        walkers.add(walker)
    assert walkers == {0, 1, 2}


@pytest.mark.parametrize("tracking_ids", [False, True])
def test_detection3d_with_labels_keeps_people_only(tmp_path: Path, tracking_ids: bool) -> None:
    people = _write_walkers(tmp_path / "det.mcap", "mcap", "/detections", "vision_msgs/msg/Detection3DArray",
                            _detections_3d(tracking_ids))
    res = ingest(tmp_path / "det.mcap", tmp_path / "s", CFG)
    df = res.session.read_tracks().table
    assert df["id"].nunique() == 3 and np.hypot(df["x"] - 5.0, df["y"] - 5.0).min() > 1.0  # the car is gone
    assert "60 of 80 entries of a person class (person; ingest.person_classes) dropped: car (20)" \
        in res.info.tracks.why
    if tracking_ids:  # tracks: the recording's ids, positions exact
        assert res.info.detection is None and "detections tracked by fipp" not in res.info.tracks.why
        assert "every detection carries a tracking id: read as tracks (ids kept)" in res.info.tracks.why
        for j in range(3):
            g = df[df["id"] == messages.person_id(f"walker-{j}")].sort_values("t")
            np.testing.assert_allclose(g[["x", "y"]].to_numpy(), people[:, j], atol=1e-6)
    else:
        assert res.info.detection is not None and res.info.detection["labels"] == {"car": 20, "person": 60}
        assert res.info.tracks.velocity_source == "detector"


def test_person_classes_setting_is_checked_and_wired_to_ingest_and_run() -> None:
    from fipp_cli.cli import ingest as ingest_cli
    from fipp_cli.cli import run as run_cli
    from fipp_cli.config import config_from_dict

    for bad in ([], [""], ["person", "  "]):
        with pytest.raises(Exception, match="person_classes"):
            config_from_dict({"ingest": {"person_classes": bad}})
    assert config_from_dict({"ingest": {"person_classes": ["Car"]}}).ingest.person_classes == ("Car",)
    for table in (ingest_cli.SETTINGS, run_cli.SETTINGS):
        assert table["person_class"][0] == "ingest.person_classes"  # type: ignore[index]
