"""The social-navigation metrics: proxemic zone times, path irregularity, jerk, minimum-distance
quantiles, and their intervals and paired differences."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from fipp_cli.experiment.metrics import (
    aggregate,
    mean_jerk,
    nearest_per_step,
    paired,
    path_irregularity,
    proxemic_times,
    quantiles,
)

TOL = 1e-9  # closed-form values from float arithmetic


def test_time_in_each_zone_uses_the_nearest_pedestrian_per_step() -> None:
    # 5 steps; distances of the pedestrians present at each step (step 3: nobody)
    step = np.array([0, 0, 1, 2, 2, 4], dtype=np.int64)
    d = np.array([2.0, 0.3, 0.5, 1.19, 1.2, 0.45])
    nearest = nearest_per_step(step, d, 5)
    assert nearest.tolist() == [0.3, 0.5, 1.19, np.inf, 0.45]
    intimate, personal = proxemic_times(nearest, 0.1)
    assert intimate == pytest.approx(0.1, abs=TOL)  # step 0 only (0.45 is not < 0.45)
    assert personal == pytest.approx(0.3, abs=TOL)  # steps 1, 2, 4 (1.2 is outside)


def test_path_irregularity_is_heading_change_per_metre() -> None:
    x = np.linspace(0, 10, 101)
    assert path_irregularity(np.stack([x, 0 * x], -1)) == 0.0  # straight
    # a circle of radius 2 m: the heading turns 1 / radius per metre
    a = np.linspace(0, np.pi, 2001)
    arc = 2.0 * np.stack([np.cos(a), np.sin(a)], -1)
    assert path_irregularity(arc) == pytest.approx(0.5, rel=1e-3)
    # an L (5 m, a right angle, 5 m) with standing steps between: pi/2 over 10 m; standing adds nothing
    legs = np.concatenate([np.stack([x[:51], 0 * x[:51]], -1), np.array([[5.0, 0.0]] * 5),
                           np.stack([0 * x[1:51] + 5.0, x[1:51]], -1)])
    assert path_irregularity(legs) == pytest.approx(np.pi / 2 / 10.0, abs=1e-6)
    # a zigzag turns both ways: absolute turns add up
    zig = np.array([[0, 0], [1, 1], [2, 0], [3, 1]], dtype=float)
    assert path_irregularity(zig) == pytest.approx(2 * (np.pi / 2) / (3 * np.sqrt(2)), abs=1e-6)
    assert path_irregularity(np.array([[0.0, 0.0], [0.05, 0.0]])) is None  # too short a path


def test_jerk_is_the_third_difference_at_the_step_rate() -> None:
    t = np.arange(0, 3, 0.1)
    assert mean_jerk(np.stack([t, 2 * t], -1), 0.1) == pytest.approx(0.0, abs=1e-6)  # constant velocity
    # x = t^3 / 6: third derivative 1 m/s^3 (exact for the third difference of a cubic)
    assert mean_jerk(np.stack([t**3 / 6, 0 * t], -1), 0.1) == pytest.approx(1.0, abs=1e-6)
    assert mean_jerk(np.zeros((3, 2)), 0.1) is None


def _row(seed: int, **kw: Any) -> dict[str, Any]:
    base = {"seed": seed, "violations": 0, "violation_time_s": 0.0, "efficiency_mps": 0.9, "min_distance_m": 1.0,
            "success": True, "time_to_goal_s": 20.0, "path_length_m": 18.0, "planning_ms_mean": 1.0,
            "path_irregularity_radpm": 0.1, "intimate_time_s": 0.0, "personal_time_s": 1.0, "jerk_mps3": 5.0}
    return {**base, **kw}


def test_aggregate_and_paired_hold_every_social_metric_with_intervals() -> None:
    a = [_row(s, min_distance_m=0.2 * (s + 1), time_to_goal_s=20.0 + s, personal_time_s=float(s)) for s in range(5)]
    a[4]["time_to_goal_s"] = None  # not reached: no time to goal
    agg = aggregate(a, 200)
    assert agg["time_to_goal_s_mean"] == pytest.approx(21.5, abs=TOL)
    lo, hi = agg["time_to_goal_s_ci95"]
    assert 20.0 <= lo <= 21.5 <= hi <= 23.0
    assert agg["personal_time_s_mean"] == pytest.approx(2.0, abs=TOL)
    assert agg["jerk_mps3_ci95"] == [5.0, 5.0]
    assert agg["min_distance_m_quantiles"]["p50"] == pytest.approx(0.6, abs=TOL)
    assert agg["min_distance_m_quantiles"]["p10"] == pytest.approx(0.28, abs=TOL)  # linear interpolation
    b = [_row(s, personal_time_s=float(s) + 1.0, time_to_goal_s=19.0) for s in range(5)]
    d = paired(a, b, 200)
    assert d["personal_time_s_diff_mean"] == pytest.approx(-1.0, abs=TOL)
    assert d["personal_time_s_diff_ci95"] == [-1.0, -1.0]
    assert d["time_to_goal_pairs"] == 4 and d["time_to_goal_s_diff_mean"] == pytest.approx(2.5, abs=TOL)
    assert d["time_to_goal_s_diff_ci95"] is not None
    # a metric nobody has gives no interval rather than NaN (experiment.json refuses NaN)
    none = aggregate([_row(0, time_to_goal_s=None)], 200)
    assert none["time_to_goal_s_mean"] is None and none["time_to_goal_s_ci95"] is None
    assert quantiles([None]) is None
