"""Flow-Informed LAO*: the improved (depth-first) LAO* of Hansen and Zilberstein (2001).

The MDP: states are free cells, actions the moves of the connectivity, each costing its
:func:`~fipp_cli.plan.costs.edge_cost`. The crowd perturbs a move's outcome: with
probability ``p = p_max * min(1, c / v_drift)``, where ``c = max(0, -d.f)`` is the flow's
speed against the move (m/s), the robot is carried one cell along the flow instead (to the
legal neighbour whose direction is nearest the flow's; it stays put when there is none);
otherwise it arrives where it meant to. The action's cost is paid either way.
With ``p_max = 0`` every move is deterministic and LAO* returns A*'s cost. With the
``dynamics`` cost the flow of a move is the lane the robot is in (``costs.lane_flow``: the
heaviest component of the map within 90 degrees of the move, else the map's mean), per move.

Improved LAO*: repeat a depth-first traversal of the best partial solution graph from the
start; in postorder expand each unexpanded tip and back up every visited state
(``V(s) = min_a c(s,a) + (1-p) V(s_a) + p V(drift_a)``); stop when a traversal expands
nothing and the final solution graph has no unexpanded state and Bellman residuals below
``epsilon``. Values start at an admissible heuristic: by default a lower bound of the
expected cost settled like Dijkstra (:func:`hexp_kernel`: a move that may be pushed back
costs ``c / (1 - p)`` on top of its intended cell), else the cost to the goal when the robot
may choose each move's outcome (:func:`hmin_kernel`), else path length times the smallest
cost per metre; states outside the solution graph stay unexpanded.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np

from .astar import decrease, pop_min, push
from .costs import heuristic


@dataclass(frozen=True)
class Mdp:
    """Flattened MDP on a grid: per action k and state n, outcomes, drift probability, cost."""

    succ: np.ndarray  # (K, N) int64, -1 where the move is not allowed
    drift: np.ndarray  # (K, N) int64, the cell the flow carries the robot to
    p_drift: np.ndarray  # (K, N) float64
    cost: np.ndarray  # (K, N) float64
    shape: tuple[int, int]
    table: np.ndarray  # (K, 6) the move set (see costs.Moves)
    drift_cost: np.ndarray  # (K, N) cheapest action of a state whose drift lands on its neighbour k (inf: none)

    @cached_property
    def by_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``succ, drift, p_drift, cost`` as (N, K) copies: a backup reads one row of each.

        LAO* and its heuristic visit states in search order, not index order; with the
        (K, N) layout every backup touches 4 K cache lines, with this one 4 (measured 1.3x
        to 2x faster on ``benchmarks/bench_plan.py``); cell indices as int32 (another 14 %).
        Value iteration sweeps states in index order and keeps the (K, N) arrays. Built on
        first use, kept with the MDP.
        """
        return (np.ascontiguousarray(self.succ.T, dtype=np.int32), np.ascontiguousarray(self.drift.T, dtype=np.int32),
                np.ascontiguousarray(self.p_drift.T), np.ascontiguousarray(self.cost.T))

    @cached_property
    def drift_mask(self) -> np.ndarray:
        """(N, K) bit masks: bit k of ``[a, j]`` when action k of state a may drift to a + move j
        (:func:`hexp_kernel` finds the actions a settled state is an outcome of without a loop
        over every action of every neighbour). Built on first use."""
        _, drift, pd, _ = self.by_state
        return _drift_mask(drift, pd, self.table, self.shape[1])


@dataclass(frozen=True)
class LaoResult:
    """Values, policy (action index per state, -1 none) and most likely path of a solve."""

    cost: float  # expected cost from the start, V(start)
    values: np.ndarray  # (N,) float64 (heuristic values where never expanded)
    policy: np.ndarray  # (N,) int64
    cells: np.ndarray  # (n, 2) most likely path, (iy, ix)
    expanded: int
    iterations: int
    backups: int
    converged: bool
    path_complete: bool  # the most likely path reaches the goal

    @property
    def found(self) -> bool:
        return bool(np.isfinite(self.cost))


