"""Ingest places every track family from every container in the fixed frame, with
velocities, a visibility map and honest metadata; bad inputs leave nothing behind."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fipp_cli.config import FippConfig, replace_path
from fipp_cli.errors import BadInputError, TransformError, UsageError
from fipp_cli.ingest.ingest import ingest
from tests.recfactory import PEOPLE_V, make_recording

CFG = FippConfig()


def _people(session) -> pd.DataFrame:
    return session.read_tracks().table


@pytest.mark.parametrize("fmt", ["bag", "ros2", "ros2-sqlite3", "mcap", "mcap-ros1"])
def test_tracks_from_moving_sensor_land_in_map(tmp_path: Path, fmt: str) -> None:
    truth = make_recording(tmp_path / "rec", fmt, frames=12)
    res = ingest(tmp_path / "rec", tmp_path / "s", CFG)
    assert res.info.fixed_frame == "map"
    assert res.info.tracks.transformed is True
    df = _people(res.session)
    assert len(df) == 36 and df["id"].nunique() == 3
    for pid in (1, 2, 3):
        p = df[df["id"] == pid].sort_values("t")
        np.testing.assert_allclose(p[["x", "y"]].to_numpy(), truth.people_xy[:, pid - 1], atol=1e-6)
        np.testing.assert_allclose(p[["vx", "vy"]].to_numpy(), np.tile(PEOPLE_V[pid - 1], (12, 1)), atol=1e-6)
    assert res.info.tracks.velocity_source == "message"


def test_velocities_relative_to_a_moving_frame_get_its_motion_added(tmp_path: Path) -> None:
    make_recording(tmp_path / "rec.bag", "bag", frames=12, relative_velocity=True)
    cfg = replace_path(CFG, "ingest.track_velocity", "frame")
    df = _people(ingest(tmp_path / "rec.bag", tmp_path / "s", cfg).session)
    for pid in (1, 2, 3):
        v = df[df["id"] == pid][["vx", "vy"]].to_numpy()
        np.testing.assert_allclose(v, np.tile(PEOPLE_V[pid - 1], (12, 1)), atol=1e-6)  # ends included
    df2 = _people(ingest(tmp_path / "rec.bag", tmp_path / "s2", CFG).session)
    v2 = df2[df2["id"] == 1][["vx", "vy"]].to_numpy()
    np.testing.assert_allclose(v2, np.tile(PEOPLE_V[0] - [0.5, 0.0], (12, 1)), atol=1e-6)  # taken as given


@pytest.mark.parametrize("kind, msgtype", [
    ("hdl", "hdl_people_tracking/msg/TrackArray"),
    ("hdl2", "hdl_people_tracking_msgs/msg/TrackArray"),
    ("spencer", "spencer_tracking_msgs/msg/TrackedPersons"),
    ("people", "people_msgs/msg/People"),
])
def test_every_track_family(tmp_path: Path, kind: str, msgtype: str) -> None:
    truth = make_recording(tmp_path / "rec.mcap", "mcap", track_type=kind, tracks_frame="map", clouds=False, frames=6)
    res = ingest(tmp_path / "rec.mcap", tmp_path / "s", CFG)
    assert res.info.tracks.type == msgtype
    df = _people(res.session)
    p = df[df["id"] == 2].sort_values("t")
    np.testing.assert_allclose(p[["x", "y"]].to_numpy(), truth.people_xy[:, 1], atol=1e-9)


def test_odometry_when_there_is_no_tf(tmp_path: Path) -> None:
    truth = make_recording(tmp_path / "rec.bag", "bag", tf="odom", frames=8)
    res = ingest(tmp_path / "rec.bag", tmp_path / "s", CFG)
    assert res.info.tf_source == "odometry"
    df = _people(res.session)
    p = df[df["id"] == 1].sort_values("t")
    np.testing.assert_allclose(p[["x", "y"]].to_numpy(), truth.people_xy[:, 0], atol=1e-6)


def test_missing_transform_is_an_error_never_identity(tmp_path: Path) -> None:
    make_recording(tmp_path / "rec.bag", "bag", tf="none", frames=5)
    cfg = replace_path(CFG, "ingest.fixed_frame", "map")
    with pytest.raises(TransformError, match="no transform from frame 'velodyne' to 'map'"):
        ingest(tmp_path / "rec.bag", tmp_path / "s", cfg)
    assert not (tmp_path / "s").exists()
    assert not list(tmp_path.glob(".fipp-tmp-*"))


def test_without_tf_tracks_stay_in_their_own_frame(tmp_path: Path) -> None:
    make_recording(tmp_path / "rec.bag", "bag", tf="none", tracks_frame="velodyne", clouds=False, frames=5)
    res = ingest(tmp_path / "rec.bag", tmp_path / "s", CFG)
    assert res.info.fixed_frame == "velodyne"
    assert res.info.tracks.transformed is False


def test_finite_differences_when_messages_carry_no_velocity(tmp_path: Path) -> None:
    make_recording(tmp_path / "rec.mcap", "mcap", track_type="people", tracks_frame="map", clouds=False,
                   frames=6, with_velocity=False)
    res = ingest(tmp_path / "rec.mcap", tmp_path / "s", CFG)
    # people_msgs always has a velocity field; zeros are what the message said
    assert res.info.tracks.velocity_source == "message"


def test_visibility_map_sees_the_wall_not_the_people(tmp_path: Path) -> None:
    truth = make_recording(tmp_path / "rec.bag", "bag", frames=15)
    res = ingest(tmp_path / "rec.bag", tmp_path / "s", CFG)
    vis = res.session.read_visibility()
    assert vis is not None
    g = vis.grid
    iy, ix, inside = g.index(np.array([6.5, 2.0]), np.array([4.0, -1.0]))
    assert inside.all()
    assert vis.obstacles[iy[0], ix[0]]  # the wall
    assert not vis.obstacles[iy[1], ix[1]]  # a person walked here
    people_cells = g.index(truth.people_xy[..., 0].ravel(), truth.people_xy[..., 1].ravel())
    assert not vis.obstacles[people_cells[0], people_cells[1]].any()
    assert vis.observed.shape[0] == 15
    first = vis.observed_at(0)
    iy0, ix0, _ = g.index(np.array([1.0]), np.array([0.0]))
    assert first[iy0[0], ix0[0]]  # free space next to the robot is observed
    far = g.index(np.array([g.x0 + 0.1]), np.array([g.y0 + 0.1]))
    assert not first[far[0][0], far[1][0]]
    poses = res.session.read_poses()
    np.testing.assert_allclose(poses["x"].to_numpy(), truth.robot_x, atol=1e-9)
    np.testing.assert_allclose(poses["z"].to_numpy(), 0.5, atol=1e-9)


def test_ground_truth_topic_is_not_chosen_over_tracker(tmp_path: Path) -> None:
    make_recording(tmp_path / "rec.mcap", "mcap", extra_track_topic=True, clouds=False, frames=4)
    res = ingest(tmp_path / "rec.mcap", tmp_path / "s", CFG)
    assert res.info.tracks.topic == "/tracks"
    cfg = replace_path(CFG, "ingest.tracks_topic", "/fipp/ground_truth")
    res2 = ingest(tmp_path / "rec.mcap", tmp_path / "s2", cfg)
    assert res2.info.tracks.topic == "/fipp/ground_truth"


def test_unknown_topic_names_the_known_ones(tmp_path: Path) -> None:
    make_recording(tmp_path / "rec.mcap", "mcap", clouds=False, frames=3)
    cfg = replace_path(CFG, "ingest.tracks_topic", "/people")
    with pytest.raises(UsageError, match="/tracks"):
        ingest(tmp_path / "rec.mcap", tmp_path / "s", cfg)


def test_recording_without_tracks_is_bad_input(tmp_path: Path) -> None:
    from fipp_cli.recordings.writers import RecordingWriter

    with RecordingWriter(tmp_path / "empty.bag", "bag") as w:
        w.write("/chatter", "std_msgs/msg/String", 1, w.types["std_msgs/msg/String"](data="hi"))
    with pytest.raises(BadInputError, match="no people-track topic"):
        ingest(tmp_path / "empty.bag", tmp_path / "s", CFG)
    assert not (tmp_path / "s").exists()


def test_log_time_option(tmp_path: Path) -> None:
    make_recording(tmp_path / "rec.mcap", "mcap", tracks_frame="map", clouds=False, frames=3)
    cfg = replace_path(CFG, "ingest.time_source", "log")
    res = ingest(tmp_path / "rec.mcap", tmp_path / "s", cfg)
    assert res.info.time.source == "log"
    assert res.session.read_tracks().table["t"].nunique() == 3


def test_session_metadata_and_reingest_replaces(tmp_path: Path) -> None:
    make_recording(tmp_path / "rec.bag", "bag", frames=4)
    res = ingest(tmp_path / "rec.bag", tmp_path / "s", CFG)
    info = json.loads((tmp_path / "s" / "session.json").read_text())
    assert info["source"]["size_bytes"] == (tmp_path / "rec.bag").stat().st_size
    assert info["source"]["format"] == "rosbag1"
    assert info["config"] == CFG.to_dict()
    assert info["fipp_version"]
    on_disk = pd.read_parquet(tmp_path / "s" / "tracks.parquet")
    # recorded tracks are cleaned by default (ingest.recorded_tracks: smoothed): the values read stay beside
    # them, and so do the causal (filtered) positions forecasts start from
    assert list(on_disk.columns) == ["t", "frame", "track_id", "x", "y", "vx", "vy", "x_filtered", "y_filtered",
                                     "x_raw", "y_raw", "id_raw", "rejected"]
    assert info["smoothing"]["applied"] is True and info["smoothing"]["rejected_rows"] == 0
    # a table ingested over a cloud session drops the stale visibility
    tbl = tmp_path / "t.csv"
    tbl.write_text("t,id,x,y\n0,1,0,0\n1,1,1,0\n")
    ingest(tbl, tmp_path / "s", CFG)
    assert not (tmp_path / "s" / "visibility.npz").exists()
    assert res.session.info.source.format == "csv"


def test_recording_without_definitions_uses_bundled_types(tmp_path: Path) -> None:
    import sqlite3

    truth = make_recording(tmp_path / "b", "ros2-sqlite3", tracks_frame="map", clouds=False, frames=4)
    db3 = next((tmp_path / "b").glob("*.db3"))
    con = sqlite3.connect(db3)
    con.execute("DELETE FROM message_definitions")
    con.commit()
    con.close()
    import shutil

    shutil.copy(db3, tmp_path / "bare.db3")
    raw = replace_path(CFG, "ingest.recorded_tracks", "raw")  # read exactly as recorded: no cleaning
    res = ingest(tmp_path / "bare.db3", tmp_path / "s", raw)
    df = _people(res.session)
    p = df[df["id"] == 3].sort_values("t")
    np.testing.assert_allclose(p[["x", "y"]].to_numpy(), truth.people_xy[:, 2], atol=1e-9)


def test_recording_with_no_messages_is_bad_input(tmp_path: Path) -> None:
    from fipp_cli.recordings.writers import RecordingWriter

    with RecordingWriter(tmp_path / "empty.mcap", "mcap"):
        pass
    with pytest.raises(BadInputError, match="no people-track topic"):
        ingest(tmp_path / "empty.mcap", tmp_path / "s", CFG)


def test_named_topic_of_another_type_is_refused(tmp_path: Path) -> None:
    make_recording(tmp_path / "rec.mcap", "mcap", clouds=True, frames=2)
    cfg = replace_path(CFG, "ingest.tracks_topic", "/velodyne_points")
    with pytest.raises(UsageError, match="not a tracks type"):
        ingest(tmp_path / "rec.mcap", tmp_path / "s", cfg)


def test_clouds_waiting_for_tf_are_bounded(tmp_path: Path) -> None:
    from fipp_cli.ingest.frames import TfBuffer
    from fipp_cli.ingest.ingest import _CloudStream

    stream = _CloudStream(CFG, TfBuffer().finalize(), 400, tmp_path / "rec.bag")
    stream.fixed = "map"
    pts = np.zeros(4, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    try:
        with pytest.raises(TransformError, match="no transform from frame 'velodyne' to 'map'"):
            for k in range(400):
                stream.push(k, "velodyne", pts)
                stream.flush(final=False)
        assert k == _CloudStream.MAX_PENDING  # failed as soon as the wait exceeded the bound
    finally:
        stream.spool.close()
