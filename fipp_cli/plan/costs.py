"""Action costs and heuristics on a grid with a frozen flow frame.

Three cost models (``docs/planning.md`` has the derivation):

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
- ``dynamics``: ``L * (1 + w * pen_dyn)`` with the flow term read from the map of dynamics
  (``fipp_cli.flow.dynamics``, per-cell direction components) where it is confident, and
  ``fipp``'s ``pen`` of the frozen frame where it is not: per cell ``c * D(d) + (1 - c) * pen``
  with ``D(d) = rho * sum_j pi_j (1 - cos(theta_j - theta_d)) / 2 * min(s_j, f_sat) / v_ref``
  (components ``j``: share ``pi_j``, direction ``theta_j``, speed ``s_j``; ``rho`` the motion
  ratio, ``c = W / (W + prior)`` the confidence; see :func:`dynamics_layer`). Every move still
  costs at least ``L``: the same heuristics as ``fipp``.

One scalar function (:func:`edge_cost`) defines a move's cost; the A* kernel calls it inline,
and :func:`edge_cost_array` uses it to build explicit graphs (LAO*'s MDP, the Dijkstra
benchmark), so every planner and baseline works on the same numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numba
import numpy as np

from ..errors import BadInputError

if TYPE_CHECKING:
    from ..flow.dynamics import DynamicsMap
    from ..flow.grid import Grid

MODE_FIPP = 0
MODE_PAPER = 1
MODE_NODE = 2
MODE_DYNAMICS = 3

#: the cost models of ``plan.cost`` (``--cost``)
COST_MODELS: tuple[str, ...] = ("fipp", "paper", "dynamics")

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


def check_cost_model(name: str, where: str | None = None) -> str:
    """``name`` if it is a cost model, else BadInputError (exit 2) listing the known ones."""
    if name not in COST_MODELS:
        raise BadInputError(f"unknown cost model {name!r}; known: {', '.join(COST_MODELS)}", where)
    return name


def cost_mode(name: str) -> int:
    """The kernels' MODE_* of a cost model name."""
    return {"fipp": MODE_FIPP, "paper": MODE_PAPER, "dynamics": MODE_DYNAMICS}[check_cost_model(name)]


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
def move_allowed(free: np.ndarray, table: np.ndarray, k: int, ay: int, ax: int) -> bool:
    """Whether move ``k`` (a row of ``Moves.table``) from cell (ay, ax) ends on a free cell of the grid
    without cutting a blocked corner (the cost arrays and the A* through time; ``astar_kernel`` inlines
    the same rule with the closed-set test between its two halves, which its hot loop is measured faster with)."""
    ny, nx = free.shape
    by = ay + table[k, 0]
    bx = ax + table[k, 1]
    if by < 0 or by >= ny or bx < 0 or bx >= nx or not free[by, bx]:
        return False
    return bool(free[ay + table[k, 2], ax + table[k, 3]] and free[ay + table[k, 4], ax + table[k, 5]])


@numba.njit(cache=True, inline="always")
def flow_penalty(fx: float, fy: float, ux: float, uy: float, ref: float, sat: float) -> float:
    """Dimensionless penalty of moving along unit (ux, uy) through flow (fx, fy) m/s."""
    m = math.sqrt(fx * fx + fy * fy)
    if m <= 0.0:
        return 0.0
    along = fx * ux + fy * uy
    return (m - along) / (2.0 * m) * min(m, sat) / ref


