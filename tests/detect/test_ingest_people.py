"""People detected by ``fipp ingest`` in recordings without tracker output: the tracker choice,
what the session records, 2D laser recordings without tf, ``fipp score`` and ``fipp info``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.config import config_from_dict
from fipp_cli.recordings.writers import RecordingWriter
from fipp_cli.session import Session
from fipp_cli.sim.simulate import simulate

from .world import LegSpec, leg_world

T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def raw_recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A raw-LiDAR recording (clouds every scan, tf, ground truth; no tracker output), moving sensor."""
    out = tmp_path_factory.mktemp("raw") / "raw.mcap"
    cfg = config_from_dict({"simulate": {"format": "mcap", "duration_s": 3.0, "seed": 11,
                                         "crowd": {"pedestrians": 10}, "robot": {"motion": "moving"},
                                         "lidar": {"max_range_m": 8.0}, "tracker": {"output": False}}})
    simulate(cfg.simulate, out)
    return out


@pytest.fixture(scope="module")
def raw_session(raw_recording: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("s") / "raw"
    res = CliRunner().invoke(cli, ["ingest", str(raw_recording), "-o", str(out), "--json"])
    assert res.exit_code == 0, res.output
    return out


def test_a_recording_without_tracker_output_gets_people_from_its_clouds(raw_session: Path) -> None:
    info = Session(raw_session).info
    assert info.tracks.topic == "/velodyne_points" and info.tracks.velocity_source == "detector"
    assert "no tracker output" in info.tracks.why and "ground-truth" in info.tracks.why
    assert info.fixed_frame == "map" and info.tracks.source_frame == "velodyne" and info.tracks.transformed
    assert info.detection is not None and info.detection["kind"] == "clouds" and info.detection["scans"] == 30
    assert info.config["detect"]["tracking"]["smooth"] is True  # the detector's effective settings are recorded
    det = pd.read_parquet(raw_session / "detections.parquet")
    assert list(det.columns) == ["t", "x", "y", "n_points", "size", "height", "score", "is_person"]
    tracks = Session(raw_session).read_tracks().table
    assert tracks["id"].nunique() == info.detection["tracks"] >= 3
    speed = np.hypot(tracks["vx"], tracks["vy"]).groupby(tracks["id"]).median()
    assert speed.between(0.5, 2.0).all()  # walking people, not noise
    assert (raw_session / "detection_frame.npz").is_file()


def test_score_rates_the_detected_tracks_against_the_ground_truth(raw_session: Path, tmp_path: Path) -> None:
    res = CliRunner().invoke(cli, ["score", str(raw_session), "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.stdout.strip().splitlines()[-1])
    assert s["scored"] and s["truth"] == "/fipp/ground_truth" and s["counted"] == "in cells the sensor observed"
    assert s["mota"] >= 0.8 and s["idf1"] >= 0.75 and s["motp_m"] <= 0.15, s
    doc = json.loads((raw_session / "track_scores.json").read_text())
    assert doc["mota"] == s["mota"] and doc["gate_m"] == 0.5
    # the same truth as a CSV gives the same scores; a tighter gate cannot score better
    from fipp_cli.detect.truth import observed_truth, truth_from_recording

    truth, _ = truth_from_recording(Session(raw_session).info.source.path, "map")
    csv = tmp_path / "truth.csv"
    truth.to_csv(csv, index=False)
    res = CliRunner().invoke(cli, ["score", str(raw_session), "--truth", str(csv), "--json"])
    s_csv = json.loads(res.stdout.strip().splitlines()[-1])
    assert s_csv["mota"] == pytest.approx(s["mota"]) and s_csv["idf1"] == pytest.approx(s["idf1"])
    res = CliRunner().invoke(cli, ["score", str(raw_session), "--truth", str(csv), "--gate", "0.05", "--json"])
    assert json.loads(res.stdout.strip().splitlines()[-1])["mota"] < s["mota"]
    assert len(observed_truth(truth, Session(raw_session).read_visibility())) < len(truth)  # not everyone is seen


def test_score_without_truth_and_with_a_bad_truth_table_is_a_clear_error(raw_session: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,id,x\n1,2,3\n")
    res = CliRunner().invoke(cli, ["score", str(raw_session), "--truth", str(bad)])
    assert res.exit_code == 2 and res.stdout == ""
    assert res.stderr.strip() == f"fipp: error: {bad}: truth table lacks column(s) y (wants t,id,x,y)"
    res = CliRunner().invoke(cli, ["score", str(raw_session), "--truth-topic", "/nope"])
    assert res.exit_code == 2 and "no ground-truth track topic" in res.stderr


def test_info_says_where_the_people_would_come_from(raw_recording: Path) -> None:
    res = CliRunner().invoke(cli, ["info", str(raw_recording)])
    assert res.exit_code == 0
    assert "people    clouds: /velodyne_points  (people detected in point clouds: no tracker output" in res.stdout
    res = CliRunner().invoke(cli, ["info", str(raw_recording), "--tracker", "topic", "--json"])
    doc = json.loads(res.stdout)
    assert doc["tracker"] == "topic" and doc["people_topic"] == "/fipp/ground_truth"


def test_a_tracker_the_recording_cannot_feed_is_refused(raw_recording: Path, tmp_path: Path) -> None:
    res = CliRunner().invoke(cli, ["ingest", str(raw_recording), "-o", str(tmp_path / "s"), "--tracker", "scan"])
    assert res.exit_code == 2
    assert res.stderr.startswith(f"fipp: error: {raw_recording}: --tracker scan needs a sensor_msgs/LaserScan topic")
    assert not (tmp_path / "s").exists()


def _laser_recording(path: Path, spec: LegSpec, with_tf: bool) -> pd.DataFrame:
    """A ROS1 bag of 2D laser scans of a leg world (frame ``laser``), with or without tf."""
    scans, truth = leg_world(spec)
    with RecordingWriter(path, "bag") as w:
        T = w.types
        for k, s in enumerate(scans):
            ns = T0 + int(round(s.t * 1e9))
            if with_tf:
                x, y, yaw = s.sensor_pose
                q = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))
                tr = T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.3),
                                                      rotation=q)
                ts = T["geometry_msgs/msg/TransformStamped"](header=w.header(ns, "odom"), child_frame_id="laser",
                                                             transform=tr)
                w.write("/tf", "tf2_msgs/msg/TFMessage", ns, T["tf2_msgs/msg/TFMessage"](transforms=[ts]))
            msg = T["sensor_msgs/msg/LaserScan"](
                header=w.header(ns, "laser", k), angle_min=float(s.angle_min),
                angle_max=float(s.angle_min + s.angle_increment * (len(s.ranges) - 1)),
                angle_increment=float(s.angle_increment), time_increment=0.0, scan_time=1.0 / spec.rate_hz,
                range_min=float(s.range_min), range_max=float(s.range_max),
                ranges=np.asarray(s.ranges, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))
            w.write("/scan", "sensor_msgs/msg/LaserScan", ns, msg)
    truth = truth.copy()
    truth["t"] = (T0 + np.round(truth["t"].to_numpy() * 1e9).astype(np.int64)) / 1e9  # the stamps as written
    return truth


