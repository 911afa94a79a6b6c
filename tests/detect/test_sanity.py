"""Doubts about detected tracks (detect/sanity.py): a crowd gives none; short, standing, jumping
tracks and a moving sensor without tf each give theirs, with the right numbers; ingest warns and
records them in session.json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.detect.background import StaticMask
from fipp_cli.detect.sanity import SHORT_TRACK_S, Scene, people_per_second, scene_of_scans, track_doubts
from fipp_cli.detect.types import LaserScan2D

from .test_ingest_people import _laser_recording
from .world import LegSpec, leg_world

RATE = 10.0  # Hz of the synthetic tracks
SHARE_ATOL = 1e-9  # shares counted from integers: exact up to float rounding


def _tracks(spans: list[tuple[float, float]], speed: float, seed: int = 0) -> pd.DataFrame:
    """One track per (start, end) span (s), at ``RATE`` Hz, walking ``speed`` m/s in a random direction."""
    rng = np.random.default_rng(seed)
    parts = []
    for i, (t0, t1) in enumerate(spans):
        t = np.arange(t0, t1 + 1e-9, 1.0 / RATE)
        a = rng.uniform(0, 2 * np.pi)
        x0, y0 = rng.uniform(-10, 10, 2)
        x = x0 + speed * np.cos(a) * (t - t0) + rng.normal(0, 0.03, len(t))
        y = y0 + speed * np.sin(a) * (t - t0) + rng.normal(0, 0.03, len(t))
        parts.append(pd.DataFrame({"t": t, "id": i + 1, "x": x, "y": y, "vx": speed * np.cos(a),
                                   "vy": speed * np.sin(a)}))
    return pd.concat(parts, ignore_index=True).sort_values(["t", "id"]).reset_index(drop=True)


def _scans(seconds: float) -> np.ndarray:
    return np.arange(0.0, seconds + 1e-9, 1.0 / RATE)


def test_a_walking_crowd_gives_no_doubt() -> None:
    rng = np.random.default_rng(1)
    starts = rng.uniform(0, 30, 40)
    spans = [(float(s), float(min(s + rng.uniform(4, 15), 40.0))) for s in starts]
    d = track_doubts(_tracks(spans, 1.2), _scans(40), None)
    assert d.warnings == ()
    assert d.tracks == 40 and d.short_share == 0.0 and d.still_share == 0.0
    assert d.median_duration_s > 4.0
    assert d.to_dict()["warnings"] == [] and d.to_dict()["occupied_share"] is None


def test_most_tracks_short_is_a_doubt_with_the_share() -> None:
    rng = np.random.default_rng(2)
    short = [(float(s), float(s) + 0.5) for s in rng.uniform(0, 55, 24)]
    long = [(float(s), float(s) + 8.0) for s in rng.uniform(0, 50, 6)]
    d = track_doubts(_tracks(short + long, 1.0), _scans(60), None)
    assert d.short_share == pytest.approx(24 / 30, abs=SHARE_ATOL)
    assert d.median_duration_s == pytest.approx(0.5, abs=1e-6)
    lines = [w for w in d.warnings if f"last under {SHORT_TRACK_S:g} s" in w]
    assert len(lines) == 1 and "80 % of 30 tracks" in lines[0] and "median 0.5 s" in lines[0]


def test_standing_tracks_are_a_doubt_and_an_occupied_map_another() -> None:
    spans = [(0.0, 20.0)] * 8
    tracks = _tracks(spans, 0.0)  # 8 tracks standing (3 cm noise) for 20 s
    d = track_doubts(tracks, _scans(20), None)
    assert d.still_share == pytest.approx(1.0, abs=SHARE_ATOL)
    assert any("100 % of 8 tracks stay within 0.5 m" in w for w in d.warnings)
    assert not any("last under" in w for w in d.warnings)
    # a map whose occupied cells cover every track position: all rows occupied
    res = 0.5
    ix = np.floor(tracks["x"].to_numpy() / res).astype(int)
    iy = np.floor(tracks["y"].to_numpy() / res).astype(int)
    origin = (int(ix.min()), int(iy.min()))
    mask = np.zeros((ix.max() - ix.min() + 1, iy.max() - iy.min() + 1), bool)
    mask[ix - origin[0], iy - origin[1]] = True
    d = track_doubts(tracks, _scans(20), StaticMask(res, origin, mask))
    assert d.occupied_share == pytest.approx(1.0, abs=SHARE_ATOL)
    assert any("100 % of the track positions lie in cells the occupancy map holds as occupied" in w
               for w in d.warnings)
    # an empty map says nothing
    assert track_doubts(tracks, _scans(20), StaticMask(res, (0, 0), np.zeros((0, 0), bool))).occupied_share is None


def test_a_jumping_count_is_a_doubt() -> None:
    base = [(0.0, 30.0), (0.0, 30.0)]
    bursts = [(float(s) + 0.05, float(s) + 0.85) for s in range(0, 30, 2) for _ in range(8)]  # 8 more every other s
    tracks = _tracks(base + bursts, 1.0)
    per_s = people_per_second(tracks, _scans(30))
    assert per_s.max() - per_s.min() > 6  # the count swings between about 2 and 10
    d = track_doubts(tracks, _scans(30), None)
    assert d.jump_share > 0.9 and d.max_jump > 6
    assert any("the people count jumps by more than 3.0 between neighbouring seconds" in w for w in d.warnings)
    # the same bursts in a crowd of 60 are a change of 13 %: no jump (the limit grows with the count)
    crowd = [(0.0, 30.0)] * 60
    d = track_doubts(_tracks(crowd + bursts, 1.0), _scans(30), None)
    assert not any("jumps" in w for w in d.warnings)


def test_two_people_say_nothing_statistical() -> None:
    d = track_doubts(_tracks([(0.0, 0.5), (3.0, 3.4)], 0.0), _scans(10), None)
    assert d.short_share == 1.0 and d.still_share == 1.0 and d.warnings == ()


def _in_sensor_frame(scans: list[LaserScan2D]) -> list[LaserScan2D]:
    """The scans of a driving sensor as a recording without tf gives them: in the sensor's own frame."""
    return [LaserScan2D(s.t, s.angle_min, s.angle_increment, s.ranges, s.range_min, s.range_max, (0.0, 0.0, 0.0))
            for s in scans]


