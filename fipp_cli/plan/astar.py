"""A* on a grid whose move costs come from :mod:`fipp_cli.plan.costs`, compiled with numba.

The inner loop computes each move's cost on the fly (no graph is built), keeps an indexed
4-ary heap keyed by ``(f, h)`` (ties broken towards the goal) with decrease-key, and
closes each cell once; with a consistent heuristic that is optimal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .costs import NO_DYNAMICS, dynamics_penalty, edge_cost, flow_penalty, heuristic


@dataclass(frozen=True)
class SearchResult:
    """A found path as cell indices (iy, ix), its cost, and the work it took."""

    cost: float
    cells: np.ndarray  # (n, 2) int64 (iy, ix), start first
    expanded: int

    @property
    def found(self) -> bool:
        return bool(np.isfinite(self.cost))


@numba.njit(cache=True, inline="always")
def _less(fa: float, ha: float, fb: float, hb: float) -> bool:
    return fa < fb or (fa == fb and ha < hb)


@numba.njit(cache=True, inline="always")
def _up(
    H: np.ndarray, pos: np.ndarray, i: int,
) -> None:
    """Sift slot i up in the packed heap H (rows f, h, node)."""
    f = H[i, 0]
    h = H[i, 1]
    n = H[i, 2]
    while i > 0:
        p = (i - 1) >> 2
        if _less(f, h, H[p, 0], H[p, 1]):
            H[i, 0] = H[p, 0]
            H[i, 1] = H[p, 1]
            H[i, 2] = H[p, 2]
            pos[int(H[i, 2])] = i
            i = p
        else:
            break
    H[i, 0] = f
    H[i, 1] = h
    H[i, 2] = n
    pos[int(n)] = i


@numba.njit(cache=True, inline="always")
def pop_min(H: np.ndarray, pos: np.ndarray, size: int) -> tuple[int, int]:
    """Remove the packed heap's top node: (its node, the new size); ``pos`` marks it closed (-2)."""
    a = int(H[0, 2])
    size -= 1
    pos[a] = -2
    if size > 0:
        H[0, 0] = H[size, 0]
        H[0, 1] = H[size, 1]
        H[0, 2] = H[size, 2]
        _down(H, pos, 0, size)
    return a, size


@numba.njit(cache=True, inline="always")
def push(H: np.ndarray, pos: np.ndarray, size: int, node: int, f: float, h: float) -> int:
    """Add ``node`` keyed ``(f, h)`` to the packed heap of ``size`` rows; the new size."""
    H[size, 0] = f
    H[size, 1] = h
    H[size, 2] = node
    _up(H, pos, size)
    return size + 1


@numba.njit(cache=True, inline="always")
def decrease(H: np.ndarray, pos: np.ndarray, slot: int, f: float) -> None:
    """Lower the key of the node in heap row ``slot`` to ``f`` (its ``h`` stays)."""
    H[slot, 0] = f
    _up(H, pos, slot)


@numba.njit(cache=True)
def walk_back(parent: np.ndarray, goal: int) -> np.ndarray:
    """The nodes from the start (``parent`` -1) to ``goal``, in order."""
    n = 1
    c = goal
    while parent[c] != -1:
        c = parent[c]
        n += 1
    nodes = np.empty(n, dtype=np.int64)
    c = goal
    for i in range(n - 1, -1, -1):
        nodes[i] = c
        c = parent[c]
    return nodes


@numba.njit(cache=True, inline="always")
def _down(
    H: np.ndarray, pos: np.ndarray, i: int, size: int,
) -> None:
    """Sift slot i down in the packed heap H."""
    f = H[i, 0]
    h = H[i, 1]
    n = H[i, 2]
    while True:
        c0 = 4 * i + 1
        if c0 >= size:
            break
        c = c0
        for j in range(c0 + 1, min(c0 + 4, size)):
            if _less(H[j, 0], H[j, 1], H[c, 0], H[c, 1]):
                c = j
        if _less(H[c, 0], H[c, 1], f, h):
            H[i, 0] = H[c, 0]
            H[i, 1] = H[c, 1]
            H[i, 2] = H[c, 2]
            pos[int(H[i, 2])] = i
            i = c
        else:
            break
    H[i, 0] = f
    H[i, 1] = h
    H[i, 2] = n
    pos[int(n)] = i


