"""Episode metrics from the recorded steps, and their aggregation with bootstrap intervals.

Per episode (all from the ``t, agent, x, y`` record, so anyone can recompute them):

- ``violations``: entries of a pedestrian's centre into the disc of ``violation_distance_m``
  around the robot's centre, one per entry (a pedestrian staying inside counts once; leaving
  and coming back counts again; a pedestrian inside at the first step counts once);
- ``violation_time_s``: steps with at least one pedestrian inside, times ``step_s``;
- ``min_distance_m``: the smallest robot-pedestrian centre distance;
- ``success``: the goal reached within ``time_limit_s``; ``time_to_goal_s`` (None if not);
- ``path_length_m``: the robot's polyline; ``efficiency_mps`` = path length / time (time to
  goal, or the whole episode when the goal was not reached), the paper's measure;
- ``planning_ms_mean``: the planner's mean time per cycle;
- ``intimate_time_s``, ``personal_time_s``: time with the nearest pedestrian's centre within
  the intimate zone (< ``INTIMATE_M`` = 0.45 m of the robot's centre) and within the personal
  zone but not the intimate one (0.45 to < ``PERSONAL_M`` = 1.2 m): steps times ``step_s``
  (Hall's zones, centre to centre as the violations);
- ``path_irregularity_radpm``: total heading change of the robot's path per metre (rad/m):
  the sum of the absolute turns between consecutive moving steps (heading of each step's
  displacement; steps under ``MOVE_EPS_M`` are standing) over the path length. It is Guzzi et
  al.'s (2013) "unnecessary turning per unit path length" (the SocNavBench definition:
  turning beyond the minimum needed to face the goal), since the robot starts facing its goal;
  SocNavBench's code instead sums the angle to the goal at every sample, which depends on the
  sample rate. None below ``MIN_PATH_M`` of travel;
- ``jerk_mps3``: mean over the steps of the norm of the third finite difference of the robot's
  positions at the step rate, divided by ``step_s^3`` (m/s^3; None below 4 steps).

The minimum distance's distribution over episodes is given as quantiles (``aggregate``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from .episode import EpisodeResult

F64 = NDArray[np.float64]
INTIMATE_M = 0.45  # Hall's intimate zone (m, centre to centre)
PERSONAL_M = 1.2  # Hall's personal zone (m)
MOVE_EPS_M = 1e-4  # a step shorter than this is standing (no heading)
MIN_PATH_M = 0.1  # path irregularity needs this much travel
QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9)


def violation_entries(step: NDArray[np.int64], pid: NDArray[np.int64], inside: NDArray[np.bool_]) -> int:
    """Number of entries into the zone: rows (step, pedestrian id, inside) -> count of runs of
    consecutive steps inside, per pedestrian."""
    if len(step) == 0:
        return 0
    order = np.lexsort((step, pid))
    s, p, ins = step[order], pid[order], inside[order]
    prev_same = np.r_[False, (p[1:] == p[:-1]) & (s[1:] == s[:-1] + 1)]
    prev_inside = np.r_[False, ins[:-1]]
    return int((ins & ~(prev_same & prev_inside)).sum())


def nearest_per_step(step: NDArray[np.int64], d: F64, steps: int) -> F64:
    """The nearest pedestrian's distance at each of ``steps`` steps (inf where nobody is there)."""
    out = np.full(steps, np.inf)
    np.minimum.at(out, step, d)
    return out


def proxemic_times(nearest: F64, step_s: float) -> tuple[float, float]:
    """Seconds with the nearest pedestrian in the intimate zone, and in the personal zone beyond it."""
    intimate = int((nearest < INTIMATE_M).sum())
    personal = int(((nearest >= INTIMATE_M) & (nearest < PERSONAL_M)).sum())
    return round(intimate * step_s, 6), round(personal * step_s, 6)


