"""The plan stage: plan a query (given, or crossing the dominant flow) with the chosen planner,
its flow-unaware baseline and the report's comparison planners; write ``plan.*`` and
``plan_compare.*``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import layout, notices
from ..config import FippConfig
from ..errors import BadInputError, UsageError
from ..flow.dynamics import build_dynamics, dynamics_grid
from ..flow.field import FlowField
from ..flow.grid import Grid
from ..flow.stage import shared_field
from ..schema import VisibilityMap
from ..session import Session, file_hash, write_json_atomic
from ..stages import StageContext, StageOutput
from . import costs as C
from .planner import (
    NoPathError,
    Plan,
    PlanProblem,
    build_problem,
    dynamics_extra,
    obstacles_on_grid,
    plan,
    plan_metrics,
    plan_with_baseline,
    warm_up,
    write_outputs,
)
from .rollout import Pedestrians
from .timed import field_frames, timed_astar
from .timed import warm_up as warm_up_timed


@dataclass(frozen=True)
class Query:
    """A planning query: start and goal (m, fixed frame), the flow frame time, and how it was chosen."""

    start: tuple[float, float]
    goal: tuple[float, float]
    time: float | None
    source: str  # "given" or "auto"
    detail: dict[str, Any] = dataclasses.field(default_factory=dict)
    time_choice: str = "given"  # how the frame was chosen: given, most_known_cells

    def to_dict(self) -> dict[str, Any]:
        return {"start": list(self.start), "goal": list(self.goal), "time_s": self.time, "source": self.source,
                "time_choice": self.time_choice, **({"auto": self.detail} if self.detail else {})}


@dataclass(frozen=True)
class PlanRequest:
    """What a command asks of the plan stage: the query (start and goal in metres, the flow
    frame time; None for the automatic query), whether to compare with
    ``report.compare_planners`` (``fipp run``) and whether to draw ``plan.png``."""

    start: tuple[float, float] | None = None
    goal: tuple[float, float] | None = None
    time: float | None = None
    compare: bool = True
    figure: bool = True
    sweep: str | float | None = None  # "all" (12 frames evenly spread) or a step in s: plan the query at several times

    def __post_init__(self) -> None:
        if (self.start is None) != (self.goal is None):
            raise UsageError("give both --start and --goal, or neither (automatic query)")
        if self.time is not None and not np.isfinite(self.time):
            raise UsageError(f"--time must be a finite time in seconds, got {self.time}")


@dataclass(frozen=True)
class PlanOutcome:
    """What the plan stage computed: the problem, the main plan, its baseline, every plan."""

    problem: PlanProblem
    main: Plan
    baseline: Plan | None
    plans: tuple[Plan, ...]
    written: dict[str, str]
    query: Query
    relative_time: float  # seconds from the field's first frame to the frame planned on
    sweep: tuple[dict[str, Any], ...] = ()  # the query planned at several times (``PlanRequest.sweep``)


def compute(ctx: StageContext) -> StageOutput:
    """Plan the request's query; write plan.csv/json/png (and plan_compare.json/png)."""
    request = ctx.params if isinstance(ctx.params, PlanRequest) else PlanRequest()
    outcome = plan_query(ctx.session, shared_field(ctx), ctx.cfg, request, ctx.progress)
    names = [Path(p).name for p in outcome.written.values()]
    summary: dict[str, Any] = {
        "query": {**outcome.query.to_dict(), "frame": outcome.problem.frame, "time_s": outcome.problem.time},
        "main": outcome.main.planner,
        "plans": [p.summary() for p in outcome.plans],
    }
    return StageOutput(tuple(names), summary, outcome)


