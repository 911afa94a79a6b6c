"""A* is optimal (against Dijkstra) for both cost models; LAO* agrees with A* and value iteration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse.csgraph import dijkstra

from fipp_cli.plan import costs as C
from fipp_cli.plan.astar import astar
from fipp_cli.plan.lao import build_mdp, lao_star, value_iteration


def _instance(seed: int, ny: int = 14, nx: int = 17):
    rng = np.random.default_rng(seed)
    free = rng.random((ny, nx)) > 0.25
    free[0, 0] = free[-1, -1] = True
    u = rng.normal(scale=1.0, size=(ny, nx))
    v = rng.normal(scale=1.0, size=(ny, nx))
    return free, u, v


def _scale(cost: str, start, goal, res: float) -> float:
    """The heuristic's scale: 1, or for the paper cost the start-goal distance D (m)."""
    return float(np.hypot(start[0] - goal[0], start[1] - goal[1]) * res) if cost == "paper" else 1.0


def _graph(free, u, v, m, mode, prm, res, start, goal):
    costs = C.edge_cost_array(free.astype(np.uint8), u, v, np.ones((1, 1)), m.table, m.length, m.ux, m.uy, mode, prm,
                              0.0, 0.0, res, *start, *goal)
    return costs, C.csr_graph(costs, m.table)


@pytest.mark.parametrize("conn", [4, 8, 16])
@pytest.mark.parametrize("cost", ["fipp", "paper"])
def test_astar_cost_equals_dijkstra_on_random_instances(conn: int, cost: str) -> None:
    m = C.moves(conn)
    mode = C.MODE_PAPER if cost == "paper" else C.MODE_FIPP
    prm = np.array([2.0, 1.0, 1.5])
    hm = C.heuristic_for(conn, cost)
    res = 0.4
    found = 0
    for seed in range(12):
        free, u, v = _instance(seed)
        ny, nx = free.shape
        start, goal = (0, 0), (ny - 1, nx - 1)
        _, G = _graph(free, u, v, m, mode, prm, res, start, goal)
        ref = dijkstra(G, indices=0)[goal[0] * nx + goal[1]]
        r = astar(
            free,
            u,
            v,
            m.table,
            m.length,
            m.ux,
            m.uy,
            mode,
            prm,
            0.0,
            0.0,
            res,
            hm,
            _scale(cost, start, goal, res),
            start,
            goal,
        )
        if not np.isfinite(ref):
            assert not r.found
            continue
        found += 1
        assert r.cost == pytest.approx(ref, rel=1e-12)
        # the returned path is a chain of allowed moves whose costs sum to the cost
        idx = r.cells[:, 0] * nx + r.cells[:, 1]
        assert idx[0] == 0 and idx[-1] == goal[0] * nx + goal[1]
        assert sum(G[a, b] for a, b in itertools.pairwise(idx)) == pytest.approx(r.cost, rel=1e-12)
    assert found >= 6


@pytest.mark.parametrize("conn", [4, 8, 16])
@pytest.mark.parametrize("cost", ["fipp", "paper"])
def test_heuristic_is_admissible_everywhere(conn: int, cost: str) -> None:
    m = C.moves(conn)
    mode = C.MODE_PAPER if cost == "paper" else C.MODE_FIPP
    prm = np.array([3.0, 1.0, 2.0])
    free, u, v = _instance(99)
    free[:] = True  # no obstacles: the heuristic must still be a lower bound
    ny, nx = free.shape
    goal = (5, 9)
    _, G = _graph(free, u, v, m, mode, prm, 0.5, (0, 0), goal)
    to_goal = dijkstra(G.T.tocsr(), indices=goal[0] * nx + goal[1])
    hm = C.heuristic_for(conn, cost)
    lmax = float(m.length.max() * 0.5)
    sc = _scale(cost, (0, 0), goal, 0.5)
    h = np.array([[C.heuristic(hm, iy, ix, goal[0], goal[1], 0.5, sc, lmax) for ix in range(nx)] for iy in range(ny)])
    assert np.all(h.ravel() <= to_goal + 1e-9)
    assert h.max() > 0.3 * to_goal.max()  # and informative
    # consistent: h(a) <= c(a, b) + h(b) on every move
    Gc = G.tocoo()
    hf = h.ravel()
    assert np.all(hf[Gc.row] <= Gc.data + hf[Gc.col] + 1e-9)


