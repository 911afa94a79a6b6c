"""The ``dynamics`` cost (issue 23 item 1): the flow term read from the map of dynamics.

A two-lane corridor: lane A walks +x at y > 0, lane B walks -x at y < 0. The frozen frame
of the mean flow averages the two lanes to 0 (the failure the cost fixes), while the map of
dynamics knows each lane's direction.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.sparse.csgraph import dijkstra

from fipp_cli.cli.main import cli
from fipp_cli.config.extract import ExtractConfig
from fipp_cli.config.plan import PlanConfig
from fipp_cli.errors import BadInputError
from fipp_cli.flow.dynamics import DynamicsMap
from fipp_cli.flow.grid import Grid
from fipp_cli.plan import costs as C
from fipp_cli.plan.astar import astar
from fipp_cli.plan.lao import build_mdp
from fipp_cli.plan.planner import build_problem, plan
from fipp_cli.plan.timed import timed_astar
from tests.cliutil import assert_one_line_error

from .conftest import make_field

SPEED = 1.2
EXT = ExtractConfig()
COST_ATOL = 1e-9  # two numba evaluations of the same edge costs, summed over < 200 moves


def corridor_map(lane_b: bool = True, upto_x: float = 30.0) -> DynamicsMap:
    """The map of 40 observations per 1 m cell: +x at y > 0 (lane A), -x at y < 0 (lane B)."""
    grid = Grid(0.0, -5.0, 1.0, 30, 10)
    xs, ys = grid.mesh()
    keep = xs < upto_x
    if not lane_b:
        keep &= ys > 0
    xy = np.repeat(np.stack([xs[keep], ys[keep]], axis=1), 40, axis=0)
    vel = np.where(xy[:, 1:2] > 0, [[SPEED, 0.0]], [[-SPEED, 0.0]])
    return DynamicsMap.empty(grid, EXT).advance(np.zeros(len(xy)), xy, vel, 0.0)


def corridor_problem(cfg: PlanConfig, dmap: DynamicsMap | None, u: np.ndarray | None = None):
    """A 30 x 10 m corridor at 0.5 m; the frame's flow ``u`` (default 0: the lanes averaged)."""
    ny, nx = 20, 60
    u = np.zeros((ny, nx)) if u is None else u
    field = make_field(u, np.zeros((ny, nx)), res=0.5, y0=-5.0)
    layer = C.dynamics_layer(dmap, field.grid, cfg.flow_ref_speed_mps, cfg.flow_saturation_mps,
                             EXT.dynamics_prior_weight)
    return build_problem(field, (2.0, -2.25), (28.0, -2.25), cfg, 0.0, dynamics=layer)


def share_in_lane_a(xy: np.ndarray) -> float:
    return float((xy[:, 1] > 0).mean())


def test_going_plus_x_plans_in_lane_a_with_the_map_and_not_with_the_mean_flow() -> None:
    cfg = PlanConfig()
    problem = corridor_problem(cfg, corridor_map())
    dyn = plan(problem, cfg, "astar", "dynamics")
    mean = plan(problem, cfg, "astar", "fipp")
    assert share_in_lane_a(mean.xy) == 0.0  # the mean flow is 0: the straight line through lane B
    assert share_in_lane_a(dyn.xy) > 0.6  # the map: cross into the lane going +x and ride it
    assert dyn.cost_model == "dynamics" and dyn.extra["dynamics_fallback"] is False
    assert dyn.extra["dynamics_cells"] == problem.grid.nx * problem.grid.ny
    # the mean-flow cost of the straight line is its length (nothing opposes it in the mean)
    assert mean.cost == pytest.approx(mean.metrics["length_m"], abs=COST_ATOL)


def _pen(problem, iy: int, ix: int, d: tuple[int, int]) -> float:
    """The dynamics penalty of the move from cell (iy, ix) by (dy, dx), as the kernels compute it."""
    u = problem.u
    n = np.hypot(*d)
    by, bx = iy + d[0], ix + d[1]
    return C.dynamics_penalty(problem.dynamics.terms, iy, ix, by, bx, 0.5 * (u[iy, ix] + u[by, bx]), 0.0,
                              d[1] / n, d[0] / n, 1.0, 2.0)


def test_joining_is_cheap_crossing_costs_more_opposing_most() -> None:
    problem = corridor_problem(PlanConfig(), corridor_map())
    iy, ix = 14, 30  # y = 2.25 m: lane A (+x)
    join, cross, oppose = (_pen(problem, iy, ix, d) for d in ((0, 1), (1, 0), (0, -1)))
    c = 40 / (40 + EXT.dynamics_prior_weight)  # the cell's confidence
    assert join == pytest.approx(0.0, abs=1e-12)
    assert cross == pytest.approx(c * SPEED / 2, rel=1e-9)  # (1 - cos 90 deg) / 2 = 1/2 of the lane's speed
    assert oppose == pytest.approx(c * SPEED, rel=1e-9)
    assert join < cross < oppose


