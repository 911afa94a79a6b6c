"""Action costs and heuristics on a grid with a frozen flow frame.

Two cost models (``docs/planning.md`` has the derivation):

- ``fipp`` (default): a move of length ``L`` (m) in unit direction ``d`` through flow ``f``
  (m/s, mean of the two cells' flow) costs ``L * (1 + w * pen)`` with
  ``pen = (|f| - d.f) / (2 |f|) * min(|f|, f_sat) / v_ref``: 0 when moving with the flow,
  ``min(|f|, f_sat) / v_ref`` straight against it. Every move costs at least ``L``, so
  path length (octile, Manhattan or Euclidean distance) is an admissible, consistent
  heuristic and A* stays optimal.
- ``paper``: the paper's literal ``c_a = c_g + c_r + c_f``: distance of the new cell to the
  goal, distance of the new cell to the robot's start, and the same flow term
  ``c_f = w * L * pen``. Its heuristic is the sum of the smallest possible ``c_g`` over
  the remaining moves (admissible and consistent, see :func:`heuristic`).

One scalar function (:func:`edge_cost`) defines a move's cost; the A* kernel calls it inline,
and :func:`edge_cost_array` uses it to build explicit graphs (LAO*'s MDP, the Dijkstra
benchmark), so every planner and baseline works on the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np

MODE_FIPP = 0
MODE_PAPER = 1
MODE_NODE = 2

H_ZERO = 0
H_OCTILE = 1
H_MANHATTAN = 2
H_EUCLID = 3
H_CHEBYSHEV = 4
H_PAPER = 5

_KNIGHT = [(1, 2), (2, 1), (2, -1), (1, -2), (-1, -2), (-2, -1), (-2, 1), (-1, 2)]


@dataclass(frozen=True)
class Moves:
    """The move set of a connectivity: offsets, cells a move must cross, lengths in cells.

    ``table`` rows are ``(dy, dx, cy1, cx1, cy2, cx2)``: the target offset and two cells (relative
    to the source) that must be free too (corner cutting is not allowed).
    """

    table: np.ndarray  # (K, 6) int64
    length: np.ndarray  # (K,) float64, in cells
    ux: np.ndarray  # (K,) unit direction x
    uy: np.ndarray  # (K,) unit direction y

    @property
    def k(self) -> int:
        return len(self.length)


def moves(connectivity: int, corner_check: bool = True) -> Moves:
    """Move set for 4, 8 or 16 connectivity (16 adds the knight moves)."""
    rows: list[tuple[int, int, int, int, int, int]] = []
    for dy, dx in [(0, 1), (1, 0), (0, -1), (-1, 0)]:
        rows.append((dy, dx, 0, 0, 0, 0))
    if connectivity >= 8:
        for dy, dx in [(1, 1), (1, -1), (-1, -1), (-1, 1)]:
            rows.append((dy, dx, dy, 0, 0, dx) if corner_check else (dy, dx, 0, 0, 0, 0))
    if connectivity >= 16:
        for dy, dx in _KNIGHT:
            sy, sx = int(np.sign(dy)), int(np.sign(dx))
            if not corner_check:
                rows.append((dy, dx, 0, 0, 0, 0))
            elif abs(dx) == 2:
                rows.append((dy, dx, 0, sx, dy, sx))
            else:
                rows.append((dy, dx, sy, 0, sy, dx))
    if connectivity not in (4, 8, 16):
        raise ValueError("connectivity must be 4, 8 or 16")
    table = np.array(rows, dtype=np.int64)
    length = np.hypot(table[:, 0], table[:, 1]).astype(np.float64)
    return Moves(table, length, table[:, 1] / length, table[:, 0] / length)


def heuristic_for(connectivity: int, cost: str) -> int:
    """The admissible heuristic kind for a cost model and connectivity."""
    if cost == "paper":
        return H_PAPER
    return {4: H_MANHATTAN, 8: H_OCTILE, 16: H_EUCLID}[connectivity]


@dataclass(frozen=True)
class CostParams:
    """Numbers of the cost model: ``mode`` (MODE_*), flow weight and speeds, geometry."""

    mode: int
    flow_weight: float
    ref_speed: float
    saturation: float

    def array(self) -> np.ndarray:
        return np.array([self.flow_weight, self.ref_speed, self.saturation], dtype=np.float64)


@numba.njit(cache=True, inline="always")
def flow_penalty(fx: float, fy: float, ux: float, uy: float, ref: float, sat: float) -> float:
    """Dimensionless penalty of moving along unit (ux, uy) through flow (fx, fy) m/s."""
    m = math.sqrt(fx * fx + fy * fy)
    if m <= 0.0:
        return 0.0
    along = fx * ux + fy * uy
    return (m - along) / (2.0 * m) * min(m, sat) / ref


@numba.njit(cache=True, inline="always")
def edge_cost(
    mode: int,
    ua: float, va: float, ub: float, vb: float,
    ux: float, uy: float, length_m: float,
    prm: np.ndarray,
    bx: float, by: float, sx: float, sy: float, gx: float, gy: float,
    node_w: float,
) -> float:
    """Cost of one move (see the module docstring); b is the new cell's centre (m)."""
    if mode == 2:
        return node_w * length_m
    pen = flow_penalty(0.5 * (ua + ub), 0.5 * (va + vb), ux, uy, prm[1], prm[2])
    cf = prm[0] * length_m * pen
    if mode == 0:
        fipp_cost: float = length_m + cf
        return fipp_cost
    paper_cost: float = math.hypot(bx - gx, by - gy) + math.hypot(bx - sx, by - sy) + cf
    return paper_cost


