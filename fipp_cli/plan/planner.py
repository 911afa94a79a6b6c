"""One entry point for every planner, the search space it runs on, and the metrics of a plan.

``build_problem`` freezes one frame of a flow field, lays the inflated static obstacles on its
grid (and, for the ``dynamics`` cost, the map of dynamics) and checks the query; ``plan`` runs
the chosen planner (A*, LAO*, flow-unaware A*, trajectory rollout) and measures the result
with ``plan_metrics``, the same way for all.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy import ndimage

from .. import layout
from ..config.plan import PlanConfig
from ..errors import BadInputError
from ..flow.field import FlowField
from ..flow.grid import Grid
from ..schema import VisibilityMap
from ..session import atomic_path, write_json_atomic, write_npz_atomic
from . import costs as C
from .astar import SearchResult, astar
from .lao import build_mdp, lao_star
from .rollout import FlowFrame, Pedestrians, RolloutPlanner

PLANNERS = ("astar", "lao", "shortest", "rollout")


class NoPathError(BadInputError):
    """The goal cannot be reached from the start in the search space (exit 2)."""


@dataclass(frozen=True)
class PlanProblem:
    """A planning query on one frozen frame of a flow field."""

    grid: Grid
    u: np.ndarray  # (ny, nx) float64 m/s
    v: np.ndarray
    known: np.ndarray  # (ny, nx) bool
    obstacles: np.ndarray  # (ny, nx) bool, static obstacles on this grid (not inflated)
    blocked: np.ndarray  # (ny, nx) bool, obstacles inflated by the robot radius
    frame: int
    time: float
    start_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    start_cell: tuple[int, int]  # (iy, ix)
    goal_cell: tuple[int, int]
    where: str = "flow field"  # the file the query is about, for error messages
    dynamics: C.DynamicsLayer | None = None  # the map of dynamics on this grid (the ``dynamics`` cost), if any

    @property
    def flow(self) -> FlowFrame:
        return FlowFrame(self.grid, self.u, self.v, self.known)

    def cell_xy(self, cells: np.ndarray) -> np.ndarray:
        """Cell centres (n, 2) in metres of cells (n, 2) (iy, ix)."""
        g = self.grid
        return np.stack([g.x0 + (cells[:, 1] + 0.5) * g.resolution, g.y0 + (cells[:, 0] + 0.5) * g.resolution], axis=1)


@dataclass(frozen=True)
class Plan:
    """A plan: the path (m), the planner's own objective, work done and the shared metrics."""

    planner: str
    cost_model: str
    xy: np.ndarray  # (n, 2)
    cost: float
    expanded: int
    planning_ms: float
    metrics: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)
    policy: np.ndarray | None = None  # LAO*: action index per cell (ny, nx), -1 none

    def summary(self) -> dict[str, Any]:
        """The JSON line of a plan (metrics first-class)."""
        return {
            "planner": self.planner,
            "cost_model": self.cost_model,
            "cost": _finite(self.cost),
            **self.metrics,
            "planning_ms": round(self.planning_ms, 3),
            "expanded": self.expanded,
            **self.extra,
        }


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def obstacles_on_grid(grid: Grid, visibility: VisibilityMap | None, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Static obstacles of the visibility map on ``grid``: (obstacles, inflated by ``radius``).

    The Euclidean distance transform of the visibility map's free cells gives each cell's
    distance (m, centre to centre) to the nearest obstacle cell; a grid cell is blocked when
    the visibility cell under its centre is closer than ``radius + res_vis / 2`` (the robot's
    disc would touch the obstacle cell). Cells outside the map are free.
    """
    obst = np.zeros(grid.shape, dtype=bool)
    blocked = np.zeros(grid.shape, dtype=bool)
    if visibility is None:
        return obst, blocked
    vgrid = visibility.grid
    vob = visibility.obstacles
    if not vob.any():
        return obst, blocked
    dist = ndimage.distance_transform_edt(~vob) * vgrid.resolution
    xs, ys = grid.mesh()
    iy, ix, inside = vgrid.index(xs, ys)
    d = np.full(grid.shape, np.inf)
    d[inside] = dist[iy[inside], ix[inside]]
    obst[inside] = vob[iy[inside], ix[inside]]
    # obstacle cells finer than this grid must not slip between its centres
    fine = np.zeros(grid.shape, dtype=bool)
    oy, ox = np.nonzero(vob)
    vx, vy = vgrid.x0 + (ox + 0.5) * vgrid.resolution, vgrid.y0 + (oy + 0.5) * vgrid.resolution
    gy, gx, ok = grid.index(vx, vy)
    fine[gy[ok], gx[ok]] = True
    obst |= fine
    own = ndimage.distance_transform_edt(~obst) * grid.resolution
    blocked = (d < radius + vgrid.resolution / 2) | (own < radius + grid.resolution / 2 - 1e-9) | obst
    return obst, blocked


def build_problem(
    field_: FlowField, start: tuple[float, float], goal: tuple[float, float], cfg: PlanConfig,
    t: float | None = None, visibility: VisibilityMap | None = None, where: str = "flow field",
    dynamics: C.DynamicsLayer | None = None,
) -> PlanProblem:
    """Freeze the frame nearest ``t`` (default the last), lay obstacles, check start and goal;
    ``dynamics`` (``costs.dynamics_layer`` on the field's grid) is kept for the ``dynamics`` cost."""
    if len(field_.times) == 0:
        raise BadInputError("flow field has no frames", where)
    k = len(field_.times) - 1 if t is None else field_.frame_index(t)
    u, v, known = field_.u[k], field_.v[k], field_.known[k]
    g = field_.grid
    obst, blocked = obstacles_on_grid(g, visibility, cfg.robot_radius_m)
    cells = []
    for name, (x, y) in (("start", start), ("goal", goal)):
        if not (np.isfinite(x) and np.isfinite(y)):
            raise BadInputError(f"{name} ({x}, {y}) is not a finite point", where)
        iy, ix, inside = g.index(np.array([x]), np.array([y]))
        if not inside[0]:
            xmin, xmax, ymin, ymax = g.extent
            raise BadInputError(
                f"{name} ({x:g}, {y:g}) m lies outside the grid x [{xmin:g}, {xmax:g}], y [{ymin:g}, {ymax:g}]", where
            )
        cell = (int(iy[0]), int(ix[0]))
        if blocked[cell]:
            near = f"within {cfg.robot_radius_m:g} m (robot radius) of a static obstacle"
            what = "a static obstacle" if obst[cell] else near
            raise BadInputError(f"{name} ({x:g}, {y:g}) m lies in {what}", where)
        cells.append(cell)
    return PlanProblem(
        g,
        u.astype(np.float64),
        v.astype(np.float64),
        known.astype(bool),
        obst,
        blocked,
        int(k),
        float(field_.times[k]),
        (float(start[0]), float(start[1])),
        (float(goal[0]), float(goal[1])),
        cells[0],
        cells[1],
        where,
        dynamics,
    )


def _cost_setup(
    problem: PlanProblem, cfg: PlanConfig, cost_model: str, flow_weight: float
) -> tuple[C.Moves, int, np.ndarray, int]:
    m = C.moves(cfg.connectivity)
    mode = C.cost_mode(cost_model)
    if mode == C.MODE_DYNAMICS and problem.dynamics is None:
        mode = C.MODE_FIPP  # an empty map of dynamics: the fipp cost (the plan stage warns)
    prm = np.array([flow_weight, cfg.flow_ref_speed_mps, cfg.flow_saturation_mps], dtype=np.float64)
    return m, mode, prm, C.heuristic_for(cfg.connectivity, cost_model)


@dataclass(frozen=True)
class _Search:
    """The grid search space of one query: free cells, moves, the cost mode and its heuristic."""

    problem: PlanProblem
    free: np.ndarray  # (ny, nx) bool
    moves: C.Moves
    mode: int
    prm: np.ndarray
    hmode: int
    hscale: float

    def astar(self, mode: int, prm: np.ndarray, hmode: int, hscale: float) -> SearchResult:
        """A* from start to goal with this cost mode and heuristic."""
        p, g, m = self.problem, self.problem.grid, self.moves
        dyn = p.dynamics.terms if mode == C.MODE_DYNAMICS and p.dynamics is not None else None
        return astar(self.free, p.u, p.v, m.table, m.length, m.ux, m.uy, mode, prm, g.x0, g.y0,
                     g.resolution, hmode, hscale, p.start_cell, p.goal_cell, dyn=dyn)


@dataclass(frozen=True)
class _Outcome:
    """What one planner found: the path, its own objective, the work done and its own extras."""

    xy: np.ndarray
    cost: float
    expanded: int
    extra: dict[str, Any] = field(default_factory=dict)
    policy: np.ndarray | None = None
    times: np.ndarray | None = None


def _search_space(problem: PlanProblem, cfg: PlanConfig, cost_model: str, flow_weight: float) -> _Search:
    m, mode, prm, hmode = _cost_setup(problem, cfg, cost_model, flow_weight)
    # the paper heuristic's scale is the start-goal distance D (see costs.heuristic)
    hscale = float(np.hypot(*np.diff(problem.cell_xy(np.array([problem.start_cell, problem.goal_cell])), axis=0)[0]))
    hscale = hscale if hmode == C.H_PAPER else 1.0
    return _Search(problem, ~problem.blocked, m, mode, prm, hmode, hscale)


def plan(
    problem: PlanProblem,
    cfg: PlanConfig,
    planner: str | None = None,
    cost_model: str | None = None,
    pedestrians: Pedestrians | None = None,
) -> Plan:
    """Run ``planner`` (default ``cfg.planner``) with ``cost_model`` (default ``cfg.cost``) and measure it.

    Raises NoPathError when the goal cannot be reached.
    """
    planner = planner or cfg.planner
    cost_model = C.check_cost_model(cost_model or cfg.cost, problem.where)
    if planner not in PLANNERS:
        raise BadInputError(f"unknown planner {planner!r}; known: {', '.join(PLANNERS)}")
    warm_up()
    if planner == "shortest":
        cost_model = "fipp"
    space = _search_space(problem, cfg, cost_model, 0.0 if planner == "shortest" else cfg.flow_weight)
    t0 = time.perf_counter()
    if planner in ("astar", "shortest"):
        out = _run_astar(space)
    elif planner == "lao":
        out = _run_lao(space, cfg)
    else:
        out = _run_rollout(problem, cfg, pedestrians)
    ms = (time.perf_counter() - t0) * 1e3
    metrics = plan_metrics(problem, out.xy, cfg, pedestrians, out.times)
    label = {"shortest": "length", "rollout": "time_s"}.get(planner, cost_model)
    extra = {**out.extra, **dynamics_extra(problem)} if label == "dynamics" else out.extra
    return Plan(planner, label, out.xy, float(out.cost), int(out.expanded), ms, metrics, extra, out.policy)


def dynamics_extra(problem: PlanProblem) -> dict[str, Any]:
    """What a plan on the ``dynamics`` cost adds to its summary: the grid cells the map knows
    and whether it fell back to the ``fipp`` cost (an empty map)."""
    cells = problem.dynamics.known_cells if problem.dynamics is not None else 0
    return {"dynamics_cells": cells, "dynamics_fallback": problem.dynamics is None}


def _run_astar(space: _Search) -> _Outcome:
    """A* (flow-aware, or the shortest path when the space's flow weight is 0)."""
    problem = space.problem
    r = space.astar(space.mode, space.prm, space.hmode, space.hscale)
    if not r.found:
        raise NoPathError(_no_path(problem), problem.where)
    return _Outcome(problem.cell_xy(r.cells), r.cost, r.expanded)


def _run_lao(space: _Search, cfg: PlanConfig) -> _Outcome:
    """LAO* on the drift MDP: the most likely path of its policy, and the policy."""
    problem, g, m = space.problem, space.problem.grid, space.moves
    layer = problem.dynamics if space.mode == C.MODE_DYNAMICS else None
    costs = C.dynamics_edge_cost_array(
        space.free.astype(np.uint8), problem.u, problem.v, layer.terms, m.table, m.length, m.ux, m.uy, space.prm,
        g.resolution,
    ) if layer is not None else C.edge_cost_array(
        space.free.astype(np.uint8),
        problem.u,
        problem.v,
        np.ones((1, 1)),
        m.table,
        m.length,
        m.ux,
        m.uy,
        space.mode,
        space.prm,
        g.x0,
        g.y0,
        g.resolution,
        *problem.start_cell,
        *problem.goal_cell,
    )
    # a proper policy exists exactly when the goal is reachable (moves are symmetric)
    reach = space.astar(C.MODE_FIPP, space.prm * [0, 1, 1], C.heuristic_for(cfg.connectivity, "fipp"), 1.0)
    if not reach.found:
        raise NoPathError(_no_path(problem), problem.where)
    flow = C.lane_flow(layer, problem.u, problem.v, m) if layer is not None else None
    mdp = build_mdp(costs, problem.u, problem.v, m.table, m.ux, m.uy, cfg.drift_max_prob, cfg.drift_speed_mps, flow)
    lao_result = lao_star(
        mdp,
        problem.start_cell,
        problem.goal_cell,
        space.hmode,
        g.resolution,
        space.hscale,
        float(m.length.max() * g.resolution),
        cfg.lao_epsilon,
        cfg.lao_max_iterations,
    )
    policy = lao_result.policy.reshape(g.shape)
    extra = {
        "lao_iterations": lao_result.iterations,
        "lao_backups": lao_result.backups,
        "lao_converged": lao_result.converged,
        "most_likely_path_complete": lao_result.path_complete,
        "policy_states": int((policy >= 0).sum()),
    }
    return _Outcome(problem.cell_xy(lao_result.cells), lao_result.cost, lao_result.expanded, extra, policy)


def _run_rollout(problem: PlanProblem, cfg: PlanConfig, pedestrians: Pedestrians | None) -> _Outcome:
    """Trajectory rollout through the frozen flow (and the pedestrians, when given): its objective is time."""
    tr = RolloutPlanner(cfg.rollout, problem.grid, problem.blocked, cfg.robot_radius_m, problem.flow)
    rr = tr.run(problem.start_xy, problem.goal_xy, problem.time, pedestrians)
    if not rr.reached:
        raise NoPathError(
            f"trajectory rollout did not reach the goal within {cfg.rollout.max_time_s:g} s "
            f"(stopped {np.hypot(*(rr.xy[-1] - problem.goal_xy)):.2f} m from it)",
            problem.where,
        )
    extra = {"rollout_time_s": round(float(rr.times[-1]), 3), "rollout_cycles": rr.cycles}
    return _Outcome(rr.xy, float(rr.times[-1]), rr.arcs_evaluated, extra, times=rr.times)


_WARM = False


def warm_up() -> None:
    """Load (or compile, once; numba caches to disk) every kernel on a tiny problem, so that
    ``planning_ms`` measures planning, not compilation."""
    global _WARM
    if _WARM:
        return
    free = np.ones((3, 3), dtype=bool)
    z = np.zeros((3, 3))
    m = C.moves(8)
    prm = np.array([1.0, 1.0, 1.0])
    dyn = np.zeros((4, 3, 3))
    for mode in (C.MODE_FIPP, C.MODE_PAPER, C.MODE_DYNAMICS):
        astar(free, z, z, m.table, m.length, m.ux, m.uy, mode, prm, 0.0, 0.0, 1.0, C.H_OCTILE, 1.0, (0, 0), (2, 2),
              dyn=dyn if mode == C.MODE_DYNAMICS else None)
    C.dynamics_edge_cost_array(free.astype(np.uint8), z, z, dyn, m.table, m.length, m.ux, m.uy, prm, 1.0)
    costs = C.edge_cost_array(
        free.astype(np.uint8),
        z,
        z,
        np.ones((1, 1)),
        m.table,
        m.length,
        m.ux,
        m.uy,
        C.MODE_FIPP,
        prm,
        0.0,
        0.0,
        1.0,
        0,
        0,
        2,
        2,
    )
    mdp = build_mdp(costs, z, z, m.table, m.ux, m.uy, 0.3, 1.0)
    build_mdp(costs, z, z, m.table, m.ux, m.uy, 0.3, 1.0, (np.zeros((m.k, 3, 3)), np.zeros((m.k, 3, 3))))
    lao_star(mdp, (0, 0), (2, 2), C.H_OCTILE, 1.0, 1.0, float(np.sqrt(2)))
    _WARM = True


def _no_path(problem: PlanProblem) -> str:
    return (
        f"no path found from ({problem.start_xy[0]:g}, {problem.start_xy[1]:g}) to "
        f"({problem.goal_xy[0]:g}, {problem.goal_xy[1]:g}) m: the goal is cut off by inflated obstacles"
    )


def path_flow_terms(problem: PlanProblem, xy: np.ndarray, cfg: PlanConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per segment: length (m), flow term ``w * L * pen`` and the flow's speed along the segment (m/s).

    The flow of a segment is the mean of the field (bilinear) at its two ends, so on a grid
    path it is exactly what the search used.
    """
    if len(xy) < 2:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    fu, fv, _ = problem.flow.sample(xy)
    d = np.diff(xy, axis=0)
    L = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        ux = np.where(L > 0, d[:, 0] / L, 0.0)
        uy = np.where(L > 0, d[:, 1] / L, 0.0)
    fx = 0.5 * (fu[1:] + fu[:-1])
    fy = 0.5 * (fv[1:] + fv[:-1])
    mag = np.hypot(fx, fy)
    along = fx * ux + fy * uy
    with np.errstate(invalid="ignore", divide="ignore"):
        pen = np.where(
            mag > 0, (mag - along) / (2 * mag) * np.minimum(mag, cfg.flow_saturation_mps) / cfg.flow_ref_speed_mps, 0.0
        )
    return L, cfg.flow_weight * L * pen, np.where(L > 0, along, 0.0)


def _resample(xy: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along a polyline at most ``step`` apart, with their arc length."""
    if len(xy) < 2:
        return xy.copy(), np.zeros(len(xy))
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.r_[0.0, np.cumsum(seg)]
    n = max(2, int(np.ceil(s[-1] / step)) + 1)
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])], axis=1), q


