"""2D laser: legs, pairs, bad ranges, on the leg-pair world (seeds 31, 32: not tuning seeds).

The leg-pair world's targets are the rules' (``classifier: rules``): the learned default was chosen
on real scans and is weaker on these perfect cylinders (docs/detection.md, "2D: the learned
classifier"); tests/detect/test_laser_real.py holds the default's tests on real scans."""

from __future__ import annotations

import numpy as np
import pytest

from fipp_cli.config.detect import DetectConfig, LaserDetectConfig
from fipp_cli.detect import LaserScan2D, detect_scans, score_tracks, track
from fipp_cli.errors import BadInputError

from .world import LegSpec, leg_world

CFG = DetectConfig()
RULES = DetectConfig(laser=LaserDetectConfig(classifier="rules"))


@pytest.mark.parametrize("motion,people,seed", [("static", 15, 31), ("moving", 20, 32)])
def test_the_rules_meet_the_leg_world_targets_and_pillars_are_never_tracked(motion, people, seed):
    spec = LegSpec(people=people, seconds=8.0, motion=motion, seed=seed)
    scans, truth = leg_world(spec)
    det = detect_scans(lambda: iter(scans), RULES)
    tracks = track(det, RULES)
    s = score_tracks(tracks, truth)
    assert s.mota >= 0.80 and s.idf1 >= 0.75 and s.motp_m <= 0.15, s
    assert det.stats.beams_dropped_nonfinite > 0  # dropouts (NaN) and no-return beams (inf)
    for x, y, r in spec.pillars:
        assert (np.hypot(tracks["x"] - x, tracks["y"] - y) > r + 0.3).all()


def _scan(ranges, t=0.0, pose=(0.0, 0.0, 0.0)):
    n = len(ranges)
    return LaserScan2D(t=t, angle_min=-np.pi, angle_increment=2 * np.pi / n, ranges=np.asarray(ranges, float),
                       range_min=0.05, range_max=30.0, sensor_pose=pose)


def _two_legs() -> np.ndarray:
    """A full-circle scan of two 6 cm legs 0.3 m apart at 3 m, every seventh beam NaN."""
    n = 1440
    ang = -np.pi + 2 * np.pi * np.arange(n) / n
    r = np.full(n, np.inf)
    r[::7] = np.nan
    for cy in (-0.15, 0.15):  # two 6 cm legs at 3 m
        d = 3.0 - 0.06 * np.sqrt(np.maximum(0, 1 - ((np.tan(ang) * 3.0 - cy) / 0.06) ** 2))
        hit = (np.abs(np.tan(ang) * 3.0 - cy) < 0.06) & (np.abs(ang) < 0.5)
        r[hit] = np.minimum(np.where(np.isfinite(r[hit]), r[hit], 99), d[hit] / np.cos(ang[hit]))
    return r


@pytest.mark.parametrize("cfg", [RULES, CFG], ids=["rules", "model"])
def test_two_legs_make_one_person_and_bad_ranges_are_ignored(cfg):
    r = _two_legs()
    det = detect_scans([_scan(r)], cfg)
    people = det.people()
    assert len(people) == 1
    if cfg is RULES:
        assert people["score"].iloc[0] == 1.0 and det.model is None
    else:  # a pair scores its legs' mean, each at least the model's threshold
        assert det.model is not None and det.model["threshold"] <= people["score"].iloc[0] <= 1.0
    assert abs(people["x"].iloc[0] - 3.0) < 0.08 and abs(people["y"].iloc[0]) < 0.05
    assert det.stats.beams_dropped_nonfinite == int((~np.isfinite(r)).sum())


def test_all_invalid_scan_is_empty_not_an_error():
    det = detect_scans([_scan([np.nan] * 100), _scan([np.inf] * 100, t=0.1)], CFG)
    assert det.stats.empty_scans == 2 and len(det.table) == 0


def test_bad_scan_inputs():
    with pytest.raises(BadInputError, match="1D"):
        detect_scans([_scan(np.zeros((3, 3)))], CFG)
    det = detect_scans([_scan([1.0] * 10, pose=(np.nan, 0, 0))], CFG)
    assert det.stats.scans_dropped == 1