@pytest.mark.parametrize("cost", ["fipp", "paper"])
def test_lao_with_deterministic_moves_returns_astar_cost(cost: str) -> None:
    m = C.moves(8)
    mode = C.MODE_PAPER if cost == "paper" else C.MODE_FIPP
    prm = np.array([2.0, 1.0, 1.5])
    hm = C.heuristic_for(8, cost)
    for seed in range(4):
        free, u, v = _instance(seed, 20, 24)
        start, goal = (0, 0), (19, 23)
        sc = _scale(cost, start, goal, 0.5)
        r = astar(free, u, v, m.table, m.length, m.ux, m.uy, mode, prm, 0.0, 0.0, 0.5, hm, sc, start, goal)
        if not r.found:
            continue
        costs, _ = _graph(free, u, v, m, mode, prm, 0.5, start, goal)
        mdp = build_mdp(costs, u, v, m.table, m.ux, m.uy, 0.0, 1.0)
        lao = lao_star(mdp, start, goal, hm, 0.5, sc, float(m.length.max() * 0.5), 1e-9)
        assert lao.converged and lao.path_complete
        assert lao.cost == pytest.approx(r.cost, rel=1e-9)
        # its most likely path is an optimal deterministic path
        nx = free.shape[1]
        idx = lao.cells[:, 0] * nx + lao.cells[:, 1]
        _, G = _graph(free, u, v, m, mode, prm, 0.5, start, goal)
        assert sum(G[a, b] for a, b in itertools.pairwise(idx)) == pytest.approx(r.cost, rel=1e-9)


