"""A* on a grid whose move costs come from :mod:`fipp_cli.plan.costs`, compiled with numba.

The inner loop computes each move's cost on the fly (no graph is built), keeps a binary
heap keyed by ``(f, h)`` (ties broken towards the goal) with lazy deletion, and closes
each cell once; with a consistent heuristic that is optimal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .costs import edge_cost, heuristic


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


@numba.njit(cache=True)
def _heap_push(hf, hh, hn, size, f, h, n):  # noqa: ANN001, ANN202 - numba
    if size == hf.shape[0]:
        nf = np.empty(2 * size)
        nh = np.empty(2 * size)
        nn = np.empty(2 * size, dtype=np.int64)
        nf[:size] = hf
        nh[:size] = hh
        nn[:size] = hn
        hf, hh, hn = nf, nh, nn
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if _less(f, h, hf[p], hh[p]):
            hf[i] = hf[p]
            hh[i] = hh[p]
            hn[i] = hn[p]
            i = p
        else:
            break
    hf[i] = f
    hh[i] = h
    hn[i] = n
    return hf, hh, hn, size + 1


@numba.njit(cache=True)
def _heap_pop(hf, hh, hn, size):  # noqa: ANN001, ANN202 - numba
    top = hn[0]
    size -= 1
    f = hf[size]
    h = hh[size]
    n = hn[size]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _less(hf[c + 1], hh[c + 1], hf[c], hh[c]):
            c += 1
        if _less(hf[c], hh[c], f, h):
            hf[i] = hf[c]
            hh[i] = hh[c]
            hn[i] = hn[c]
            i = c
        else:
            break
    if size > 0:
        hf[i] = f
        hh[i] = h
        hn[i] = n
    return top, size


@numba.njit(cache=True)
def astar_kernel(
    free: np.ndarray, u: np.ndarray, v: np.ndarray, node_w: np.ndarray,
    table: np.ndarray, length: np.ndarray, ux: np.ndarray, uy: np.ndarray,
    mode: int, prm: np.ndarray, x0: float, y0: float, res: float,
    hmode: int, hscale: float, lmax: float,
    sy: int, sx: int, gy: int, gx: int,
):  # noqa: ANN201 - numba
    """A* from (sy, sx) to (gy, gx); returns (cost, path (n, 2), expanded)."""
    ny, nx = free.shape
    N = ny * nx
    K = table.shape[0]
    g = np.full(N, np.inf)
    parent = np.full(N, -1, dtype=np.int64)
    closed = np.zeros(N, dtype=np.uint8)
    cap = 1 << 12
    hf = np.empty(cap)
    hh = np.empty(cap)
    hn = np.empty(cap, dtype=np.int64)
    size = 0
    s = sy * nx + sx
    goal = gy * nx + gx
    sxm = x0 + (sx + 0.5) * res
    sym = y0 + (sy + 0.5) * res
    gxm = x0 + (gx + 0.5) * res
    gym = y0 + (gy + 0.5) * res
    g[s] = 0.0
    h0 = heuristic(hmode, sy, sx, gy, gx, res, hscale, lmax)
    hf, hh, hn, size = _heap_push(hf, hh, hn, size, h0, h0, s)
    expanded = 0
    while size > 0:
        a, size = _heap_pop(hf, hh, hn, size)
        if closed[a]:
            continue
        closed[a] = 1
        expanded += 1
        if a == goal:
            break
        iy = a // nx
        ix = a - iy * nx
        ga = g[a]
        for k in range(K):
            by = iy + table[k, 0]
            bx = ix + table[k, 1]
            if by < 0 or by >= ny or bx < 0 or bx >= nx or not free[by, bx]:
                continue
            b = by * nx + bx
            if closed[b]:
                continue
            if not free[iy + table[k, 2], ix + table[k, 3]] or not free[iy + table[k, 4], ix + table[k, 5]]:
                continue
            if mode == 2:
                c = node_w[by, bx] * length[k] * res
            else:
                c = edge_cost(
                    mode, u[iy, ix], v[iy, ix], u[by, bx], v[by, bx], ux[k], uy[k], length[k] * res, prm,
                    x0 + (bx + 0.5) * res, y0 + (by + 0.5) * res, sxm, sym, gxm, gym, 1.0,
                )
            gb = ga + c
            if gb < g[b]:
                g[b] = gb
                parent[b] = a
                hb = heuristic(hmode, by, bx, gy, gx, res, hscale, lmax)
                hf, hh, hn, size = _heap_push(hf, hh, hn, size, gb + hb, hb, b)
    if not closed[goal]:
        return np.inf, np.zeros((0, 2), dtype=np.int64), expanded
    n = 1
    c = goal
    while c != s:
        c = parent[c]
        n += 1
    path = np.empty((n, 2), dtype=np.int64)
    c = goal
    for i in range(n - 1, -1, -1):
        path[i, 0] = c // nx
        path[i, 1] = c % nx
        c = parent[c]
    return g[goal], path, expanded


def astar(
    free: np.ndarray, u: np.ndarray, v: np.ndarray, table: np.ndarray, length: np.ndarray,
    ux: np.ndarray, uy: np.ndarray, mode: int, prm: np.ndarray,
    x0: float, y0: float, res: float, hmode: int, hscale: float,
    start: tuple[int, int], goal: tuple[int, int], node_w: np.ndarray | None = None,
) -> SearchResult:
    """Typed wrapper around :func:`astar_kernel` (cells are (iy, ix))."""
    free8 = np.ascontiguousarray(free, dtype=np.uint8)
    nw = np.ones((1, 1)) if node_w is None else np.ascontiguousarray(node_w, dtype=np.float64)
    lmax = float(length.max() * res)
    cost, path, expanded = astar_kernel(
        free8, np.ascontiguousarray(u, dtype=np.float64), np.ascontiguousarray(v, dtype=np.float64), nw,
        table, length, ux, uy, int(mode), prm, float(x0), float(y0), float(res),
        int(hmode), float(hscale), lmax, int(start[0]), int(start[1]), int(goal[0]), int(goal[1]),
    )
    return SearchResult(float(cost), path, int(expanded))