@numba.njit(cache=True, inline="always")
def dynamics_penalty(
    dyn: np.ndarray, ay: int, ax: int, by: int, bx: int, fx: float, fy: float, ux: float, uy: float,
    ref: float, sat: float,
) -> float:
    """Dimensionless penalty of the move a -> b along unit (ux, uy) with the map of dynamics.

    ``dyn`` (4, ny, nx) is :attr:`DynamicsLayer.terms` (``m0, mx, my, c`` per cell): the map's
    disagreement ``(m0 - d.M) / 2 / v_ref`` averaged over the two cells, plus ``fipp``'s
    penalty of the frame's flow ``(fx, fy)`` (mean of the two cells) weighted by ``1 - c``
    (the mean confidence of the two cells): exactly ``fipp``'s penalty where the map knows nothing.
    """
    da = dyn[0, ay, ax] - ux * dyn[1, ay, ax] - uy * dyn[2, ay, ax]
    db = dyn[0, by, bx] - ux * dyn[1, by, bx] - uy * dyn[2, by, bx]
    known = 0.5 * (dyn[3, ay, ax] + dyn[3, by, bx])
    pen: float = max(0.0, 0.25 * (da + db) / ref)
    if known < 1.0:
        pen += (1.0 - known) * flow_penalty(fx, fy, ux, uy, ref, sat)
    return pen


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
                if not move_allowed(free, table, k, iy, ix):
                    continue
                by = iy + table[k, 0]
                bx = ix + table[k, 1]
                if mode == 2:
                    out[k, iy, ix] = node_w[by, bx] * length[k] * res
                else:
                    out[k, iy, ix] = edge_cost(
                        mode, u[iy, ix], v[iy, ix], u[by, bx], v[by, bx], ux[k], uy[k], length[k] * res, prm,
                        x0 + (bx + 0.5) * res, y0 + (by + 0.5) * res, sxm, sym, gxm, gym, 1.0,
                    )
    return out


@numba.njit(cache=True)
def dynamics_edge_cost_array(
    free: np.ndarray, u: np.ndarray, v: np.ndarray, dyn: np.ndarray,
    table: np.ndarray, length: np.ndarray, ux: np.ndarray, uy: np.ndarray, prm: np.ndarray, res: float,
) -> np.ndarray:
    """(K, ny, nx) ``dynamics`` cost of every move from every cell (as the A* kernel's); inf where not allowed."""
    ny, nx = free.shape
    K = table.shape[0]
    out = np.full((K, ny, nx), np.inf)
    for iy in range(ny):
        for ix in range(nx):
            if not free[iy, ix]:
                continue
            for k in range(K):
                if not move_allowed(free, table, k, iy, ix):
                    continue
                by = iy + table[k, 0]
                bx = ix + table[k, 1]
                pen = dynamics_penalty(dyn, iy, ix, by, bx, 0.5 * (u[iy, ix] + u[by, bx]),
                                       0.5 * (v[iy, ix] + v[by, bx]), ux[k], uy[k], prm[1], prm[2])
                out[k, iy, ix] = length[k] * res * (1.0 + prm[0] * pen)
    return out


#: the ``dyn`` argument of the kernels when no map of dynamics is used (never read)
NO_DYNAMICS = np.zeros((4, 1, 1))


@dataclass(frozen=True)
class DynamicsLayer:
    """The map of dynamics laid on a planning grid, for the ``dynamics`` cost and LAO*'s drift.

    ``terms`` (4, ny, nx): per planning cell, from the map cell under its centre, with
    ``s = c * rho`` (confidence times motion ratio) and each component's speed saturated at
    ``f_sat``: ``m0 = s * sum_j pi_j min(s_j, f_sat)`` (m/s), ``(mx, my) = s * sum_j pi_j
    min(s_j, f_sat) (cos theta_j, sin theta_j)`` and ``c``. Then the map's penalty of direction
    ``d`` is ``(m0 - d.(mx, my)) / (2 v_ref)``: ``fipp``'s penalty of the mean velocity plus
    ``(m0 - |M|) / 2``, the motion that opposing components cancel out of a mean.
    ``pi``, ``vel`` (map cells, B components) and ``index`` (map cell of each planning cell,
    -1 outside) serve :func:`lane_flow`.
    """

    terms: np.ndarray  # (4, ny, nx) float64
    pi: np.ndarray  # (M, B) component shares of the map's cells
    vel: np.ndarray  # (M, B, 2) component mean velocities (m/s)
    scale: np.ndarray  # (M,) c * rho
    index: np.ndarray  # (ny, nx) int64 map cell of each planning cell, -1 outside the map
    known_cells: int  # planning cells the map has moving observations in

    @property
    def confidence(self) -> np.ndarray:
        result: np.ndarray = self.terms[3]
        return result