def pedestrian_distance(
    problem: PlanProblem,
    xy: np.ndarray,
    cfg: PlanConfig,
    pedestrians: Pedestrians | None,
    times: np.ndarray | None = None,
) -> tuple[float | None, str]:
    """Smallest robot-pedestrian distance (m) along a path, and where pedestrians came from.

    With tracks: the robot follows the path at ``robot_speed_mps`` from the plan time; at each
    point the pedestrians of the nearest recorded frame, moved at constant velocity to that
    time; ``times`` (s after the plan time, one per point of ``xy``) replaces that timing for
    a trajectory that carries its own (the rollout's, which may wait). Without tracks: the
    nearest cell whose flow is at least ``crowd_min_speed_mps`` (the crowd the field
    predicts). None when there are no pedestrians at all.
    """
    pts, s = _resample(xy, 0.1)
    if pedestrians is not None and len(pedestrians):
        if times is not None:
            pts, tq = xy, problem.time + np.asarray(times, dtype=float)
        else:
            tq = problem.time + s / cfg.robot_speed_mps
        best = np.inf
        for ti, p in zip(tq, pts, strict=False):
            ped, _ = pedestrians.at(float(ti))
            if len(ped):
                best = min(best, float(np.hypot(*(ped - p).T).min()))
        return (None if not np.isfinite(best) else best), "tracks"
    crowd = problem.known & (np.hypot(problem.u, problem.v) >= cfg.crowd_min_speed_mps)
    if not crowd.any():
        return None, "field"
    g = problem.grid
    dist = ndimage.distance_transform_edt(~crowd) * g.resolution
    iy, ix, inside = g.index(pts[:, 0], pts[:, 1])
    return float(dist[iy[inside], ix[inside]].min()) if inside.any() else None, "field"


