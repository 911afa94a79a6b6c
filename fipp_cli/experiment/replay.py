"""``fipp experiment --recording``: the planners among the pedestrians of a real recording.

The recorded people walk as they did: they cannot react to the robot (they were recorded
without it), so the question is counterfactual: "would this planner have kept more
distance from these people than TR?". The rest is the simulated loop of ``episode.py``:

- **Queries** (one per seed, drawn in the main process, the same for every planner): a
  start time ``t0`` among the recorded frames with at least ``replay_min_people`` people
  (and at least ``warmup_s`` of recording before it when there is that much); a start and a
  goal at recorded positions of people (any time: where people walk, inside the observed
  area), at least ``min(min_start_goal_m, half the observed area's diagonal)`` apart, the
  start at least ``2 violation_distance_m`` from everyone present at ``t0``, and enough
  recording left to drive 1.5 times the straight line at full speed, plus 5 s. Seeded by ``(seed, recording
  name)``.
- **Observation** (causal): every ``replan_s`` the planner gets the tracks of the last
  recorded frame at or before the current time, with velocities by backward differences
  (the table's own ``vx, vy`` may be central differences, which need the next frame), and
  the field ``IncrementalField`` extracted from every recorded frame so far (from
  ``t0 - warmup_s``), one frame at a time as in the simulated loop.
- **World**: the observed area (the box of every recorded position, plus 0.5 m) is the
  robot's wall; the people's positions at each step of ``step_s`` are the recorded ones,
  linearly interpolated between the frames where a person is recorded in both (the
  ground truth the metrics use). An episode ends at the goal, after ``time_limit_s`` or
  at the end of the recording (then it failed).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .. import layout
from ..config import FippConfig
from ..errors import BadInputError
from ..flow.grid import Grid
from ..sim.scenarios import Area
from .episode import EpisodeResult, EpisodeSpec, drive_within, replan_timed
from .occlusion import Occlusion
from .planners import Controller, make_controller
from .world import F64, IncrementalField, Observation, Robot, occlusion_for, uses_dynamics

NO_TRACKS = "--recording needs tracked people to replay, and this recording has none"


@dataclass(frozen=True)
class Recorded:
    """A recording's people as arrays: positions per frame (NaN where absent)."""

    name: str
    where: str
    times: F64  # (F,) s, the recorded frames
    ids: NDArray[np.int64]  # (P,)
    xy: F64  # (F, P, 2)
    present: NDArray[np.bool_]  # (F, P) recorded in that frame
    area: tuple[float, float, float, float]  # x0, y0, x1, y1 (m)

    def velocity(self, j: int) -> F64:
        """Backward-difference velocities (P, 2) at frame ``j`` (0 where a person has no previous frame)."""
        if j == 0:
            return np.zeros((len(self.ids), 2))
        v = (self.xy[j] - self.xy[j - 1]) / (self.times[j] - self.times[j - 1])
        return np.where(np.isfinite(v), v, 0.0)

    def at(self, t: float) -> tuple[NDArray[np.int64], F64]:
        """People at time ``t``: recorded in the frames on both sides of it, linearly interpolated."""
        j = int(np.searchsorted(self.times, t, side="right")) - 1
        if j < 0:
            return np.zeros(0, np.int64), np.zeros((0, 2))
        if j >= len(self.times) - 1 or self.times[j] == t:
            p = self.xy[j]
        else:
            w = (t - self.times[j]) / (self.times[j + 1] - self.times[j])
            p = (1.0 - w) * self.xy[j] + w * self.xy[j + 1]
        ok = np.isfinite(p[:, 0])
        return self.ids[ok], p[ok]


@dataclass(frozen=True)
class ReplayQuery:
    """One query of a replay: departure time (recording clock), start and goal (m)."""

    seed: int
    t0: float
    start: tuple[float, float]
    goal: tuple[float, float]


