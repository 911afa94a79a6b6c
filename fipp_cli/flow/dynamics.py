"""A map of dynamics: where people usually walk, in which directions and how fast.

Beside the per-frame flow field (which knows the crowd of the last seconds), this is the
memory of a recording, in the spirit of CLiFF-maps (Kucner et al.): per cell of a coarse
grid (``dynamics_resolution_m``) a mixture of motion components, one per direction sector
(``dynamics_bins`` equal sectors of the circle), each with a weight (how many moving
observations fell in that sector, time-decayed), a mean velocity (direction and speed) and
a speed spread; plus the decayed count of still observations. The components are the
sector moments of the observed velocities, a discretised circular mixture: one numpy
``bincount`` per update, no per-cell fit (docs/validation.md, "The map's fit", measures a
fitted Gaussian mixture per cell against it: no better, 200-1200x slower).

Causal by construction: a map ``at`` time ``t`` holds only rows with ``t_row <= t``, each
weighted ``exp(-(t - t_row) / dynamics_tau_s)`` (no decay when ``tau`` is infinite).
``DynamicsMap.advance`` moves a map forward in time with the rows in between (decay, then
add), so a series of maps over a recording costs one pass over its rows.

Prediction (``predict``) follows CLiFF-LHMP (Zhu et al. 2023): a walker starts with their
own current velocity; every ``dynamics_step_s`` the component of their cell that best
agrees with their current heading (mixture weight times ``exp(-dtheta^2 / (2 beta^2))``,
``beta = dynamics_beta_rad``) pulls the heading and the speed toward its own, by that
agreement times the cell's confidence ``W / (W + dynamics_prior_weight)`` times
``dynamics_pull_gain`` (1: the whole way in one step, as CLiFF-LHMP). Where the map
knows nothing (or the walker stands still) the velocity is kept: the constant-velocity
model; with ``dynamics_unknown: stop`` a step into a cell where nobody was ever observed
(a wall, beyond the area) stops the walker there instead. ``to_flow_field`` exposes the
dominant component as a one-frame ``FlowField`` for planners.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..config.extract import ExtractConfig
from ..tracks import Tracks
from .field import FlowField
from .grid import Grid


@dataclass(frozen=True)
class DynamicsMap:
    """Decayed sector moments per cell. Arrays are (ny, nx, B) unless said otherwise."""

    grid: Grid
    time_s: float  # the map holds rows with t <= time_s
    weight: np.ndarray  # decayed count of moving observations per sector
    vx: np.ndarray  # decayed sums of the velocity components
    vy: np.ndarray
    speed: np.ndarray  # decayed sums of the speed and of its square
    speed2: np.ndarray
    still: np.ndarray  # (ny, nx) decayed count of still observations
    tau_s: float
    min_speed_mps: float

    @property
    def bins(self) -> int:
        return int(self.weight.shape[2])

    @classmethod
    def empty(cls, grid: Grid, cfg: ExtractConfig, time_s: float = -math.inf) -> DynamicsMap:
        shape = (grid.ny, grid.nx, cfg.dynamics_bins)
        z = np.zeros(shape)
        return cls(grid, time_s, z, z.copy(), z.copy(), z.copy(), z.copy(), np.zeros(shape[:2]),
                   cfg.dynamics_tau_s, cfg.dynamics_min_speed_mps)

    # -- building ------------------------------------------------------------------------
    def advance(self, t: np.ndarray, xy: np.ndarray, vel: np.ndarray, until: float) -> DynamicsMap:
        """The map at ``until`` (>= ``time_s``): this one decayed, plus the rows with
        ``time_s < t <= until`` among ``t`` (n,), ``xy`` (n, 2), ``vel`` (n, 2)."""
        if until < self.time_s:
            raise ValueError("a map of dynamics only moves forward in time")
        t = np.asarray(t, dtype=np.float64)
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        vel = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
        new = (t > self.time_s) & (t <= until) & np.isfinite(xy).all(axis=1) & np.isfinite(vel).all(axis=1)
        t, xy, vel = t[new], xy[new], vel[new]
        decay = 1.0 if not math.isfinite(self.tau_s) or not math.isfinite(self.time_s) else math.exp(
            -(until - self.time_s) / self.tau_s)
        w_row = np.ones(len(t)) if not math.isfinite(self.tau_s) else np.exp(-(until - t) / self.tau_s)
        g = self.grid
        iy, ix, inside = g.index(xy[:, 0], xy[:, 1])
        s = np.hypot(vel[:, 0], vel[:, 1])
        moving = s >= self.min_speed_mps
        B = self.bins
        sector = np.floor(np.mod(np.arctan2(vel[:, 1], vel[:, 0]), 2 * np.pi) / (2 * np.pi / B)).astype(np.int64)
        sector = np.clip(sector, 0, B - 1)
        cell = iy * g.nx + ix
        ncell = g.nx * g.ny
        m = inside & moving
        flat = cell[m] * B + sector[m]
        size = ncell * B

        def add(old: np.ndarray, values: np.ndarray) -> np.ndarray:
            acc = np.bincount(flat, weights=w_row[m] * values, minlength=size).reshape(old.shape)
            result: np.ndarray = old * decay + acc
            return result

        still = self.still * decay + np.bincount(cell[inside & ~moving], weights=w_row[inside & ~moving],
                                                 minlength=ncell).reshape(self.still.shape)
        return DynamicsMap(
            g, float(until),
            add(self.weight, np.ones(int(m.sum()))), add(self.vx, vel[m, 0]), add(self.vy, vel[m, 1]),
            add(self.speed, s[m]), add(self.speed2, s[m] ** 2), still, self.tau_s, self.min_speed_mps,
        )

    # -- reading -------------------------------------------------------------------------
    def components(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per cell and sector: mixture weight (sums to 1 over a known cell's sectors), mean
        direction (rad), mean speed (m/s), speed standard deviation (m/s)."""
        w = self.weight
        total = w.sum(axis=2, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            pi = np.where(total > 0, w / np.where(total > 0, total, 1.0), 0.0)
            safe = np.where(w > 0, w, 1.0)
            angle = np.arctan2(self.vy / safe, self.vx / safe)
            speed = np.where(w > 0, self.speed / safe, 0.0)
            spread = np.sqrt(np.maximum(np.where(w > 0, self.speed2 / safe, 0.0) - speed**2, 0.0))
        return pi, angle, speed, spread

    def motion_ratio(self) -> np.ndarray:
        """(ny, nx) share of the observations that moved (CLiFF's motion ratio; 0 where none)."""
        moving = self.weight.sum(axis=2)
        total = moving + self.still
        with np.errstate(invalid="ignore", divide="ignore"):
            result: np.ndarray = np.where(total > 0, moving / np.where(total > 0, total, 1.0), 0.0)
        return result

    def to_flow_field(self, grid: Grid | None = None, time_s: float | None = None) -> FlowField:
        """One frame at ``time_s`` (default the map's time) on ``grid`` (default the map's):
        the dominant component's mean velocity, scaled by the motion ratio (a lane people
        mostly stand in flows slowly); known where the map has moving observations."""
        pi, angle, speed, _ = self.components()
        k = np.argmax(pi, axis=2)
        a = np.take_along_axis(angle, k[..., None], axis=2)[..., 0]
        s = np.take_along_axis(speed, k[..., None], axis=2)[..., 0] * self.motion_ratio()
        known = self.weight.sum(axis=2) > 0
        u, v = np.where(known, s * np.cos(a), 0.0), np.where(known, s * np.sin(a), 0.0)
        target = grid or self.grid
        if target != self.grid:
            xs, ys = target.mesh()
            iy, ix, inside = self.grid.index(xs, ys)
            iyc, ixc = np.clip(iy, 0, self.grid.ny - 1), np.clip(ix, 0, self.grid.nx - 1)
            u = np.where(inside, u[iyc, ixc], 0.0)
            v = np.where(inside, v[iyc, ixc], 0.0)
            known = inside & known[iyc, ixc]
        t = self.time_s if time_s is None else time_s
        return FlowField(target, np.array([t if math.isfinite(t) else 0.0]), u[None].astype(np.float32),
                         v[None].astype(np.float32), known[None], "dynamics", {"dynamics_time_s": t})


def dynamics_grid(grid: Grid, cfg: ExtractConfig) -> Grid:
    """The map's coarse grid covering a flow grid."""
    return Grid.covering(*grid.extent, cfg.dynamics_resolution_m)


def _rows(tracks: Tracks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tab = tracks.table
    return (tab["t"].to_numpy(dtype=np.float64), tab[["x", "y"]].to_numpy(dtype=np.float64),
            tab[["vx", "vy"]].to_numpy(dtype=np.float64))


def build_dynamics(tracks: Tracks, grid: Grid, cfg: ExtractConfig, until: float | None = None) -> DynamicsMap:
    """The map of dynamics of ``tracks`` (their ``vx, vy``) at ``until`` (default: the last
    row), on ``grid`` (use ``dynamics_grid``); only rows with ``t <= until`` enter it."""
    t, xy, vel = _rows(tracks)
    end = float(t.max()) if until is None and len(t) else (0.0 if until is None else float(until))
    return DynamicsMap.empty(grid, cfg).advance(t, xy, vel, end)


def dynamics_series(tracks: Tracks, grid: Grid, cfg: ExtractConfig, times: np.ndarray) -> list[DynamicsMap]:
    """The map at each of ``times`` (ascending), each from the rows up to it: one pass."""
    t, xy, vel = _rows(tracks)
    order = np.argsort(t, kind="stable")
    t, xy, vel = t[order], xy[order], vel[order]
    maps: list[DynamicsMap] = []
    cur = DynamicsMap.empty(grid, cfg)
    for until in np.asarray(times, dtype=np.float64):
        a = int(np.searchsorted(t, cur.time_s, side="right")) if math.isfinite(cur.time_s) else 0
        b = int(np.searchsorted(t, until, side="right"))
        cur = cur.advance(t[a:b], xy[a:b], vel[a:b], float(until))
        maps.append(cur)
    return maps


def _wrap(a: np.ndarray) -> np.ndarray:
    result: np.ndarray = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return result


def predict(dmap: DynamicsMap, start: np.ndarray, velocity: np.ndarray, leads: np.ndarray,
            cfg: ExtractConfig) -> np.ndarray:
    """CLiFF-LHMP-style forecasts (module docstring): positions (m, L, 2) at ``leads`` (L,)
    seconds after the start, for walkers at ``start`` (m, 2) moving at ``velocity`` (m, 2)."""
    start = np.asarray(start, dtype=np.float64).reshape(-1, 2)
    vel = np.asarray(velocity, dtype=np.float64).reshape(-1, 2).copy()
    leads = np.asarray(leads, dtype=np.float64)
    m = len(start)
    if m == 0 or len(leads) == 0:
        return np.zeros((m, len(leads), 2))
    pi, angle, speed, _ = dmap.components()
    total = dmap.weight.sum(axis=2)
    conf = total / (total + cfg.dynamics_prior_weight)
    g = dmap.grid
    dt = cfg.dynamics_step_s
    n_steps = max(1, int(math.ceil(float(leads.max()) / dt - 1e-9)))
    step_t = np.arange(n_steps + 1) * dt
    pos = np.empty((m, n_steps + 1, 2))
    pos[:, 0] = start
    p = start.copy()
    two_b2 = 2.0 * cfg.dynamics_beta_rad**2
    rows = np.arange(m)
    seen = (total + dmap.still) > 0  # cells anybody was observed in, moving or not
    stop_unknown = cfg.dynamics_unknown == "stop"
    for k in range(n_steps):
        iy, ix, inside = g.index(p[:, 0], p[:, 1])
        iyc, ixc = np.clip(iy, 0, g.ny - 1), np.clip(ix, 0, g.nx - 1)
        s_cur = np.hypot(vel[:, 0], vel[:, 1])
        th = np.arctan2(vel[:, 1], vel[:, 0])
        d = _wrap(angle[iyc, ixc] - th[:, None])  # (m, B)
        score = pi[iyc, ixc] * np.exp(-(d**2) / two_b2)
        c = np.argmax(score, axis=1)
        dth = d[rows, c]
        pull = cfg.dynamics_pull_gain * np.exp(-(dth**2) / two_b2) * conf[iyc, ixc] * (pi[iyc, ixc, c] > 0)
        pull = np.where(inside & (s_cur >= dmap.min_speed_mps), pull, 0.0)
        th_new = th + pull * dth
        s_new = s_cur + cfg.dynamics_speed_pull * pull * (speed[iyc, ixc, c] - s_cur)
        vel = np.stack([s_new * np.cos(th_new), s_new * np.sin(th_new)], axis=1)
        if stop_unknown:
            q = p + vel * dt
            jy, jx, ins = g.index(q[:, 0], q[:, 1])
            into = ~(ins & seen[np.clip(jy, 0, g.ny - 1), np.clip(jx, 0, g.nx - 1)])
            vel = np.where(into[:, None], 0.0, vel)  # nobody has ever walked there: stop, for good
        p = p + vel * dt
        pos[:, k + 1] = p
    return np.stack([_interp_rows(leads, step_t, pos[:, :, axis]) for axis in range(2)], axis=2)


def _interp_rows(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``np.interp(x, xp, fp[i])`` for every row of ``fp`` (m, len(xp)) at once (xp ascending)."""
    if len(xp) == 1:
        return np.repeat(fp[:, :1], len(x), axis=1)
    j = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, len(xp) - 2)
    w = np.clip((x - xp[j]) / (xp[j + 1] - xp[j]), 0.0, 1.0)
    result: np.ndarray = fp[:, j] * (1 - w) + fp[:, j + 1] * w
    return result


def dynamics_forecaster(
    grid: Grid, cfg: ExtractConfig
) -> Callable[[Tracks, float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]:
    """``forecast(observed, t0, start, velocity, leads) -> positions (m, L, 2)``: the map of
    the rows ``observed`` up to ``t0`` (on the coarse grid over ``grid``), then ``predict``."""
    dgrid = dynamics_grid(grid, cfg)

    def forecast(observed: Tracks, t0: float, start: np.ndarray, velocity: np.ndarray,
                 leads: np.ndarray) -> np.ndarray:
        return predict(build_dynamics(observed, dgrid, cfg, t0), start, velocity, leads, cfg)

    return forecast