def plan_metrics(
    problem: PlanProblem,
    xy: np.ndarray,
    cfg: PlanConfig,
    pedestrians: Pedestrians | None = None,
    times: np.ndarray | None = None,
) -> dict[str, Any]:
    """Length, flow cost, counter-flow distance and pedestrian clearance of a path (all planners alike)."""
    L, flow, along = path_flow_terms(problem, xy, cfg)
    dmin, source = pedestrian_distance(problem, xy, cfg, pedestrians, times)
    return {
        "length_m": round(float(L.sum()), 6),
        "flow_cost": round(float(flow.sum()), 6),
        "fipp_cost": round(float(L.sum() + flow.sum()), 6),
        "counterflow_m": round(float(L[along <= -cfg.counterflow_min_speed_mps].sum()), 6),
        "min_pedestrian_distance_m": None if dmin is None else round(dmin, 4),
        "pedestrian_source": source,
        "path_points": int(len(xy)),
    }


def plan_with_baseline(
    problem: PlanProblem,
    cfg: PlanConfig,
    planner: str | None = None,
    cost_model: str | None = None,
    pedestrians: Pedestrians | None = None,
) -> tuple[Plan, Plan | None]:
    """The chosen plan and, when ``cfg.baseline``, flow-unaware A* on the same query."""
    main = plan(problem, cfg, planner, cost_model, pedestrians)
    base = None
    if cfg.baseline and main.planner != "shortest":
        base = plan(problem, cfg, "shortest", None, pedestrians)
    return main, base