def recorded_from_table(table: pd.DataFrame, name: str, where: str) -> Recorded:
    """``Recorded`` of a track table (``t, id, x, y``; the session's fixed frame), on a regular clock.

    People need not share timestamps (THOR's 2.5 Hz rows are staggered per person): each
    person is interpolated linearly onto frames every ``period`` s (the median of the people's
    own median sampling periods), from their first to their last row, except across gaps
    longer than 2.5 periods. Tables whose people share frames (ETH/UCY, HERMES) keep them.
    """
    tab = table[np.isfinite(table["x"]) & np.isfinite(table["y"])].sort_values(["id", "t"], kind="stable")
    if tab.empty:
        raise BadInputError(f"{NO_TRACKS} (no track row with a position)", where)
    t = tab["t"].to_numpy(np.float64)
    pid = tab["id"].to_numpy(np.int64)
    pxy = tab[["x", "y"]].to_numpy(np.float64)
    ids, start = np.unique(pid, return_index=True)
    stop = np.r_[start[1:], len(pid)]
    steps = [np.median(np.diff(t[a:b])) for a, b in zip(start, stop, strict=True) if b - a > 1]
    period = float(np.median(steps)) if steps else 1.0
    if not period > 0:
        raise BadInputError("the recording's people have no time between their rows", where)
    times = t.min() + period * np.arange(int(np.floor((t.max() - t.min()) / period + 1e-6)) + 1)
    xy = np.full((len(times), len(ids), 2), np.nan)
    for k, (a, b) in enumerate(zip(start, stop, strict=True)):  # one np.interp per person
        ts = t[a:b]
        lo = int(np.searchsorted(times, ts[0] - 1e-6, side="left"))
        hi = int(np.searchsorted(times, ts[-1] + 1e-6, side="right"))
        if hi <= lo:
            continue
        tq = times[lo:hi]
        seg = np.clip(np.searchsorted(ts, tq, side="right"), 1, max(1, len(ts) - 1))
        gap = (ts[seg] - ts[seg - 1]) if len(ts) > 1 else np.zeros(len(tq))
        ok = gap <= 2.5 * period + 1e-9
        xy[lo:hi, k, 0] = np.where(ok, np.interp(tq, ts, pxy[a:b, 0]), np.nan)
        xy[lo:hi, k, 1] = np.where(ok, np.interp(tq, ts, pxy[a:b, 1]), np.nan)
    lo_xy = pxy.min(axis=0) - 0.5
    hi_xy = pxy.max(axis=0) + 0.5
    return Recorded(name, where, times, ids, xy, np.isfinite(xy[:, :, 0]),
                    (float(lo_xy[0]), float(lo_xy[1]), float(hi_xy[0]), float(hi_xy[1])))


@functools.lru_cache(maxsize=2)
def load_recorded(session_path: str, name: str) -> Recorded:
    """The session's tracks as ``Recorded`` (cached per process: workers load it once)."""
    from ..session import Session

    s = Session(Path(session_path))
    where = str(s.file(layout.TRACKS))
    if not s.file(layout.TRACKS).is_file() or s.info.tracks.rows == 0:
        raise BadInputError(f"{NO_TRACKS} (the session holds no people tracks)", where)
    return recorded_from_table(s.read_tracks().table, name, where)


def draw_queries(rec: Recorded, cfg: FippConfig) -> list[ReplayQuery]:
    """One query per seed (see the module docstring); BadInputError when too few people."""
    e = cfg.experiment
    counts = rec.present.sum(axis=1)
    if int(counts.max()) < e.replay_min_people:
        raise BadInputError(
            f"at most {int(counts.max())} people at once in the recording; drawing replay queries needs frames "
            f"with at least experiment.replay_min_people = {e.replay_min_people}", rec.where)
    x0, y0, x1, y1 = rec.area
    margin = e.robot_radius_m + 0.05
    d_min = min(e.min_start_goal_m, 0.5 * float(np.hypot(x1 - x0, y1 - y0)))
    t_first, t_last = float(rec.times[0]), float(rec.times[-1])
    all_xy = rec.xy[rec.present]
    inside = ((all_xy[:, 0] >= x0 + margin) & (all_xy[:, 0] <= x1 - margin) & (all_xy[:, 1] >= y0 + margin)
              & (all_xy[:, 1] <= y1 - margin))
    all_xy = all_xy[inside]
    out = []
    for seed in range(e.first_seed, e.first_seed + e.seeds):
        rng = np.random.default_rng(np.random.SeedSequence([seed, sum(map(ord, rec.name))]))
        for _ in range(1000):
            need = min(e.warmup_s, 0.5 * (t_last - t_first))
            ok = np.flatnonzero((counts >= e.replay_min_people) & (rec.times >= t_first + need))
            if len(ok) == 0:
                ok = np.flatnonzero(counts >= e.replay_min_people)
            j = int(rng.choice(ok))
            a = all_xy[int(rng.integers(len(all_xy)))]
            b = all_xy[int(rng.integers(len(all_xy)))]
            room = t_last - float(rec.times[j]) - 5.0
            clear = float(np.hypot(*(rec.xy[j][rec.present[j]] - a).T).min())
            if (np.hypot(*(a - b)) >= d_min and clear >= 2.0 * e.violation_distance_m
                    and room >= 1.5 * np.hypot(*(a - b)) / e.max_speed_mps):
                break
        else:
            raise BadInputError(f"no start and goal {d_min:.1f} m apart with time left to reach them in the "
                                "recording (lower experiment.min_start_goal_m)", rec.where)
        out.append(ReplayQuery(seed, float(rec.times[j]), (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))))
    return out