def path_irregularity(xy: F64) -> float | None:
    """Total absolute heading change per metre of path (rad/m), see the module docstring."""
    seg = np.diff(np.asarray(xy, dtype=np.float64).reshape(-1, 2), axis=0)
    step = np.hypot(seg[:, 0], seg[:, 1])
    length = float(step.sum())
    if length < MIN_PATH_M:
        return None
    moving = seg[step >= MOVE_EPS_M]
    heading = np.arctan2(moving[:, 1], moving[:, 0])
    turn = np.mod(np.diff(heading) + np.pi, 2 * np.pi) - np.pi
    return round(float(np.abs(turn).sum()) / length, 6)


def mean_jerk(xy: F64, step_s: float) -> float | None:
    """Mean norm of the third finite difference of positions over ``step_s^3`` (m/s^3)."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(xy) < 4:
        return None
    j = np.diff(xy, n=3, axis=0) / step_s**3
    return round(float(np.hypot(j[:, 0], j[:, 1]).mean()), 6)


def episode_metrics(res: EpisodeResult, violation_distance: float, step_s: float) -> dict[str, Any]:
    """The metrics of one episode (see the module docstring)."""
    r = res.robot_xy[res.ped_step]
    d = np.hypot(*(res.ped_xy - r).T) if len(res.ped_step) else np.zeros(0)
    intimate_s, personal_s = proxemic_times(nearest_per_step(res.ped_step, d, len(res.t)), step_s)
    inside = d < violation_distance
    steps_inside = np.unique(res.ped_step[inside])
    seg = np.hypot(*np.diff(res.robot_xy, axis=0).T) if len(res.robot_xy) > 1 else np.zeros(0)
    length = float(seg.sum())
    duration = float(res.t[-1]) if len(res.t) else 0.0
    t_eff = res.time_to_goal_s if res.time_to_goal_s is not None else duration
    return {
        "violations": violation_entries(res.ped_step, res.ped_id, inside),
        "violation_time_s": round(len(steps_inside) * step_s, 6),
        "min_distance_m": round(float(d.min()), 6) if len(d) else None,
        "success": bool(res.reached),
        "time_to_goal_s": None if res.time_to_goal_s is None else round(float(res.time_to_goal_s), 6),
        "path_length_m": round(length, 6),
        "efficiency_mps": round(length / t_eff, 6) if t_eff > 0 else 0.0,
        "planning_ms_mean": round(float(res.planning_ms.mean()), 3) if len(res.planning_ms) else 0.0,
        "cycles": res.cycles,
        "intimate_time_s": intimate_s,
        "personal_time_s": personal_s,
        "path_irregularity_radpm": path_irregularity(res.robot_xy),
        "jerk_mps3": mean_jerk(res.robot_xy, step_s),
    }


def bootstrap_ci(x: Sequence[float | None], resamples: int, seed: int = 0) -> list[float] | None:
    """95 % percentile bootstrap interval of the mean (``scipy.stats.bootstrap``) of the values that
    are not None; a single or constant sample gives [value, value], none at all None (JSON refuses NaN)."""
    a = np.asarray([v for v in x if v is not None], dtype=np.float64)
    if len(a) == 0:
        return None
    if len(a) == 1 or np.all(a == a[0]):
        return [round(float(a[0]), 6)] * 2
    r = stats.bootstrap((a,), np.mean, n_resamples=resamples, confidence_level=0.95, method="percentile",
                        random_state=np.random.default_rng(seed))
    return [round(float(r.confidence_interval.low), 6), round(float(r.confidence_interval.high), 6)]


def _mean(x: Sequence[Any]) -> float | None:
    a = [float(v) for v in x if v is not None]
    return round(float(np.mean(a)), 6) if a else None


def quantiles(x: Sequence[Any]) -> dict[str, float] | None:
    """``p10, p25, p50, p75, p90`` of the values that are not None (None when there are none)."""
    a = np.asarray([float(v) for v in x if v is not None])
    if len(a) == 0:
        return None
    return {f"p{round(100 * q)}": round(float(np.quantile(a, q)), 6) for q in QUANTILES}


#: per-episode metrics whose mean and 95 % interval ``aggregate`` adds (the social-navigation set)
SOCIAL_METRICS = ("time_to_goal_s", "path_irregularity_radpm", "intimate_time_s", "personal_time_s", "jerk_mps3")


def aggregate(rows: Sequence[dict[str, Any]], resamples: int) -> dict[str, Any]:
    """Per planner of one scenario: means, intervals, success rate (``rows`` = its episodes);
    the social-navigation metrics with intervals, and the minimum distance's quantiles."""
    v = [r["violations"] for r in rows]
    eff = [r["efficiency_mps"] for r in rows]
    social: dict[str, Any] = {}
    for key in SOCIAL_METRICS:
        vals = [r.get(key) for r in rows]
        social[f"{key}_mean"] = _mean(vals)
        social[f"{key}_ci95"] = bootstrap_ci(vals, resamples)
    return {
        "episodes": len(rows),
        "violations_mean": _mean(v),
        "violations_ci95": bootstrap_ci(v, resamples),
        "violation_time_s_mean": _mean([r["violation_time_s"] for r in rows]),
        "min_distance_m_mean": _mean([r["min_distance_m"] for r in rows]),
        "success_rate": round(float(np.mean([r["success"] for r in rows])), 6) if rows else None,
        "time_to_goal_s_mean": _mean([r["time_to_goal_s"] for r in rows]),
        "path_length_m_mean": _mean([r["path_length_m"] for r in rows]),
        "efficiency_mps_mean": _mean(eff),
        "efficiency_ci95": bootstrap_ci(eff, resamples),
        "planning_ms_mean": _mean([r["planning_ms_mean"] for r in rows]),
        **social,
        "min_distance_m_ci95": bootstrap_ci([r["min_distance_m"] for r in rows], resamples),
        "min_distance_m_quantiles": quantiles([r["min_distance_m"] for r in rows]),
    }