def compare(main: Plan, base: Plan | None) -> dict[str, Any] | None:
    """Differences main - baseline of the shared metrics (and ratios of length and flow cost)."""
    if base is None:
        return None
    out: dict[str, Any] = {"baseline": base.summary()}
    for key in ("length_m", "flow_cost", "fipp_cost", "counterflow_m", "min_pedestrian_distance_m"):
        a, b = main.metrics.get(key), base.metrics.get(key)
        out[f"delta_{key}"] = None if a is None or b is None else round(a - b, 6)
    out["length_ratio"] = (
        round(main.metrics["length_m"] / base.metrics["length_m"], 6) if base.metrics["length_m"] > 0 else None
    )
    return out


def write_outputs(
    out_dir: str | Path,
    problem: PlanProblem,
    main: Plan,
    base: Plan | None,
    config: dict[str, Any],
    inputs: dict[str, Any] | None = None,
    draw: Callable[[Path], None] | None = None,
) -> dict[str, str]:
    """Write ``plan.csv`` (x, y), ``plan.json`` (summary, comparison, query, effective config),
    for LAO* ``plan_policy.npz`` and, given ``draw`` (the caller's figure: a planner does not
    draw), ``plan.png``; atomically. Returns the paths written."""
    out_dir = Path(out_dir)
    written: dict[str, str] = {}
    df = pd.DataFrame({"x": main.xy[:, 0], "y": main.xy[:, 1]})
    with atomic_path(out_dir / layout.PLAN_CSV) as tmp:
        df.to_csv(tmp, index=False, float_format="%.4f")
    written["csv"] = str(out_dir / layout.PLAN_CSV)
    if main.policy is not None:
        m = C.moves(int(config.get("plan", {}).get("connectivity", 8)))
        write_npz_atomic(
            out_dir / layout.PLAN_POLICY,
            policy=main.policy.astype(np.int16),
            moves=m.table[:, :2],
            **problem.grid.to_arrays(),
        )
        written["policy"] = str(out_dir / layout.PLAN_POLICY)
    elif (out_dir / layout.PLAN_POLICY).is_file():  # a stale policy of an earlier LAO* plan
        (out_dir / layout.PLAN_POLICY).unlink()
    if draw is not None:
        draw(out_dir / layout.PLAN_PNG)
        written["figure"] = str(out_dir / layout.PLAN_PNG)
    doc = {
        "summary": main.summary(),
        "comparison": compare(main, base),
        "query": {
            "start": list(problem.start_xy),
            "goal": list(problem.goal_xy),
            "start_cell": list(problem.start_cell),
            "goal_cell": list(problem.goal_cell),
            "frame": problem.frame,
            "time_s": problem.time,
            "grid": dataclasses.asdict(problem.grid),
            "blocked_cells": int(problem.blocked.sum()),
        },
        "inputs": inputs or {},
        "outputs": dict(written, json=str(out_dir / layout.PLAN_JSON)),
        "config": config,
    }
    write_json_atomic(out_dir / layout.PLAN_JSON, doc)
    written["json"] = str(out_dir / layout.PLAN_JSON)
    return written


def effective(cfg: PlanConfig, **overrides: Any) -> PlanConfig:
    """``cfg`` with the CLI's choices applied (validated)."""
    out = dataclasses.replace(cfg, **{k: v for k, v in overrides.items() if v is not None})
    out.validate()
    return out