def plan_query(session: Session, field: FlowField, cfg: FippConfig, request: PlanRequest,
               progress: Any = None) -> PlanOutcome:
    """Plan ``request`` on ``session``'s field with ``plan.planner`` and its flow-unaware baseline
    (and, with ``request.compare``, ``report.compare_planners``); write the files."""
    where = str(session.file(layout.FLOW))
    vis = session.read_visibility()
    if request.time is not None and len(field.times):
        lo, hi = float(field.times[0]), float(field.times[-1])
        slack = max(1.0, 0.1 * (hi - lo))
        if not lo - slack <= request.time <= hi + slack:
            raise UsageError(f"--time {request.time:g} s is outside the recording's field ({lo:.3f} .. {hi:.3f} s, "
                             "the session's clock)")
    if request.start is not None and request.goal is not None:
        t, choice = request.time, "given"
        if t is None:  # the last frame may be empty (the crowd left): the frame the automatic query uses
            t, choice = busiest_time(field), "most_known_cells"
        query = Query((float(request.start[0]), float(request.start[1])),
                      (float(request.goal[0]), float(request.goal[1])), t, "given", time_choice=choice)
    else:
        query = auto_query(field, vis, cfg, where)
    problem = with_dynamics(session, field, cfg, build_problem(field, query.start, query.goal, cfg.plan, query.time,
                                                               vis, where=where))
    peds = Pedestrians(session.read_tracks()) if session.file(layout.TRACKS).is_file() else None
    names = list(dict.fromkeys(cfg.report.compare_planners)) if request.compare else []
    total = 2 + len(names)
    tick = progress or (lambda done, total: None)
    tick(0, total)
    if cfg.plan.through_time:
        main = plan_through_time(field, problem, cfg, peds)
        base = plan(problem, cfg.plan, "shortest", None, peds) if cfg.plan.baseline else None
    else:
        main, base = plan_with_baseline(problem, cfg.plan, pedestrians=peds)
    tick(2, total)
    flow_path = session.file(layout.FLOW)
    inputs = {"session": str(session.path), "flow_hash": file_hash(flow_path) if flow_path.is_file() else None,
              "flow_model": field.model}
    rel = problem.time - float(field.times[0])
    title = ""
    if not request.compare:
        frames = "the flow frames from" if cfg.plan.through_time else "the flow frame at"
        title = f"{main.planner} ({main.cost_model}) and flow-unaware A* on {frames} t = {rel:.1f} s"
        title = title if base is not None else title.replace(" and flow-unaware A*", "")
    plans = [main] + ([base] if base is not None else [])

    def draw(path: Path) -> None:
        from ..report.figures.plan import plan_figure

        plan_figure(problem, plans, path, title=title, model=str(field.model))

    written = write_outputs(session.path, problem, main, base, cfg.to_dict(), inputs,
                            draw=draw if request.figure else None)
    sweep = tuple(time_sweep(session, field, query, cfg, vis, peds, request.sweep, where)) \
        if request.sweep is not None else ()
    if request.compare:
        failed: dict[str, str] = {}
        for i, name in enumerate(names):
            if name not in {p.planner for p in plans}:
                try:
                    plans.append(plan(problem, cfg.plan, name, None, peds))
                except NoPathError as exc:
                    failed[name] = exc.message
            tick(3 + i, total)
        _write_comparison(session, field, problem, query, plans, failed, inputs, cfg)
        written["compare_json"] = str(session.file(layout.PLAN_COMPARE_JSON))
        written["compare_figure"] = str(session.file(layout.PLAN_COMPARE_PNG))
    return PlanOutcome(problem, main, base, tuple(plans), written, query, rel, sweep)


def with_dynamics(session: Session, field: FlowField, cfg: FippConfig, problem: PlanProblem,
                  warn: bool = True) -> PlanProblem:
    """``problem`` with the map of dynamics of the session's tracks up to the planned frame's
    time (causal, as a robot planning then would know it; on the field's grid through
    ``extract.dynamics_*``), when ``plan.cost`` is ``dynamics``. No tracks, or no moving
    observation up to then: a warning that the cost falls back to the ``fipp`` cost."""
    if cfg.plan.cost != "dynamics":
        return problem
    ext = cfg.extract
    path = session.file(layout.TRACKS)
    layer = None
    if path.is_file():
        dmap = build_dynamics(session.read_tracks(), dynamics_grid(field.grid, ext), ext, until=problem.time)
        layer = C.dynamics_layer(dmap, field.grid, cfg.plan.flow_ref_speed_mps, cfg.plan.flow_saturation_mps,
                                 ext.dynamics_prior_weight)
    if layer is None and warn:
        notices.warn(f"plan.cost dynamics: the map of dynamics is empty (no moving tracks up to t = {problem.time:.3f} "
                     "s); the cost falls back to the fipp cost", path if path.is_file() else session.path)
    return dataclasses.replace(problem, dynamics=layer)


