"""Pedestrians moved by a social force model, or along a replayed trajectory table.

Social force (Helbing & Molnar 1995; exponential repulsion of Helbing, Farkas & Vicsek
2000), per unit mass:

    a_i = (v0_i e_i - v_i) / tau
        + sum_j [A exp((r_ij - d_ij) / B) w(phi_ij) + k max(r_ij - d_ij, 0)] n_ij
        + sum_walls A_w exp((r_i - d_iw) / B_w) n_iw  +  robot term  +  noise

with ``w(phi) = lambda + (1 - lambda) (1 + cos phi) / 2`` (people ahead matter more),
``r_ij`` the sum of body radii, ``n_ij`` the unit vector from j to i. Speeds are capped
at ``max_speed_factor * v0_i``. Everything is vectorised over pedestrians (N x N).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..config.simulate import CrowdConfig
from ..errors import BadInputError
from ..tracks import Tracks
from .scenarios import Area, Group, group_of_each

GOAL_REACHED_M = 1.0
OBSTACLE_RANGE_M = 0.5  # decay length of a static object's repulsion (longer than a wall's: walk around early)


@dataclass
class CrowdState:
    """Positions, velocities and ids of the pedestrians present at one instant."""

    ids: np.ndarray  # int64 (n,) ground-truth id (a new one for every entering pedestrian)
    pos: np.ndarray  # float64 (n, 2) m, map
    vel: np.ndarray  # float64 (n, 2) m/s, map
    born: np.ndarray  # float64 (n,) s, time each id appeared


def segment_distance(p: np.ndarray, seg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances (n, s) from points ``p`` (n, 2) to segments ``seg`` (s, 2, 2) and the
    unit vectors (n, s, 2) from the nearest segment point to each point."""
    a, b = seg[:, 0], seg[:, 1]
    ab = b - a
    L2 = np.maximum((ab**2).sum(-1), 1e-12)
    u = np.clip(((p[:, None, :] - a[None]) * ab[None]).sum(-1) / L2, 0.0, 1.0)
    near = a[None] + u[..., None] * ab[None]
    diff = p[:, None, :] - near
    d = np.sqrt((diff**2).sum(-1))
    return d, diff / np.maximum(d, 1e-9)[..., None]


