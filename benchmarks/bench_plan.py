"""Speed of the planners against baselines measured in the same run, on the same graphs.

1. Flow-aware A* (fipp cost, direction-dependent edge costs computed on the fly) on a
   1000x1000 grid against ``scipy.sparse.csgraph.dijkstra`` on the same graph built
   explicitly (graph build excluded; scipy has no early exit, it settles every node).
2. Node-cost A* (cost of entering a cell = its weight, 8-connected, corners may be cut)
   against PyPI's ``pyastar2d`` (C++) on the same 1000x1000 weights.
3. Improved LAO* against Gauss-Seidel value iteration (numba too, started from the
   geometric admissible heuristic) on a 200x200 MDP where the flow makes moves drift
   (MDP build excluded for both), over random start/goal pairs (fixed seed); the ratio is
   of the summed times. LAO*'s own heuristic (``hexp``, a bounded backward Dijkstra of
   expected-cost lower bounds) and its state-major copy of the MDP (built once per MDP) are
   inside its time.

Every numba kernel is run once on a small instance first, so compile time is excluded.
Each timing is the best of ``--repeat`` runs, ours and the baseline alternating (so that
load from other jobs on the machine hits both). The optimal costs/values are checked equal.
The last line is one JSON object of time ratios, ours first (lower is better for us).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scipy import ndimage
from scipy.sparse.csgraph import dijkstra

from fipp_cli.plan import costs as C
from fipp_cli.plan.astar import astar
from fipp_cli.plan.lao import build_mdp, lao_star, value_iteration
from fipp_cli.plan.planner import warm_up


def best_of(fn, repeat: int):
    """(best wall time in s, last result)."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def paired(fa, fb, repeat: int):
    """Best times and last results of two functions run alternately (load drifts hit both)."""
    ta = tb = np.inf
    ra = rb = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        ra = fa()
        ta = min(ta, time.perf_counter() - t0)
        t0 = time.perf_counter()
        rb = fb()
        tb = min(tb, time.perf_counter() - t0)
    return ta, ra, tb, rb


