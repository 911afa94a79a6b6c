"""Per-frame flow models on a grid: the paper's literal Active-Langevin equation, the
calibrated ``langevin`` default, and a plain ``kernel`` baseline.

All three work on the same neighbourhood: every pedestrian is mapped to its nearest grid
cell (the paper's "centroid mapped to the closest location on the mesh grid"), and a cell's
neighbours are the pedestrians whose cells lie within ``h = radius_m`` of it (distances
between cell centres). The neighbourhood is built by a disk stencil around each
pedestrian's cell, so the work is O(pedestrians x stencil + cells) with no loop over cells;
every per-cell sum is one ``np.bincount`` over the cells that have a neighbour at all.

Each model returns a ``CellValues``: the touched cells (flat indices), their velocity
(m, 2) float64 m/s (for ``paper``, the force as printed, read as a velocity), and whether
the untouched cells also count as estimated (with 0: the paper applies its equation at
every cell). Outputs are always finite and never faster than ``MAX_FLOW_SPEED_MPS`` (what a
stored field may hold): a faster cell is capped to it, keeping its direction, and counted
(``CellValues.capped``, ``peak_mps``), so that the extractor can say the model diverged
(the printed equation does on real crowds: docs/flow-model.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..config.extract import ExtractConfig
from .grid import Grid
from .store import MAX_FLOW_SPEED_MPS

#: speeds below this (m/s) count as zero when dividing by an average velocity
V_EPS = 1e-6
#: hard bound on any input velocity component (m/s) so products stay finite
OUT_BOUND = 1e6


@dataclass(frozen=True)
class Neighbours:
    """Pedestrian-cell pairs within ``h`` for one frame.

    ``cell`` (P,) flat cell index ``iy * nx + ix``; ``ped`` (P,) pedestrian index;
    ``dist`` (P,) m, cell-centre distance (0 for the pedestrian's own cell);
    ``vel`` (n, 2) m/s of the pedestrians; ``ncells`` the grid's cell count;
    ``cells`` (m,) the distinct touched cells, ascending, and ``pc`` (P,) each pair's index
    into ``cells``; ``frame_vel`` the velocities of everybody in the frame when ``vel`` is only
    some of them (the frame's mean speed and velocity, which ``langevin`` and ``paper`` use,
    are theirs), else None.
    """

    cell: np.ndarray
    ped: np.ndarray
    dist: np.ndarray
    vel: np.ndarray
    ncells: int
    cells: np.ndarray
    pc: np.ndarray
    frame_vel: np.ndarray | None = None

    @property
    def count(self) -> int:
        return len(self.vel)

    @property
    def everybody(self) -> np.ndarray:
        """Velocities (k, 2) of everybody in the frame (the frame averages are over these)."""
        return self.vel if self.frame_vel is None else self.frame_vel

    @property
    def pair_vel(self) -> tuple[np.ndarray, np.ndarray]:
        """Velocity components of each pair's pedestrian (computed once)."""
        pv = self.__dict__.get("_pv")
        if pv is None:
            pv = (self.vel[self.ped, 0], self.vel[self.ped, 1])
            object.__setattr__(self, "_pv", pv)
        return pv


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


def neighbours(grid: Grid, pos: np.ndarray, vel: np.ndarray, radius_m: float,
               frame_vel: np.ndarray | None = None) -> Neighbours:
    """Pairs (cell, pedestrian) whose cell-centre distance is <= radius_m (vectorised).

    ``frame_vel``: when ``pos, vel`` are only the people near the cells of interest, the
    (finite) velocities of everybody in the frame, for the frame averages."""
    pos, vel = clean_inputs(pos, vel)
    if frame_vel is not None:  # cleaned as ``vel`` is (their positions are finite)
        frame_vel = clean_inputs(np.zeros((len(frame_vel), 2)), frame_vel)[1]
    ncells = grid.nx * grid.ny
    if len(pos) == 0:
        e = np.zeros(0, dtype=np.int64)
        return Neighbours(e, e, np.zeros(0), vel, ncells, e, e, frame_vel)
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
    # distinct touched cells without sorting the pairs: mark, list, look up
    cells = np.flatnonzero(np.bincount(cell, minlength=ncells))
    lookup = np.empty(ncells, dtype=np.int64)
    lookup[cells] = np.arange(len(cells))
    return Neighbours(cell, ped, dist, vel, ncells, cells, lookup[cell], frame_vel)


@dataclass(frozen=True)
class CellValues:
    """A model's output for one frame: velocity (m, 2) m/s at ``cells`` (m,) flat indices;
    ``everywhere``: the other cells are estimated too, as 0 (else they have no estimate)."""

    cells: np.ndarray
    vel: np.ndarray
    everywhere: bool = False
    capped: int = 0  # cells whose speed was beyond MAX_FLOW_SPEED_MPS (capped to it)
    peak_mps: float = 0.0  # the fastest speed the model gave, before the cap

    def dense(self, ncells: int) -> tuple[np.ndarray, np.ndarray]:
        """(vel (ncells, 2), support (ncells,)) on the whole grid."""
        vel = np.zeros((ncells, 2))
        vel[self.cells] = self.vel
        sup = np.full(ncells, self.everywhere)
        sup[self.cells] = True
        return vel, sup


def _sum(nb: Neighbours, weights: np.ndarray) -> np.ndarray:
    return np.bincount(nb.pc, weights=weights, minlength=len(nb.cells))


def _sum2(nb: Neighbours, w: np.ndarray | None) -> np.ndarray:
    """Per touched cell sum of (weighted) neighbour velocities, (m, 2)."""
    vx, vy = nb.pair_vel
    if w is not None:
        vx, vy = vx * w, vy * w
    return np.stack([_sum(nb, vx), _sum(nb, vy)], axis=1)


def _friction(nb: Neighbours, others: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """mu = 1 - mean(d)/max(d) over the neighbours (d > 0) of each cell; 0 without any.

    Returns (mu, neighbour count)."""
    cnt = _sum(nb, others.astype(np.float64))
    dsum = _sum(nb, np.where(others, nb.dist, 0.0))
    dmax = np.zeros(len(nb.cells))
    if others.any():
        np.maximum.at(dmax, nb.pc[others], nb.dist[others])
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = np.where((cnt > 0) & (dmax > 0), 1.0 - dsum / np.maximum(cnt, 1) / np.where(dmax > 0, dmax, 1.0), 0.0)
    return mu, cnt


def _finish(vel: np.ndarray) -> np.ndarray:
    """Finite velocities no faster than ``MAX_FLOW_SPEED_MPS`` (see ``_bounded``)."""
    return _bounded(vel)[0]


def _bounded(vel: np.ndarray) -> tuple[np.ndarray, int, float]:
    """(velocities (m, 2), cells capped, peak speed): non-finite components made finite, speeds beyond
    ``MAX_FLOW_SPEED_MPS`` scaled down to it (direction kept), so a stored field always loads."""
    vel = np.clip(np.nan_to_num(vel, nan=0.0, posinf=OUT_BOUND, neginf=-OUT_BOUND), -OUT_BOUND, OUT_BOUND)
    speed = np.hypot(vel[:, 0], vel[:, 1])
    over = speed > MAX_FLOW_SPEED_MPS
    if not over.any():
        return vel, 0, float(speed.max(initial=0.0))
    vel = vel * _scale_to(speed, over, MAX_FLOW_SPEED_MPS)[:, None]
    return vel, int(np.count_nonzero(over)), float(speed.max())


def _values(cells: np.ndarray, vel: np.ndarray, everywhere: bool = False) -> CellValues:
    out, capped, peak = _bounded(vel)
    return CellValues(cells, out, everywhere, capped, peak)


def _scale_to(speed: np.ndarray, over: np.ndarray, vmax: float) -> np.ndarray:
    """``vmax / speed`` where ``over``, else 1; never divides elsewhere (a subnormal speed would overflow)."""
    scale = np.ones_like(speed)
    np.divide(vmax, speed, out=scale, where=over)
    return scale


def _cap_speed(vel: np.ndarray, vmax: float) -> np.ndarray:
    s = np.hypot(vel[:, 0], vel[:, 1])
    capped: np.ndarray = vel * _scale_to(s, s > vmax, vmax)[:, None]
    return capped


def paper(nb: Neighbours, cfg: ExtractConfig) -> CellValues:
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
    everybody = nb.everybody
    v_avg = everybody.mean(axis=0) if len(everybody) else np.zeros(2)
    s_avg = float(np.hypot(*v_avg))
    alpha = np.hypot(v_rel[:, 0], v_rel[:, 1]) / s_avg if s_avg > V_EPS else np.zeros(len(nb.cells))
    force = (cfg.xi - mu + alpha)[:, None] * v_own - alpha[:, None] * v_rel
    return _values(nb.cells, force, everywhere=True)


def _kernel_weights(nb: Neighbours, cfg: ExtractConfig) -> np.ndarray:
    """Per pair weight of the velocity estimate ``v`` at a cell (``cfg.kernel_weighting``).

    ``distance``: ``exp(-d^2 / (2 sigma^2))``. ``nearest``: that weight for the cell's nearest
    pedestrian(s) only (several at the same cell-centre distance are averaged), 0 for the
    others. ``agreement``: the distance weight times ``exp(-|v_j - v_ref|^2 / (2 a^2))``, ``v_ref``
    the mean velocity of the cell's nearest pedestrian(s), ``a = agreement_mps``: a walker
    coming the other way does not drag the estimate where somebody else is nearer. The
    nearest pedestrians keep their distance weight, so the supported cells never change."""
    w: np.ndarray = np.exp(-0.5 * (nb.dist / cfg.kernel_sigma_m) ** 2)
    if cfg.kernel_weighting == "distance" or len(nb.dist) == 0:
        return w
    dmin = np.full(len(nb.cells), np.inf)
    np.minimum.at(dmin, nb.pc, nb.dist)
    nearest = nb.dist <= dmin[nb.pc] + 1e-9
    if cfg.kernel_weighting == "nearest":
        result: np.ndarray = np.where(nearest, w, 0.0)
        return result
    vx, vy = nb.pair_vel
    n_near = np.maximum(_sum(nb, nearest.astype(np.float64)), 1.0)
    rx = _sum(nb, np.where(nearest, vx, 0.0)) / n_near
    ry = _sum(nb, np.where(nearest, vy, 0.0)) / n_near
    dv2 = (vx - rx[nb.pc]) ** 2 + (vy - ry[nb.pc]) ** 2
    agreement: np.ndarray = w * np.exp(-0.5 * dv2 / cfg.agreement_mps**2)
    return agreement


def kernel(nb: Neighbours, cfg: ExtractConfig) -> CellValues:
    """Baseline: Gaussian-weighted (``kernel_sigma_m``) mean velocity of the pedestrians
    within ``h`` of each cell (weighted as ``kernel_weighting`` says); supported where at
    least one is."""
    w = _kernel_weights(nb, cfg)
    wsum = _sum(nb, w)
    support = wsum > 0
    vel = _sum2(nb, w) / np.where(support, wsum, 1.0)[:, None]
    return _values(nb.cells[support], _cap_speed(vel, cfg.max_speed_mps)[support])


def langevin(nb: Neighbours, cfg: ExtractConfig) -> CellValues:
    """Calibrated Active-Langevin field in m/s (see docs/flow-model.md).

    ``v`` at a cell is the kernel estimate of the crowd's velocity there (so an empty cell
    carries its neighbours' motion, not 0); neighbours are the pedestrians within ``h``
    outside the cell; ``v_rel`` their velocity sum or mean (``cfg.v_rel``); ``mu`` as printed;
    ``alpha = |v_rel| / v_avg`` with ``v_avg`` the frame's mean velocity vector's length
    (``vector``) or mean speed (``speed``), clipped to ``alpha_max``. The force
    ``F = -mu*v + alpha*(v - v_rel) + xi*v`` (per unit mass) acts for ``force_gain_s``:
    the field is ``v + force_gain_s * F``, capped at ``max_speed_mps``. ``v`` weighs the
    neighbours as ``kernel_weighting`` says (``_kernel_weights``).
    """
    w = _kernel_weights(nb, cfg)
    wsum = _sum(nb, w)
    support = wsum > 0
    v_cell = _sum2(nb, w) / np.where(support, wsum, 1.0)[:, None]
    others = nb.dist > 0
    mu, cnt = _friction(nb, others)
    v_rel = _sum2(nb, others.astype(np.float64))
    if cfg.v_rel == "mean":
        v_rel = v_rel / np.maximum(cnt, 1)[:, None]
    everybody = nb.everybody
    if len(everybody):
        if cfg.alpha == "vector":
            s_avg = float(np.hypot(*everybody.mean(axis=0)))
        else:
            s_avg = float(np.hypot(everybody[:, 0], everybody[:, 1]).mean())
    else:
        s_avg = 0.0
    if s_avg > V_EPS:
        alpha = np.minimum(np.hypot(v_rel[:, 0], v_rel[:, 1]) / s_avg, cfg.alpha_max)
    else:
        alpha = np.zeros(len(nb.cells))
    force = (cfg.xi - mu + alpha)[:, None] * v_cell - alpha[:, None] * v_rel
    vel = _cap_speed(v_cell + cfg.force_gain_s * force, cfg.max_speed_mps)
    return _values(nb.cells[support], vel[support])


MODELS = {"paper": paper, "langevin": langevin, "kernel": kernel}


def reference_loop(grid: Grid, pos: np.ndarray, vel: np.ndarray, cfg: ExtractConfig) -> tuple[np.ndarray, np.ndarray]:
    """The same equations as ``MODELS[cfg.model]`` (and ``kernel_weighting``), one grid cell at a
    time in plain Python.

    Slow by design: the ground truth for tests and the baseline of
    ``benchmarks/bench_extract.py``. Returns (vel (ncells, 2), support (ncells,))."""
    import math

    pos, vel = clean_inputs(pos, vel)
    res, rc = grid.resolution, cfg.radius_m / grid.resolution
    lim = 1e12
    cells = [
        (
            math.floor(min(max((p[0] - grid.x0) / res, -lim), lim)),
            math.floor(min(max((p[1] - grid.y0) / res, -lim), lim)),
        )
        for p in pos
    ]
    n = len(pos)
    if n:
        mean_v = (sum(v[0] for v in vel) / n, sum(v[1] for v in vel) / n)
        s_vec = math.hypot(*mean_v)
        s_speed = sum(math.hypot(v[0], v[1]) for v in vel) / n
    else:
        s_vec = s_speed = 0.0
    out = np.zeros((grid.nx * grid.ny, 2))
    sup = np.zeros(grid.nx * grid.ny, dtype=bool)
    for iy in range(grid.ny):
        for ix in range(grid.nx):
            own: list[tuple[int, float]] = []  # (k, d) pairs
            near: list[tuple[int, float]] = []
            for k, (cx, cy) in enumerate(cells):
                dc = math.hypot(cy - iy, cx - ix)
                if dc <= rc + 1e-9:
                    (own if dc == 0 else near).append((k, dc * res))
            c = iy * grid.nx + ix
            if near:
                ds = [d for _, d in near]
                mu = 1.0 - (sum(ds) / len(ds)) / max(ds)
            else:
                mu = 0.0
            rx = float(sum(vel[k][0] for k, _ in near))
            ry = float(sum(vel[k][1] for k, _ in near))
            if cfg.model == "paper":
                if own:
                    vx = sum(vel[k][0] for k, _ in own) / len(own)
                    vy = sum(vel[k][1] for k, _ in own) / len(own)
                else:
                    vx = vy = 0.0
                alpha = math.hypot(rx, ry) / s_vec if s_vec > V_EPS else 0.0
                g = cfg.xi - mu + alpha
                out[c] = (g * vx - alpha * rx, g * vy - alpha * ry)
                sup[c] = True
                continue
            ws = wx = wy = 0.0
            pairs = own + near
            dmin = min((d for _, d in pairs), default=0.0)
            closest = [k for k, d in pairs if d <= dmin + 1e-9]
            rx_ref = sum(vel[k][0] for k in closest) / max(len(closest), 1)
            ry_ref = sum(vel[k][1] for k in closest) / max(len(closest), 1)
            for k, d in pairs:
                w = math.exp(-0.5 * (d / cfg.kernel_sigma_m) ** 2)
                if cfg.kernel_weighting == "nearest" and d > dmin + 1e-9:
                    w = 0.0
                elif cfg.kernel_weighting == "agreement":
                    dv2 = (vel[k][0] - rx_ref) ** 2 + (vel[k][1] - ry_ref) ** 2
                    w *= math.exp(-0.5 * dv2 / cfg.agreement_mps**2)
                ws += w
                wx += w * vel[k][0]
                wy += w * vel[k][1]
            if not ws > 0:
                continue
            sup[c] = True
            vx, vy = wx / ws, wy / ws
            if cfg.model == "langevin":
                if cfg.v_rel == "mean" and near:
                    rx, ry = rx / len(near), ry / len(near)
                s_avg = s_vec if cfg.alpha == "vector" else s_speed
                alpha = min(math.hypot(rx, ry) / s_avg, cfg.alpha_max) if s_avg > V_EPS else 0.0
                g = cfg.xi - mu + alpha
                fx, fy = g * vx - alpha * rx, g * vy - alpha * ry
                vx, vy = vx + cfg.force_gain_s * fx, vy + cfg.force_gain_s * fy
            s = math.hypot(vx, vy)
            if s > cfg.max_speed_mps:
                vx, vy = vx * cfg.max_speed_mps / s, vy * cfg.max_speed_mps / s
            out[c] = (vx, vy)
    return _finish(out), sup
