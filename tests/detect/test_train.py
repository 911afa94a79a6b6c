"""Training samples from scans (the segment at a label is a leg, far ones are not, those between are
left out) and the fit (cross-validated scores, a model that loads and predicts as fitted).

The synthetic scans are raycast here: legs are small arcs (0.06 m radius circles), walls lines,
bins large circles, so that a classifier has something real to learn."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from fipp_cli.config.detect import DEFAULT_CONFIG
from fipp_cli.detect.laser_features import FEATURE_SET, FEATURES
from fipp_cli.detect.model import load_model
from fipp_cli.detect.train import NEG_M, POS_M, RECALL_TARGET, Samples, fit, scan_samples
from fipp_cli.detect.types import LaserScan2D

LEG_RADIUS_M = 0.06
#: 0.25 deg beams over the half plane in front of the sensor (x > 0)
ANGLE_MIN, ANGLE_INC, BEAMS = -np.pi / 2, np.deg2rad(0.25), 721
RANGE_MAX_M = 20.0
RADIUS_COL = FEATURES.index("radius")


def ray_ranges(circles: Sequence[tuple[float, float, float]], walls: Sequence[tuple[float, float, float, float]],
               noise_m: float = 0.0, seed: int = 0) -> np.ndarray:
    """Ranges (BEAMS,) of a scan from the origin: the nearest hit of each beam on the circles
    (x, y, radius) and wall segments (x0, y0, x1, y1); inf where a beam hits nothing."""
    a = ANGLE_MIN + ANGLE_INC * np.arange(BEAMS)
    d = np.c_[np.cos(a), np.sin(a)]
    best = np.full(BEAMS, np.inf)
    for cx, cy, r in circles:  # a loop over the handful of objects, beams vectorised
        b = d @ np.array([cx, cy])
        disc = b**2 - (cx**2 + cy**2 - r**2)
        t = np.where(disc >= 0, b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
        best = np.minimum(best, np.where(t > 0, t, np.inf))
    for x0, y0, x1, y1 in walls:
        e = np.array([x1 - x0, y1 - y0])
        den = d[:, 0] * e[1] - d[:, 1] * e[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (x0 * e[1] - y0 * e[0]) / den
            u = (x0 * d[:, 1] - y0 * d[:, 0]) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        best = np.minimum(best, np.where(hit, t, np.inf))
    if noise_m:
        best = best + np.random.default_rng(seed).normal(0.0, noise_m, BEAMS)
    return best


def scan_of(t: float, ranges: np.ndarray) -> LaserScan2D:
    return LaserScan2D(t, ANGLE_MIN, ANGLE_INC, ranges, 0.05, RANGE_MAX_M, (0.0, 0.0, 0.0))


#: a room: a back wall at x = 6, side walls at y = +-4
ROOM = [(6.0, -4.0, 6.0, 4.0), (0.5, 4.0, 6.0, 4.0), (0.5, -4.0, 6.0, -4.0)]


def person_legs(k: int, n: int) -> list[tuple[float, float]]:
    """Two legs of a person walking across the room in scan ``k`` of ``n``."""
    y = -2.5 + 5.0 * k / max(n - 1, 1)
    swing = 0.12 * np.sin(k)
    return [(2.5 + swing, y - 0.12), (2.5 - swing, y + 0.12)]


def test_the_segment_at_a_label_is_a_leg_far_ones_are_not_and_those_between_are_left_out() -> None:
    cfg = DEFAULT_CONFIG.laser
    leg = (2.0, 0.0)
    pole = (2.25, 0.15)  # 0.29 m from the label: neither a leg (> POS_M) nor surely not one (< NEG_M)
    assert POS_M < np.hypot(0.25, 0.15) < NEG_M
    circles = [(*leg, LEG_RADIUS_M), (*pole, 0.05), (3.0, -2.0, 0.3)]
    scan = scan_of(10.0, ray_ranges(circles, ROOM))
    X_all, y_all = scan_samples([scan], None, cfg)[:2]  # a negative recording: every segment, all 0
    assert len(y_all) >= 6 and not y_all.any()  # leg, pole, bin, wall pieces
    X, y, t = scan_samples([scan], [np.array([leg])], cfg)[:3]
    assert len(y) == len(y_all) - 1  # the pole's segment is left out
    assert int(y.sum()) == 1
    pos = X[y == 1][0]
    assert pos[RADIUS_COL] == pytest.approx(LEG_RADIUS_M, abs=0.015)  # the leg's arc: its circle's radius
    # which segment was left out: the one whose centroid lies at the pole (same order as the samples)
    from fipp_cli.detect.laser import _beams, segment_scan
    from fipp_cli.detect.types import DetectStats

    b = _beams(scan, cfg, DetectStats())
    assert b is not None
    _, feats, cx, cy = segment_scan(b, cfg)
    np.testing.assert_allclose(feats, X_all, atol=1e-12)  # the samples are the detector's own segments
    at_pole = int(np.argmin(np.hypot(cx - pole[0], cy - pole[1])))
    assert np.hypot(cx[at_pole] - pole[0], cy[at_pole] - pole[1]) < 0.06
    kept = np.delete(np.arange(len(X_all)), at_pole)
    np.testing.assert_allclose(X, X_all[kept], atol=1e-12)  # exactly the pole's row is left out
    np.testing.assert_array_equal(t, np.full(len(y), 10.0))


def test_a_label_far_from_every_segment_makes_no_positive_and_a_scan_without_labels_only_negatives() -> None:
    cfg = DEFAULT_CONFIG.laser
    scan = scan_of(0.0, ray_ranges([(2.0, 0.0, LEG_RADIUS_M)], ROOM))
    y = scan_samples([scan], [np.array([[2.0, 1.2]])], cfg)[1]  # a label 1.2 m beside the leg
    assert not y.any()  # no segment within POS_M of it ...
    assert len(y) == len(scan_samples([scan], None, cfg)[1])  # ... and every one farther than NEG_M: all negatives
    y0 = scan_samples([scan], [np.zeros((0, 2))], cfg)[1]  # a scan labelled with nobody
    assert len(y0) == len(scan_samples([scan], None, cfg)[1]) and not y0.any()


def separable(n: int, seed: int) -> Samples:
    """Samples of two well separated classes over 100 s of two recordings (20 blocks of 5 s each)."""
    rng = np.random.default_rng(seed)
    s = Samples.empty(FEATURE_SET, FEATURES)
    for g in range(2):
        y = (rng.random(n) < 0.3).astype(np.int64)
        X = rng.normal(0.0, 1.0, (n, len(FEATURES))) + 4.0 * y[:, None] * (np.arange(len(FEATURES)) < 3)
        s.add(X, y, np.sort(rng.uniform(0.0, 100.0, n)), {"path": f"rec{g}", "topic": "/scan", "kind": "x"})
    return s


@pytest.mark.parametrize("kind", ["random_forest", "gradient_boosting"])
def test_fit_on_separable_data_scores_high_and_gives_a_model_that_loads(kind: str, tmp_path: Path) -> None:
    samples = separable(300, seed=1)
    model, cv = fit(samples, kind, folds=3, seed=0, settings={"why": "test"})
    assert cv.folds == 3 and cv.precision > 0.9 and cv.average_precision > 0.9
    # the threshold: the highest out-of-fold score that keeps RECALL_TARGET of the positives
    # (or the highest allowed threshold, 0.95, when even that keeps more)
    assert cv.recall >= RECALL_TARGET and (cv.recall < RECALL_TARGET + 0.02 or cv.threshold == 0.95)
    assert cv.positives == int(samples.y.sum()) and cv.negatives == int((samples.y == 0).sum())
    assert 0.05 <= cv.threshold <= 0.95 and model.threshold == cv.threshold
    path = tmp_path / "m.npz"
    model.save(path)
    back = load_model(path, FEATURE_SET, FEATURES)
    assert back.digest == model.digest and back.kind == kind
    np.testing.assert_array_equal(back.predict(samples.X), model.predict(samples.X))  # arrays read back
    pred = back.predict(samples.X) >= back.threshold
    assert (pred == (samples.y == 1)).mean() > 0.95
    prov = back.provenance
    assert prov["settings"] == {"why": "test"} and prov["samples"]["positives"] == cv.positives
    assert [r["path"] for r in prov["recordings"]] == ["rec0", "rec1"]
    assert prov["cross_validation"]["precision"] == pytest.approx(cv.precision, abs=1e-4)  # rounded to 4 places


def test_a_given_threshold_is_used_and_too_few_samples_are_refused() -> None:
    samples = separable(200, seed=2)
    model, cv = fit(samples, "random_forest", threshold=0.7, folds=2)
    assert cv.threshold == 0.7 and model.threshold == 0.7
    assert model.provenance["threshold"]["chosen"] == "given"
    few = Samples.empty(FEATURE_SET, FEATURES)
    few.add(np.zeros((30, len(FEATURES))), np.zeros(30), np.arange(30.0), {"path": "neg"})
    from fipp_cli.errors import BadInputError
    with pytest.raises(BadInputError, match="0 positive and 30 negative samples"):
        fit(few)
