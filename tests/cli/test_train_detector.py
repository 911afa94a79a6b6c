"""``fipp train-detector`` end to end on tiny bags made here (leg_tracker's layout: a LaserScan copy of
each labelled scan and a PoseArray of legs with zero stamps; a bag with nobody in it), the model it
writes used by ``fipp ingest --detector-model`` and named in session.json, and one-line refusals."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result

from fipp_cli.cli.main import cli
from fipp_cli.detect.laser_features import FEATURE_SET, FEATURES
from fipp_cli.detect.model import load_model
from fipp_cli.recordings.writers import RecordingWriter
from tests.cliutil import assert_one_line_error
from tests.detect.test_train import ANGLE_INC, ANGLE_MIN, BEAMS, LEG_RADIUS_M, RANGE_MAX_M, person_legs, ray_ranges

T0 = 1_700_000_000_000_000_000
SCANS = 60  # 4 Hz over 15 s: three 5 s blocks per recording
DT_NS = 250_000_000


def room(k: int) -> list[tuple[float, float, float, float]]:
    """Walls, a cupboard's corner and a door frame; the room drifts a little from scan to scan."""
    s = 0.02 * np.sin(0.3 * k)
    return [(6.0 + s, -4.0, 6.0 + s, 4.0), (0.5, 4.0, 6.0, 4.0), (0.5, -4.0, 6.0, -4.0),
            (4.0, 1.5, 4.6, 1.5), (4.0, 1.5, 4.0, 2.4), (3.2, -3.0, 3.2, -2.2)]


def write_scan(w: RecordingWriter, topic: str, ns: int, frame: str, ranges: np.ndarray, seq: int) -> None:
    T = w.types
    r = np.where(np.isfinite(ranges), ranges, np.inf).astype(np.float32)
    scan = T["sensor_msgs/msg/LaserScan"](
        header=w.header(ns, frame, seq), angle_min=ANGLE_MIN, angle_max=ANGLE_MIN + ANGLE_INC * (BEAMS - 1),
        angle_increment=ANGLE_INC, time_increment=0.0, scan_time=0.25, range_min=0.05, range_max=RANGE_MAX_M,
        ranges=r, intensities=np.zeros(0, dtype=np.float32))
    w.write(topic, "sensor_msgs/msg/LaserScan", ns + 1000, scan)


def write_positive(path: Path, label_offset: tuple[float, float] = (0.0, 0.0)) -> list[list[tuple[float, float]]]:
    """A person walking through the room, every scan labelled (legs in the laser's frame, zero
    stamps, as leg_tracker writes them); returns the labels."""
    labels = []
    with RecordingWriter(path, "bag") as w:
        T = w.types
        for k in range(SCANS):
            ns = T0 + k * DT_NS
            legs = person_legs(k, SCANS)
            circles = [(x, y, LEG_RADIUS_M) for x, y in legs] + [(1.5, -3.0, 0.25)]  # and a bin
            write_scan(w, "/training_scan", ns, "laser", ray_ranges(circles, room(k), 0.004, seed=k), k)
            shown = [(x + label_offset[0], y + label_offset[1]) for x, y in legs]
            poses = [T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                                 orientation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1))
                     for x, y in shown]
            w.write("/leg_cluster_positions", "geometry_msgs/msg/PoseArray", ns + 2000,
                    T["geometry_msgs/msg/PoseArray"](header=w.header(0, "laser"), poses=poses))
            labels.append(shown)
    return labels


def write_negative(path: Path, topic: str = "/scan") -> None:
    """The room with bins and no people."""
    with RecordingWriter(path, "bag") as w:
        for k in range(SCANS):
            circles = [(2.0 + 0.01 * k, 1.0, 0.3), (3.0, -1.0, 0.22)]
            write_scan(w, topic, T0 + k * DT_NS, "laser", ray_ranges(circles, room(k + 7), 0.004, seed=100 + k), k)


def run(*args: str | Path) -> Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("bags")
    write_positive(d / "positive_extracted.bag")
    write_negative(d / "negative.bag")
    return {"pos": d / "positive_extracted.bag", "neg": d / "negative.bag", "dir": d}


@pytest.fixture(scope="module")
def trained(bags: dict[str, Path]) -> tuple[Path, dict[str, object]]:
    out = bags["dir"] / "models" / "legs.npz"
    res = run("train-detector", "--positive", bags["pos"], "--negative", bags["neg"], "-o", out, "--folds", "3",
              "--json")
    assert res.exit_code == 0, res.output
    return out, json.loads(res.stdout)