@numba.njit(cache=True)
def astar_kernel(
    free: np.ndarray, u: np.ndarray, v: np.ndarray, node_w: np.ndarray,
    table: np.ndarray, length: np.ndarray, ux: np.ndarray, uy: np.ndarray,
    mode: int, prm: np.ndarray, dyn: np.ndarray, x0: float, y0: float, res: float,
    hmode: int, hscale: float, lmax: float,
    sy: int, sx: int, gy: int, gx: int,
) -> tuple[float, np.ndarray, int]:
    """A* from (sy, sx) to (gy, gx); returns (cost, path (n, 2), expanded).

    ``dyn``: the map of dynamics' terms (``costs.DynamicsLayer.terms``) for ``MODE_DYNAMICS``.

    Indexed 4-ary heap keyed by (f, h) with decrease-key: each cell is in the heap at most
    once, ``pos`` is its slot (-1 never reached, -2 closed).
    """
    ny, nx = free.shape
    N = ny * nx
    K = table.shape[0]
    g = np.empty(N)
    parent = np.empty(N, dtype=np.int64)
    pos = np.full(N, -1, dtype=np.int64)
    H = np.empty((N, 3))  # heap rows: f, h, node (exact as float64): a slot and its children are contiguous
    size = 0
    s = sy * nx + sx
    goal = gy * nx + gx
    sxm = x0 + (sx + 0.5) * res
    sym = y0 + (sy + 0.5) * res
    gxm = x0 + (gx + 0.5) * res
    gym = y0 + (gy + 0.5) * res
    lens = length * res
    g[s] = 0.0
    parent[s] = -1
    h0 = heuristic(hmode, sy, sx, gy, gx, res, hscale, lmax)
    size = push(H, pos, 0, s, h0, h0)
    expanded = 0
    found = False
    while size > 0:
        a, size = pop_min(H, pos, size)
        expanded += 1
        if a == goal:
            found = True
            break
        iy = a // nx
        ix = a - iy * nx
        ga = g[a]
        if mode != 2:
            ua = u[iy, ix]
            va = v[iy, ix]
        for k in range(K):
            by = iy + table[k, 0]
            bx = ix + table[k, 1]
            if by < 0 or by >= ny or bx < 0 or bx >= nx or not free[by, bx]:
                continue
            b = by * nx + bx
            pb = pos[b]
            if pb == -2:
                continue
            if not free[iy + table[k, 2], ix + table[k, 3]] or not free[iy + table[k, 4], ix + table[k, 5]]:
                continue
            if mode == 0:  # the fipp branch of edge_cost, without the paper's geometry
                c = lens[k] * (1.0 + prm[0] * flow_penalty(0.5 * (ua + u[by, bx]), 0.5 * (va + v[by, bx]),
                                                          ux[k], uy[k], prm[1], prm[2]))
            elif mode == 2:
                c = node_w[by, bx] * lens[k]
            elif mode == 3:
                c = lens[k] * (1.0 + prm[0] * dynamics_penalty(dyn, iy, ix, by, bx, 0.5 * (ua + u[by, bx]),
                                                               0.5 * (va + v[by, bx]), ux[k], uy[k], prm[1], prm[2]))
            else:
                c = edge_cost(
                    mode, ua, va, u[by, bx], v[by, bx], ux[k], uy[k], lens[k], prm,
                    x0 + (bx + 0.5) * res, y0 + (by + 0.5) * res, sxm, sym, gxm, gym, 1.0,
                )
            gb = ga + c
            if pb == -1:
                hb = heuristic(hmode, by, bx, gy, gx, res, hscale, lmax)
                g[b] = gb
                parent[b] = a
                size = push(H, pos, size, b, gb + hb, hb)
            elif gb < g[b]:
                g[b] = gb
                parent[b] = a
                decrease(H, pos, pb, gb + H[pb, 1])
    if not found:
        return np.inf, np.zeros((0, 2), dtype=np.int64), expanded
    nodes = walk_back(parent, goal)
    path = np.empty((len(nodes), 2), dtype=np.int64)
    for i in range(len(nodes)):
        path[i, 0] = nodes[i] // nx
        path[i, 1] = nodes[i] % nx
    return g[goal], path, expanded


def astar(
    free: np.ndarray, u: np.ndarray, v: np.ndarray, table: np.ndarray, length: np.ndarray,
    ux: np.ndarray, uy: np.ndarray, mode: int, prm: np.ndarray,
    x0: float, y0: float, res: float, hmode: int, hscale: float,
    start: tuple[int, int], goal: tuple[int, int], node_w: np.ndarray | None = None,
    dyn: np.ndarray | None = None,
) -> SearchResult:
    """Typed wrapper around :func:`astar_kernel` (cells are (iy, ix)); ``dyn`` the map of
    dynamics' terms (``costs.DynamicsLayer.terms``, (4, ny, nx)), needed by ``MODE_DYNAMICS``."""
    free8 = np.ascontiguousarray(free, dtype=np.uint8)
    nw = np.ones((1, 1)) if node_w is None else np.ascontiguousarray(node_w, dtype=np.float64)
    if mode == 3 and (dyn is None or dyn.shape != (4, *free.shape)):
        raise ValueError("MODE_DYNAMICS needs the map of dynamics' terms (4, ny, nx) on the search grid")
    dterms = NO_DYNAMICS if dyn is None else np.ascontiguousarray(dyn, dtype=np.float64)
    lmax = float(length.max() * res)
    cost, path, expanded = astar_kernel(
        free8, np.ascontiguousarray(u, dtype=np.float64), np.ascontiguousarray(v, dtype=np.float64), nw,
        table, length, ux, uy, int(mode), prm, dterms, float(x0), float(y0), float(res),
        int(hmode), float(hscale), lmax, int(start[0]), int(start[1]), int(goal[0]), int(goal[1]),
    )
    return SearchResult(float(cost), path, int(expanded))
