"""The tracker on hand-made detections: smoothing, re-linking, static clutter, empties."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from fipp_cli.config.detect import DetectConfig, TrackingConfig
from fipp_cli.detect import track

CFG = DetectConfig()


def _dets(t, x, y):
    return pd.DataFrame({"t": t, "x": x, "y": y, "n_points": 20, "size": 0.5, "height": 1.7, "score": 1.0,
                         "is_person": True})


def test_straight_walkers_get_one_id_each_and_smoothed_velocity():
    rng = np.random.default_rng(0)
    t = np.arange(100) * 0.1
    a = _dets(t, -5 + 1.2 * t + rng.normal(0, 0.05, 100), 0.0 + rng.normal(0, 0.05, 100))
    b = _dets(t, 5 - 0.8 * t + rng.normal(0, 0.05, 100), 3.0 + rng.normal(0, 0.05, 100))
    out = track(pd.concat([a, b]), CFG)
    assert out["id"].nunique() == 2
    assert len(out) == 200  # tentative detections kept once confirmed (offline)
    fast = out[out["y"] < 1.5]
    inner = fast.iloc[5:-5]
    assert np.abs(inner["vx"] - 1.2).max() < 0.25
    assert np.abs(inner["vx"] - 1.2).mean() < 0.1
    # the smoother beats raw positions
    err = np.abs(fast["y"].to_numpy()).mean()
    assert err < 0.04


def test_occlusion_longer_than_coasting_is_relinked():
    t = np.arange(60) * 0.1
    keep = (t < 2.0) | (t > 3.6)  # 1.6 s unseen > max_coast_s = 1.0
    d = _dets(t[keep], 1.0 * t[keep], np.zeros(keep.sum()))
    assert track(d, CFG)["id"].nunique() == 1
    no_relink = DetectConfig(tracking=dataclasses.replace(TrackingConfig(), relink_max_gap_s=0.0))
    assert track(d, no_relink)["id"].nunique() == 2


def test_static_clutter_and_flicker_are_not_tracks():
    t = np.arange(50) * 0.1
    rng = np.random.default_rng(1)
    static = _dets(t, 2.0 + rng.normal(0, 0.03, 50), 2.0 + rng.normal(0, 0.03, 50))
    flicker = _dets(t[::5], rng.uniform(-10, 10, 10), rng.uniform(-10, 10, 10))  # never confirmed
    assert len(track(pd.concat([static, flicker]), CFG)) == 0


def test_non_person_rows_and_empty_input():
    t = np.arange(30) * 0.1
    d = _dets(t, t, t)
    d["is_person"] = False
    out = track(d, CFG)
    assert len(out) == 0 and list(out.columns) == ["t", "frame", "id", "x", "y", "vx", "vy"]
    assert len(track(d.iloc[:0], CFG)) == 0
