"""The flow field between its frames, with the people moving (``validate.time_sampling: tracks``).

A stored frame is the field at a track stamp. Between two frames ``ta < t < tb`` the people
have moved on: a walker covers 0.5-1 m between frames 0.4-0.8 s apart, and a walker coming
the other way passes through the cells the first one is about to enter. Interpolating the
frames in time at fixed cells (``linear``) mixes the two, and even interpolating along the
motion (``advect``, ``fipp_cli/flow/advect.py``) has to guess which of the two frames' walkers
a place belongs to (measured in ``docs/validation.md``: the tails of the reconstruction).

Here the field at ``t`` is what the extractor would compute at a stamp ``t``: every person
with two consecutive rows around ``t`` at most ``fill_gaps_s`` apart (the extractor's own rule
for placing a person between their rows) stands at the linear interpolation of those rows,
with the linear interpolation of their velocities, and the model (``extract.model``, same
settings) refreshes the cells within ``h`` of them on top of the state of frame ``a`` (with
``empty_cells: zero`` or the ``paper`` model, the cells in view at ``t`` are zeroed first, as
at any stamp). At a stored stamp it is that frame exactly; outside the stored span times clamp
as in ``FlowField.sample``. Memory ages are those of frame ``a``.

Each distinct time costs one model evaluation over the people present (about a millisecond
for 50 people); an integration asks for the same few times per step, so the last frames are
cached. Nothing is held beyond that: memory does not grow with the recording. When only a
few points are asked for (leave-one-out moves one pedestrian), the model is evaluated with
the people near them only (within ``h`` plus the reach of the bilinear corners, plus a slack
that later queries at the same time may move within), the frame averages still over
everybody: the values at those points are the same, bit for bit (tested).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..config.extract import ExtractConfig
from ..tracks import Tracks
from .extract import track_rows
from .fast import evaluate, local_bilinear
from .field import FlowField, bilinear_rows, frame_of
from .models import CellValues

#: cells in view at a time (flat mask over the grid), as the extractor's visibility gives them
ViewMask = Callable[[float], np.ndarray]

_CACHE = 8
_SHARE_S = 1e-6
#: at most this many query points use the local evaluation
LOCAL_MAX_POINTS = 16
_NO_VIEW = np.zeros(0, dtype=bool)
_NO_CELLS = np.zeros(0, dtype=np.int64)
_NO_VEL = np.zeros((0, 2), dtype=np.float32)
#: m: a later query at the same time may move this far from the points a local frame was made for
_SLACK_M = 0.5


class TrackedSampler:
    """Velocity of ``field`` at points and any time, the people of ``tracks`` moving between
    frames (module docstring). ``tracks`` are the rows the field was built from; ``cfg`` the
    extract settings it was built with; ``view`` the cells in view at a time (default: all)."""

    def __init__(self, field: FlowField, tracks: Tracks, cfg: ExtractConfig, view: ViewMask | None = None) -> None:
        self.field, self.cfg, self.view = field, cfg, view
        self.times = np.asarray(field.times, dtype=np.float64)
        g = field.grid
        self._geom = (float(g.x0), float(g.y0), float(g.resolution), int(g.nx), int(g.ny))
        ids, t, pos, vel = track_rows(tracks, cfg)  # the rows the extractor uses, sorted by track
        dt = np.diff(t)
        seg = np.flatnonzero((ids[:-1] == ids[1:]) & (dt > 0) & (dt <= cfg.fill_gaps_s + 1e-9))
        seg = seg[np.argsort(t[seg], kind="stable")]
        # segment j: a person between rows seg[j] and seg[j] + 1 of the same track
        self._t0, self._t1 = t[seg], t[seg + 1]
        self._p0, self._dp = pos[seg], pos[seg + 1] - pos[seg]
        self._v0, self._dv = vel[seg], vel[seg + 1] - vel[seg]
        self._longest = float((self._t1 - self._t0).max()) if len(seg) else 0.0
        self._stamps = np.unique(t)  # where people appear, disappear or change segment
        # time key -> (state, the points a local state was made for (None: whole), the whole frame once built)
        self._cache: dict[tuple[int, float], tuple[tuple[int, CellValues | None, bool], np.ndarray | None,
                                                   tuple[np.ndarray, np.ndarray] | None]] = {}
        # a person contributes to a cell within h of the person's cell centre (<= res / sqrt 2 away);
        # a point reads the four cell centres around it (<= res * sqrt 2 away)
        self._reach = cfg.radius_m + 1.5 * np.sqrt(2.0) * g.resolution

    def _key(self, t: float) -> tuple[int, float]:
        """Cache key of ``t``: times within 1 us of each other share a frame (an RK4 step's end
        and the next step's start), unless a row stamp lies within 1 us: just before a stamp,
        people who appear at it are not there yet."""
        j = int(np.searchsorted(self._stamps, t))
        near = any(0 <= i < len(self._stamps) and abs(self._stamps[i] - t) <= _SHARE_S for i in (j - 1, j))
        return (1, float(t)) if near else (0, float(round(t / _SHARE_S)))

    def people_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Positions (m, 2) and velocities (m, 2) of the people between two of their rows at ``t``."""
        lo = int(np.searchsorted(self._t0, t - self._longest, side="left"))
        hi = int(np.searchsorted(self._t0, t, side="right"))
        s = np.arange(lo, hi)
        s = s[self._t1[s] > t]
        w = ((t - self._t0[s]) / (self._t1[s] - self._t0[s]))[:, None]
        return self._p0[s] + w * self._dp[s], self._v0[s] + w * self._dv[s]

    def frame_at(self, t: float, points: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(velocity (cells, 2) float32, known (cells,)) of the field at ``t``, flat over the grid;
        with at most ``LOCAL_MAX_POINTS`` ``points`` (m, 2), exact only near them (module docstring)."""
        whole = points is None or len(points) > LOCAL_MAX_POINTS
        k, res, zero = self._state(t, points)
        entry = self._cache[self._key(t)]
        if whole and entry[2] is not None:  # built by an earlier step at this time
            return entry[2]
        f = self.field
        uv = np.empty((f.grid.nx * f.grid.ny, 2), dtype=np.float32)
        uv[:, 0] = frame_of(f.u, k).ravel()
        uv[:, 1] = frame_of(f.v, k).ravel()
        known = np.array(frame_of(f.known, k), dtype=bool).ravel()
        if res is not None:
            if zero:
                in_view = self._in_view(t, len(known))
                uv[in_view] = 0.0
                known[in_view] = True
            uv[res.cells] = res.vel
            known[res.cells] = True
        if whole:  # kept with its state: reused by the steps that share a time
            self._cache[self._key(t)] = (entry[0], entry[1], (uv, known))
        return uv, known

    def _state(self, t: float, points: np.ndarray | None) -> tuple[int, CellValues | None, bool]:
        """What the field at ``t`` is made of: frame ``k`` and, strictly between two frames, the
        model's cells on top of it (after zeroing the cells in view, ``zero``); cached by time
        (module docstring), local to ``points`` when there are few."""
        key = self._key(t)
        local = points is not None and len(points) <= LOCAL_MAX_POINTS
        hit = self._cache.get(key)
        if hit is not None:
            state, made_for, _ = hit
            if made_for is None:
                return state
            if local and points is not None and len(made_for) and bool(_within(points, made_for, _SLACK_M).all()):
                return state
        state = self._compute(t, points if local else None)
        if len(self._cache) >= _CACHE:
            self._cache.clear()
        self._cache[key] = (state, None if not local or points is None else np.array(points, dtype=np.float64), None)
        return state

    def _compute(self, t: float, points: np.ndarray | None) -> tuple[int, CellValues | None, bool]:
        times = self.times
        T = len(times)
        ka = int(np.searchsorted(times, t, side="right")) - 1
        k = min(max(ka, 0), T - 1)
        if not (0 <= ka < T - 1 and times[ka] < t):
            return k, None, False
        pos, vel = self.people_at(t)
        if points is None:
            res = evaluate(self.field.grid, pos, vel, self.cfg)
        else:
            near = _within(pos, points, self._reach + _SLACK_M)
            res = evaluate(self.field.grid, pos[near], vel[near], self.cfg, frame_vel=vel)
        return k, res, res.everywhere or self.cfg.empty_cells != "hold"

    def _in_view(self, t: float, n: int) -> np.ndarray:
        return np.ones(n, dtype=bool) if self.view is None else self.view(t)

    def _local(self, t: float, points: np.ndarray) -> np.ndarray:
        """(m, 2) velocity at few ``points`` at ``t``: what ``frame_at`` would hold at their corner
        cells, bilinear as ``FlowField.sample``, without building the whole frame (compiled)."""
        k, res, zero = self._state(t, points)
        f = self.field
        fu = np.ascontiguousarray(frame_of(f.u, k), dtype=np.float32).ravel()
        fv = np.ascontiguousarray(frame_of(f.v, k), dtype=np.float32).ravel()
        in_view = self._in_view(t, len(fu)) if zero else _NO_VIEW
        cells = res.cells if res is not None else _NO_CELLS
        cvel = res.vel.astype(np.float32) if res is not None else _NO_VEL
        x0, y0, r, nx, ny = self._geom
        out: np.ndarray = local_bilinear(points[:, 0], points[:, 1], x0, y0, r, nx, ny, fu, fv, cells, cvel,
                                         in_view, zero)
        return out

    def _bilinear(self, values: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(m, c) of ``values`` (cells, c) at points, bilinear as ``FlowField.sample`` (0 outside)."""
        return bilinear_rows(values.__getitem__, self._geom, x, y)

    def __call__(self, x: Any, y: Any, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Velocity (u, v) at points ``(x, y)`` at time ``t`` (one scalar)."""
        x = np.asarray(x, dtype=np.float64).ravel()
        y = np.asarray(y, dtype=np.float64).ravel()
        if len(self.times) == 0:
            return np.zeros(x.shape), np.zeros(x.shape)
        points = np.stack([x, y], axis=1)
        if len(points) <= LOCAL_MAX_POINTS:
            a = self._local(float(t), points)
        else:
            uv, _ = self.frame_at(float(t), points)
            a = self._bilinear(uv, x, y)
        return a[:, 0], a[:, 1]

    def known_share(self, x: Any, y: Any, t: float) -> np.ndarray:
        """Bilinear share in [0, 1] of known cells at points at time ``t``."""
        x = np.asarray(x, dtype=np.float64).ravel()
        y = np.asarray(y, dtype=np.float64).ravel()
        if len(self.times) == 0:
            return np.zeros(x.shape)
        _, known = self.frame_at(float(t), np.stack([x, y], axis=1))
        result: np.ndarray = np.clip(self._bilinear(known[:, None].astype(np.float64), x, y)[:, 0], 0.0, 1.0)
        return result


def _within(a: np.ndarray, b: np.ndarray, r: float) -> np.ndarray:
    """(len(a),) whether each point of ``a`` lies within ``r`` of some point of ``b`` (both few or small)."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros(len(a), dtype=bool)
    d2 = ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)
    result: np.ndarray = (d2 <= r * r).any(axis=1)
    return result