#: the name of ``fipp plan --through-time``'s planner in plan.json, the summary and the figure
THROUGH_TIME = "astar-time"


def plan_through_time(field: FlowField, problem: PlanProblem, cfg: FippConfig, pedestrians: Pedestrians | None) -> Plan:
    """A* through time (``fipp_cli.plan.timed``): the move from a cell the robot reaches at time
    ``t`` (leaving at the plan time, ``plan.robot_speed_mps``) costs the fipp cost on the field's
    frame nearest ``t`` (the recorded frames up to ``plan.time_horizon_s`` after the plan's, the
    last one after that). No social term. Needs the fipp or dynamics cost and 4 or 8 moves (octile
    distance is its heuristic); the dynamics cost reads ``problem.dynamics`` (the same map for every
    frame). The metrics are those of every planner (measured on the plan's frame)."""
    pc = cfg.plan
    if pc.planner != "astar" or pc.cost not in ("fipp", "dynamics") or pc.connectivity == 16:
        raise UsageError(f"--through-time plans A* on the fipp cost or the dynamics cost with 4 or 8 moves, not "
                         f"planner {pc.planner!r}, cost {pc.cost!r}, connectivity {pc.connectivity}")
    warm_up()
    warm_up_timed()
    m = C.moves(pc.connectivity)
    U, V, period = field_frames(field, problem.frame, pc.time_horizon_s)
    S = np.zeros_like(U)
    prm = np.array([pc.flow_weight, pc.flow_ref_speed_mps, pc.flow_saturation_mps])
    t0 = time.perf_counter()
    dyn = problem.dynamics.terms if pc.cost == "dynamics" and problem.dynamics is not None else None
    r = timed_astar(~problem.blocked, U, V, S, period, pc.robot_speed_mps, m.table, m.length, m.ux, m.uy, prm,
                    problem.grid.resolution, problem.start_cell, problem.goal_cell, dyn)
    ms = (time.perf_counter() - t0) * 1e3
    if not r.found:
        raise NoPathError(f"no path from start to goal through time on {len(U)} frames", problem.where)
    xy = problem.cell_xy(r.cells)
    metrics = plan_metrics(problem, xy, pc, pedestrians)
    extra = {"through_time": True, "time_frames": len(U), "time_frame_s": round(period, 6),
             "time_horizon_s": pc.time_horizon_s, "arrival_s": round(float(r.times[-1]), 3)}
    if pc.cost == "dynamics":
        extra.update(dynamics_extra(problem))
    return Plan(THROUGH_TIME, pc.cost, xy, r.cost, r.expanded, ms, metrics, extra)


def busiest_time(field: FlowField) -> float:
    """The time of the field frame with the most known cells (the frame ``auto_query`` plans on)."""
    if len(field.times) == 0:
        raise BadInputError("flow field has no frames")
    k = int(np.argmax(field.known_counts()))
    return float(field.times[k])


