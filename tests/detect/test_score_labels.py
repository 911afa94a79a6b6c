"""``fipp score --truth LABELS``: tracks against leg labels, counted only at the labelled scans
(a track at an unlabelled scan is no false positive; one at a scan labelled with nobody is)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.recordings.writers import RecordingWriter
from tests.cliutil import assert_one_line_error

from .test_labels import write_label_bag

T0 = 1_700_000_000_000_000_000
FRAMES = 10
SCORE_ATOL = 1e-9  # scores are ratios of small counts worked out by hand


#: labelled scans 0, 2, 4, 6 hold person 1's two legs; scan 8 is labelled with nobody
LABELLED = [0, 2, 4, 6, 8]
LEGS = [[(0.85, 0.0), (1.15, 0.0)]] * 4 + [[]]


def _ns(k: int) -> int:
    return T0 + k * 100_000_000


def _track_bag(path: Path, labels: bool = False) -> None:
    """A tracker's output without tf (frame ``laser``): person 1 stands at (1, 0) in every frame,
    person 2 at (5, 0) in the odd frames only; ``labels``: with a stamped PoseArray ``/labels`` of
    :data:`LEGS` at the :data:`LABELLED` frames."""
    with RecordingWriter(path, "bag") as w:
        T = w.types

        def track(i: int, x: float) -> object:
            return T["hdl_people_tracking/msg/Track"](
                id=i, age=0.0, pos=T["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0),
                vel=T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0), pos_cov=np.zeros(9), vel_cov=np.zeros(9),
                associated=[])

        for k in range(FRAMES):
            tracks = [track(1, 1.0)] + ([track(2, 5.0)] if k % 2 else [])
            msg = T["hdl_people_tracking/msg/TrackArray"](header=w.header(_ns(k), "laser"), tracks=tracks)
            w.write("/tracks", "hdl_people_tracking/msg/TrackArray", _ns(k), msg)
            if labels and k in LABELLED:
                poses = [T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                                     orientation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1))
                         for x, y in LEGS[LABELLED.index(k)]]
                w.write("/labels", "geometry_msgs/msg/PoseArray", _ns(k),
                        T["geometry_msgs/msg/PoseArray"](header=w.header(_ns(k), "laser"), poses=poses))


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("lab")
    _track_bag(root / "tracks.bag")
    res = CliRunner().invoke(cli, ["ingest", str(root / "tracks.bag"), "-o", str(root / "s"), "--json"])
    assert res.exit_code == 0, res.output
    return root / "s"


def _score(session: Path, *args: str) -> dict[str, object]:
    res = CliRunner().invoke(cli, ["score", str(session), *args, "--json"])
    assert res.exit_code == 0, res.output
    out: dict[str, object] = json.loads(res.stdout)
    return out


def test_scored_only_at_labelled_scans(session: Path, tmp_path: Path) -> None:
    bag = tmp_path / "labels.bag"
    write_label_bag(bag, [_ns(k) for k in LABELLED], LEGS)
    s = _score(session, "--truth", str(bag))
    # person 1 is matched at scans 0-6; its track at the empty scan 8 is a false positive; person 2's
    # track (odd scans only) and person 1's at odd scans are not counted
    assert s["truth_kind"] == "labels" and s["label_topic"] == "/leg_cluster_positions"
    assert s["labelled_scans"] == 5 and s["labelled_scans_empty"] == 1 and s["labelled_legs"] == 8
    assert s["frames"] == 5 and s["truth_objects"] == 4
    assert s["false_positives"] == 1 and s["misses"] == 0 and s["id_switches"] == 0
    assert s["mota"] == pytest.approx(1 - 1 / 4, abs=SCORE_ATOL)
    assert s["motp_m"] == pytest.approx(0.0, abs=1e-6)  # the midpoint of the legs is the track
    assert s["track_rows_left_out"] == 10  # person 1 at 5 odd scans, person 2 at 5 odd scans
    assert s["pairing"] == {"pair_max_m": 0.75, "link_gate_m": 1.0, "link_max_gap_s": 1.0}
    doc = json.loads((session / "track_scores.json").read_text())
    assert doc["truth_kind"] == "labels" and doc["mota"] == s["mota"]
    text = CliRunner().invoke(cli, ["score", str(session), "--truth", str(bag)])
    assert text.exit_code == 0, text.output
    assert "8 legs in 5 labelled scans (1 with nobody)" in text.stdout and "MOTA     0.750" in text.stdout


def test_a_csv_of_legs_is_labels_and_one_with_ids_stays_people(session: Path, tmp_path: Path) -> None:
    legs = tmp_path / "legs.csv"
    rows = [f"{_ns(k) / 1e9:.9f},{x},{y}" for k, leg in zip(LABELLED, LEGS, strict=True) for x, y in leg]
    legs.write_text("t,x,y\n" + "\n".join(rows) + "\n")
    s = _score(session, "--truth", str(legs))
    # a CSV cannot say a scan was labelled with nobody: scans 0-6 only, no false positive
    assert s["truth_kind"] == "labels" and s["labelled_scans"] == 4 and s["false_positives"] == 0
    assert s["mota"] == pytest.approx(1.0, abs=SCORE_ATOL)
    people = tmp_path / "people.csv"
    people.write_text("t,id,x,y\n" + "\n".join(f"{_ns(k) / 1e9:.9f},1,1.0,0.0" for k in range(FRAMES)) + "\n")
    s = _score(session, "--truth", str(people))
    assert s["truth_kind"] == "tracks" and s["false_positives"] == 5  # person 2, counted in every frame


def test_labels_matching_no_scan_are_a_one_line_error(session: Path, tmp_path: Path) -> None:
    bag = tmp_path / "other.bag"
    write_label_bag(bag, [_ns(k) + 50_000_000 for k in LABELLED], LEGS)  # halfway between the scans
    res = CliRunner().invoke(cli, ["score", str(session), "--truth", str(bag)])
    assert_one_line_error(res, 2, str(bag), "5 of 5 labelled scans match no scan within 0.1 ms")


def test_a_label_topic_that_is_no_pose_array_is_a_one_line_error(session: Path, tmp_path: Path) -> None:
    bag = tmp_path / "labels.bag"
    write_label_bag(bag, [_ns(k) for k in LABELLED], LEGS)
    res = CliRunner().invoke(cli, ["score", str(session), "--truth", str(bag), "--truth-topic", "/training_scan"])
    assert_one_line_error(res, 2, str(bag), "/training_scan is a sensor_msgs/msg/LaserScan, not a "
                                            "geometry_msgs/msg/PoseArray")


def test_labels_in_another_frame_without_tf_are_refused(session: Path, tmp_path: Path) -> None:
    bag = tmp_path / "labels.bag"
    write_label_bag(bag, [_ns(k) for k in LABELLED], LEGS, frame="base_link")
    res = CliRunner().invoke(cli, ["score", str(session), "--truth", str(bag)])
    assert_one_line_error(res, 2, "labels of /leg_cluster_positions are in frame 'base_link', the session's fixed "
                                  "frame is 'laser'", "no recording read has tf")


def test_labels_in_another_frame_are_placed_through_the_tf_of_their_recording(session: Path, tmp_path: Path) -> None:
    bag = tmp_path / "labels.bag"
    legs = [[(x - 0.5, y) for x, y in leg] for leg in LEGS]  # base_link sits 0.5 m ahead of the laser
    write_label_bag(bag, [_ns(k) for k in LABELLED], legs, frame="base_link", static_tf=("laser", "base_link", 0.5))
    s = _score(session, "--truth", str(bag))
    assert s["false_positives"] == 1 and s["misses"] == 0 and s["motp_m"] == pytest.approx(0.0, abs=1e-6)


def test_a_zero_stamp_count_mismatch_is_a_one_line_error(session: Path, tmp_path: Path) -> None:
    bag = tmp_path / "labels.bag"
    write_label_bag(bag, [_ns(k) for k in LABELLED], LEGS, extra_scans=2)
    res = CliRunner().invoke(cli, ["score", str(session), "--truth", str(bag)])
    assert_one_line_error(res, 2, str(bag), "but /training_scan has 7 scans")


def test_a_table_that_is_neither_people_nor_legs_says_both_forms(session: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n1,2\n")
    res = CliRunner().invoke(cli, ["score", str(session), "--truth", str(bad)])
    assert_one_line_error(res, 2, str(bad), "lacks column(s) y (wants t,id,x,y of people or t,x,y of legs)")


def test_a_recording_of_tracks_as_truth_and_labels_in_the_sessions_own_recording(session: Path,
                                                                                  tmp_path: Path) -> None:
    own = Path(json.loads((session / "session.json").read_text())["source"]["path"])
    s = _score(session, "--truth", str(own), "--truth-topic", "/tracks")  # a track topic: truth of people
    assert s["truth_kind"] == "tracks" and s["mota"] == pytest.approx(1.0, abs=SCORE_ATOL)
    res = CliRunner().invoke(cli, ["score", str(session), "--truth", str(own)])  # nothing to take as truth
    assert_one_line_error(res, 2, str(own), "neither a ground-truth track topic", "PoseArray label topic")
    # labels with their own stamps, in the recording the session was ingested from, named by topic
    both = tmp_path / "both.bag"
    _track_bag(both, labels=True)
    res = CliRunner().invoke(cli, ["ingest", str(both), "-o", str(tmp_path / "s2"), "--json"])
    assert res.exit_code == 0, res.output
    s = _score(tmp_path / "s2", "--truth-topic", "/labels")
    assert s["truth_kind"] == "labels" and s["labelled_scans"] == 5 and s["false_positives"] == 1
