"""Doubts about detected tracks: the shapes that say "clutter, not a crowd".

A detector that invents people (chair legs, door frames, a moving sensor's view of the walls)
still produces a track table that every later stage accepts. These checks look at the *shape*
of the tracks fipp detected itself (never at a recorded tracker's output, and not tuned to one
detector) and give one line per doubt, with the numbers:

- **most tracks short**: more than ``SHORT_SHARE`` of the tracks last under ``SHORT_TRACK_S``;
- **standing still**: more than ``STILL_SHARE`` of the tracks stay within ``STILL_RADIUS_M`` of
  their mean position, or (with a static map: the detector's own, else the scene pass's map of
  every return) more than ``OCCUPIED_SHARE`` of the track rows lie in cells the map holds as
  occupied;
- **a jumping count**: the people tracked at once (each track counted from its first to its last
  row), averaged per second, changes between neighbouring seconds by more than
  ``max(JUMP_PEOPLE, JUMP_RELATIVE x the mean count)`` in more than ``JUMP_SHARE`` of them;
- **a moving sensor without a fixed frame**: the scans stay in the sensor's own frame (no tf or
  odometry) and under ``SCENE_OVERLAP_MIN`` of a scan's occupied cells were occupied about
  ``SCENE_LAG_S`` earlier: the scene moves, so no occupancy map can hold the furniture still;
  only the classifier is relied on (with the tracks of ``SHORT_TRACK_S`` or more per minute).

Share checks need at least ``MIN_TRACKS`` tracks and the count check ``MIN_SECONDS`` seconds: a
recording of one or two people says nothing statistical. ``docs/detection.md`` ("When tracks look
wrong") gives the numbers measured on real and simulated recordings that set these thresholds.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from .background import BackgroundGrid, StaticMask
from .types import LaserScan2D

#: a track lasting less than this (s) is short (the issue's "invented people" count tracks of 1 s or more)
SHORT_TRACK_S = 1.0
#: more than this share of short tracks: "most tracks short"
SHORT_SHARE = 0.5
#: a track whose every position stays within this of its mean (m) stood still
STILL_RADIUS_M = 0.5
#: more than this share of standing tracks is a doubt
STILL_SHARE = 0.5
#: more than this share of track rows in occupied cells of the static map is a doubt
OCCUPIED_SHARE = 0.3
#: a change of the per-second people count by more than max(JUMP_PEOPLE, JUMP_RELATIVE x mean) is a jump ...
JUMP_PEOPLE = 3.0
JUMP_RELATIVE = 0.25
#: ... and jumps in more than this share of neighbouring seconds are a doubt
JUMP_SHARE = 0.1
#: share checks need this many tracks, the count check this many seconds
MIN_TRACKS = 5
MIN_SECONDS = 10
#: scene check: occupied cells (m) of a scan compared with those of the scan about SCENE_LAG_S earlier,
#: grown by one cell; a median share under SCENE_OVERLAP_MIN means the scene moves in the fixed frame
SCENE_CELL_M = 0.2
SCENE_LAG_S = 1.0
SCENE_OVERLAP_MIN = 0.5
#: the static map of the scene check: all returns, the laser detector's background rule
SCENE_MAX_RANGE_M = 15.0
SCENE_STATIC_CELL_M = 0.15
SCENE_STATIC_RATIO = 0.5
SCENE_STATIC_MIN_OBSERVED = 5


@dataclass(frozen=True)
class DoubtThresholds:
    """The thresholds of the checks (defaults: the module constants, documented above)."""

    short_track_s: float = SHORT_TRACK_S
    short_share: float = SHORT_SHARE
    still_radius_m: float = STILL_RADIUS_M
    still_share: float = STILL_SHARE
    occupied_share: float = OCCUPIED_SHARE
    jump_people: float = JUMP_PEOPLE
    jump_relative: float = JUMP_RELATIVE
    jump_share: float = JUMP_SHARE
    min_tracks: int = MIN_TRACKS
    min_seconds: int = MIN_SECONDS
    scene_overlap_min: float = SCENE_OVERLAP_MIN


THRESHOLDS = DoubtThresholds()


@dataclass(frozen=True)
class Scene:
    """How still the scene is in the fixed frame (``scene_of_scans``).

    ``overlap``: median share of a scan's occupied cells occupied in the scan about
    ``SCENE_LAG_S`` earlier (1: a still scene); ``static``: cells occupied in most scans that
    observed them (every return counted, people included); ``in_sensor_frame``: the scans were
    not placed through tf (the sensor's frame is the fixed frame)."""

    overlap: float | None
    pairs: int
    static: StaticMask | None
    in_sensor_frame: bool


@dataclass(frozen=True)
class TrackDoubts:
    """The numbers of the checks and one line per doubt (empty: the tracks look like people)."""

    tracks: int
    median_duration_s: float
    short_share: float
    still_share: float
    occupied_share: float | None  # None: no static map was available
    seconds: int
    mean_people: float
    jump_share: float
    max_jump: float
    long_tracks_per_min: float  # tracks lasting SHORT_TRACK_S or more, per minute of recording
    scene_overlap: float | None  # None: not measured (clouds)
    sensor_frame_fixed: bool
    warnings: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """What ``session.json`` records (``detection.doubts``)."""
        def r3(v: float | None) -> float | None:
            return None if v is None else round(float(v), 3)

        return {
            "tracks": self.tracks,
            "median_duration_s": r3(self.median_duration_s),
            "short_share": r3(self.short_share),
            "still_share": r3(self.still_share),
            "occupied_share": r3(self.occupied_share),
            "seconds": self.seconds,
            "mean_people": r3(self.mean_people),
            "jump_share": r3(self.jump_share),
            "max_jump": r3(self.max_jump),
            "long_tracks_per_min": r3(self.long_tracks_per_min),
            "scene_overlap": r3(self.scene_overlap),
            "sensor_frame_fixed": self.sensor_frame_fixed,
            "warnings": list(self.warnings),
        }


def _pct(v: float) -> str:
    return f"{100 * v:.0f} %"


def people_per_second(tracks: pd.DataFrame, scan_times: np.ndarray) -> np.ndarray:
    """Mean number of people tracked at once in each second of the scans (a track counts from its
    first to its last row, coasting included)."""
    st = np.sort(np.asarray(scan_times, np.float64))
    if not len(st):
        return np.zeros(0)
    g = tracks.groupby("id")["t"]
    s0, s1 = np.sort(g.min().to_numpy()), np.sort(g.max().to_numpy())
    active = np.searchsorted(s0, st, "right") - np.searchsorted(s1, st, "left")
    sec = np.floor(st - st[0]).astype(np.int64)
    sums = np.bincount(sec, weights=active)
    counts = np.bincount(sec)
    seen = counts > 0
    return np.asarray(sums[seen] / counts[seen], np.float64)


def track_doubts(tracks: pd.DataFrame, scan_times: np.ndarray, static: StaticMask | None,
                 cfg: DoubtThresholds = THRESHOLDS, scene: Scene | None = None) -> TrackDoubts:
    """The checks of the module docstring on a detected track table (``t, id, x, y, ...``)."""
    st = np.asarray(scan_times, np.float64)
    span = float(st.max() - st.min()) if len(st) > 1 else 0.0
    n = int(tracks["id"].nunique()) if len(tracks) else 0
    if n:
        g = tracks.groupby("id")
        dur = (g["t"].max() - g["t"].min()).to_numpy()
        dx = tracks["x"] - g["x"].transform("mean")
        dy = tracks["y"] - g["y"].transform("mean")
        radius = np.hypot(dx, dy).groupby(tracks["id"]).max().to_numpy()
        short = float(np.mean(dur < cfg.short_track_s))
        still = float(np.mean(radius <= cfg.still_radius_m))
        median = float(np.median(dur))
        long_per_min = float(np.sum(dur >= cfg.short_track_s) / span * 60.0) if span > 0 else 0.0
    else:
        short = still = median = long_per_min = 0.0
    occupied = None
    if static is None and scene is not None:
        static = scene.static
    if static is not None and n and static.cells:
        occupied = float(np.mean(static(tracks["x"].to_numpy(), tracks["y"].to_numpy())))
    per_s = people_per_second(tracks, st) if n else np.zeros(0)
    mean_people = float(per_s.mean()) if len(per_s) else 0.0
    steps = np.abs(np.diff(per_s))
    limit = max(cfg.jump_people, cfg.jump_relative * mean_people)
    jump_share = float(np.mean(steps > limit)) if len(steps) else 0.0
    max_jump = float(steps.max()) if len(steps) else 0.0
    overlap = scene.overlap if scene is not None else None
    in_sensor = bool(scene.in_sensor_frame) if scene is not None else False

    lines: list[str] = []
    if n >= cfg.min_tracks and short > cfg.short_share:
        lines.append(f"tracks look like clutter: {_pct(short)} of {n} tracks last under {cfg.short_track_s:g} s "
                     f"(median {median:.1f} s; real people are tracked for seconds)")
    if n >= cfg.min_tracks and still > cfg.still_share:
        lines.append(f"tracks look like clutter: {_pct(still)} of {n} tracks stay within {cfg.still_radius_m:g} m "
                     "of one place (standing objects taken for people?)")
    if occupied is not None and n >= cfg.min_tracks and occupied > cfg.occupied_share:
        lines.append(f"tracks look like clutter: {_pct(occupied)} of the track positions lie in cells the occupancy "
                     "map holds as occupied (furniture or walls)")
    if len(per_s) >= cfg.min_seconds and jump_share > cfg.jump_share:
        lines.append(f"tracks look like clutter: the people count jumps by more than {limit:.1f} between "
                     f"neighbouring seconds in {_pct(jump_share)} of {len(steps)} (largest {max_jump:.1f}, "
                     f"mean {mean_people:.1f} people)")
    if in_sensor and overlap is not None and overlap < cfg.scene_overlap_min:
        lines.append(f"the sensor seems to move (only {_pct(overlap)} of a scan's returns are where they were "
                     f"{SCENE_LAG_S:g} s before) and the recording has no tf or odometry: the occupancy map cannot "
                     f"help, only the classifier is relied on ({long_per_min:.0f} tracks of {cfg.short_track_s:g} s "
                     "or more per minute; a moving view of furniture looks like walking people)")
    return TrackDoubts(n, median, short, still, occupied, int(len(per_s)), mean_people, jump_share, max_jump,
                       long_per_min, overlap, in_sensor, tuple(lines))


def _cells(xy: np.ndarray) -> np.ndarray:
    """Unique cell keys of points (m) at ``SCENE_CELL_M``."""
    c = np.floor(xy / SCENE_CELL_M).astype(np.int64)
    return np.unique(c[:, 0] * (1 << 32) + c[:, 1])


_GROW = np.array([dx * (1 << 32) + dy for dx in (-1, 0, 1) for dy in (-1, 0, 1)], np.int64)


def scene_of_scans(scans: Iterable[LaserScan2D], in_sensor_frame: bool) -> Scene:
    """How still the scene of 2D scans is (``Scene``): one pass, per scan numpy over its beams.

    Each scan's returns within ``SCENE_MAX_RANGE_M`` are rasterised at ``SCENE_CELL_M``; the share
    of its cells that were occupied (grown by one cell) in the scan about ``SCENE_LAG_S`` earlier
    is its overlap. The static map counts every return with the background rule of
    ``background.py`` (occupied in at least ``SCENE_STATIC_RATIO`` of ``SCENE_STATIC_MIN_OBSERVED``
    or more observations)."""
    grid = BackgroundGrid(SCENE_STATIC_CELL_M, SCENE_MAX_RANGE_M, 1440)
    recent: deque[tuple[float, np.ndarray]] = deque()
    shares: list[float] = []
    for s in scans:
        r = np.asarray(s.ranges, np.float64)
        x0, y0, yaw = (float(v) for v in s.sensor_pose)
        ang = s.angle_min + s.angle_increment * np.arange(len(r)) + yaw
        hi = min(float(s.range_max), SCENE_MAX_RANGE_M)
        ok = np.isfinite(r) & (r >= s.range_min) & (r <= hi)
        free = ang[np.isposinf(r) | (np.isfinite(r) & (r > hi))]
        xy = np.c_[x0 + r[ok] * np.cos(ang[ok]), y0 + r[ok] * np.sin(ang[ok])]
        grid.update((x0, y0), xy, grid.first_return((x0, y0), xy, seen_az=np.r_[ang[ok], free]))
        if not len(xy):
            continue
        cells = _cells(xy)
        while len(recent) > 1 and recent[1][0] <= s.t - SCENE_LAG_S:
            recent.popleft()
        if recent and recent[0][0] <= s.t - SCENE_LAG_S:
            grown = np.unique((recent[0][1][:, None] + _GROW[None]).ravel())
            shares.append(float(np.mean(np.isin(cells, grown, assume_unique=True))))
        recent.append((float(s.t), cells))
    static = grid.static_mask(SCENE_STATIC_RATIO, SCENE_STATIC_MIN_OBSERVED, 0) if grid.updates else None
    return Scene(float(np.median(shares)) if shares else None, len(shares), static, in_sensor_frame)