def test_trains_a_model_that_scores_well_and_records_its_provenance(trained: tuple[Path, dict], bags: dict) -> None:
    out, doc = trained
    cv = doc["cross_validation"]
    # precision high at the threshold that keeps train.RECALL_TARGET (0.8) of the legs out of fold
    assert cv["folds"] == 3 and cv["precision"] > 0.9 and cv["recall"] >= 0.8 and cv["average_precision"] > 0.9
    assert cv["positives"] >= 1.8 * SCANS  # nearly every labelled leg found its segment
    recs = {r["kind"]: r for r in doc["recordings"]}
    assert recs["positive"]["path"] == str(bags["pos"]) and recs["positive"]["topic"] == "/training_scan"
    assert recs["positive"]["labelled_scans"] == SCANS and recs["positive"]["label_topic"] == "/leg_cluster_positions"
    assert recs["negative"]["positives"] == 0 and recs["negative"]["negatives"] >= 3 * SCANS
    model = load_model(out, FEATURE_SET, FEATURES)
    assert doc["model"]["sha256"] == model.digest and doc["model"]["name"] == model.name
    assert model.threshold == pytest.approx(cv["threshold"], abs=1e-4)  # the JSON rounds to 4 places
    assert model.provenance["trained_with"] == "fipp train-detector"
    assert model.provenance["settings"]["feature_set"] == FEATURE_SET
    assert all(len(r["sha256"]) == 16 for r in model.provenance["recordings"])  # each file's digest (session.file_hash)
    assert sorted(p.name for p in out.parent.iterdir()) == ["legs.npz"]  # no temporary file left


def test_text_output_names_the_scores_and_each_recording(bags: dict[str, Path], tmp_path: Path) -> None:
    res = run("train-detector", "--positive", bags["pos"], "--negative", bags["neg"], "-o", tmp_path / "m.npz",
              "--folds", "2", "--classifier", "gradient_boosting", "--threshold", "0.5")
    assert res.exit_code == 0, res.output
    text = res.stdout
    for part in ("gradient_boosting", "precision", "recall", "F1", "average precision", "threshold 0.500",
                 str(bags["pos"]), str(bags["neg"]), "labelled scans"):
        assert part in text, part
    assert load_model(tmp_path / "m.npz").kind == "gradient_boosting"


def test_ingest_uses_the_model_and_session_json_names_it(trained: tuple[Path, dict], bags: dict,
                                                         tmp_path: Path) -> None:
    out, doc = trained
    session = tmp_path / "s"
    res = run("ingest", bags["pos"], "--tracker", "scan", "--detector-model", out, "-o", session, "--json")
    assert res.exit_code == 0, res.output
    info = json.loads((session / "session.json").read_text())
    assert info["config"]["detect"]["model_path"] == str(out.absolute())
    used = info["detection"]["model"]
    assert used["sha256"] == doc["model"]["sha256"] and used["file"] == str(out.absolute())
    assert json.loads(res.stdout)["detection"]["model"]["name"] == doc["model"]["name"]
    assert info["detection"]["person_detections"] > 0


def test_ingest_refuses_a_damaged_or_foreign_model(trained: tuple[Path, dict], bags: dict, tmp_path: Path) -> None:
    out, _ = trained
    cut = tmp_path / "cut.npz"
    cut.write_bytes(out.read_bytes()[:1000])
    res = run("ingest", bags["pos"], "--tracker", "scan", "--detector-model", cut, "-o", tmp_path / "s1")
    assert res.exit_code == 2 and f"fipp: error: {cut}: damaged" in res.stderr, res.output
    assert "Traceback" not in res.output
    a = dict(np.load(out, allow_pickle=False))
    doc = json.loads(a["header"].tobytes())
    doc["feature_set"] = "cloud-cluster/1"
    a["header"] = np.frombuffer(json.dumps(doc).encode(), dtype=np.uint8)
    cloud = tmp_path / "cloud.npz"
    np.savez(cloud, **a)
    res = run("ingest", bags["pos"], "--tracker", "scan", "--detector-model", cloud, "-o", tmp_path / "s2")
    assert res.exit_code == 2 and "cloud-cluster/1 (3D point clouds)" in res.stderr, res.output
    res = run("ingest", bags["pos"], "--detector-model", tmp_path / "absent.npz", "-o", tmp_path / "s3")
    assert_one_line_error(res, 2, "--detector-model", "does not exist")