def test_the_scene_is_still_for_a_still_sensor_and_moves_for_a_moving_one_without_tf() -> None:
    still, _ = leg_world(LegSpec(people=6, seconds=5.0, motion="static", seed=3))
    moving, _ = leg_world(LegSpec(people=6, seconds=5.0, motion="moving", seed=3))
    a = scene_of_scans(still, in_sensor_frame=True)
    b = scene_of_scans(_in_sensor_frame(moving), in_sensor_frame=True)
    c = scene_of_scans(moving, in_sensor_frame=False)  # placed through tf: the room stands still
    assert a.overlap is not None and b.overlap is not None and c.overlap is not None
    assert a.overlap > 0.8 and c.overlap > 0.8 and b.overlap < 0.5, (a.overlap, b.overlap, c.overlap)
    assert a.static is not None and a.static.cells > 0
    walkers = _tracks([(0.0, 5.0)] * 6, 1.0)
    assert not any("sensor seems to move" in w for w in track_doubts(walkers, _scans(5), None, scene=a).warnings)
    lines = [w for w in track_doubts(walkers, _scans(5), None, scene=b).warnings if "sensor seems to move" in w]
    assert len(lines) == 1 and "no tf or odometry" in lines[0] and "only the classifier is relied on" in lines[0]
    # the same moving scene with tf is not this doubt (the occupancy map can hold it still)
    moved = Scene(b.overlap, b.pairs, b.static, in_sensor_frame=False)
    assert not any("sensor seems to move" in w for w in track_doubts(walkers, _scans(5), None, scene=moved).warnings)


def test_ingest_warns_and_records_the_doubts_of_a_moving_sensor_without_tf(tmp_path: Path) -> None:
    spec = LegSpec(people=6, seconds=6.0, motion="moving", seed=41)
    _laser_recording(tmp_path / "laser.bag", spec, with_tf=False)
    (tmp_path / "rules.yaml").write_text("detect:\n  laser:\n    classifier: rules\n")  # any detector: the scene
    res = CliRunner().invoke(cli, ["ingest", str(tmp_path / "laser.bag"), "-o", str(tmp_path / "s"),
                                   "--config", str(tmp_path / "rules.yaml")])
    assert res.exit_code == 0, res.output
    assert "/scan: the sensor seems to move" in res.stderr
    doc = json.loads((tmp_path / "s" / "session.json").read_text())
    doubts = doc["detection"]["doubts"]
    assert doubts["sensor_frame_fixed"] is True and doubts["scene_overlap"] < 0.5
    assert any("sensor seems to move" in w for w in doubts["warnings"])
    assert any("sensor seems to move" in w for w in doc["stages"]["ingest"]["summary"]["warnings"])
