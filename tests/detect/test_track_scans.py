"""track_scans: the track score floor of the learned 2D detector, and the gaps it fills."""

from __future__ import annotations

import numpy as np
import pandas as pd

from fipp_cli.config.detect import DetectConfig
from fipp_cli.detect.legs import track_scans
from fipp_cli.detect.types import DetectionTable, detections_frame

CFG = DetectConfig()


def walker(score: float, every: int = 1) -> DetectionTable:
    """One person walking 1 m/s along x for 4 s at 10 Hz, detected in every ``every``-th scan with ``score``."""
    times = np.round(np.arange(40) * 0.1, 6)
    parts = [detections_frame(float(t), np.array([t]), np.array([0.0]), np.array([8]), np.array([0.3]),
                              np.array([np.nan]), np.array([score]), np.array([True]))
             for k, t in enumerate(times) if k % every == 0]
    return DetectionTable(pd.concat(parts, ignore_index=True), times, model={"threshold": 0.6})


def test_a_track_scoring_below_the_floor_is_dropped_and_one_above_it_kept() -> None:
    assert track_scans(walker(0.45), CFG).empty  # below the floor of 0.5
    kept = track_scans(walker(0.55), CFG)
    assert kept["id"].nunique() == 1 and len(kept) == 40


def test_a_model_with_a_low_threshold_lowers_the_floor_to_it() -> None:
    """A model trained on little data scores low: its own threshold, not 0.5, is the floor then."""
    low = walker(0.2)
    low = DetectionTable(low.table, low.scan_times, model={"threshold": 0.1})
    assert track_scans(low, CFG)["id"].nunique() == 1
    assert track_scans(DetectionTable(low.table, low.scan_times, model={"threshold": 0.3}), CFG).empty


def test_unseen_scans_between_detections_get_interpolated_rows() -> None:
    tracks = track_scans(walker(0.9, every=2), CFG)  # seen in every other scan only
    assert tracks["id"].nunique() == 1
    assert len(tracks) == 39  # every scan from the first to the last detection (t = 0 .. 3.8), not only 20
    np.testing.assert_allclose(tracks["x"].to_numpy(), tracks["t"].to_numpy(), atol=0.05)  # on the walker's line