def test_a_cell_both_lanes_share_costs_where_its_mean_flow_is_zero() -> None:
    """Half the people +x, half -x in every cell: the mean velocity is 0 (fipp: free), the map
    says every direction meets half the crowd head-on or across."""
    grid = Grid(0.0, -5.0, 1.0, 30, 10)
    xs, ys = grid.mesh()
    xy = np.repeat(np.stack([xs.ravel(), ys.ravel()], axis=1), 40, axis=0)
    vel = np.tile([[SPEED, 0.0], [-SPEED, 0.0]], (len(xy) // 2, 1))
    dmap = DynamicsMap.empty(grid, EXT).advance(np.zeros(len(xy)), xy, vel, 0.0)
    problem = corridor_problem(PlanConfig(), dmap)
    c = 40 / (40 + EXT.dynamics_prior_weight)
    for d in ((0, 1), (1, 0), (0, -1)):
        assert _pen(problem, 10, 30, d) == pytest.approx(c * SPEED / 2, rel=1e-9)


def test_unknown_cells_cost_as_fipp() -> None:
    """Where the map has no observation the dynamics cost is the fipp cost of the frame, exactly."""
    rng = np.random.default_rng(3)
    cfg = PlanConfig()
    u = rng.normal(size=(20, 60))
    problem = corridor_problem(cfg, corridor_map(upto_x=10.0), u=u)  # the map knows x < 10 m only
    m = C.moves(8)
    free = (~problem.blocked).astype(np.uint8)
    prm = np.array([cfg.flow_weight, cfg.flow_ref_speed_mps, cfg.flow_saturation_mps])
    g = problem.grid
    fipp = C.edge_cost_array(free, problem.u, problem.v, np.ones((1, 1)), m.table, m.length, m.ux, m.uy,
                             C.MODE_FIPP, prm, g.x0, g.y0, g.resolution, 0, 0, 1, 1)
    dyn = C.dynamics_edge_cost_array(free, problem.u, problem.v, problem.dynamics.terms, m.table, m.length, m.ux,
                                     m.uy, prm, g.resolution)
    unknown = g.mesh()[0] > 10.5  # both ends of every move from here lie beyond the map's cells
    ok = np.isfinite(fipp) & unknown[None]
    np.testing.assert_allclose(dyn[ok], fipp[ok], rtol=1e-12)
    assert not np.allclose(dyn[:, ~unknown], fipp[:, ~unknown])
    # every move costs at least its length: the length heuristics stay admissible
    lengths = m.length[:, None, None] * g.resolution
    assert (dyn[np.isfinite(dyn)] >= np.broadcast_to(lengths, dyn.shape)[np.isfinite(dyn)] - 1e-12).all()


def test_astar_on_the_dynamics_cost_equals_dijkstra() -> None:
    cfg = PlanConfig()
    rng = np.random.default_rng(0)
    problem = corridor_problem(cfg, corridor_map(upto_x=20.0), u=rng.normal(size=(20, 60)))
    m = C.moves(8)
    g = problem.grid
    free = ~problem.blocked
    prm = np.array([cfg.flow_weight, 1.0, 2.0])
    costs = C.dynamics_edge_cost_array(free.astype(np.uint8), problem.u, problem.v, problem.dynamics.terms, m.table,
                                       m.length, m.ux, m.uy, prm, g.resolution)
    s, t = problem.start_cell, problem.goal_cell
    ref = dijkstra(C.csr_graph(costs, m.table), indices=s[0] * g.nx + s[1])[t[0] * g.nx + t[1]]
    r = astar(free, problem.u, problem.v, m.table, m.length, m.ux, m.uy, C.MODE_DYNAMICS, prm, g.x0, g.y0,
              g.resolution, C.H_OCTILE, 1.0, s, t, dyn=problem.dynamics.terms)
    assert r.cost == pytest.approx(ref, abs=COST_ATOL)


def test_lao_runs_on_it_and_drifts_only_where_no_lane_goes_the_robots_way() -> None:
    cfg = PlanConfig()
    problem = corridor_problem(cfg, corridor_map())
    lao = plan(problem, cfg, "lao", "dynamics")
    assert lao.extra["most_likely_path_complete"] and share_in_lane_a(lao.xy) > 0.6
    # without drift LAO* is A* on the same costs
    still = dataclasses.replace(cfg, drift_max_prob=0.0)
    assert plan(problem, still, "lao", "dynamics").cost == pytest.approx(plan(problem, still, "astar",
                                                                              "dynamics").cost, abs=1e-6)
    m = C.moves(8)
    fx, fy = C.lane_flow(problem.dynamics, problem.u, problem.v, m)
    costs = C.dynamics_edge_cost_array((~problem.blocked).astype(np.uint8), problem.u, problem.v,
                                       problem.dynamics.terms, m.table, m.length, m.ux, m.uy,
                                       np.array([2.0, 1.0, 2.0]), 0.5)
    mdp = build_mdp(costs, problem.u, problem.v, m.table, m.ux, m.uy, 0.4, 1.0, (fx, fy))
    nx = problem.grid.nx
    east = 0  # move (0, 1): +x
    in_a, in_b = 14 * nx + 30, 5 * nx + 30  # y = 2.25 m and y = -2.25 m
    assert mdp.p_drift[east, in_a] == 0.0  # in the lane going +x: not pushed back
    assert mdp.p_drift[east, in_b] > 0.3  # nobody goes +x there: lane B pushes it back
    assert mdp.drift[east, in_b] == in_b - 1  # ... one cell along lane B (-x)
    # the frame's mean flow (0) never pushes: the map is what makes LAO* drift here
    plain = build_mdp(costs, problem.u, problem.v, m.table, m.ux, m.uy, 0.4, 1.0)
    assert not plain.p_drift.any()


def test_through_time_with_one_frame_is_astar_on_the_dynamics_cost() -> None:
    cfg = PlanConfig()
    rng = np.random.default_rng(1)
    problem = corridor_problem(cfg, corridor_map(upto_x=20.0), u=rng.normal(size=(20, 60)))
    m = C.moves(8)
    prm = np.array([cfg.flow_weight, 1.0, 2.0])
    free = ~problem.blocked
    r = timed_astar(free, problem.u, problem.v, np.zeros_like(problem.u), 1.0, 1.0, m.table, m.length, m.ux, m.uy,
                    prm, 0.5, problem.start_cell, problem.goal_cell, problem.dynamics.terms)
    a = plan(problem, cfg, "astar", "dynamics")
    assert r.cost == pytest.approx(a.cost, abs=COST_ATOL)
    np.testing.assert_array_equal(problem.cell_xy(r.cells), a.xy)


def test_an_empty_map_falls_back_to_fipp_and_unknown_names_are_refused() -> None:
    cfg = PlanConfig()
    empty = DynamicsMap.empty(Grid(0.0, -5.0, 1.0, 30, 10), EXT)
    problem = corridor_problem(cfg, empty)
    assert problem.dynamics is None
    dyn = plan(problem, cfg, "astar", "dynamics")
    assert dyn.extra["dynamics_fallback"] is True and dyn.extra["dynamics_cells"] == 0
    assert dyn.cost == pytest.approx(plan(problem, cfg, "astar", "fipp").cost, abs=COST_ATOL)
    with pytest.raises(BadInputError, match="unknown cost model 'mean'; known: fipp, paper, dynamics"):
        plan(problem, cfg, "astar", "mean")


# -- fipp plan on a session (the zara01 head bundled for tests) ---------------------------------

@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory, repo_root: Path) -> Path:
    tmp = tmp_path_factory.mktemp("dyn")
    (tmp / "c.yaml").write_text("ingest:\n  dt_s: 0.4\n")
    out = tmp / "zara.fipp"
    res = CliRunner().invoke(cli, ["plan", str(repo_root / "tests/data/zara01_head.txt"), "-o", str(out), "--start",
                                   "0,3", "--goal", "15,6", "--time", "20", "--config", str(tmp / "c.yaml"),
                                   "--no-figure", "--json"])
    assert res.exit_code == 0, res.output
    return out


def _config(tmp: Path, text: str) -> str:
    path = tmp / "cost.yaml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("extra", [[], ["--through-time"], ["--planner", "lao"]])
def test_fipp_plan_with_the_dynamics_cost(session: Path, tmp_path: Path, extra: list[str]) -> None:
    cfg = _config(tmp_path, "plan:\n  cost: dynamics\n")
    res = CliRunner().invoke(cli, ["plan", str(session), "--start", "0,3", "--goal", "15,6", "--time", "20",
                                   "--config", cfg, "--no-figure", "--json", *extra])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["cost_model"] == "dynamics" and out["dynamics_fallback"] is False and out["dynamics_cells"] > 0
    assert "warning" not in res.stderr
    doc = json.loads((session / "plan.json").read_text())
    assert doc["config"]["plan"]["cost"] == "dynamics"


def test_an_empty_map_warns_that_the_cost_falls_back(session: Path, tmp_path: Path) -> None:
    # nobody is faster than 100 m/s: every observation is still, the map has no motion
    cfg = _config(tmp_path, "plan:\n  cost: dynamics\nextract:\n  dynamics_min_speed_mps: 100.0\n")
    res = CliRunner().invoke(cli, ["plan", str(session), "--start", "0,3", "--goal", "15,6", "--time", "20",
                                   "--config", cfg, "--no-figure", "--json"])
    assert res.exit_code == 0, res.output
    lines = [line for line in res.stderr.splitlines() if "warning" in line]
    assert len(lines) == 1 and "map of dynamics is empty" in lines[0] and "falls back to the fipp cost" in lines[0]
    assert json.loads(res.stdout)["dynamics_fallback"] is True


def test_an_unknown_cost_model_in_the_config_exits_2(session: Path, tmp_path: Path) -> None:
    cfg = _config(tmp_path, "plan:\n  cost: mean\n")
    res = CliRunner().invoke(cli, ["plan", str(session), "--start", "0,3", "--goal", "15,6", "--config", cfg])
    assert_one_line_error(res, 2, "plan.cost", "'fipp', 'paper', 'dynamics'")