def sweep_times(field: FlowField, sweep: str | float, limit: int | None = None) -> list[float]:
    """Frame times of a sweep: ``all`` = 12 frames evenly spread over the field, or every ``step`` s.

    ``limit`` (``plan.max_sweep_times``) guards the number of times a step asks for before any
    is made: ``every:1e-9`` over a minute would be 6e10 of them.
    """
    t = np.asarray(field.times, dtype=np.float64)
    if isinstance(sweep, str):
        if sweep != "all":
            raise UsageError(f"--time must be a time in seconds, 'all' or 'every:STEP', got {sweep!r}")
        idx = np.unique(np.linspace(0, len(t) - 1, min(12, len(t))).round().astype(np.int64))
        return [float(t[i]) for i in idx]
    if not (np.isfinite(sweep) and sweep > 0):
        raise UsageError(f"--time every:{sweep:g}: the step must be a finite number of seconds > 0")
    span = float(t[-1] - t[0]) if len(t) else 0.0
    wanted = math.floor(span / float(sweep) + 1e-9) + 1
    if limit is not None and wanted > limit:
        least = span / max(limit - 1, 1)
        raise UsageError(f"--time every:{sweep:g}: {wanted:.4g} plan times over the field's {span:.3f} s, more "
                         f"than plan.max_sweep_times = {limit}; use a step of at least {least:.4g} s")
    if len(t) == 1:
        return [float(t[0])]
    want = np.arange(t[0], t[-1] + 1e-9, float(sweep))
    pos = np.clip(np.searchsorted(t, want), 1, len(t) - 1)  # the nearest frame is one of its two neighbours
    idx = np.unique(np.where(want - t[pos - 1] <= t[pos] - want, pos - 1, pos))  # a tie: the earlier, as argmin
    return [float(t[i]) for i in idx]


def time_sweep(session: Session, field: FlowField, query: Query, cfg: FippConfig, vis: VisibilityMap | None,
               peds: Pedestrians | None, sweep: str | float, where: str) -> list[dict[str, Any]]:
    """The query planned (``plan.planner`` and flow-unaware A*) on each frame of the sweep."""
    rows = []
    for t in sweep_times(field, sweep, cfg.plan.max_sweep_times):
        problem = build_problem(field, query.start, query.goal, cfg.plan, t, vis, where=where)
        problem = with_dynamics(session, field, cfg, problem, warn=False)
        main = plan_through_time(field, problem, cfg, peds) if cfg.plan.through_time else plan(
            problem, cfg.plan, None, None, peds)
        base = plan(problem, cfg.plan, "shortest", None, peds)
        rows.append({
            "time_s": problem.time, "frame": problem.frame, "known_cells": int(problem.known.sum()),
            "people": len(peds.at(problem.time)[0]) if peds is not None else None,
            "planner": main.planner, "length_m": main.metrics["length_m"], "flow_cost": main.metrics["flow_cost"],
            "counterflow_m": main.metrics["counterflow_m"], "baseline_length_m": base.metrics["length_m"],
            "baseline_flow_cost": base.metrics["flow_cost"], "baseline_counterflow_m": base.metrics["counterflow_m"],
            "same_path": bool(main.xy.shape == base.xy.shape and np.allclose(main.xy, base.xy)),
        })
    return rows


def _write_comparison(session: Session, field: FlowField, problem: PlanProblem, query: Query, plans: list[Plan],
                      failed: dict[str, str], inputs: dict[str, Any], cfg: FippConfig) -> None:
    """plan_compare.json and plan_compare.png: every planner on the same query."""
    from ..report.figures.plan import plan_figure

    main = plans[0]
    plan_figure(problem, plans, session.file(layout.PLAN_COMPARE_PNG),
                f"{main.planner} and baselines on the flow frame at t = {problem.time - float(field.times[0]):.1f} s")
    doc = {
        "query": {**query.to_dict(), "frame": problem.frame, "time_s": problem.time},
        "main": main.planner,
        "plans": [{"role": "main" if i == 0 else "baseline", **p.summary()} for i, p in enumerate(plans)],
        "paths": {p.planner: np.round(p.xy, 4).tolist() for p in plans},
        "failed": failed,
        "inputs": inputs,
        "config": cfg.to_dict(),
    }
    write_json_atomic(session.file(layout.PLAN_COMPARE_JSON), doc)


