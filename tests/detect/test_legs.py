"""People from leg tracks (``laser.people_from: leg_tracks``): hidden legs, passing people, poles."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from fipp_cli.config.detect import DetectConfig, LaserDetectConfig
from fipp_cli.detect import LaserScan2D, detect_scans
from fipp_cli.detect.legs import leg_tracks, track_leg_people, track_scans
from fipp_cli.detect.types import DetectionTable, empty_detections
from fipp_cli.errors import BadInputError

CFG = DetectConfig(laser=dataclasses.replace(LaserDetectConfig(), people_from="leg_tracks"))
DT = 1 / 7.5  # s: the scan period of leg_tracker's Hokuyo recordings
T = np.arange(60) * DT  # 8 s


def _legs(t, x, y, score=1.0):
    return pd.DataFrame({"t": t, "x": x, "y": y, "n_points": 8, "size": 0.1, "height": np.nan, "score": score,
                         "is_person": True})


def _walker(x0, y0, vx, phase=0.0):
    """A person at (x0 + vx t, y0) and its two legs 0.2 m apart sideways, swinging in anti-phase +-0.2 m
    along the walk (one stride per second)."""
    cx = x0 + vx * T
    swing = 0.2 * np.sin(2 * np.pi * T + phase) * np.sign(vx)
    return cx, (cx + swing, np.full(len(T), y0 + 0.1)), (cx - swing, np.full(len(T), y0 - 0.1))


def _table(legs):
    return DetectionTable(empty_detections(), T.copy(), legs=pd.concat(legs, ignore_index=True))


def test_two_legs_hidden_in_turn_give_one_person_track_at_every_scan():
    cx, (ax, ay), (bx, by) = _walker(-4.0, 1.0, 1.0)
    k = np.arange(len(T)) % 4  # every other scan one leg is hidden, a and b in turn: both, a, both, b, ...
    sa, sb = k != 3, k != 1
    out = track_scans(_table([_legs(T[sa], ax[sa], ay[sa]), _legs(T[sb], bx[sb], by[sb])]), CFG)
    assert out["id"].nunique() == 1
    assert len(out) == len(T) and np.allclose(np.sort(out["t"].to_numpy()), T, atol=1e-9)  # no scan missing
    err = np.hypot(out["x"].to_numpy() - np.interp(out["t"], T, cx), out["y"].to_numpy() - 1.0)
    # one leg seen, the other interpolated over two scans: the midpoint is off by the swing's curvature
    assert np.median(err) < 0.1 and err.max() < 0.25, err


def test_legs_of_two_people_passing_keep_two_ids():
    _, la1, la2 = _walker(-4.0, 0.0, 1.0)
    _, lb1, lb2 = _walker(4.0, 0.45, -1.0, phase=1.0)  # legs pass within 0.25 m of each other near t = 4 s
    out = track_scans(_table([_legs(T, *la1), _legs(T, *la2), _legs(T, *lb1), _legs(T, *lb2)]), CFG)
    assert out["id"].nunique() == 2
    for _, g in out.groupby("id"):  # each id stays on one person's line (0 or 0.45 m), within 0.1 m
        y = g["y"].to_numpy()
        assert (np.abs(y) < 0.1).all() or (np.abs(y - 0.45) < 0.1).all()
        assert len(g) >= len(T) - 2


def test_a_lone_static_leg_is_no_person_but_a_lone_moving_confident_one_is():
    rng = np.random.default_rng(3)
    pole = _legs(T, 2.0 + rng.normal(0, 0.01, len(T)), 1.0 + rng.normal(0, 0.01, len(T)))
    assert len(track_scans(_table([pole]), CFG)) == 0
    _, (ax, ay), _ = _walker(-4.0, -2.0, 1.0)
    assert track_scans(_table([pole, _legs(T, ax, ay)]), CFG)["id"].nunique() == 1
    assert len(track_scans(_table([pole, _legs(T, ax, ay, score=0.6)]), CFG)) == 0  # half believed: none


def test_leg_tracks_fill_a_hidden_leg_between_detections():
    t = T[:10]
    keep = np.r_[True, True, True, False, True, True, True, True, True, True]
    dense = leg_tracks(_legs(t[keep], 0.5 * t[keep], np.zeros(keep.sum())), t)
    assert dense["uid"].nunique() == 1 and len(dense) == 10
    hidden = dense[~dense["seen"].to_numpy()]
    assert len(hidden) == 1 and abs(hidden["x"].iloc[0] - 0.5 * t[3]) < 0.02  # m: linear walk, smoothed


def test_detect_scans_keeps_the_legs_only_for_leg_tracks():
    n = 720
    ang = -np.pi + 2 * np.pi * np.arange(n) / n
    r = np.full(n, np.inf)
    for cy in (-0.15, 0.15):  # two 6 cm legs at 3 m
        hit = (np.abs(np.tan(ang) * 3.0 - cy) < 0.06) & (np.abs(ang) < 0.5)
        r[hit] = 3.0 / np.cos(ang[hit])
    scan = LaserScan2D(t=0.0, angle_min=-np.pi, angle_increment=2 * np.pi / n, ranges=r, range_min=0.05,
                       range_max=30.0, sensor_pose=(0.0, 0.0, 0.0))
    rules = DetectConfig(laser=dataclasses.replace(CFG.laser, classifier="rules"))
    assert detect_scans([scan], dataclasses.replace(rules, laser=dataclasses.replace(
        rules.laser, people_from="scan_pairs"))).legs is None
    legs = detect_scans([scan], rules).legs
    assert legs is not None and len(legs) == 2 and legs["is_person"].all()
    assert np.allclose(np.sort(legs["y"].to_numpy()), [-0.15, 0.15], atol=0.03)


def test_people_from_is_validated_and_leg_tracks_need_the_legs():
    with pytest.raises(ValueError, match="people_from"):
        dataclasses.replace(LaserDetectConfig(), people_from="pairs").validate()
    with pytest.raises(BadInputError, match="leg detections"):
        track_leg_people(DetectionTable(empty_detections(), T.copy()), CFG)
