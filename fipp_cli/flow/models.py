"""Per-frame flow models on a grid: the paper's literal Active-Langevin equation, the
calibrated ``langevin`` default, and a plain ``kernel`` baseline.

All three work on the same neighbourhood: every pedestrian is mapped to its nearest grid
cell (the paper's "centroid mapped to the closest location on the mesh grid"), and a cell's
neighbours are the pedestrians whose cells lie within ``h = radius_m`` of it (distances
between cell centres). The neighbourhood is built by a disk stencil around each
pedestrian's cell, so the work is O(pedestrians x stencil + cells) with no loop over cells;
every per-cell sum is one ``np.bincount``.

Each model returns ``(vel, support)``: ``vel`` (ncells, 2) float64 m/s (for ``paper``,
the force as printed, read as a velocity) and ``support`` (ncells,) bool, the cells that
got an estimate this frame. Outputs are always finite.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..config.extract import ExtractConfig
from .grid import Grid

#: speeds below this (m/s) count as zero when dividing by an average velocity
V_EPS = 1e-6
#: hard bound on any output component (m/s) so float32 storage never overflows
OUT_BOUND = 1e6


@dataclass(frozen=True)
class Neighbours:
    """Pedestrian-cell pairs within ``h`` for one frame.

    ``cell`` (P,) flat cell index ``iy * nx + ix``; ``ped`` (P,) pedestrian index;
    ``dist`` (P,) m, cell-centre distance (0 for the pedestrian's own cell);
    ``vel`` (n, 2) m/s of the pedestrians; ``ncells`` the grid's cell count.
    """

    cell: np.ndarray
    ped: np.ndarray
    dist: np.ndarray
    vel: np.ndarray
    ncells: int

    @property
    def count(self) -> int:
        return len(self.vel)


@lru_cache(maxsize=32)
def disk_stencil(radius_cells: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integer offsets (dy, dx) with hypot <= radius_cells, and their length in cells."""
    r = int(np.floor(radius_cells + 1e-9))
    dy, dx = np.mgrid[-r : r + 1, -r : r + 1]
    d = np.hypot(dy, dx)
    keep = d <= radius_cells + 1e-9
    return dy[keep].astype(np.int64), dx[keep].astype(np.int64), d[keep]


def clean_inputs(pos: np.ndarray, vel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drop pedestrians with a non-finite position; non-finite velocity components become 0."""
    pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
    vel = np.asarray(vel, dtype=np.float64).reshape(-1, 2)
    ok = np.isfinite(pos).all(axis=1)
    pos, vel = pos[ok], vel[ok]
    vel = np.where(np.isfinite(vel), vel, 0.0)
    # bound absurd inputs so products stay finite
    return pos, np.clip(vel, -OUT_BOUND, OUT_BOUND)


def neighbours(grid: Grid, pos: np.ndarray, vel: np.ndarray, radius_m: float) -> Neighbours:
    """Pairs (cell, pedestrian) whose cell-centre distance is <= radius_m (vectorised)."""
    pos, vel = clean_inputs(pos, vel)
    ncells = grid.nx * grid.ny
    if len(pos) == 0:
        e = np.zeros(0, dtype=np.int64)
        return Neighbours(e, e, np.zeros(0), vel, ncells)
    # far-away pedestrians cannot reach the grid; keep indices in int64 range
    lim = 1e12
    fx = np.clip((pos[:, 0] - grid.x0) / grid.resolution, -lim, lim)
    fy = np.clip((pos[:, 1] - grid.y0) / grid.resolution, -lim, lim)
    ix = np.floor(fx).astype(np.int64)
    iy = np.floor(fy).astype(np.int64)
    sdy, sdx, sd = disk_stencil(radius_m / grid.resolution)
    cy = iy[:, None] + sdy[None, :]
    cx = ix[:, None] + sdx[None, :]
    inside = (cx >= 0) & (cx < grid.nx) & (cy >= 0) & (cy < grid.ny)
    ped = np.broadcast_to(np.arange(len(pos))[:, None], cy.shape)[inside]
    cell = (cy * grid.nx + cx)[inside]
    dist = np.broadcast_to(sd[None, :] * grid.resolution, cy.shape)[inside]
    return Neighbours(cell, ped, dist, vel, ncells)


def _sum(nb: Neighbours, weights: np.ndarray) -> np.ndarray:
    return np.bincount(nb.cell, weights=weights, minlength=nb.ncells)


def _sum2(nb: Neighbours, w: np.ndarray | None) -> np.ndarray:
    """Per-cell sum of (weighted) neighbour velocities, (ncells, 2)."""
    vx = nb.vel[nb.ped, 0]
    vy = nb.vel[nb.ped, 1]
    if w is not None:
        vx, vy = vx * w, vy * w
    return np.stack([_sum(nb, vx), _sum(nb, vy)], axis=1)


def _friction(nb: Neighbours, others: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """mu = 1 - mean(d)/max(d) over the neighbours (d > 0) of each cell; 0 without any.

    Returns (mu, neighbour count)."""
    cnt = _sum(nb, others.astype(np.float64))
    dsum = _sum(nb, np.where(others, nb.dist, 0.0))
    dmax = np.zeros(nb.ncells)
    if others.any():
        np.maximum.at(dmax, nb.cell[others], nb.dist[others])
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = np.where((cnt > 0) & (dmax > 0), 1.0 - dsum / np.maximum(cnt, 1) / np.where(dmax > 0, dmax, 1.0), 0.0)
    return mu, cnt


def _finish(vel: np.ndarray) -> np.ndarray:
    vel = np.nan_to_num(vel, nan=0.0, posinf=OUT_BOUND, neginf=-OUT_BOUND)
    return np.clip(vel, -OUT_BOUND, OUT_BOUND)


def _cap_speed(vel: np.ndarray, vmax: float) -> np.ndarray:
    s = np.hypot(vel[:, 0], vel[:, 1])
    scale = np.where(s > vmax, vmax / np.where(s > 0, s, 1.0), 1.0)
    return vel * scale[:, None]


def paper(nb: Neighbours, cfg: ExtractConfig) -> tuple[np.ndarray, np.ndarray]:
    """The equation as printed: ``F = -mu*v + alpha*(v - v_rel) + xi*v`` at every cell.

    ``v`` is the mean velocity of the pedestrians mapped to the cell (0 in an empty cell),
    neighbours are the other pedestrians within ``h``, ``v_rel`` the *sum* of their
    velocities, ``mu = 1 - mean(d)/max(d)`` (0 without neighbours), ``v_avg`` the mean
    velocity vector of everybody in the frame and ``alpha = |v_rel| / |v_avg|`` (0 when
    ``|v_avg| = 0``). The force is returned as is (read as m/s); every cell is supported.
    """
    own = nb.dist == 0
    others = ~own
    n_own = _sum(nb, own.astype(np.float64))
    v_own = _sum2(nb, own.astype(np.float64)) / np.maximum(n_own, 1)[:, None]
    mu, _ = _friction(nb, others)
    v_rel = _sum2(nb, others.astype(np.float64))
    v_avg = nb.vel.mean(axis=0) if nb.count else np.zeros(2)
    s_avg = float(np.hypot(*v_avg))
    alpha = np.hypot(v_rel[:, 0], v_rel[:, 1]) / s_avg if s_avg > V_EPS else np.zeros(nb.ncells)
    force = (cfg.xi - mu + alpha)[:, None] * v_own - alpha[:, None] * v_rel
    return _finish(force), np.ones(nb.ncells, dtype=bool)


def kernel(nb: Neighbours, cfg: ExtractConfig) -> tuple[np.ndarray, np.ndarray]:
    """Baseline: Gaussian-weighted (``kernel_sigma_m``) mean velocity of the pedestrians
    within ``h`` of each cell; supported where at least one is."""
    w = np.exp(-0.5 * (nb.dist / cfg.kernel_sigma_m) ** 2)
    wsum = _sum(nb, w)
    support = wsum > 0
    vel = _sum2(nb, w) / np.where(support, wsum, 1.0)[:, None]
    return _finish(_cap_speed(_finish(vel), cfg.max_speed_mps)), support


def langevin(nb: Neighbours, cfg: ExtractConfig) -> tuple[np.ndarray, np.ndarray]:
    """Calibrated Active-Langevin field in m/s (see docs/flow-model.md).

    ``v`` at a cell is the kernel estimate of the crowd's velocity there (so an empty cell
    carries its neighbours' motion, not 0); neighbours are the pedestrians within ``h``
    outside the cell; ``v_rel`` their velocity sum or mean (``cfg.v_rel``); ``mu`` as printed;
    ``alpha = |v_rel| / v_avg`` with ``v_avg`` the frame's mean velocity vector's length
    (``vector``) or mean speed (``speed``), clipped to ``alpha_max``. The force
    ``F = -mu*v + alpha*(v - v_rel) + xi*v`` (per unit mass) acts for ``force_gain_s``:
    the field is ``v + force_gain_s * F``, capped at ``max_speed_mps``.
    """
    w = np.exp(-0.5 * (nb.dist / cfg.kernel_sigma_m) ** 2)
    wsum = _sum(nb, w)
    support = wsum > 0
    v_cell = _sum2(nb, w) / np.where(support, wsum, 1.0)[:, None]
    others = nb.dist > 0
    mu, cnt = _friction(nb, others)
    v_rel = _sum2(nb, others.astype(np.float64))
    if cfg.v_rel == "mean":
        v_rel = v_rel / np.maximum(cnt, 1)[:, None]
    if nb.count:
        if cfg.alpha == "vector":
            s_avg = float(np.hypot(*nb.vel.mean(axis=0)))
        else:
            s_avg = float(np.hypot(nb.vel[:, 0], nb.vel[:, 1]).mean())
    else:
        s_avg = 0.0
    if s_avg > V_EPS:
        alpha = np.minimum(np.hypot(v_rel[:, 0], v_rel[:, 1]) / s_avg, cfg.alpha_max)
    else:
        alpha = np.zeros(nb.ncells)
    force = (cfg.xi - mu + alpha)[:, None] * v_cell - alpha[:, None] * v_rel
    vel = v_cell + cfg.force_gain_s * force
    vel = np.where(support[:, None], vel, 0.0)
    return _finish(_cap_speed(_finish(vel), cfg.max_speed_mps)), support


MODELS = {"paper": paper, "langevin": langevin, "kernel": kernel}
