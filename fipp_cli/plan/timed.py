"""A* with a social cost and, optionally, through time.

A move from ``a`` to ``b`` of length ``L`` (m) entered at time ``t_a`` (s after the plan
time) costs

    L * (1 + w * pen(d, f_k))  +  L * S_k[b]

with ``k`` the frame of ``t_a`` (``k = min(floor(t_a / frame_s + 1/2), T - 1)``): the fipp
flow term of ``docs/planning.md`` on frame ``k`` of a stack of flow frames and a social
penalty per metre ``S_k`` (``social_map``: a Gaussian of the predicted pedestrians of frame
``k``). The robot's time at ``b`` is ``t_a + L / speed``. With one frame (``T = 1``) this
is the frozen-frame search of ``fipp plan`` plus the social term; with more frames the
cost of entering a cell uses the field at the time the robot would get there (the last
observed frame first, then the forecast frames).

With the map of dynamics (``dyn``, ``costs.DynamicsLayer.terms``) ``pen`` is the ``dynamics``
cost's (``costs.dynamics_penalty``): the map's (one, for every frame: it is the crowd's usual
motion) where it is confident, frame ``k``'s ``fipp`` penalty where it is not.

Every move still costs at least ``L``, so octile distance is admissible. With costs that
depend on the arrival time, closing each cell once (on its first, cheapest label) is the
usual approximation of time-dependent A*: it is exact when the costs do not depend on
time (``T = 1``, tested against ``astar``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from ..flow.field import FlowField
from ..flow.grid import Grid
from ..flow.models import disk_stencil
from .astar import decrease, pop_min, push, walk_back
from .costs import NO_DYNAMICS, dynamics_penalty, flow_penalty, heuristic, move_allowed

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class TimedResult:
    """A path as cells (iy, ix), its cost, its arrival times (s) and the cells closed."""

    cost: float
    cells: NDArray[np.int64]
    times: F64
    expanded: int

    @property
    def found(self) -> bool:
        return bool(np.isfinite(self.cost))


@numba.njit(cache=True)
def timed_astar_kernel(free, U, V, S, frame_s, speed, table, length, ux, uy, prm, dyn, use_dyn, res, sy, sx, gy, gx):  # type: ignore[no-untyped-def]
    """A* on frames (T, ny, nx) of flow U, V and social penalty S; returns (cost, path, times, expanded).

    ``use_dyn``: the flow term is ``dynamics_penalty`` with ``dyn`` (4, ny, nx), else ``flow_penalty``."""
    T, ny, nx = U.shape
    N = ny * nx
    K = table.shape[0]
    g = np.empty(N)
    tarr = np.empty(N)
    parent = np.empty(N, dtype=np.int64)
    pos = np.full(N, -1, dtype=np.int64)
    H = np.empty((N, 3))
    s = sy * nx + sx
    goal = gy * nx + gx
    lmax = 0.0
    for k in range(K):
        lmax = max(lmax, length[k] * res)
    g[s] = 0.0
    tarr[s] = 0.0
    parent[s] = -1
    h0 = heuristic(1, sy, sx, gy, gx, res, 1.0, lmax)
    size = push(H, pos, 0, s, h0, h0)
    expanded = 0
    found = False
    while size > 0:
        a, size = pop_min(H, pos, size)
        expanded += 1
        if a == goal:
            found = True
            break
        ay = a // nx
        ax = a - ay * nx
        ta = tarr[a]
        kf = int(ta / frame_s + 0.5)
        if kf > T - 1:
            kf = T - 1
        for k in range(K):
            if not move_allowed(free, table, k, ay, ax):
                continue
            by = ay + table[k, 0]
            bx = ax + table[k, 1]
            b = by * nx + bx
            if pos[b] == -2:
                continue
            L = length[k] * res
            fx = 0.5 * (U[kf, ay, ax] + U[kf, by, bx])
            fy = 0.5 * (V[kf, ay, ax] + V[kf, by, bx])
            if use_dyn:
                pen = dynamics_penalty(dyn, ay, ax, by, bx, fx, fy, ux[k], uy[k], prm[1], prm[2])
            else:
                pen = flow_penalty(fx, fy, ux[k], uy[k], prm[1], prm[2])
            c = L * (1.0 + prm[0] * pen) + L * S[kf, by, bx]
            gb = g[a] + c
            if pos[b] == -1:
                g[b] = gb
                tarr[b] = ta + L / speed
                parent[b] = a
                hb = heuristic(1, by, bx, gy, gx, res, 1.0, lmax)
                size = push(H, pos, size, b, gb + hb, hb)
            elif gb < g[b]:
                g[b] = gb
                tarr[b] = ta + L / speed
                parent[b] = a
                i = pos[b]
                decrease(H, pos, i, gb + H[i, 1])
    if not found:
        return np.inf, np.zeros((0, 2), dtype=np.int64), np.zeros(0), expanded
    nodes = walk_back(parent, goal)
    path = np.empty((len(nodes), 2), dtype=np.int64)
    times = np.empty(len(nodes))
    for i in range(len(nodes)):
        path[i, 0] = nodes[i] // nx
        path[i, 1] = nodes[i] - (nodes[i] // nx) * nx
        times[i] = tarr[nodes[i]]
    return g[goal], path, times, expanded


def timed_astar(
    free: NDArray[np.bool_], U: F64, V: F64, S: F64, frame_s: float, speed: float, table: NDArray[np.int64],
    length: F64, ux: F64, uy: F64, prm: F64, res: float, start: tuple[int, int], goal: tuple[int, int],
    dyn: F64 | None = None,
) -> TimedResult:
    """Typed wrapper of :func:`timed_astar_kernel`; U, V, S are (T, ny, nx) or (ny, nx); ``dyn`` the
    map of dynamics' terms (4, ny, nx) for the ``dynamics`` cost (None: the ``fipp`` cost)."""
    U3, V3, S3 = (np.ascontiguousarray(np.asarray(a, dtype=np.float64).reshape((-1, *free.shape))) for a in (U, V, S))
    if dyn is not None and dyn.shape != (4, *free.shape):
        raise ValueError("the map of dynamics' terms must be (4, ny, nx) on the search grid")
    dterms = NO_DYNAMICS if dyn is None else np.ascontiguousarray(dyn, dtype=np.float64)
    cost, path, times, expanded = timed_astar_kernel(
        np.ascontiguousarray(free, dtype=np.uint8), U3, V3, S3, float(frame_s), float(speed), table, length, ux, uy,
        np.ascontiguousarray(prm, dtype=np.float64), dterms, dyn is not None, float(res), int(start[0]), int(start[1]),
        int(goal[0]),
        int(goal[1]),
    )
    return TimedResult(float(cost), path, times, int(expanded))