def test_labels_from_a_csv_per_positive(bags: dict[str, Path], tmp_path: Path) -> None:
    legs = write_positive(tmp_path / "p.bag")
    rows = [f"{(T0 + k * DT_NS) / 1e9:.9f},{x},{y}" for k, ls in enumerate(legs) for x, y in ls]
    csv = tmp_path / "legs.csv"
    csv.write_text("t,x,y\n" + "\n".join(rows) + "\n")
    res = run("train-detector", "--positive", tmp_path / "p.bag", "--labels", csv, "--negative", bags["neg"],
              "-o", tmp_path / "m.npz", "--folds", "2", "--json")
    assert res.exit_code == 0, res.output
    pos = next(r for r in json.loads(res.stdout)["recordings"] if r["kind"] == "positive")
    assert pos["labels"] == str(csv) and pos["labelled_scans"] == SCANS and pos["positives"] >= 1.8 * SCANS


def refuse(args: Sequence[str | Path], *parts: str, out: Path | None = None) -> None:
    res = run("train-detector", *args)
    assert_one_line_error(res, 2, *parts)
    assert "Traceback" not in res.stderr
    if out is not None:
        assert not out.exists()


def test_bad_input_is_refused_in_one_line(bags: dict[str, Path], tmp_path: Path) -> None:
    pos, neg, out = bags["pos"], bags["neg"], tmp_path / "m.npz"
    refuse(["--positive", pos, "--labels", "/training_scan", "--negative", neg, "-o", out],
           str(pos), "/training_scan is a sensor_msgs/msg/LaserScan, not a geometry_msgs/msg/PoseArray", out=out)
    refuse(["--positive", pos, "--labels", "/nope", "--negative", neg, "-o", out], str(pos), "no label topic /nope",
           out=out)
    late = tmp_path / "late.csv"
    late.write_text("t,x,y\n5.0,1.0,0.0\n")
    refuse(["--positive", pos, "--labels", late, "--negative", neg, "-o", out], str(late), "match no scan", out=out)
    far = tmp_path / "far_extracted.bag"
    write_positive(far, label_offset=(-1.5, 0.0))  # every label 1.5 m in front of its leg: no segment at it
    refuse(["--positive", far, "--negative", neg, "-o", out], str(far), "none of the", "labelled legs", out=out)
    refuse(["--negative", neg, "-o", out], "Missing option '--positive'", out=out)
    refuse(["--positive", pos, "-o", out], "Missing option '--negative'", out=out)
    refuse(["--positive", pos, "--negative", pos, "-o", out], "given both as --positive and as --negative", out=out)
    refuse(["--positive", pos, "--negative", tmp_path / "absent.bag", "-o", out], "absent.bag", out=out)
    no_scan = tmp_path / "no_scan.bag"
    with RecordingWriter(no_scan, "bag") as w:
        T = w.types
        w.write("/leg_cluster_positions", "geometry_msgs/msg/PoseArray", T0,
                T["geometry_msgs/msg/PoseArray"](header=w.header(T0, "laser"), poses=[]))
    refuse(["--positive", pos, "--negative", no_scan, "-o", out], str(no_scan), "no sensor_msgs/msg/LaserScan topic",
           out=out)
    refuse(["--positive", pos, "--negative", neg, "-o", tmp_path], str(tmp_path), "is a folder")
    refuse(["--positive", pos, "--negative", neg, "-o", out, "--threshold", "1.5"], "--threshold 1.5", out=out)
    refuse(["--positive", pos, "--negative", neg, "-o", out, "--folds", "1"], "--folds 1", out=out)
    refuse(["--positive", pos, "--positive", far, "--labels", "a.csv", "--negative", neg, "-o", out],
           "--labels given 1 times for 2 --positive", out=out)
    refuse(["--positive", pos, "--negative", neg, "-o", out, "--kind", "clouds"], "--kind clouds", out=out)


def test_help_explains_with_an_example() -> None:
    res = run("train-detector", "--help")
    assert res.exit_code == 0
    for part in ("--positive", "--negative", "--labels", "positive_2_extracted.bag", "negative_2.bag",
                 "--detector-model"):
        assert part in res.output, part
    assert "train-detector" in run("--help").output
    assert "--detector-model" in run("ingest", "--help").output and "--detector-model" in run("run", "--help").output


def test_a_changed_detector_model_makes_the_ingest_stage_stale() -> None:
    from fipp_cli.config import config_from_dict
    from fipp_cli.stages import STAGES, settings_hash

    ingest = next(s for s in STAGES if s.name == "ingest")
    a = config_from_dict({"detect": {"model_path": "/models/a.npz"}}).to_dict()
    b = config_from_dict({"detect": {"model_path": "/models/b.npz"}}).to_dict()
    assert settings_hash(a, ingest.settings) != settings_hash(b, ingest.settings)
