"""``fipp train-detector --kind clouds`` end to end on tiny raw-LiDAR recordings made here (fipp simulate
with clutter, a static sensor; a recording with clutter and nobody in it): the model file, its
cross-validated numbers, ``fipp ingest --tracker clouds --detector-model`` using it, and one-line refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner, Result

from fipp_cli.cli.main import cli
from fipp_cli.config import config_from_dict
from fipp_cli.detect.cloud_features import FEATURE_SET, FEATURES
from fipp_cli.detect.model import load_model
from fipp_cli.detect.truth import truth_from_recording
from fipp_cli.recordings.pointcloud import array_to_cloud
from fipp_cli.recordings.writers import RecordingWriter
from fipp_cli.sim.simulate import _tf, sensed_frames, simulate
from tests.cliutil import assert_one_line_error

CLOUDS = 40  # 8 s at 5 Hz: two 5 s blocks per recording


def _world(seed: int, pedestrians: int, clutter: int) -> dict[str, object]:
    return {"simulate": {"format": "mcap", "duration_s": 8.0, "seed": seed, "crowd": {"pedestrians": pedestrians},
                         "robot": {"motion": "static"}, "lidar": {"max_range_m": 10.0, "cloud_rate_hz": 5.0},
                         "tracker": {"output": False}, "clutter": {"count": clutter}}}


def write_empty(path: Path, seed: int) -> None:
    """A static LiDAR in a world of clutter with nobody in it: the simulator's clouds (it needs one
    pedestrian) with every point within 0.8 m of that pedestrian removed, in the sensor's frame,
    placed by one static map -> velodyne transform."""
    frames, _ = sensed_frames(config_from_dict(_world(seed, 1, 12)).simulate)
    x, y, z, yaw = frames[0].sensor_pose
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    t0 = 1_700_000_000_000_000_000
    with RecordingWriter(path, "mcap") as w:
        w.write("/tf_static", "tf2_msgs/msg/TFMessage", t0, _tf(w, t0, "map", "velodyne", (x, y, z), yaw))
        for k, f in enumerate(frames):
            p = f.points.astype(np.float64)
            near = np.hypot(p[:, None, 0] - f.xy[None, :, 0], p[:, None, 1] - f.xy[None, :, 1]).min(axis=1) < 0.8
            local = (p[~near] - np.array([x, y, z])) @ R  # map -> velodyne
            ns = t0 + int(round(f.t * 1e9))
            w.write("/velodyne_points", "sensor_msgs/msg/PointCloud2", ns,
                    array_to_cloud(w.types, w.header(ns, "velodyne", k), local))


def run(*args: str | Path) -> Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def recs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("clouds")
    simulate(config_from_dict(_world(3, 8, 10)).simulate, d / "crowd.mcap")
    write_empty(d / "empty.mcap", 4)
    return {"pos": d / "crowd.mcap", "neg": d / "empty.mcap", "dir": d}


@pytest.fixture(scope="module")
def trained(recs: dict[str, Path]) -> tuple[Path, dict]:
    out = recs["dir"] / "models" / "people.npz"
    res = run("train-detector", "--kind", "clouds", "--positive", recs["pos"], "--negative", recs["neg"], "-o", out,
              "--folds", "2", "--json")
    assert res.exit_code == 0, res.output
    return out, json.loads(res.stdout)


def test_trains_a_cloud_model_with_cross_validated_numbers_and_provenance(trained: tuple[Path, dict],
                                                                          recs: dict[str, Path]) -> None:
    out, doc = trained
    assert doc["kind"] == "clouds" and doc["feature_set"] == FEATURE_SET
    cv = doc["cross_validation"]
    assert cv["folds"] == 2 and cv["positives"] >= 2 * CLOUDS and cv["negatives"] >= 2 * CLOUDS
    assert cv["recall"] >= 0.985 - 1e-9  # the threshold keeps CLOUD_RECALL_TARGET of the people out of fold
    assert cv["average_precision"] > 0.8 and 0.0 < cv["precision"] <= 1.0
    recs_by = {r["kind"]: r for r in doc["recordings"]}
    pos, neg = recs_by["positive"], recs_by["negative"]
    assert pos["path"] == str(recs["pos"]) and pos["topic"] == "/velodyne_points" and pos["fixed_frame"] == "map"
    assert pos["truth_topic"] == "/fipp/ground_truth" and pos["scans"] == pos["labelled_scans"] == CLOUDS
    assert neg["positives"] == 0 and neg["negatives"] > 0 and neg["scans"] == CLOUDS
    assert neg["without_background_only"] > 0  # static clutter is learned although the background hides it
    model = load_model(out, FEATURE_SET, FEATURES)  # the feature set and features this fipp computes
    assert model.feature_set == FEATURE_SET and doc["model"]["sha256"] == model.digest
    assert model.threshold == pytest.approx(cv["threshold"], abs=1e-4)  # the JSON rounds to 4 places
    assert model.provenance["trained_with"] == "fipp train-detector --kind clouds"
    assert model.provenance["settings"]["feature_set"] == FEATURE_SET
    assert [r["kind"] for r in model.provenance["recordings"]] == ["positive", "negative"]
    assert sorted(p.name for p in out.parent.iterdir()) == ["people.npz"]  # no temporary file left


def test_text_output_names_the_recordings_and_the_scores(recs: dict[str, Path], tmp_path: Path) -> None:
    res = run("train-detector", "--kind", "clouds", "--positive", recs["pos"], "-o", tmp_path / "m.npz",
              "--folds", "2", "--classifier", "gradient_boosting", "--threshold", "0.5")
    assert res.exit_code == 0, res.output
    for part in ("gradient_boosting", "people", "clutter", "labelled clouds", "precision", "recall",
                 "threshold 0.500", str(recs["pos"])):
        assert part in res.stdout, part
    assert load_model(tmp_path / "m.npz").kind == "gradient_boosting"


def _ingest(recording: Path, out: Path, *extra: str | Path) -> dict:
    res = run("ingest", recording, "--tracker", "clouds", "-o", out, *extra)
    assert res.exit_code == 0, res.output
    info: dict = json.loads((out / "session.json").read_text())
    return info


def test_ingest_uses_the_trained_model(trained: tuple[Path, dict], recs: dict[str, Path], tmp_path: Path) -> None:
    out, _ = trained
    info = _ingest(recs["pos"], tmp_path / "s", "--detector-model", out)
    assert info["config"]["detect"]["model_path"] == str(out.absolute())
    assert info["detection"]["person_detections"] > 0
    mine = pd.read_parquet(tmp_path / "s" / "detections.parquet")
    _ingest(recs["pos"], tmp_path / "p")  # the packaged model
    packaged = pd.read_parquet(tmp_path / "p" / "detections.parquet")
    assert len(mine) == len(packaged)  # the same clusters ...
    assert not np.allclose(mine["score"], packaged["score"], atol=1e-6)  # ... scored by another model


def test_session_json_names_the_cloud_model(trained: tuple[Path, dict], recs: dict[str, Path],
                                            tmp_path: Path) -> None:
    out, doc = trained
    used = _ingest(recs["pos"], tmp_path / "s", "--detector-model", out)["detection"]["model"]
    assert used is not None and used["sha256"] == doc["model"]["sha256"] and used["file"] == str(out.absolute())


def test_truth_from_a_csv_gives_the_same_samples_as_the_topic(trained: tuple[Path, dict], recs: dict[str, Path],
                                                              tmp_path: Path) -> None:
    _, doc = trained
    truth, _ = truth_from_recording(recs["pos"], "map")
    csv = tmp_path / "people.csv"
    truth.to_csv(csv, index=False, float_format="%.9f")
    res = run("train-detector", "--kind", "clouds", "--positive", recs["pos"], "--truth", csv, "--negative",
              recs["neg"], "-o", tmp_path / "m.npz", "--folds", "2", "--json")
    assert res.exit_code == 0, res.output
    pos = next(r for r in json.loads(res.stdout)["recordings"] if r["kind"] == "positive")
    want = next(r for r in doc["recordings"] if r["kind"] == "positive")
    assert pos["truth"] == str(csv) and pos["truth_topic"] is None
    assert (pos["positives"], pos["negatives"]) == (want["positives"], want["negatives"])


def refuse(args: list[str | Path], *parts: str, out: Path | None = None) -> None:
    res = run("train-detector", *args)
    assert_one_line_error(res, 2, *parts)
    assert "Traceback" not in res.stderr
    if out is not None:
        assert not out.exists()


def test_bad_input_is_refused_in_one_line(recs: dict[str, Path], trained: tuple[Path, dict],
                                          tmp_path: Path) -> None:
    pos, neg, out = recs["pos"], recs["neg"], tmp_path / "m.npz"
    clouds = ["--kind", "clouds"]
    laser = tmp_path / "laser.bag"
    with RecordingWriter(laser, "bag") as w:
        T = w.types
        w.write("/scan", "sensor_msgs/msg/LaserScan", 1_000, T["sensor_msgs/msg/LaserScan"](
            header=w.header(1_000, "laser"), angle_min=-1.0, angle_max=1.0, angle_increment=0.5, time_increment=0.0,
            scan_time=0.1, range_min=0.1, range_max=10.0, ranges=np.ones(5, np.float32),
            intensities=np.zeros(0, np.float32)))
    refuse([*clouds, "--positive", laser, "-o", out], str(laser),
           "no point-cloud topic (PointCloud2, PointCloud, Livox CustomMsg)", out=out)
    refuse([*clouds, "--positive", neg, "-o", out], str(neg), "no ground-truth track topic", out=out)
    refuse([*clouds, "--positive", pos, "--truth-topic", "/velodyne_points", "-o", out], str(pos),
           "--truth-topic /velodyne_points is sensor_msgs/msg/PointCloud2, not a people-track topic", out=out)
    truth, _ = truth_from_recording(pos, "map")
    late = tmp_path / "late.csv"
    truth.assign(t=truth["t"] + 100.0).to_csv(late, index=False)
    refuse([*clouds, "--positive", pos, "--truth", late, "-o", out], str(late), "match none of the", out=out)
    far = tmp_path / "far.csv"
    truth.assign(x=truth["x"] + 50.0).to_csv(far, index=False, float_format="%.9f")
    refuse([*clouds, "--positive", pos, "--truth", far, "-o", out], str(far), "none of the reported clusters",
           out=out)
    short = tmp_path / "short.csv"
    truth[truth["t"] < truth["t"].min() + 4.0].to_csv(short, index=False, float_format="%.9f")
    refuse([*clouds, "--positive", pos, "--truth", short, "--negative", neg, "-o", out],
           "positive samples lie in 1 and the negative ones in", out=out)
    refuse([*clouds, "--positive", pos, "--truth", late, "--truth", far, "-o", out],
           "--truth given 2 times for 1 --positive", out=out)
    refuse([*clouds, "--positive", pos, "--labels", "/x", "-o", out], "--labels is for --kind scan", out=out)
    refuse([*clouds, "--positive", pos, "--truth", far, "--truth-topic", "/fipp/ground_truth", "-o", out],
           "--truth and --truth-topic", out=out)
    refuse(["--positive", pos, "--negative", neg, "--truth", far, "-o", out], "--truth is for --kind clouds",
           out=out)
    refuse([*clouds, "--positive", pos, "--negative", pos, "-o", out], "given both as --positive and as --negative",
           out=out)
    # a model of the other kind is refused by ingest, never replaced by the packaged one
    legs = Path(__file__).resolve().parents[2] / "fipp_cli" / "detect" / "models" / "laser_legs.npz"
    res = run("ingest", pos, "--tracker", "clouds", "--detector-model", legs, "-o", tmp_path / "s")
    assert_one_line_error(res, 2, str(legs), "laser-segment/2 (2D laser scans)", "3D point clouds")


def test_help_explains_clouds() -> None:
    res = run("train-detector", "--help")
    assert res.exit_code == 0
    for part in ("--kind", "clouds", "--truth", "--truth-topic", "--cloud-topic", "/fipp/ground_truth",
                 "--tracker clouds"):
        assert part in res.output, part