def auto_query(field: FlowField, visibility: VisibilityMap | None, cfg: FippConfig, where: str = "flow field") -> Query:
    """A query crossing the dominant flow of the time-averaged field (docs/report.md).

    The crowd flow is the cells of the time-averaged field at least ``report.query_min_speed_mps``
    fast. Its dominant axis ``d`` is the principal eigenvector of ``sum f f^T / |f|`` over those
    cells (speed-weighted directions; opposing lanes share one axis), pointing along the mean
    flow. Through the speed-weighted centroid ``c``, start and goal lie on the perpendicular
    ``n``: at the 5th and 95th percentiles of the flow cells' offsets along ``n``, widened by
    ``report.query_margin_m``, each pulled back towards ``c`` (one cell at a time) until it is
    on a cell the sensor saw and outside the inflated static obstacles. The plan uses the field
    frame with the most known cells. Raises UsageError when there is no such flow or the
    crossing is shorter than ``report.query_min_length_m``.
    """
    rc = cfg.report
    g = field.grid
    if len(field.times) == 0:
        raise BadInputError("flow field has no frames", where)
    u, v, known = field.mean()
    speed = np.hypot(u, v)
    moving = known & (speed >= rc.query_min_speed_mps)
    if int(moving.sum()) < 3:
        raise UsageError(
            f"no crowd flow of at least report.query_min_speed_mps = {rc.query_min_speed_mps:g} m/s in the "
            "time-averaged field to cross; give --start X,Y and --goal X,Y", where)
    xs, ys = g.mesh()
    fu, fv, w = u[moving].astype(np.float64), v[moving].astype(np.float64), speed[moving].astype(np.float64)
    tensor = np.array([[np.sum(fu * fu / w), np.sum(fu * fv / w)], [np.sum(fu * fv / w), np.sum(fv * fv / w)]])
    vals, vecs = np.linalg.eigh(tensor)
    d = vecs[:, int(np.argmax(vals))]
    mean_f = np.array([fu.sum(), fv.sum()])
    if float(d @ mean_f) < 0 or (abs(float(d @ mean_f)) < 1e-9 and (d[0] < 0 or (d[0] == 0 and d[1] < 0))):
        d = -d
    n = np.array([-d[1], d[0]])
    pts = np.stack([xs[moving], ys[moving]], axis=1)
    c = (pts * w[:, None]).sum(axis=0) / w.sum()
    off = (pts - c) @ n
    lo = float(np.percentile(off, 5)) - rc.query_margin_m
    hi = float(np.percentile(off, 95)) + rc.query_margin_m
    _, blocked = obstacles_on_grid(g, visibility, cfg.plan.robot_radius_m)
    seen = _seen_on_grid(g, visibility)

    def pull(s: float) -> tuple[float, float]:
        step = g.resolution if s > 0 else -g.resolution
        while abs(s) >= g.resolution:
            x, y = c + s * n
            iy, ix, inside = g.index(np.array([x]), np.array([y]))
            if inside[0] and seen[iy[0], ix[0]] and not blocked[iy[0], ix[0]]:
                return float(x), float(y)
            s -= step
        raise UsageError(f"no free, observed cell on the crossing of the dominant flow through ({c[0]:.2f}, "
                         f"{c[1]:.2f}) m; give --start X,Y and --goal X,Y", where)

    start, goal = pull(lo), pull(hi)
    length = float(np.hypot(goal[0] - start[0], goal[1] - start[1]))
    if length < rc.query_min_length_m:
        raise UsageError(f"the crossing of the dominant flow is only {length:.2f} m long (report.query_min_length_m "
                         f"= {rc.query_min_length_m:g}); give --start X,Y and --goal X,Y", where)
    k = int(np.argmax(field.known_counts()))
    angle = float(np.degrees(np.arctan2(d[1], d[0])))
    detail = {"flow_direction_deg": round(angle, 3), "flow_centroid": [round(float(c[0]), 4), round(float(c[1]), 4)],
              "flow_cells": int(moving.sum()), "frame": k}
    return Query((round(start[0], 4), round(start[1], 4)), (round(goal[0], 4), round(goal[1], 4)),
                 float(field.times[k]), "auto", detail)


def _seen_on_grid(grid: Grid, visibility: VisibilityMap | None) -> NDArray[np.bool_]:
    """Cells of ``grid`` the sensor ever observed (every cell without a visibility map)."""
    if visibility is None:
        return np.ones(grid.shape, dtype=bool)
    vg = visibility.grid
    ever = visibility.observed_ever
    xs, ys = grid.mesh()
    iy, ix, inside = vg.index(xs, ys)
    return np.where(inside, ever[np.clip(iy, 0, vg.ny - 1), np.clip(ix, 0, vg.nx - 1)], False)