class _Feed:
    """The recorded frames fed to the field as the clock passes them, each seen from where the
    robot is then (only the people in view when there is an occlusion model); the last frame fed
    is what the next observation holds."""

    def __init__(self, rec: Recorded, fld: IncrementalField, occ: Occlusion | None, first: int) -> None:
        self.rec, self.fld, self.occ = rec, fld, occ
        self.next = first  # next frame to feed
        self.last = -1  # last frame fed
        self.seen = np.zeros(len(rec.ids), dtype=bool)  # who the sensor saw in the last frame fed

    def until(self, t: float, sensor_xy: F64) -> None:
        """Feed every recorded frame at or before ``t``."""
        rec = self.rec
        while self.next < len(rec.times) and rec.times[self.next] <= t + 1e-9:
            j = self.next
            ok = rec.present[j].copy()
            if self.occ is not None:
                ok[ok] = self.occ.visible(sensor_xy, rec.xy[j][ok])
            self.fld.update(float(rec.times[j]), rec.xy[j][ok], rec.velocity(j)[ok])
            self.last, self.seen = j, ok
            self.next += 1

    def tracks(self) -> tuple[NDArray[np.int64], F64, F64]:
        """Ids, positions and backward-difference velocities of the last frame fed (as seen)."""
        if self.last < 0:
            return np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2))
        ok = self.seen
        return self.rec.ids[ok], self.rec.xy[self.last][ok], self.rec.velocity(self.last)[ok]


def run_replay_episode(cfg: FippConfig, rec: Recorded, spec: EpisodeSpec, q: ReplayQuery,
                       keep_observations: bool = False) -> EpisodeResult:
    """One planner on one query among the recorded people (see the module docstring)."""
    e = cfg.experiment
    x0, y0, x1, y1 = rec.area
    grid = Grid.covering(x0, x1, y0, y1, e.flow_resolution_m)
    fld = IncrementalField(grid, dataclasses.replace(cfg.extract, resolution_m=e.flow_resolution_m),
                           uses_dynamics(spec.planner, e, cfg.plan.cost))
    ctrl: Controller = make_controller(spec.planner, cfg, grid, rec.area)
    goal = np.array(q.goal)
    robot = Robot(q.start[0], q.start[1], float(np.arctan2(goal[1] - q.start[1], goal[0] - q.start[0])))
    dt = e.step_s
    occ = occlusion_for(e, cfg.simulate.crowd.body_radius_m, Area(x0, y0, x1, y1).walls(),
                        cfg.simulate.lidar.azimuth_step_deg)
    feed = _Feed(rec, fld, occ, int(np.searchsorted(rec.times, q.t0 - e.warmup_s, side="left")))
    for j in range(feed.next if fld.dynamics is not None else 0):  # before the warm-up: the map of dynamics only
        ok = rec.present[j]
        fld.remember(float(rec.times[j]), rec.xy[j][ok], rec.velocity(j)[ok])
    every = max(1, int(round(e.replan_s / dt)))
    n_steps = int(np.floor(min(e.time_limit_s, float(rec.times[-1]) - q.t0) / dt + 1e-9)) + 1
    ts, rxy, p_step, p_id, p_xy = [], [], [], [], []
    plan_ms: list[float] = []
    observations: list[Observation] = []
    reached, t_goal, expanded = False, None, 0
    seen: set[int] = set()
    for i in range(n_steps):
        t = i * dt
        feed.until(q.t0 + t, robot.xy)
        ids, pos = rec.at(q.t0 + t)
        seen.update(ids.tolist())
        ts.append(t)
        rxy.append(robot.xy)
        p_step.append(np.full(len(ids), i, dtype=np.int64))
        p_id.append(ids)
        p_xy.append(pos)
        if np.hypot(*(goal - robot.xy)) <= e.goal_tolerance_m:
            reached, t_goal = True, t
            break
        if i == n_steps - 1:
            break
        if i % every == 0:
            obs = Observation(q.t0 + t, *feed.tracks(), fld.snapshot())
            if keep_observations:
                observations.append(obs)
            expanded += replan_timed(ctrl, obs, robot, goal, plan_ms)
        drive_within(ctrl, robot, goal, e, rec.area)
    return EpisodeResult(
        spec, len(seen), q.start, q.goal, np.asarray(ts), np.asarray(rxy), np.concatenate(p_step),
        np.concatenate(p_id), np.concatenate(p_xy), reached, t_goal, np.asarray(plan_ms), expanded, len(plan_ms),
        observations,
    )


def replay_job(args: tuple[FippConfig, str, str, EpisodeSpec, ReplayQuery]) -> EpisodeResult:
    """A worker's episode: the recording loaded once per process."""
    cfg, session_path, name, spec, q = args
    return run_replay_episode(cfg, load_recorded(session_path, name), spec, q)