@pytest.mark.parametrize("with_tf", [False, True])
def test_a_2d_laser_recording_gives_walking_tracks_by_the_rules(tmp_path: Path, with_tf: bool) -> None:
    """The leg-pair world's targets are the rules' (the learned default is tested on real scans,
    tests/detect/test_laser_real.py)."""
    spec = LegSpec(people=8, seconds=6.0, motion="moving" if with_tf else "static", seed=41)
    truth = _laser_recording(tmp_path / "laser.bag", spec, with_tf)
    rules = tmp_path / "rules.yaml"
    rules.write_text("detect:\n  laser:\n    classifier: rules\n")
    res = CliRunner().invoke(cli, ["ingest", str(tmp_path / "laser.bag"), "-o", str(tmp_path / "s"),
                                   "--config", str(rules)])
    assert res.exit_code == 0, res.output
    if with_tf:
        assert "no tf" not in res.stderr
    else:  # a stationary sensor without tf: the people stay in its frame, and fipp says so
        assert "the recording has no tf or odometry: people detected in /scan stay in the sensor's frame 'laser'" \
            in res.stderr
    session = Session(tmp_path / "s")
    info = session.info
    assert info.detection is not None and info.detection["kind"] == "scan"
    assert info.fixed_frame == ("odom" if with_tf else "laser")
    tracks = session.read_tracks().table
    length = tracks.groupby("id")["t"].agg(lambda t: t.max() - t.min())
    speed = np.hypot(tracks["vx"], tracks["vy"]).groupby(tracks["id"]).median()
    assert (length >= 2.0).sum() >= 4  # several seconds long ...
    assert speed[length >= 2.0].between(0.4, 2.0).all()  # ... at walking speeds
    from fipp_cli.detect import score_tracks

    s = score_tracks(tracks, truth)
    assert s.mota >= 0.80 and s.idf1 >= 0.75 and s.motp_m <= 0.15, s  # the moving-sensor targets