class SocialForceCrowd:
    """A generated crowd in a walled area; ``step(t, dt, robot_xy)`` advances it."""

    def __init__(self, cfg: CrowdConfig, area: Area, groups: list[Group], rng: np.random.Generator,
                 robot_xy: np.ndarray, obstacles: np.ndarray | None = None) -> None:
        self.cfg = cfg
        self.area = area
        self.groups = groups
        self.rng = rng
        self.walls = area.walls()
        #: (k, 3) x, y, radius of static objects people walk around (``clutter.py``); none by default
        self.obstacles = np.zeros((0, 3)) if obstacles is None else np.asarray(obstacles, np.float64).reshape(-1, 3)
        n = cfg.pedestrians
        self.group = group_of_each(n, groups)
        self.v0 = np.clip(
            rng.normal(cfg.desired_speed_mps, cfg.desired_speed_std_mps, n),
            0.5 * cfg.desired_speed_mps, 1.5 * cfg.desired_speed_mps,
        )
        self.pos = np.zeros((n, 2))
        self.vel = np.zeros((n, 2))
        self.goal = np.zeros((n, 2))
        self.ids = np.arange(n, dtype=np.int64)
        self.born = np.zeros(n)
        self.next_id = n
        dirs = [np.zeros(2) if g.direction is None else np.asarray(g.direction, float) for g in groups]
        self.dir = np.array([dirs[k] for k in self.group])
        self.flows = np.abs(self.dir).sum(-1) > 0
        # coordinate of the far end line along each walker's direction
        far = [0.0 if g.direction is None else float(np.dot(
            np.where(np.asarray(g.direction) > 0, g.lane_max, g.lane_min), g.direction)) for g in groups]
        self.far = np.array([far[k] for k in self.group])
        self._place_initial(np.asarray(robot_xy, dtype=np.float64))

    # -- placement ----------------------------------------------------------------------
    def _lane(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        g = self.groups[self.group[i]]
        return np.asarray(g.lane_min), np.asarray(g.lane_max)

    def _place_initial(self, robot_xy: np.ndarray) -> None:
        """Rejection sampling: at least 0.8 m between people and 1.5 m from the robot."""
        placed: list[np.ndarray] = []
        for i in range(len(self.pos)):
            lo, hi = self._lane(i)
            best, best_d = None, -1.0
            for _ in range(60):
                c = lo + self.rng.random(2) * (hi - lo)
                d = min([np.hypot(*(c - q)) for q in placed] + [np.hypot(*(c - robot_xy)) - 0.7, 99.0]
                        + self._clearance(c).tolist())
                if d > best_d:
                    best, best_d = c, d
                if d >= 0.8:
                    break
            assert best is not None
            placed.append(best)
            self.pos[i] = best
            self.goal[i] = self._new_goal(i, best)
            e = self.goal[i] - best
            self.vel[i] = self.v0[i] * e / max(np.hypot(*e), 1e-9)

    def _clearance(self, c: np.ndarray) -> np.ndarray:
        """The gap between a body at ``c`` and each obstacle's footprint circle, plus 0.5 m: on the
        scale of the 0.8 m spacing placement wants between people (>= 0.8 is a 0.3 m gap)."""
        o = self.obstacles
        gap: np.ndarray = np.hypot(c[0] - o[:, 0], c[1] - o[:, 1]) - o[:, 2] - self.cfg.body_radius_m + 0.5
        return gap

    def _new_goal(self, i: int, p: np.ndarray) -> np.ndarray:
        g = self.groups[self.group[i]]
        lo, hi = np.asarray(g.lane_min), np.asarray(g.lane_max)
        if g.direction is None:
            result: np.ndarray = lo + self.rng.random(2) * (hi - lo)
            for _ in range(20 if len(self.obstacles) else 0):  # a goal inside an object is never reached
                if (self._clearance(result) >= 0.8).all():
                    break
                result = lo + self.rng.random(2) * (hi - lo)
            return result
        d = np.asarray(g.direction)
        # the far end of the lane, keeping the walker's own lateral offset
        far = np.where(d > 0, hi, np.where(d < 0, lo, p))
        return far

    def _respawn(self, i: int, t: float) -> None:
        """Pedestrian ``i`` left through the far door; a new one enters at the near end."""
        g = self.groups[self.group[i]]
        lo, hi = np.asarray(g.lane_min), np.asarray(g.lane_max)
        d = np.asarray(g.direction)
        others = np.delete(self.pos, i, axis=0)
        best, best_d = None, -1.0
        for _ in range(8):
            c = lo + self.rng.random(2) * (hi - lo)
            c = np.where(d > 0, lo, np.where(d < 0, hi, c))
            dist = np.sqrt(((others - c) ** 2).sum(-1)).min() if len(others) else 99.0
            if len(self.obstacles):
                dist = min(dist, float(self._clearance(c).min()))
            if dist > best_d:
                best, best_d = c, dist
        assert best is not None
        self.pos[i] = best
        self.goal[i] = self._new_goal(i, best)
        self.vel[i] = self.v0[i] * d
        self.ids[i] = self.next_id
        self.next_id += 1
        self.born[i] = t

    # -- dynamics -----------------------------------------------------------------------
    def accelerations(self, robot_xy: np.ndarray) -> np.ndarray:
        """Social force (per unit mass) on every pedestrian, without the noise term."""
        c = self.cfg
        p, v = self.pos, self.vel
        e = self.goal - p
        e /= np.maximum(np.sqrt((e**2).sum(-1)), 1e-9)[:, None]
        acc = (self.v0[:, None] * e - v) / c.relaxation_s
        # people
        diff = p[:, None, :] - p[None, :, :]
        d = np.sqrt((diff**2).sum(-1))
        np.fill_diagonal(d, np.inf)
        n = diff / np.maximum(d, 1e-9)[..., None]
        r = 2 * c.body_radius_m
        cos_phi = -(n * e[:, None, :]).sum(-1)
        w = c.anisotropy + (1 - c.anisotropy) * 0.5 * (1 + cos_phi)
        mag = c.person_strength_mps2 * np.exp((r - d) / c.person_range_m) * w
        mag += c.contact_stiffness_ps2 * np.maximum(r - d, 0.0)
        acc += (mag[..., None] * n).sum(1)
        # walls
        dw, nw = segment_distance(p, self.walls)
        magw = c.wall_strength_mps2 * np.exp((c.body_radius_m - dw) / c.wall_range_m)
        magw += c.contact_stiffness_ps2 * np.maximum(c.body_radius_m - dw, 0.0)
        acc += (magw[..., None] * nw).sum(1)
        # the robot
        dr_vec = p - robot_xy[None, :]
        dr = np.sqrt((dr_vec**2).sum(-1))
        nr = dr_vec / np.maximum(dr, 1e-9)[:, None]
        rr = c.body_radius_m + c.robot_radius_m
        magr = c.robot_strength_mps2 * np.exp((rr - dr) / c.person_range_m)
        magr += c.contact_stiffness_ps2 * np.maximum(rr - dr, 0.0)
        acc += magr[:, None] * nr
        if len(self.obstacles):
            acc += self._obstacle_force(p, e)
        return acc

    def _obstacle_force(self, p: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Static objects push like walls (over a longer range, so walkers turn early) and, when
        one lies ahead, steer sideways around it on the side the walker is already on (a head-on
        push alone would hold a flow walker in front of it)."""
        c = self.cfg
        o = self.obstacles
        diff = p[:, None, :] - o[None, :, :2]
        dc = np.sqrt((diff**2).sum(-1))
        n = diff / np.maximum(dc, 1e-9)[..., None]
        d = dc - o[None, :, 2]
        mag = c.wall_strength_mps2 * np.exp((c.body_radius_m - d) / OBSTACLE_RANGE_M)
        mag += c.contact_stiffness_ps2 * np.maximum(c.body_radius_m - d, 0.0)
        ahead = np.maximum(-(n * e[:, None, :]).sum(-1), 0.0)  # 1: the object lies straight ahead
        tang = np.stack([-n[..., 1], n[..., 0]], -1)
        side = np.where((tang * e[:, None, :]).sum(-1) >= 0, 1.0, -1.0)
        out: np.ndarray = (mag[..., None] * (n + (ahead * side)[..., None] * tang)).sum(1)
        return out

    def step(self, t: float, dt: float, robot_xy: np.ndarray) -> None:
        """Advance by ``dt`` seconds (semi-implicit Euler), then recycle and re-goal."""
        c = self.cfg
        acc = self.accelerations(np.asarray(robot_xy, dtype=np.float64))
        acc += self.rng.normal(0.0, c.noise_mps2, acc.shape)
        v = self.vel + dt * acc
        speed = np.sqrt((v**2).sum(-1))
        vmax = c.max_speed_factor * self.v0
        v *= np.minimum(1.0, vmax / np.maximum(speed, 1e-9))[:, None]
        self.vel = v
        self.pos = self.pos + dt * v
        # keep bodies inside the walls (a last resort; the wall force normally suffices)
        a = self.area
        m = c.body_radius_m
        self.pos[:, 0] = np.clip(self.pos[:, 0], a.x0 + m, a.x1 - m)
        self.pos[:, 1] = np.clip(self.pos[:, 1], a.y0 + m, a.y1 - m)
        if len(self.obstacles):  # ... and outside the objects' footprints
            o = self.obstacles
            diff = self.pos[:, None, :] - o[None, :, :2]
            dc = np.sqrt((diff**2).sum(-1))
            inside = dc < o[None, :, 2] + m
            if inside.any():
                i, k = np.nonzero(inside)
                nrm = diff[i, k] / np.maximum(dc[i, k], 1e-9)[:, None]
                self.pos[i] = o[k, :2] + nrm * (o[k, 2] + m)[:, None]
        reached = np.sqrt(((self.goal - self.pos) ** 2).sum(-1)) < GOAL_REACHED_M
        # flow walkers also leave once within GOAL_REACHED_M of the lane's far end line
        along = (self.pos * self.dir).sum(-1)
        passed = self.flows & (along > self.far - GOAL_REACHED_M)
        for i in np.flatnonzero(reached | passed).tolist():
            if self.flows[i]:
                self._respawn(i, t + dt)
            else:
                self.goal[i] = self._new_goal(i, self.pos[i])

    def state(self) -> CrowdState:
        """A copy of the current positions, velocities and ids."""
        return CrowdState(self.ids.copy(), self.pos.copy(), self.vel.copy(), self.born.copy())


class ReplayCrowd:
    """Pedestrians along a real trajectory table, linearly interpolated to the frame times.

    A pedestrian is present from its first to its last row (no extrapolation). Positions
    are shifted so the box of the positions inside the window is centred on the origin.
    Replayed pedestrians do not react to the robot (they were recorded without it).
    """

    def __init__(self, tracks: Tracks, start_s: float, times: np.ndarray, where: str) -> None:
        tab = tracks.table
        t0 = float(tab["t"].min()) + start_s
        t1 = t0 + float(times[-1])
        inside = tab[(tab["t"] >= t0) & (tab["t"] <= t1)]
        if inside.empty:
            raise BadInputError(
                f"no trajectory rows in the replay window {start_s:g}..{start_s + float(times[-1]):g} s "
                f"after the table's first time (the table spans 0..{float(tab['t'].max() - tab['t'].min()):.1f} s; "
                "choose --start and --duration inside it)", where)
        self.t0 = t0
        xy = inside[["x", "y"]].to_numpy()
        lo, hi = xy.min(0), xy.max(0)
        self.shift = -0.5 * (lo + hi)
        self.box = (float(lo[0] + self.shift[0]), float(lo[1] + self.shift[1]),
                    float(hi[0] + self.shift[0]), float(hi[1] + self.shift[1]))
        born_abs = tab.groupby("id", sort=True)["t"].min()
        tab = tab[(tab["t"] >= t0 - 2.0) & (tab["t"] <= t1 + 2.0)].sort_values(["id", "t"], kind="stable")
        self.times = np.asarray(times, dtype=np.float64)
        codes, ids = pd.factorize(tab["id"], sort=True)
        self.ids = np.asarray(ids, dtype=np.int64)
        self._code = codes.astype(np.int64)
        self._t = tab["t"].to_numpy(np.float64) - t0
        self._val = tab[["x", "y", "vx", "vy"]].to_numpy(np.float64)
        self._val[:, :2] += self.shift
        n = len(self.ids)
        self._seg0 = np.searchsorted(self._code, np.arange(n), side="left")
        self._seg1 = np.searchsorted(self._code, np.arange(n), side="right")
        self._first = self._t[self._seg0]
        self._last = self._t[self._seg1 - 1]
        self.born = born_abs.loc[self.ids].to_numpy(np.float64) - t0
        # one sorted key per row (person, time) so a frame's lookups are one searchsorted
        self._stride = float(self._t.max() - self._t.min()) + 10.0
        self._key = self._code * self._stride + (self._t - self._t.min())
        self.n_people = int(((self._first <= self.times[-1]) & (self._last >= 0.0)).sum())

    def state_at(self, frame: int) -> CrowdState:
        """Everyone whose rows span the time of frame ``frame``, linearly interpolated."""
        tq = float(self.times[frame])
        act = np.flatnonzero((self._first <= tq) & (self._last >= tq))
        if len(act) == 0:
            return CrowdState(np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))
        q = act * self._stride + (tq - self._t.min())
        hi = np.searchsorted(self._key, q, side="right")
        hi = np.clip(hi, self._seg0[act] + 1, np.maximum(self._seg1[act] - 1, self._seg0[act] + 1))
        single = self._seg1[act] - self._seg0[act] == 1
        hi = np.where(single, self._seg0[act], hi)
        lo = np.where(single, hi, hi - 1)
        dt = self._t[hi] - self._t[lo]
        w = np.where(dt > 0, (tq - self._t[lo]) / np.where(dt > 0, dt, 1.0), 0.0)
        v = self._val[lo] + w[:, None] * (self._val[hi] - self._val[lo])
        return CrowdState(self.ids[act], v[:, :2].copy(), v[:, 2:].copy(), self.born[act])
