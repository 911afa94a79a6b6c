"""Trajectory-rollout (TR) local planner, the paper's flow-unaware baseline, and pedestrians.

Each control cycle samples forward speeds ``v`` in ``[0, v_max]`` and turn rates ``omega`` in
``[-omega_max, omega_max]``, simulates the unicycle arc of every pair for ``horizon_s``,
drops arcs that leave the grid, enter an inflated obstacle or come closer than
``robot_radius + pedestrian_radius`` to a predicted pedestrian, and scores the rest by
``progress_weight * (goal distance now - at the arc's end)
- clearance_weight * max(0, social_distance - clearance)``. The best arc is followed for
``control_period_s``, then the cycle repeats with fresh pedestrian observations.
Pedestrians are predicted with the flow field (their own velocity where the field has no
estimate) or at constant velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config.plan import RolloutConfig
from ..flow.grid import Grid
from ..tracks import Tracks


class Pedestrians:
    """Observed pedestrians per frame, from a track table; positions at any time by CV."""

    def __init__(self, tracks: Tracks) -> None:
        df = tracks.table
        self.times = np.unique(df["t"].to_numpy())
        t = df["t"].to_numpy()
        order = np.argsort(t, kind="stable")
        self._xy = df[["x", "y"]].to_numpy()[order]
        self._v = df[["vx", "vy"]].to_numpy()[order]
        ts = t[order]
        self._bounds = np.searchsorted(ts, self.times, side="left")
        self._ends = np.searchsorted(ts, self.times, side="right")

    def __len__(self) -> int:
        return len(self.times)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(positions (m, 2), velocities (m, 2)) observed in the frame nearest ``t``, moved
        at constant velocity from that frame's stamp to ``t``."""
        if len(self.times) == 0:
            return np.zeros((0, 2)), np.zeros((0, 2))
        k = int(np.argmin(np.abs(self.times - t)))
        sl = slice(self._bounds[k], self._ends[k])
        xy, v = self._xy[sl], self._v[sl]
        return xy + v * (t - self.times[k]), v.copy()