@numba.njit(cache=True, inline="always")
def heuristic(hmode: int, iy: int, ix: int, gy: int, gx: int, res: float, scale: float, lmax: float) -> float:
    """Lower bound on the cost from cell (iy, ix) to the goal cell.

    ``H_PAPER`` (``scale`` carries ``D``, the start-goal distance in m): each move brings the
    robot at most ``lmax`` m nearer the goal, so the cell reached by the i-th move is at least
    ``d - i*lmax`` from the goal (a bound on its ``c_g``), and the cell j moves before the goal
    is at least ``D - j*lmax`` from the start (a bound on its ``c_r``). With at least
    ``n = ceil(d/lmax)`` moves left, summing both gives
    ``sum_i max(0, d - i*lmax) + sum_{j<n} max(0, D - j*lmax)``; it is consistent.
    """
    dy = abs(iy - gy)
    dx = abs(ix - gx)
    if hmode == 0:
        return 0.0
    if hmode == 1:
        lo = min(dx, dy)
        hi = max(dx, dy)
        return (hi + (math.sqrt(2.0) - 1.0) * lo) * res * scale
    if hmode == 2:
        return (dx + dy) * res * scale
    if hmode == 3:
        return math.hypot(dx, dy) * res * scale
    if hmode == 4:
        return max(dx, dy) * scale
    d = math.hypot(dx, dy) * res
    m = math.floor(d / lmax + 1e-9)
    hg = m * d - lmax * m * (m + 1) / 2.0
    n = math.ceil(d / lmax - 1e-9)
    k = min(n, math.floor(scale / lmax - 1e-9) + 1) if scale > 0 else 0
    hr = k * scale - lmax * k * (k - 1) / 2.0 if k > 0 else 0.0
    return max(0.0, hg) + max(0.0, hr)


@numba.njit(cache=True)
def edge_cost_array(
    free: np.ndarray, u: np.ndarray, v: np.ndarray, node_w: np.ndarray,
    table: np.ndarray, length: np.ndarray, ux: np.ndarray, uy: np.ndarray,
    mode: int, prm: np.ndarray, x0: float, y0: float, res: float,
    sy_: int, sx_: int, gy_: int, gx_: int,
) -> np.ndarray:
    """(K, ny, nx) cost of every move from every cell; inf where the move is not allowed."""
    ny, nx = free.shape
    K = table.shape[0]
    out = np.full((K, ny, nx), np.inf)
    sxm = x0 + (sx_ + 0.5) * res
    sym = y0 + (sy_ + 0.5) * res
    gxm = x0 + (gx_ + 0.5) * res
    gym = y0 + (gy_ + 0.5) * res
    for iy in range(ny):
        for ix in range(nx):
            if not free[iy, ix]:
                continue
            for k in range(K):
                by = iy + table[k, 0]
                bx = ix + table[k, 1]
                if by < 0 or by >= ny or bx < 0 or bx >= nx or not free[by, bx]:
                    continue
                if not free[iy + table[k, 2], ix + table[k, 3]] or not free[iy + table[k, 4], ix + table[k, 5]]:
                    continue
                if mode == 2:
                    out[k, iy, ix] = node_w[by, bx] * length[k] * res
                else:
                    out[k, iy, ix] = edge_cost(
                        mode, u[iy, ix], v[iy, ix], u[by, bx], v[by, bx], ux[k], uy[k], length[k] * res, prm,
                        x0 + (bx + 0.5) * res, y0 + (by + 0.5) * res, sxm, sym, gxm, gym, 1.0,
                    )
    return out


def csr_graph(costs: np.ndarray, table: np.ndarray) -> Any:
    """The (N, N) sparse matrix of the moves in ``costs`` (for scipy.sparse.csgraph)."""
    from scipy.sparse import csr_matrix

    K, ny, nx = costs.shape
    rows, cols, vals = [], [], []
    idx = np.arange(ny * nx).reshape(ny, nx)
    for k in range(K):
        ok = np.isfinite(costs[k])
        src = idx[ok]
        rows.append(src)
        cols.append(src + table[k, 0] * nx + table[k, 1])
        vals.append(costs[k][ok])
    return csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(ny * nx, ny * nx))