@pytest.mark.parametrize("start, goal, upwind", [((12, 26), (26, 12), True), ((20, 4), (22, 35), False)])
def test_lao_matches_value_iteration_with_drift(start, goal, upwind: bool) -> None:
    m = C.moves(8)
    prm = np.array([2.0, 1.0, 1.5])
    free = np.ones((40, 40), dtype=bool)
    rng = np.random.default_rng(1)
    u = 0.8 + 0.2 * rng.normal(size=free.shape)  # a steady crowd towards +x: moving west drifts
    v = 0.2 * rng.normal(size=free.shape)
    costs, _ = _graph(free, u, v, m, C.MODE_FIPP, prm, 0.5, start, goal)
    mdp = build_mdp(costs, u, v, m.table, m.ux, m.uy, 0.4, 1.0)
    assert (mdp.p_drift > 0).any()
    lmax = float(m.length.max() * 0.5)
    lao = lao_star(mdp, start, goal, C.H_OCTILE, 0.5, 1.0, lmax, 1e-10)
    V, _, _ = value_iteration(mdp, goal, C.H_OCTILE, 0.5, 1.0, lmax, 1e-10)
    s = start[0] * 40 + start[1]
    assert lao.converged
    assert lao.cost == pytest.approx(V[s], abs=1e-6)
    # values agree on every state the final policy can reach
    reach = {s}
    stack = [s]
    while stack:
        a = stack.pop()
        k = lao.policy[a]
        if a == goal[0] * 40 + goal[1] or k < 0:
            continue
        for b in (mdp.succ[k, a], mdp.drift[k, a]):
            if b not in reach:
                reach.add(b)
                stack.append(b)
    r = np.array(sorted(reach))
    assert np.allclose(lao.values[r], V[r], atol=1e-6)
    det = astar(
        free, u, v, m.table, m.length, m.ux, m.uy, C.MODE_FIPP, prm, 0.0, 0.0, 0.5, C.H_OCTILE, 1.0, start, goal
    )
    if upwind:  # drift makes the expected cost exceed the deterministic optimum
        assert lao.cost > det.cost + 1e-6
    else:  # with the crowd the heuristic is tight and keeps LAO* off most of the grid
        assert lao.expanded < 0.25 * free.size
        assert lao.cost >= det.cost - 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_expected_cost_heuristic_is_admissible_and_tighter_than_all_outcomes(seed: int) -> None:
    """hexp <= the optimal values (value iteration) on every state that reaches the goal, with and
    without the early stop, and >= h_min (it is the bound LAO* starts from)."""
    from fipp_cli.plan.lao import heuristic_values, hexp_kernel, hmin_kernel

    rng = np.random.default_rng(seed)
    ny, nx = 24, 30
    free = rng.random((ny, nx)) > 0.15
    y = np.arange(ny)[:, None] * np.ones((1, nx))
    u = np.where(y < ny / 2, 1.2, -1.2) + 0.4 * rng.normal(size=(ny, nx))  # two opposite lanes, noisy
    v = 0.4 * rng.normal(size=(ny, nx))
    m = C.moves(8)
    prm = np.array([2.0, 1.0, 2.0])
    costs = C.edge_cost_array(free.astype(np.uint8), u, v, np.ones((1, 1)), m.table, m.length, m.ux, m.uy,
                              C.MODE_FIPP, prm, 0.0, 0.0, 0.5, 0, 0, 0, 0)
    mdp = build_mdp(costs, u, v, m.table, m.ux, m.uy, 0.4, 1.0)
    assert (mdp.p_drift > 0.3).any()
    cells = np.argwhere(free)
    start, goal = (tuple(int(c) for c in cells[i]) for i in rng.choice(len(cells), 2, replace=False))
    lmax = float(m.length.max() * 0.5)
    s, g = start[0] * nx + start[1], goal[0] * nx + goal[1]
    hd = heuristic_values(ny, nx, C.H_OCTILE, goal[0], goal[1], 0.5, 1.0, lmax)
    V, _, _ = value_iteration(mdp, goal, C.H_OCTILE, 0.5, 1.0, lmax, 1e-11, init="zero")
    hmin = hmin_kernel(mdp.succ, mdp.drift_cost, mdp.cost, mdp.table, nx, g, s, 0.0, hd)
    proper = free.ravel() & np.isfinite(hmin)  # value iteration leaves the others at 0
    for factor in (0.0, 1.1):
        h = hexp_kernel(*mdp.by_state, mdp.table, nx, g, s, factor, hd, hd, mdp.drift_mask)
        assert np.all(h[proper] <= V[proper] + 1e-9)
        # a second pass with the first as the floor of unsettled outcomes is still admissible
        h2 = hexp_kernel(*mdp.by_state, mdp.table, nx, g, s, factor, hd, h, mdp.drift_mask)
        assert np.all(h2[proper] <= V[proper] + 1e-9)
    h = hexp_kernel(*mdp.by_state, mdp.table, nx, g, s, 0.0, hd, hd, mdp.drift_mask)
    assert np.all(h[proper] >= hmin[proper] - 1e-9)
    assert (h[proper] > hmin[proper] + 1e-6).any()  # strictly tighter where moves can be pushed back
    lao = lao_star(mdp, start, goal, C.H_OCTILE, 0.5, 1.0, lmax, 1e-10)
    assert lao.converged and lao.cost == pytest.approx(V[s], abs=1e-6)



@settings(max_examples=200, deadline=None)
@given(fx=st.floats(-3, 3), fy=st.floats(-3, 3), ang=st.floats(0, 2 * np.pi))
def test_flow_penalty_is_bounded_and_zero_with_the_flow(fx: float, fy: float, ang: float) -> None:
    ref, sat = 1.0, 2.0
    ux, uy = np.cos(ang), np.sin(ang)
    pen = C.flow_penalty(fx, fy, ux, uy, ref, sat)
    m = np.hypot(fx, fy)
    assert -1e-12 <= pen <= min(m, sat) / ref + 1e-12
    if m > 1e-9:
        assert C.flow_penalty(fx, fy, fx / m, fy / m, ref, sat) == pytest.approx(0.0, abs=1e-12)
        assert C.flow_penalty(fx, fy, -fx / m, -fy / m, ref, sat) == pytest.approx(min(m, sat) / ref)