_WARM = False


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernel once, so that timings exclude it."""
    global _WARM
    if _WARM:
        return
    from .costs import moves

    m = moves(8)
    z = np.zeros((1, 3, 3))
    for dyn in (None, np.zeros((4, 3, 3))):
        timed_astar(np.ones((3, 3), bool), z, z, z, 1.0, 1.0, m.table, m.length, m.ux, m.uy,
                    np.array([2.0, 1.0, 2.0]), 1.0, (0, 0), (2, 2), dyn)
    _WARM = True


def social_map(grid: Grid, xy: F64, weight: float, sigma_m: float) -> F64:
    """Social penalty per metre (ny, nx): ``weight * sum_j exp(-d_j^2 / (2 sigma^2))`` over the
    pedestrians ``xy`` (m, 2), cut at 3 sigma (a disk stencil around each one's cell; no loop
    over cells or people)."""
    out = np.zeros(grid.nx * grid.ny)
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    xy = xy[np.isfinite(xy).all(axis=1)]
    if weight <= 0 or len(xy) == 0:
        return out.reshape(grid.shape)
    r = grid.resolution
    dy, dx, _ = disk_stencil(3.0 * sigma_m / r)
    ix = np.floor((xy[:, 0] - grid.x0) / r).astype(np.int64)
    iy = np.floor((xy[:, 1] - grid.y0) / r).astype(np.int64)
    cx = ix[:, None] + dx[None, :]
    cy = iy[:, None] + dy[None, :]
    ddx = grid.x0 + (cx + 0.5) * r - xy[:, 0:1]
    ddy = grid.y0 + (cy + 0.5) * r - xy[:, 1:2]
    w = np.exp(-(ddx**2 + ddy**2) / (2.0 * sigma_m**2))
    inside = (cx >= 0) & (cx < grid.nx) & (cy >= 0) & (cy < grid.ny)
    out += np.bincount((cy * grid.nx + cx)[inside], weights=w[inside], minlength=grid.nx * grid.ny)
    return (weight * out).reshape(grid.shape)


def add_node_cost(costs: F64, node: F64, table: NDArray[np.int64], length: F64, res: float) -> F64:
    """Edge costs (K, ny, nx) plus ``L * node[b]`` for every allowed move into ``b`` (inf stays inf)."""
    K, ny, nx = costs.shape
    out: F64 = np.array(costs, dtype=np.float64, copy=True)
    pad = np.pad(node, 2)
    for k in range(K):  # one vectorised shift per move direction
        dy, dx = int(table[k, 0]), int(table[k, 1])
        shifted = pad[2 + dy : 2 + dy + ny, 2 + dx : 2 + dx + nx]
        out[k] += length[k] * res * shifted
    return out


def field_frames(field: FlowField, k: int, horizon_s: float) -> tuple[F64, F64, float]:
    """Flow frames (T, ny, nx) of ``field`` from frame ``k`` to the last within ``horizon_s`` after it,
    and their period (s, the median spacing of those frames; 1 s with one frame)."""
    t = np.asarray(field.times, dtype=np.float64)
    k2 = int(np.searchsorted(t, t[k] + horizon_s + 1e-9, side="right"))
    idx = range(k, max(k + 1, k2))
    frames = [field.frame(i) for i in idx]
    U = np.stack([np.asarray(f[0], dtype=np.float64) for f in frames])
    V = np.stack([np.asarray(f[1], dtype=np.float64) for f in frames])
    period = float(np.median(np.diff(t[k : k + len(frames)]))) if len(frames) > 1 else 1.0
    return U, V, period if period > 0 else 1.0