@numba.njit(cache=True)
def _build_mdp(
    costs: np.ndarray, u: np.ndarray, v: np.ndarray, table: np.ndarray, ux: np.ndarray, uy: np.ndarray,
    pmax: float, vdrift: float, FX: np.ndarray, FY: np.ndarray, per_move: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    K, ny, nx = costs.shape
    N = ny * nx
    succ = np.full((K, N), -1, dtype=np.int64)
    drift = np.full((K, N), -1, dtype=np.int64)
    pd = np.zeros((K, N))
    cost = np.full((K, N), np.inf)
    dcost = np.full((K, N), np.inf)
    for iy in range(ny):
        for ix in range(nx):
            a = iy * nx + ix
            for k in range(K):
                c = costs[k, iy, ix]
                if not np.isfinite(c):
                    continue
                by = iy + table[k, 0]
                bx = ix + table[k, 1]
                b = by * nx + bx
                succ[k, a] = b
                cost[k, a] = c
                if per_move:  # the flow of move k in each cell (the lane the robot is in)
                    fx = 0.5 * (FX[k, iy, ix] + FX[k, by, bx])
                    fy = 0.5 * (FY[k, iy, ix] + FY[k, by, bx])
                else:
                    fx = 0.5 * (u[iy, ix] + u[by, bx])
                    fy = 0.5 * (v[iy, ix] + v[by, bx])
                counter = -(fx * ux[k] + fy * uy[k])
                p = 0.0
                if counter > 0.0 and pmax > 0.0:
                    p = pmax * min(1.0, counter / vdrift)
                if p <= 0.0:
                    drift[k, a] = b
                    continue
                pd[k, a] = p
                bestdot = 0.0
                target = a
                jt = -1
                for j in range(K):
                    if not np.isfinite(costs[j, iy, ix]):
                        continue
                    dot = fx * ux[j] + fy * uy[j]
                    if dot > bestdot:
                        bestdot = dot
                        target = (iy + table[j, 0]) * nx + ix + table[j, 1]
                        jt = j
                drift[k, a] = target
                if jt >= 0 and c < dcost[jt, a]:
                    dcost[jt, a] = c
    return succ, drift, pd, cost, dcost


def build_mdp(
    costs: np.ndarray, u: np.ndarray, v: np.ndarray, table: np.ndarray, ux: np.ndarray, uy: np.ndarray,
    drift_max_prob: float, drift_speed: float, flow: tuple[np.ndarray, np.ndarray] | None = None,
) -> Mdp:
    """The MDP of the moves in ``costs`` (K, ny, nx) with the flow (u, v) perturbing them; ``flow``
    (two (K, ny, nx) arrays, ``costs.lane_flow``) replaces (u, v) by a flow per move."""
    per_move = flow is not None
    FX, FY = (np.zeros((1, 1, 1)), np.zeros((1, 1, 1))) if flow is None else (
        np.ascontiguousarray(flow[0], dtype=np.float64), np.ascontiguousarray(flow[1], dtype=np.float64))
    if per_move and (FX.shape != costs.shape or FY.shape != costs.shape):
        raise ValueError("build_mdp: the flow per move must be (K, ny, nx) like the costs")
    succ, drift, pd, cost, dcost = _build_mdp(
        np.ascontiguousarray(costs, dtype=np.float64), np.ascontiguousarray(u, dtype=np.float64),
        np.ascontiguousarray(v, dtype=np.float64), table, ux, uy, float(drift_max_prob), float(drift_speed),
        FX, FY, per_move,
    )
    return Mdp(succ, drift, pd, cost, costs.shape[1:], np.ascontiguousarray(table, dtype=np.int64), dcost)


@numba.njit(cache=True)
def _drift_mask(drift: np.ndarray, pd: np.ndarray, table: np.ndarray, nx: int) -> np.ndarray:
    """(N, K) int64: bit k of ``[a, j]`` set when action k of a may drift to its neighbour a + move j."""
    N, K = drift.shape
    out = np.zeros((N, K), dtype=np.int64)
    for a in range(N):
        ay = a // nx
        ax = a - ay * nx
        for k in range(K):
            if pd[a, k] <= 0.0:
                continue
            d = drift[a, k]
            dy = d // nx - ay
            dx = d - (d // nx) * nx - ax
            for j in range(K):
                if table[j, 0] == dy and table[j, 1] == dx:
                    out[a, j] |= 1 << k
    return out


@numba.njit(cache=True, inline="always")
def _backup(
    a: int, succ: np.ndarray, drift: np.ndarray, pd: np.ndarray, cost: np.ndarray, V: np.ndarray,
) -> tuple[float, int]:
    K = succ.shape[0]
    best = np.inf
    arg = -1
    for k in range(K):
        b = succ[k, a]
        if b < 0:
            continue
        p = pd[k, a]
        q = cost[k, a] + (1.0 - p) * V[b] + p * V[drift[k, a]]
        if q < best:
            best = q
            arg = k
    return best, arg



@numba.njit(cache=True, inline="always")
def _backup_s(
    a: int, succ: np.ndarray, drift: np.ndarray, pd: np.ndarray, cost: np.ndarray, V: np.ndarray,
) -> tuple[float, int]:
    K = succ.shape[1]
    best = np.inf
    arg = -1
    for k in range(K):
        b = succ[a, k]
        if b < 0:
            continue
        p = pd[a, k]
        q = cost[a, k] + (1.0 - p) * V[b] + p * V[drift[a, k]]
        if q < best:
            best = q
            arg = k
    return best, arg

@numba.njit(cache=True)
def heuristic_values(
    shape_y: int, shape_x: int, hmode: int, gy: int, gx: int, res: float, scale: float, lmax: float,
) -> np.ndarray:
    """Heuristic of every cell (flattened)."""
    out = np.empty(shape_y * shape_x)
    for iy in range(shape_y):
        for ix in range(shape_x):
            out[iy * shape_x + ix] = heuristic(hmode, iy, ix, gy, gx, res, scale, lmax)
    return out


@numba.njit(cache=True, inline="always")
def _raise_unsettled(pos: np.ndarray, value: np.ndarray, front: float) -> None:
    """A search stopped at ``front``: every state not settled (``pos`` != -2) is worth at least it."""
    for a in range(len(value)):
        if pos[a] != -2 and front < value[a]:
            value[a] = front


@numba.njit(cache=True, inline="always")
def _raise_to(value: np.ndarray, floor_h: np.ndarray) -> None:
    """``value = max(value, floor_h)`` in place (another admissible heuristic as a floor)."""
    for a in range(len(value)):
        if floor_h[a] > value[a]:
            value[a] = floor_h[a]


@numba.njit(cache=True)
def hmin_kernel(
    succ: np.ndarray, dcost: np.ndarray, cost: np.ndarray, table: np.ndarray, nx: int, goal: int, start: int,
    factor: float, floor_h: np.ndarray,
) -> np.ndarray:
    """Cost to the goal when the robot may pick each move's outcome (Dijkstra backwards).

    The expected cost of a move is at least that of its cheaper outcome, so this
    all-outcomes relaxation is an admissible heuristic of the MDP (exact when moves are
    deterministic). The search stops once its frontier passes ``factor`` times the start's
    value (``factor`` <= 0: never); a state not settled by then gets the frontier value,
    still a lower bound. Each value is at least ``floor_h`` (another admissible heuristic).
    Both outcomes of a move are grid neighbours of its cell, so a state's predecessors
    are found among its neighbours (``dcost`` holds the drift edges; no reverse graph).
    """
    K, N = succ.shape
    ny = N // nx
    dist = np.full(N, np.inf)
    pos = np.full(N, -1, dtype=np.int64)
    H = np.zeros((N, 3))  # packed heap rows (f, h = 0, node), shared with A*
    dist[goal] = 0.0
    size = push(H, pos, 0, goal, 0.0, 0.0)
    bound = np.inf
    while size > 0:
        if H[0, 0] > bound:
            _raise_unsettled(pos, dist, H[0, 0])
            break
        b, size = pop_min(H, pos, size)
        db = dist[b]
        if b == start and factor > 0.0:
            bound = factor * db
        by = b // nx
        bx = b - by * nx
        for j in range(K):
            ay = by - table[j, 0]
            ax = bx - table[j, 1]
            if ay < 0 or ay >= ny or ax < 0 or ax >= nx:
                continue
            a = ay * nx + ax
            pa = pos[a]
            if pa == -2:
                continue
            best = dcost[j, a]
            if succ[j, a] == b and cost[j, a] < best:
                best = cost[j, a]
            da = db + best
            if da < dist[a]:
                dist[a] = da
                if pa == -1:
                    size = push(H, pos, size, a, da, 0.0)
                else:
                    decrease(H, pos, pa, da)
    _raise_to(dist, floor_h)
    return dist


@numba.njit(cache=True)
def hexp_kernel(
    succ: np.ndarray, drift: np.ndarray, pd: np.ndarray, cost: np.ndarray, table: np.ndarray, nx: int, goal: int,
    start: int, factor: float, floor_h: np.ndarray, prev: np.ndarray, dmask: np.ndarray,
) -> np.ndarray:
    """A lower bound of the optimal expected cost to the goal, settled like Dijkstra (default heuristic).

    States are settled in increasing label order. When the cheapest unsettled state is
    settled at label ``m``, every other unsettled state's optimal value is at least ``m``, so
    an action's expected cost is at least ``x_k = (c + sum_settled P L) / sum_settled P``: its
    settled outcomes at their labels, the unsettled ones at the value being settled (the
    solution of ``x = c + sum_settled P L + (1 - sum_settled P) x``). A state's tentative label
    is ``min_k x_k``; by induction every settled label is at most the optimal value (the
    unsettled state of least optimal value ``V*`` has ``V* >= x_k* >= its tentative >= m``).
    Against the flow a move that may be pushed back costs ``c / (1 - p)`` on top of its
    intended cell's label, which the all-outcomes relaxation (:func:`hmin_kernel`) misses:
    there the robot picks the cheaper outcome. Labels are also at least ``floor_h``. The
    search stops once the frontier passes ``factor`` times the start's label (``factor`` <= 0:
    never); unsettled states then get the frontier value, still a lower bound. ``prev`` is
    another admissible heuristic: an unsettled outcome ``u`` also counts at least
    ``prev[u]`` (the root of ``x = c + sum_settled P L + P_u max(x, prev[u])``), so a second
    pass with ``prev`` the first one's labels is tighter (measured: not worth its time).
    Arrays are state-major (:attr:`Mdp.by_state`); ``dmask`` is :attr:`Mdp.drift_mask`.
    """
    N, K = succ.shape
    ny = N // nx
    lab = np.full(N, np.inf)  # tentative, then settled labels
    pos = np.full(N, -1, dtype=np.int64)
    H = np.zeros((N, 3))  # packed heap rows (f, h = 0, node), shared with A*
    lab[goal] = 0.0
    size = push(H, pos, 0, goal, 0.0, 0.0)
    bound = np.inf
    while size > 0:
        if H[0, 0] > bound:
            _raise_unsettled(pos, lab, H[0, 0])
            break
        b, size = pop_min(H, pos, size)
        if floor_h[b] > lab[b]:
            lab[b] = floor_h[b]
        lb = lab[b]
        if b == start and factor > 0.0:
            bound = factor * lb
        by = b // nx
        bx = b - by * nx
        for j in range(K):  # neighbours a of b: b is an outcome of some action of a
            ay = by - table[j, 0]
            ax = bx - table[j, 1]
            if ay < 0 or ay >= ny or ax < 0 or ax >= nx:
                continue
            a = ay * nx + ax
            pa = pos[a]
            if pa == -2:
                continue
            best = lab[a]
            # the actions of a with b as an outcome: move j (a to b) and those drifting to b
            mask = dmask[a, j] | ((1 << j) if succ[a, j] == b else 0)
            while mask:
                k = 0
                while not (mask >> k) & 1:
                    k += 1
                mask &= ~(1 << k)
                # its settled outcomes (b among them) at their labels: at most two outcomes, so
                # no accumulators are needed
                p = pd[a, k]
                sk = succ[a, k]
                ws = 0.0
                sc = 0.0
                u = -1
                if pos[sk] == -2:
                    ws += 1.0 - p
                    sc += (1.0 - p) * lab[sk]
                else:
                    u = sk
                if p > 0.0:
                    dk = drift[a, k]
                    if pos[dk] == -2:
                        ws += p
                        sc += p * lab[dk]
                    else:
                        u = dk
                if ws <= 0.0:
                    continue
                x = (cost[a, k] + sc) / ws
                if u >= 0:  # one outcome unsettled: its value is also at least prev
                    x2 = cost[a, k] + sc + (1.0 - ws) * prev[u]
                    if x2 > x:
                        x = x2
                if x < best:
                    best = x
            if best < lab[a]:
                lab[a] = best
                if pa == -1:
                    size = push(H, pos, size, a, best, 0.0)
                else:
                    decrease(H, pos, pa, best)
    _raise_to(lab, floor_h)
    return lab


@numba.njit(cache=True)
def _check(
    succ: np.ndarray, drift: np.ndarray, pd: np.ndarray, cost: np.ndarray, V: np.ndarray, policy: np.ndarray,
    expanded: np.ndarray, stamp: np.ndarray, stack: np.ndarray, start: int, goal: int, mark: int,
) -> tuple[bool, float]:
    """Traverse the solution graph of ``policy`` from ``start`` without changing anything:
    (holds an unexpanded state, largest Bellman residual of the marked actions on it)."""
    top = 1
    stack[0] = start
    stamp[start] = mark
    resid = 0.0
    while top > 0:
        top -= 1
        a = stack[top]
        if a == goal:
            continue
        k = policy[a]
        if not expanded[a] or k < 0:
            return True, np.inf
        q, _ = _backup_s(a, succ, drift, pd, cost, V)
        p = pd[a, k]
        qk = cost[a, k] + (1.0 - p) * V[succ[a, k]] + p * V[drift[a, k]]
        # V must equal the backup of the marked action, which must be (near) the best
        r = max(abs(qk - V[a]), qk - q)
        if r > resid:
            resid = r
        b = succ[a, k]
        if stamp[b] != mark:
            stamp[b] = mark
            stack[top] = b
            top += 1
        d = drift[a, k]
        if pd[a, k] > 0.0 and stamp[d] != mark:
            stamp[d] = mark
            stack[top] = d
            top += 1
    return False, resid


@numba.njit(cache=True)
def lao_kernel(
    succ: np.ndarray, drift: np.ndarray, pd: np.ndarray, cost: np.ndarray, h: np.ndarray, start: int,
    goal: int, eps: float, max_iter: int, eager: bool,
) -> tuple[np.ndarray, np.ndarray, int, int, int, bool]:
    """Improved LAO*; returns (V, policy, expanded, iterations, backups, converged).

    ``eager``: a tip met by the traversal is expanded and backed up on entry and the
    traversal continues below it (so one traversal grows the greedy graph down to the goal
    or to known states); otherwise tips are expanded in postorder as in Hansen and
    Zilberstein's Table 4. Both keep values admissible and stop on the same test.
    """
    N, _K = succ.shape
    V = h.copy()
    V[goal] = 0.0
    expanded = np.zeros(N, dtype=np.uint8)
    policy = np.full(N, -1, dtype=np.int64)
    stamp = np.zeros(N, dtype=np.int64)
    st_node = np.empty(2 * N + 2, dtype=np.int64)
    st_phase = np.empty(2 * N + 2, dtype=np.uint8)
    n_expanded = 0
    backups = 0
    it = 0
    converged = False
    while it < max_iter:
        it += 1
        new_tips = 0
        resid = 0.0
        top = 0
        st_node[0] = start
        st_phase[0] = 0
        stamp[start] = it
        top = 1
        while top > 0:
            top -= 1
            a = st_node[top]
            ph = st_phase[top]
            if a == goal:
                continue
            if ph == 0:
                st_node[top] = a
                st_phase[top] = 1
                top += 1
                if eager and not expanded[a]:
                    expanded[a] = 1
                    n_expanded += 1
                    new_tips += 1
                    q, arg = _backup_s(a, succ, drift, pd, cost, V)
                    backups += 1
                    r = abs(q - V[a]) if np.isfinite(q) else np.inf
                    if r > resid:
                        resid = r
                    V[a] = q
                    policy[a] = arg
                k = policy[a]
                if expanded[a] and k >= 0:
                    b = succ[a, k]
                    if stamp[b] != it:
                        stamp[b] = it
                        st_node[top] = b
                        st_phase[top] = 0
                        top += 1
                    d = drift[a, k]
                    if pd[a, k] > 0.0 and stamp[d] != it:
                        stamp[d] = it
                        st_node[top] = d
                        st_phase[top] = 0
                        top += 1
            else:
                if not expanded[a]:
                    expanded[a] = 1
                    n_expanded += 1
                    new_tips += 1
                q, arg = _backup_s(a, succ, drift, pd, cost, V)
                backups += 1
                k0 = policy[a]
                if k0 >= 0 and arg != k0:  # keep the current action on a tie
                    p0 = pd[a, k0]
                    q0 = cost[a, k0] + (1.0 - p0) * V[succ[a, k0]] + p0 * V[drift[a, k0]]
                    if q0 <= q + 1e-12 * abs(q):
                        arg = k0
                r = abs(q - V[a]) if np.isfinite(q) else np.inf
                if r > resid:
                    resid = r
                V[a] = q
                policy[a] = arg
        if new_tips == 0 and resid < eps:
            # backups late in a traversal can switch actions upstream, so the final solution
            # graph may differ from the one traversed: converged only when it has no tips
            # and every state on it is within epsilon of its backup
            tips, r_final = _check(succ, drift, pd, cost, V, policy, expanded, stamp, st_node, start, goal, -it)
            if not tips and r_final < eps:
                converged = True
                break
        if not np.isfinite(V[start]):
            break
    return V, policy, n_expanded, it, backups, converged


@numba.njit(cache=True)
def value_iteration_kernel(
    succ: np.ndarray, drift: np.ndarray, pd: np.ndarray, cost: np.ndarray, h: np.ndarray, goal: int,
    eps: float, max_sweeps: int,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Gauss-Seidel value iteration over every state (the baseline); returns (V, policy, sweeps)."""
    _K, N = succ.shape
    V = h.copy()
    V[goal] = 0.0
    policy = np.full(N, -1, dtype=np.int64)
    sweeps = 0
    while sweeps < max_sweeps:
        sweeps += 1
        resid = 0.0
        for a in range(N):
            if a == goal:
                continue
            q, arg = _backup(a, succ, drift, pd, cost, V)
            if arg < 0:
                continue
            r = abs(q - V[a])
            if r > resid:
                resid = r
            V[a] = q
            policy[a] = arg
        if resid < eps:
            break
    return V, policy, sweeps


@numba.njit(cache=True)
def _likely_path(
    succ: np.ndarray, drift: np.ndarray, pd: np.ndarray, policy: np.ndarray, start: int, goal: int, nx: int,
) -> tuple[np.ndarray, bool]:
    N = succ.shape[1]
    seen = np.zeros(N, dtype=np.uint8)
    out = np.empty((N, 2), dtype=np.int64)
    n = 0
    a = start
    while True:
        out[n, 0] = a // nx
        out[n, 1] = a % nx
        n += 1
        if a == goal:
            return out[:n], True
        seen[a] = 1
        k = policy[a]
        if k < 0:
            return out[:n], False
        b = succ[k, a] if pd[k, a] <= 0.5 else drift[k, a]
        if seen[b]:
            b = succ[k, a]
            if seen[b]:
                return out[:n], False
        a = b


def lao_star(
    mdp: Mdp, start: tuple[int, int], goal: tuple[int, int], hmode: int, res: float, hscale: float,
    lmax: float, epsilon: float = 1e-6, max_iterations: int = 1_000_000, heuristic_kind: str = "hexp",
    eager: bool = True, h_factor: float = 1.1,
) -> LaoResult:
    """Solve the MDP from ``start`` to ``goal`` (cells (iy, ix)) with improved LAO*.

    ``heuristic_kind``: ``hexp`` (default) the expected-cost bound settled like Dijkstra
    (:func:`hexp_kernel`), ``hmin`` the all-outcomes relaxation (:func:`hmin_kernel`); both
    settled up to ``h_factor`` times the start's value (<= 0: over all states; the rest get
    the frontier value) and at least the geometric heuristic ``hmode`` of the cost model;
    ``distance`` that heuristic alone.
    ``eager`` (default): tips are expanded when the traversal meets them and it continues
    below them (fewer traversals over the growing graph); else in postorder (Table 4).
    """
    ny, nx = mdp.shape
    s = int(start[0]) * nx + int(start[1])
    g = int(goal[0]) * nx + int(goal[1])
    hd = heuristic_values(ny, nx, int(hmode), int(goal[0]), int(goal[1]), float(res), float(hscale), float(lmax))
    succ, drift, pd, cost = mdp.by_state
    if heuristic_kind == "hexp":
        h = hexp_kernel(succ, drift, pd, cost, mdp.table, nx, g, s, float(h_factor), hd, hd, mdp.drift_mask)
    elif heuristic_kind == "hmin":
        h = hmin_kernel(mdp.succ, mdp.drift_cost, mdp.cost, mdp.table, nx, g, s, float(h_factor), hd)
    elif heuristic_kind == "distance":
        h = hd
    else:
        raise ValueError(f"unknown heuristic {heuristic_kind!r}")
    V, policy, n_exp, it, backups, conv = lao_kernel(
        succ, drift, pd, cost, h, s, g, float(epsilon), int(max_iterations), bool(eager)
    )
    cells, ok = _likely_path(mdp.succ, mdp.drift, mdp.p_drift, policy, s, g, nx)
    return LaoResult(float(V[s]), V, policy, cells, int(n_exp), int(it), int(backups), bool(conv), bool(ok))


def value_iteration(
    mdp: Mdp, goal: tuple[int, int], hmode: int, res: float, hscale: float, lmax: float,
    epsilon: float = 1e-6, max_sweeps: int = 100_000, init: str = "distance",
) -> tuple[np.ndarray, np.ndarray, int]:
    """Gauss-Seidel value iteration over all states: (values, policy, sweeps).

    ``init``: ``distance`` starts from the geometric heuristic (the usual baseline),
    ``hmin`` from LAO*'s default heuristic, ``zero`` from 0. Every state must reach the goal.
    """
    ny, nx = mdp.shape
    g = int(goal[0]) * nx + int(goal[1])
    if init == "distance":
        h = heuristic_values(ny, nx, int(hmode), int(goal[0]), int(goal[1]), float(res), float(hscale), float(lmax))
    elif init == "hmin":
        hd = heuristic_values(ny, nx, int(hmode), int(goal[0]), int(goal[1]), float(res), float(hscale), float(lmax))
        h = hmin_kernel(mdp.succ, mdp.drift_cost, mdp.cost, mdp.table, nx, g, -1, 0.0, hd)
    else:
        h = np.zeros(ny * nx)
    return value_iteration_kernel(mdp.succ, mdp.drift, mdp.p_drift, mdp.cost, h, g, float(epsilon), int(max_sweeps))
