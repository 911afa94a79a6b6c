"""The learned 2D default on real scans: leg_tracker's labelled Hokuyo recordings in sample_data/laser/.

These recordings are among the packaged model's training data (every labelled bag is), so these
tests guard the whole pipeline (segments, classifier, occupancy, pairing, tracking, scoring at
labelled scans) against regressions; the held-out numbers (trained on the other session) are
``benchmarks/bench_detect.py --real``'s and docs/detection.md's. The thresholds are the issue's
targets, not measured values."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.session import Session

DATA = Path(__file__).resolve().parents[2] / "sample_data" / "laser"


def test_the_labelled_walker_is_tracked_at_the_targets(tmp_path: Path) -> None:
    out = tmp_path / "p2"
    res = CliRunner().invoke(cli, ["score", str(DATA / "positive_2.bag"), "-o", str(out), "--truth",
                                   str(DATA / "positive_2_extracted.bag"), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert doc["truth_kind"] == "labels" and doc["labelled_scans"] == 83
    assert doc["mota"] >= 0.6 and doc["recall"] >= 0.8, doc  # issue 20's targets at a 0.5 m gate
    model = Session(out).info.detection["model"]
    assert model["feature_set"] == "laser-segment/2" and model["file"] == "packaged"
    res = CliRunner().invoke(cli, ["report", str(out)])
    assert res.exit_code == 0, res.output
    page = (out / "report.md").read_text()
    assert f"Classifier: {model['name']}" in page  # the report names the model used ...
    assert "Tracks against /leg_cluster_positions" in page  # ... and keeps the scores against the labels


def test_nobody_is_invented_in_furniture_while_the_robot_drives(tmp_path: Path) -> None:
    """30 s of a robot driving through rooms with nobody in them (no odometry): at most 5 invented
    people per minute (tracks lasting 1 s or more), and a warning that the sensor moves without odometry."""
    res = CliRunner().invoke(cli, ["ingest", str(DATA / "negative_2_rear_30s.bag"), "-o", str(tmp_path / "n")])
    if res.exit_code == 2:  # nobody tracked at all: the best answer, said as an error naming the topic
        assert "no person was tracked" in res.stderr
        return
    assert res.exit_code == 0, res.output
    tracks: pd.DataFrame = Session(tmp_path / "n").read_tracks().table
    life = tracks.groupby("id")["t"].agg(lambda t: t.max() - t.min())
    assert (life >= 1.0).sum() <= 2  # 5 per minute over 30 s
    assert "odometry" in res.stderr