def paired(a: Sequence[dict[str, Any]], b: Sequence[dict[str, Any]], resamples: int) -> dict[str, Any]:
    """``a`` minus ``b`` paired by seed (only seeds both have): violations, violation time, efficiency,
    minimum distance (seeds where both met someone), time to goal (seeds both reached) and the other
    social-navigation metrics (seeds where both have them), each with its 95 % interval."""
    by_seed = {r["seed"]: r for r in b}
    pairs = [(r, by_seed[r["seed"]]) for r in a if r["seed"] in by_seed]
    out: dict[str, Any] = {"pairs": len(pairs)}
    for key in ("violations", "violation_time_s", "efficiency_mps"):
        d = [float(x[key]) - float(y[key]) for x, y in pairs]
        out[f"{key}_diff_mean"] = _mean(d)
        out[f"{key}_diff_ci95"] = bootstrap_ci(d, resamples)
    near = [float(x["min_distance_m"]) - float(y["min_distance_m"]) for x, y in pairs
            if x.get("min_distance_m") is not None and y.get("min_distance_m") is not None]
    out["min_distance_m_diff_mean"] = _mean(near)
    out["min_distance_m_diff_ci95"] = bootstrap_ci(near, resamples)
    both = [(x, y) for x, y in pairs if x["time_to_goal_s"] is not None and y["time_to_goal_s"] is not None]
    ttg = [x["time_to_goal_s"] - y["time_to_goal_s"] for x, y in both]
    out["time_to_goal_s_diff_mean"] = _mean(ttg)
    out["time_to_goal_s_diff_ci95"] = bootstrap_ci(ttg, resamples)
    out["time_to_goal_pairs"] = len(both)
    for key in SOCIAL_METRICS[1:]:  # seeds where both have the metric
        d = [float(x[key]) - float(y[key]) for x, y in pairs if x.get(key) is not None and y.get(key) is not None]
        out[f"{key}_diff_mean"] = _mean(d)
        out[f"{key}_diff_ci95"] = bootstrap_ci(d, resamples)
    return out