def dynamics_layer(dmap: DynamicsMap | None, grid: Grid, ref_speed: float, saturation: float,
                   prior_weight: float) -> DynamicsLayer | None:
    """The layer of ``dmap`` on ``grid`` (None when the map has no moving observation at all).

    A map cell's confidence is ``W / (W + prior_weight)`` (``W`` its decayed count of moving
    observations; ``extract.dynamics_prior_weight``), as the map's predictor uses it.
    """
    if dmap is None:
        return None
    total = dmap.weight.sum(axis=2)
    if not (total > 0).any():
        return None
    pi, angle, speed, _ = dmap.components()
    with np.errstate(invalid="ignore", divide="ignore"):
        conf = np.where(total > 0, total / (total + prior_weight), 0.0) if prior_weight > 0 else (total > 0) * 1.0
    scale = conf * dmap.motion_ratio()
    mag = pi * np.minimum(speed, saturation)
    m0 = scale * mag.sum(axis=2)
    mx = scale * (mag * np.cos(angle)).sum(axis=2)
    my = scale * (mag * np.sin(angle)).sum(axis=2)
    xs, ys = grid.mesh()
    iy, ix, inside = dmap.grid.index(xs, ys)
    mg = dmap.grid
    flat = np.where(inside, np.clip(iy, 0, mg.ny - 1) * mg.nx + np.clip(ix, 0, mg.nx - 1), -1)
    terms = np.zeros((4, *grid.shape))
    for i, a in enumerate((m0, mx, my, conf)):
        terms[i] = np.where(inside, a.reshape(-1)[np.maximum(flat, 0)], 0.0)
    vel = np.stack([speed * np.cos(angle), speed * np.sin(angle)], axis=-1).reshape(-1, dmap.bins, 2)
    return DynamicsLayer(terms, pi.reshape(-1, dmap.bins), vel, scale.reshape(-1), flat.astype(np.int64),
                         int((terms[3] > 0).sum()))


def lane_flow(layer: DynamicsLayer, u: np.ndarray, v: np.ndarray, mv: Moves) -> tuple[np.ndarray, np.ndarray]:
    """Per move k and cell (K, ny, nx): the flow that may carry the robot off move k (LAO*'s drift).

    The lane the robot is in: the heaviest component within 90 degrees of the move (moving
    with it, the robot is not pushed back); when none goes its way, the map cell's mean
    velocity (everyone opposes the move: the crowd's mean pushes, as ``fipp``). Scaled by
    ``c * rho`` and blended with the frame's flow ``(u, v)`` by ``1 - c``: the frame's flow
    where the map knows nothing.
    """
    cosd = (layer.vel[None, :, :, 0] * mv.ux[:, None, None] + layer.vel[None, :, :, 1] * mv.uy[:, None, None])
    along = (layer.pi[None] > 0) & (cosd > 0)  # (K, M, B)
    heavy = np.argmax(np.where(along, layer.pi[None], -1.0), axis=2)  # (K, M)
    lane = np.take_along_axis(layer.vel[None], heavy[:, :, None, None], axis=2)[:, :, 0]  # (K, M, 2)
    mean = (layer.pi[:, :, None] * layer.vel).sum(axis=1)  # (M, 2)
    flow = np.where(along.any(axis=2)[..., None], lane, mean[None]) * layer.scale[None, :, None]
    idx = np.maximum(layer.index, 0)
    inside = layer.index >= 0
    c = layer.confidence
    fx = np.where(inside, flow[:, idx, 0], 0.0) + (1.0 - c) * u
    fy = np.where(inside, flow[:, idx, 1], 0.0) + (1.0 - c) * v
    return fx, fy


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
