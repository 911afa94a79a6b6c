"""Violations are counted once per entry; bootstrap intervals and paired differences."""

from __future__ import annotations

from typing import Any

import numpy as np

from fipp_cli.experiment.metrics import bootstrap_ci, paired, violation_entries


def test_violation_counted_once_per_entry() -> None:
    # pedestrian 1: outside, inside for 3 steps, outside, inside again -> 2 entries
    # pedestrian 2: inside from the first step for 2 steps -> 1 entry
    # pedestrian 3: inside at steps 2 and 4 but absent at 3 (left the area, came back) -> 2 entries
    rows = [(0, 1, False), (1, 1, True), (2, 1, True), (3, 1, True), (4, 1, False), (5, 1, True),
            (0, 2, True), (1, 2, True), (2, 2, False),
            (2, 3, True), (4, 3, True)]
    rng = np.random.default_rng(0)
    rng.shuffle(rows)  # order of rows must not matter
    step, pid, inside = (np.array(c) for c in zip(*rows, strict=True))
    assert violation_entries(step.astype(np.int64), pid.astype(np.int64), inside.astype(bool)) == 5


def test_no_rows_no_violations() -> None:
    e = np.zeros(0, dtype=np.int64)
    assert violation_entries(e, e, np.zeros(0, bool)) == 0


def test_bootstrap_interval_contains_mean_and_is_deterministic() -> None:
    x = [0.0, 1.0, 3.0, 2.0, 5.0, 1.0]
    lo, hi = bootstrap_ci(x, 500)
    assert lo < np.mean(x) < hi
    assert bootstrap_ci(x, 500) == [lo, hi]
    assert bootstrap_ci([2.0, 2.0, 2.0], 500) == [2.0, 2.0]


def test_paired_difference_uses_matching_seeds_only() -> None:
    a: list[dict[str, Any]] = [
        {"seed": 0, "violations": 1, "violation_time_s": 0.1, "efficiency_mps": 0.9, "time_to_goal_s": 10.0},
         {"seed": 1, "violations": 0, "violation_time_s": 0.0, "efficiency_mps": 0.8, "time_to_goal_s": None},
         {"seed": 5, "violations": 9, "violation_time_s": 9.0, "efficiency_mps": 0.1, "time_to_goal_s": 1.0}]
    b: list[dict[str, Any]] = [
        {"seed": 0, "violations": 3, "violation_time_s": 0.3, "efficiency_mps": 0.7, "time_to_goal_s": 12.0},
         {"seed": 1, "violations": 2, "violation_time_s": 0.2, "efficiency_mps": 0.6, "time_to_goal_s": 11.0}]
    d = paired(a, b, 200)
    assert d["pairs"] == 2
    assert d["violations_diff_mean"] == -2.0
    assert abs(d["efficiency_mps_diff_mean"] - 0.2) < 1e-9
    assert d["time_to_goal_pairs"] == 1 and d["time_to_goal_s_diff_mean"] == -2.0