def connected(free: np.ndarray, want: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The cells of the largest 4-connected free region nearest the wanted ones."""
    lab, _k = ndimage.label(free)
    big = np.argmax(np.bincount(lab.ravel())[1:]) + 1
    iy, ix = np.nonzero(lab == big)
    out = []
    for y, x in want:
        j = int(np.argmin((iy - y) ** 2 + (ix - x) ** 2))
        out.append((int(iy[j]), int(ix[j])))
    return out


def crowd(n: int, seed: int, obstacle_share: float = 0.08) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A smooth crowd flow (two opposite lanes plus eddies, ~1.3 m/s) and blob obstacles."""
    rng = np.random.default_rng(seed)
    y, _x = np.mgrid[0:n, 0:n] / n
    u = 1.2 * np.sign(np.sin(2 * np.pi * 2 * y)) + ndimage.gaussian_filter(rng.normal(size=(n, n)), n / 40) * n / 15
    v = ndimage.gaussian_filter(rng.normal(size=(n, n)), n / 40) * n / 15
    blobs = ndimage.gaussian_filter(rng.random((n, n)), n / 100)
    free = blobs < np.quantile(blobs, 1 - obstacle_share)
    return free, u, v


def bench_dijkstra(repeat: int) -> dict:
    n, res = 1000, 0.1
    free, u, v = crowd(n, 1)
    start, goal = connected(free, [(20, 20), (n - 21, n - 21)])
    m = C.moves(8)
    prm = np.array([2.0, 1.0, 2.0])
    t0 = time.perf_counter()
    costs = C.edge_cost_array(free.astype(np.uint8), u, v, np.ones((1, 1)), m.table, m.length, m.ux, m.uy,
                              C.MODE_FIPP, prm, 0.0, 0.0, res, *start, *goal)
    G = C.csr_graph(costs, m.table)
    t_build = time.perf_counter() - t0
    del costs
    s, g = start[0] * n + start[1], goal[0] * n + goal[1]
    t_a, r, t_d, dist = paired(
        lambda: astar(free, u, v, m.table, m.length, m.ux, m.uy, C.MODE_FIPP, prm, 0.0, 0.0, res, C.H_OCTILE, 1.0,
                      start, goal),
        lambda: dijkstra(G, directed=True, indices=s), repeat)
    same = bool(np.isclose(r.cost, dist[g], rtol=1e-9, atol=0))
    return {"n": n, "edges": int(G.nnz), "astar_s": t_a, "dijkstra_s": t_d, "graph_build_s": t_build,
            "astar_cost": r.cost, "dijkstra_cost": float(dist[g]), "same_cost": same, "expanded": r.expanded,
            "ratio": t_a / t_d}


def bench_pyastar2d(repeat: int) -> dict:
    import pyastar2d

    n = 1000
    rng = np.random.default_rng(2)
    w = (1.0 + 9.0 * ndimage.gaussian_filter(rng.random((n, n)), 3) ** 2 * 10).astype(np.float32)
    w = np.maximum(w, 1.0).astype(np.float32)
    blocked = ndimage.gaussian_filter(rng.random((n, n)), 8) > 0.52
    start, goal = connected(~blocked, [(5, 5), (n - 6, n - 6)])
    w[blocked] = np.inf
    m = C.moves(8, corner_check=False)
    ones = np.ones(m.k)
    free = np.isfinite(w)
    w64 = w.astype(np.float64)
    z = np.zeros((1, 1))
    hscale = float(w[free].min())

    def ours():
        return astar(free, z, z, m.table, ones, m.ux, m.uy, C.MODE_NODE, np.zeros(3), 0.0, 0.0, 1.0,
                     C.H_CHEBYSHEV, hscale, start, goal, node_w=w64)

    t_o, r, t_p, path = paired(ours, lambda: pyastar2d.astar_path(w, start, goal, allow_diagonal=True), repeat)
    pc = float(w64[path[1:, 0], path[1:, 1]].sum())
    return {"n": n, "ours_s": t_o, "pyastar2d_s": t_p, "ours_cost": r.cost, "pyastar2d_cost": pc,
            "same_cost": bool(np.isclose(r.cost, pc, rtol=1e-5)), "ratio": t_o / t_p}


def solution_graph(mdp, policy: np.ndarray, s: int, goal: int) -> np.ndarray:
    """States the policy can reach from ``s`` (either outcome of each move)."""
    seen, stack = {s}, [s]
    while stack:
        a = stack.pop()
        k = policy[a]
        if a == goal or k < 0:
            continue
        for b in (int(mdp.succ[k, a]), int(mdp.drift[k, a])):
            if b not in seen:
                seen.add(b)
                stack.append(b)
    return np.array(sorted(seen))


def bench_lao(repeat: int, queries: int = 6) -> dict:
    n, res = 200, 0.25
    free, u, v = crowd(n, 3, obstacle_share=0.05)
    lab = ndimage.label(free)[0]
    free = lab == np.argmax(np.bincount(lab.ravel())[1:]) + 1  # value iteration needs every state proper
    m = C.moves(8)
    prm = np.array([2.0, 1.0, 2.0])
    costs = C.edge_cost_array(free.astype(np.uint8), u, v, np.ones((1, 1)), m.table, m.length, m.ux, m.uy,
                              C.MODE_FIPP, prm, 0.0, 0.0, res, 0, 0, 0, 0)
    mdp = build_mdp(costs, u, v, m.table, m.ux, m.uy, 0.4, 1.0)
    lmax = float(m.length.max() * res)
    eps = 1e-9
    rng = np.random.default_rng(4)
    cells = np.argwhere(free)
    rows = []
    for _ in range(queries):  # random start and goal, as in the paper's simulation runs
        start, goal = (tuple(int(c) for c in cells[i]) for i in rng.choice(len(cells), 2, replace=False))
        def lao(kind: str = "hexp", s: Any = start, g: Any = goal) -> Any:
            return lao_star(mdp, s, g, C.H_OCTILE, res, 1.0, lmax, eps, heuristic_kind=kind)

        def vi(init: str = "distance", g: Any = goal) -> Any:
            return value_iteration(mdp, g, C.H_OCTILE, res, 1.0, lmax, eps, init=init)

        t_l, r, t_v, (V, _, sweeps) = paired(lao, vi, repeat)
        t_ld, rd = best_of(lambda: lao("distance"), repeat)
        t_lh, rh = best_of(lambda: lao("hmin"), repeat)
        t_vh, (_, _, _sweeps_h) = best_of(lambda: vi("hmin"), repeat)
        s = start[0] * n + start[1]
        on = solution_graph(mdp, r.policy, s, goal[0] * n + goal[1])
        rows.append(
            {
                "start": start,
                "goal": goal,
                "distance_m": float(np.hypot(*np.subtract(start, goal)) * res),
                "lao_s": t_l,
                "vi_s": t_v,
                "lao_distance_s": t_ld,
                "lao_hmin_s": t_lh,
                "expanded_hmin": rh.expanded,
                "vi_hmin_s": t_vh,
                "lao_value": r.cost,
                "vi_value": float(V[s]),
                "diff_graph": float(np.abs(r.values[on] - V[on]).max()),
                "graph_states": len(on),
                "expanded": r.expanded,
                "traversals": r.iterations,
                "sweeps": int(sweeps),
                "same": bool(abs(r.cost - V[s]) <= 1e-6 and abs(rd.cost - V[s]) <= 1e-6 and abs(rh.cost - V[s]) <= 1e-6
                             and r.converged),
            }
        )
    tot = {k: sum(r[k] for r in rows) for k in ("lao_s", "vi_s", "lao_distance_s", "lao_hmin_s", "vi_hmin_s")}
    return {
        "n": n,
        "states": int(free.sum()),
        "rows": rows,
        **tot,
        "same_values": all(r["same"] for r in rows),
        "ratio": tot["lao_s"] / tot["vi_s"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    t0 = time.perf_counter()
    warm_up()
    # the node-cost kernel variant and value iteration, compiled (or loaded) outside the timings
    f3 = np.ones((3, 3), bool)
    m = C.moves(8, corner_check=False)
    astar(
        f3,
        np.zeros((1, 1)),
        np.zeros((1, 1)),
        m.table,
        np.ones(m.k),
        m.ux,
        m.uy,
        C.MODE_NODE,
        np.zeros(3),
        0.0,
        0.0,
        1.0,
        C.H_CHEBYSHEV,
        1.0,
        (0, 0),
        (2, 2),
        node_w=np.ones((3, 3)),
    )
    m8 = C.moves(8)
    c3 = C.edge_cost_array(
        f3.astype(np.uint8),
        np.zeros((3, 3)),
        np.zeros((3, 3)),
        np.ones((1, 1)),
        m8.table,
        m8.length,
        m8.ux,
        m8.uy,
        0,
        np.ones(3),
        0.0,
        0.0,
        1.0,
        0,
        0,
        2,
        2,
    )
    mdp3 = build_mdp(c3, np.zeros((3, 3)), np.zeros((3, 3)), m8.table, m8.ux, m8.uy, 0.3, 1.0)
    for init in ("distance", "hmin"):
        value_iteration(mdp3, (2, 2), C.H_OCTILE, 1.0, 1.0, 1.5, init=init)
    for kind in ("distance", "hmin"):
        lao_star(mdp3, (0, 0), (2, 2), C.H_OCTILE, 1.0, 1.0, 1.5, heuristic_kind=kind)
    print(f"warm-up (numba compile or cache load, excluded from all timings): {time.perf_counter() - t0:.2f} s")

    d = bench_dijkstra(args.repeat)
    print(
        f"[1] flow-aware A* vs scipy dijkstra, {d['n']}x{d['n']} grid, {d['edges']} directed edges: "
        f"A* {d['astar_s'] * 1e3:.1f} ms ({d['expanded']} expanded), dijkstra {d['dijkstra_s'] * 1e3:.1f} ms "
        f"(graph build {d['graph_build_s']:.2f} s, excluded); cost {d['astar_cost']:.6f} vs {d['dijkstra_cost']:.6f} "
        f"same={d['same_cost']}; ratio {d['ratio']:.3f} (target <= 1.0)"
    )
    p = bench_pyastar2d(args.repeat)
    print(
        f"[2] node-cost A* vs pyastar2d, {p['n']}x{p['n']}: ours {p['ours_s'] * 1e3:.1f} ms, pyastar2d "
        f"{p['pyastar2d_s'] * 1e3:.1f} ms; cost {p['ours_cost']:.3f} vs {p['pyastar2d_cost']:.3f} "
        f"same={p['same_cost']}; "
        f"ratio {p['ratio']:.3f} (target <= 2)"
    )
    lao = bench_lao(args.repeat)
    print(
        f"[3] LAO* vs value iteration, {lao['n']}x{lao['n']} ({lao['states']} free states, drift up to 0.4), "
        f"{len(lao['rows'])} random start/goal pairs (value iteration solves each goal anew):"
    )
    for r in lao["rows"]:
        print(
            f"    {r['start']} -> {r['goal']} ({r['distance_m']:.1f} m): LAO* {r['lao_s'] * 1e3:.1f} ms "
            f"({r['expanded']} expanded, {r['traversals']} traversals; with h_min {r['expanded_hmin']}), "
            f"VI {r['vi_s'] * 1e3:.1f} ms ({r['sweeps']} sweeps); "
            f"V(start) {r['lao_value']:.9f} vs {r['vi_value']:.9f}, largest difference over the {r['graph_states']} "
            f"states of LAO*'s solution graph {r['diff_graph']:.1e}; ratio {r['lao_s'] / r['vi_s']:.3f}"
        )
    print(
        f"    total: LAO* {lao['lao_s'] * 1e3:.1f} ms, VI {lao['vi_s'] * 1e3:.1f} ms, same={lao['same_values']}; "
        f"ratio {lao['ratio']:.3f} (target <= 0.1, i.e. >= 10x faster)"
    )
    print(
        f"    for reference: LAO* with the plain distance heuristic {lao['lao_distance_s'] * 1e3:.1f} ms "
        f"(ratio {lao['lao_distance_s'] / lao['vi_s']:.3f}), with the all-outcomes h_min "
        f"{lao['lao_hmin_s'] * 1e3:.1f} ms "
        f"(ratio {lao['lao_hmin_s'] / lao['vi_s']:.3f}); value iteration started from h_min "
        f"{lao['vi_hmin_s'] * 1e3:.1f} ms (LAO* / that {lao['lao_s'] / lao['vi_hmin_s']:.3f})"
    )
    ok = d["same_cost"] and p["same_cost"] and lao["same_values"]
    if not ok:
        print("WARNING: a planner and its baseline disagree on the optimum; the ratios below are not comparable")
    for name, val, target in (
        ("astar_vs_dijkstra", d["ratio"], 1.0),
        ("astar_vs_pyastar2d", p["ratio"], 2.0),
        ("lao_vs_value_iteration", lao["ratio"], 0.1),
    ):
        print(f"{name}: {val:.4f} {'meets' if val <= target else 'MISSES'} target {target}")
    print(
        json.dumps(
            {
                "astar_vs_dijkstra": round(d["ratio"], 4),
                "astar_vs_pyastar2d": round(p["ratio"], 4),
                "lao_vs_value_iteration": round(lao["ratio"], 4),
            }
        )
    )


if __name__ == "__main__":
    main()