@dataclass(frozen=True)
class FlowFrame:
    """One frame of a flow field for point sampling: (u, v) m/s and known mask on a grid."""

    grid: Grid
    u: np.ndarray
    v: np.ndarray
    known: np.ndarray

    def sample(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bilinear (u, v) between cell centres at points (..., 2), and whether the nearest cell is known."""
        g = self.grid
        x, y = xy[..., 0], xy[..., 1]
        fx = (x - g.x0) / g.resolution - 0.5
        fy = (y - g.y0) / g.resolution - 0.5
        ix0 = np.floor(fx).astype(np.int64)
        iy0 = np.floor(fy).astype(np.int64)
        ax, ay = fx - ix0, fy - iy0
        c = [np.clip(ix0, 0, g.nx - 1), np.clip(ix0 + 1, 0, g.nx - 1)]
        r = [np.clip(iy0, 0, g.ny - 1), np.clip(iy0 + 1, 0, g.ny - 1)]
        out = []
        for arr in (self.u, self.v):
            val = (arr[r[0], c[0]] * (1 - ax) * (1 - ay) + arr[r[0], c[1]] * ax * (1 - ay)
                   + arr[r[1], c[0]] * (1 - ax) * ay + arr[r[1], c[1]] * ax * ay)
            out.append(val)
        iy, ix, inside = g.index(x, y)
        known = np.zeros(x.shape, dtype=bool)
        known[inside] = self.known[iy[inside], ix[inside]]
        return np.where(inside, out[0], 0.0), np.where(inside, out[1], 0.0), known


def predict(
    xy: np.ndarray, vel: np.ndarray, steps: int, dt: float, flow: FlowFrame | None
) -> np.ndarray:
    """Pedestrian positions (steps, m, 2) after 1..steps steps of ``dt``.

    With ``flow`` each pedestrian moves with the field where it is known and keeps its own
    velocity elsewhere (explicit Euler); without, at constant velocity.
    """
    out = np.empty((steps, len(xy), 2))
    p = xy.astype(float).copy()
    for i in range(steps):
        if flow is None:
            step = vel
        else:
            fu, fv, known = flow.sample(p)
            step = np.where(known[:, None], np.stack([fu, fv], axis=-1), vel)
        p = p + step * dt
        out[i] = p
    return out


@dataclass(frozen=True)
class RolloutResult:
    """The executed trajectory of a rollout run."""

    xy: np.ndarray  # (n, 2) m
    times: np.ndarray  # (n,) s since the start
    reached: bool
    arcs_evaluated: int
    cycles: int


class RolloutPlanner:
    """A (v, omega) sampling local planner on an inflated obstacle grid.

    ``choose`` is one control decision (what a closed-loop simulation calls each cycle);
    ``run`` drives it from start to goal against observed pedestrians.
    """

    def __init__(
        self, cfg: RolloutConfig, grid: Grid, blocked: np.ndarray, robot_radius: float,
        flow: FlowFrame | None = None,
    ) -> None:
        self.cfg = cfg
        self.grid = grid
        self.blocked = np.asarray(blocked, dtype=bool)
        self.robot_radius = float(robot_radius)
        self.flow = flow if cfg.prediction == "field" else None
        self.steps = max(1, int(round(cfg.horizon_s / cfg.step_s)))
        vs = np.linspace(0.0, cfg.max_speed_mps, cfg.speed_samples)
        ws = np.linspace(-cfg.max_yaw_rate_rps, cfg.max_yaw_rate_rps, cfg.yaw_rate_samples)
        V, W = np.meshgrid(vs, ws, indexing="ij")
        self.v = V.ravel()
        self.w = W.ravel()
        # exact unicycle arcs in the robot frame, (S, steps, 3): x, y, heading
        tau = cfg.step_s * np.arange(1, self.steps + 1)
        th = self.w[:, None] * tau[None, :]
        straight = np.abs(self.w) < 1e-9
        with np.errstate(invalid="ignore", divide="ignore"):
            ax = np.where(straight[:, None], self.v[:, None] * tau, self.v[:, None] * np.sin(th) / self.w[:, None])
            ay = np.where(straight[:, None], 0.0, self.v[:, None] * (1 - np.cos(th)) / self.w[:, None])
        self.arcs = np.stack([ax, ay, th], axis=-1)

    def _free(self, xy: np.ndarray) -> np.ndarray:
        iy, ix, inside = self.grid.index(xy[..., 0], xy[..., 1])
        ok = inside.copy()
        ok[inside] = ~self.blocked[iy[inside], ix[inside]]
        result: np.ndarray = ok
        return result

    def choose(
        self, pose: np.ndarray, goal: np.ndarray, ped_xy: np.ndarray, ped_v: np.ndarray
    ) -> tuple[int, np.ndarray]:
        """Index of the best arc (-1: none is safe) and all arcs in the world frame (S, steps, 3)."""
        c, s = np.cos(pose[2]), np.sin(pose[2])
        wx = pose[0] + c * self.arcs[..., 0] - s * self.arcs[..., 1]
        wy = pose[1] + s * self.arcs[..., 0] + c * self.arcs[..., 1]
        world = np.stack([wx, wy, pose[2] + self.arcs[..., 2]], axis=-1)
        ok = self._free(world[..., :2]).all(axis=1)
        d0 = float(np.hypot(*(goal - pose[:2])))
        d_end = np.hypot(wx[:, -1] - goal[0], wy[:, -1] - goal[1])
        score = self.cfg.progress_weight * (d0 - d_end)
        if len(ped_xy):
            peds = predict(ped_xy, ped_v, self.steps, self.cfg.step_s, self.flow)  # (steps, m, 2)
            diff = world[:, :, None, :2] - peds[None, :, :, :]
            clear = np.sqrt((diff**2).sum(-1)).min(axis=(1, 2))
            ok &= clear >= self.robot_radius + self.cfg.pedestrian_radius_m
            score = score - self.cfg.clearance_weight * np.maximum(0.0, self.cfg.social_distance_m - clear)
        if not ok.any():
            return -1, world
        score = np.where(ok, score, -np.inf)
        return int(np.argmax(score)), world

    def run(
        self, start: tuple[float, float], goal: tuple[float, float], t0: float = 0.0,
        pedestrians: Pedestrians | None = None, heading: float | None = None,
    ) -> RolloutResult:
        """Drive from ``start`` to ``goal`` (m) from time ``t0``, observing ``pedestrians`` each cycle."""
        cfg = self.cfg
        g = np.asarray(goal, dtype=float)
        th0 = float(np.arctan2(g[1] - start[1], g[0] - start[0])) if heading is None else heading
        pose = np.array([start[0], start[1], th0], dtype=float)
        n_exec = max(1, int(round(cfg.control_period_s / cfg.step_s)))
        xs, ts = [pose[:2].copy()], [0.0]
        t, arcs, cycles, reached = 0.0, 0, 0, False
        empty = np.zeros((0, 2))
        while t < cfg.max_time_s:
            if np.hypot(*(g - pose[:2])) <= cfg.goal_tolerance_m:
                reached = True
                break
            ped_xy, ped_v = pedestrians.at(t0 + t) if pedestrians is not None else (empty, empty)
            best, world = self.choose(pose, g, ped_xy, ped_v)
            arcs += len(self.v)
            cycles += 1
            if best < 0:  # no safe arc: stand still for one period
                t += n_exec * cfg.step_s
                xs.append(pose[:2].copy())
                ts.append(t)
                continue
            seg = world[best, :n_exec]
            d = np.hypot(seg[:, 0] - g[0], seg[:, 1] - g[1])
            hit = np.flatnonzero(d <= cfg.goal_tolerance_m)
            if len(hit):
                seg = seg[: hit[0] + 1]
            for i, p in enumerate(seg):
                xs.append(p[:2].copy())
                ts.append(t + (i + 1) * cfg.step_s)
            t += len(seg) * cfg.step_s
            pose = seg[-1].copy()
        return RolloutResult(np.array(xs), np.array(ts), reached, arcs, cycles)
