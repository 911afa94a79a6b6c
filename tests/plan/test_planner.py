"""The planner entry point: search space, errors, flow-aware behaviour, metrics, rollout."""

from __future__ import annotations

import numpy as np
import pytest

from fipp_cli.config.plan import PlanConfig, RolloutConfig
from fipp_cli.errors import BadInputError
from fipp_cli.flow.grid import Grid
from fipp_cli.plan.planner import NoPathError, build_problem, compare, obstacles_on_grid, plan, plan_with_baseline
from fipp_cli.plan.rollout import Pedestrians, RolloutPlanner
from fipp_cli.schema import VisibilityMap
from fipp_cli.tracks import Tracks, make_table

from .conftest import lanes, make_field, visibility_for


def test_flow_aware_astar_joins_the_lane_going_its_way() -> None:
    f = lanes()  # y < 10 m flows +x, y >= 10 m flows -x
    cfg = PlanConfig()
    pr = build_problem(f, (2.0, 15.0), (28.0, 15.0), cfg)  # start and goal in the -x lane, goal towards +x
    main, base = plan_with_baseline(pr, cfg)
    assert base is not None and base.planner == "shortest"
    assert base.metrics["length_m"] == pytest.approx(26.0)
    assert base.metrics["counterflow_m"] == pytest.approx(26.0)
    assert main.metrics["counterflow_m"] < 0.1 * base.metrics["counterflow_m"]
    assert main.metrics["length_m"] > base.metrics["length_m"]
    assert main.metrics["fipp_cost"] < base.metrics["fipp_cost"]
    assert main.cost == pytest.approx(main.metrics["fipp_cost"], rel=1e-6)  # metrics measure what A* minimised
    assert np.any(main.xy[:, 1] < 10.0)  # it went into the +x lane
    cmp = compare(main, base)
    assert cmp["delta_counterflow_m"] < 0


def test_uniform_flow_against_the_goal_costs_the_documented_formula() -> None:
    u = np.full((10, 40), -1.5)
    f = make_field(u, np.zeros_like(u))
    cfg = PlanConfig(flow_weight=2.0, flow_ref_speed_mps=1.0, flow_saturation_mps=1.0)
    pr = build_problem(f, (1.25, 2.25), (16.25, 2.25), cfg)
    p = plan(pr, cfg)
    # straight against 1.5 m/s, saturated at 1 m/s: every metre costs 1 + 2 * 1 * 1
    assert p.metrics["length_m"] == pytest.approx(15.0)
    assert p.cost == pytest.approx(15.0 * 3.0)
    assert p.metrics["flow_cost"] == pytest.approx(30.0)
    assert p.metrics["counterflow_m"] == pytest.approx(15.0)


def test_obstacles_are_inflated_by_the_robot_radius() -> None:
    f = make_field(np.zeros((20, 20)), np.zeros((20, 20)), res=0.25)
    obst = np.zeros((20, 20), bool)
    obst[10, 10] = True
    vis = visibility_for(f, obst)
    o, blocked = obstacles_on_grid(f.grid, vis, 0.5)
    assert o[10, 10]
    assert blocked[10, 12] and blocked[12, 10] and not blocked[10, 13] and not blocked[13, 10]
    # a coarser visibility map is resampled onto the field's grid
    coarse = VisibilityMap.static(Grid(0.0, 0.0, 1.0, 5, 5), np.eye(5, dtype=bool))
    o2, b2 = obstacles_on_grid(f.grid, coarse, 0.0)
    assert o2[2, 2] and o2[6, 6] and not o2[2, 10] and (b2 == o2).all()


def test_query_errors_name_the_cause() -> None:
    f = make_field(np.zeros((20, 20)), np.zeros((20, 20)), res=0.5)
    obst = np.zeros((20, 20), bool)
    obst[:, 10] = True  # a wall from edge to edge
    vis = visibility_for(f, obst)
    cfg = PlanConfig(robot_radius_m=0.3)
    with pytest.raises(BadInputError, match="outside the grid") as e:
        build_problem(f, (-1.0, 1.0), (8.0, 1.0), cfg, visibility=vis, where="S/flow.npz")
    assert "S/flow.npz" in str(e.value)
    with pytest.raises(BadInputError, match="static obstacle"):
        build_problem(f, (5.2, 1.0), (8.0, 1.0), cfg, visibility=vis)
    with pytest.raises(BadInputError, match="robot radius"):
        build_problem(f, (4.9, 1.0), (8.0, 1.0), cfg, visibility=vis)
    pr = build_problem(f, (1.0, 1.0), (8.0, 1.0), cfg, visibility=vis)
    for planner in ("astar", "lao", "shortest"):
        with pytest.raises(NoPathError, match="no path"):
            plan(pr, cfg, planner)


def test_plans_avoid_inflated_obstacles_and_time_picks_the_nearest_frame() -> None:
    ny, nx = 20, 30
    u = np.zeros((3, ny, nx), np.float32)
    u[2] = 1.0
    from fipp_cli.flow.field import FlowField
    from fipp_cli.flow.grid import Grid

    f = FlowField(Grid(0, 0, 0.5, nx, ny), np.array([0.0, 1.0, 2.0]), u, np.zeros_like(u), np.ones_like(u, bool))
    obst = np.zeros((ny, nx), bool)
    obst[0:15, 14:16] = True
    cfg = PlanConfig()
    pr = build_problem(f, (2.0, 2.0), (12.0, 2.0), cfg, t=0.9, visibility=visibility_for(f, obst))
    assert pr.frame == 1 and pr.time == 1.0
    assert build_problem(f, (2.0, 2.0), (12.0, 2.0), cfg).frame == 2  # default: the last frame
    costs = {}
    for planner in ("astar", "lao", "shortest"):
        p = plan(pr, cfg, planner)
        iy, ix, _ = pr.grid.index(p.xy[:, 0], p.xy[:, 1])
        assert not pr.blocked[iy, ix].any()
        assert p.xy[:, 1].max() > 7.5  # around the wall's end
        costs[planner] = p.cost
    # frame 1 has no flow: every planner finds the same optimum (many tied paths: LAO* must
    # not stop on a solution graph that changed during its last traversal)
    assert costs["lao"] == pytest.approx(costs["astar"], rel=1e-9)
    assert costs["shortest"] == pytest.approx(costs["astar"], rel=1e-9)


def test_lao_plan_returns_policy_and_a_complete_most_likely_path() -> None:
    f = lanes(30, 40, speed=1.5)
    cfg = PlanConfig(drift_max_prob=0.4)
    pr = build_problem(f, (2.0, 12.0), (18.0, 12.0), cfg)
    p = plan(pr, cfg, "lao")
    det = plan(pr, cfg, "astar")
    assert p.policy is not None and p.policy.shape == pr.grid.shape
    assert p.extra["lao_converged"] and p.extra["most_likely_path_complete"]
    assert np.allclose(p.xy[0], pr.cell_xy(np.array([pr.start_cell]))[0])
    assert np.allclose(p.xy[-1], pr.cell_xy(np.array([pr.goal_cell]))[0])
    deterministic = plan(pr, PlanConfig(drift_max_prob=0.0), "lao")
    assert deterministic.cost == pytest.approx(det.cost, rel=1e-9)


def test_paper_cost_differs_from_the_default() -> None:
    f = lanes()
    cfg = PlanConfig()
    pr = build_problem(f, (2.0, 15.0), (28.0, 15.0), cfg)
    paper = plan(pr, cfg, "astar", "paper")
    fipp = plan(pr, cfg, "astar", "fipp")
    assert paper.cost_model == "paper"
    # c_g + c_r dominate the literal cost: it keeps the robot near the start-goal line, into the flow
    assert paper.metrics["counterflow_m"] > fipp.metrics["counterflow_m"] + 10.0
    assert paper.cost > 10 * fipp.cost


def _tracks(rows: list[tuple[float, int, float, float, float, float]]) -> Tracks:
    t, i, x, y, vx, vy = (np.array(c) for c in zip(*rows, strict=False))
    df, src = make_table(t, i, x, y, vx, vy)
    return Tracks(df, "map", src)


def test_pedestrian_distance_from_tracks_follows_the_robot_in_time() -> None:
    f = make_field(np.zeros((10, 40)), np.zeros((10, 40)))
    cfg = PlanConfig(robot_speed_mps=1.0)
    pr = build_problem(f, (1.25, 2.25), (16.25, 2.25), cfg)
    # a pedestrian standing on the path at x = 10 m: distance ~0; one walking away from it: far
    peds = Pedestrians(_tracks([(0.0, 1, 10.0, 2.25, 0.0, 0.0), (0.0, 2, 3.0, 4.5, 0.0, 1.0)]))
    p = plan(pr, cfg, "shortest", pedestrians=peds)
    assert p.metrics["pedestrian_source"] == "tracks"
    assert p.metrics["min_pedestrian_distance_m"] == pytest.approx(0.0, abs=0.06)
    peds2 = Pedestrians(_tracks([(0.0, 2, 3.0, 4.5, 0.0, 1.0), (0.0, 3, 14.25, 2.25, -1.0, 0.0)]))
    # ped 3 walks towards the robot: they meet near x = 1.25 + (13 / 2) = 7.75 m
    p2 = plan(pr, cfg, "shortest", pedestrians=peds2)
    assert p2.metrics["min_pedestrian_distance_m"] == pytest.approx(0.0, abs=0.06)
    # without tracks: the nearest cell of moving crowd in the field
    u = np.zeros((10, 40))
    u[8:, :] = 1.0
    pr3 = build_problem(make_field(u, np.zeros_like(u)), (1.25, 1.25), (16.25, 1.25), cfg)
    p3 = plan(pr3, cfg, "shortest")
    assert p3.metrics["pedestrian_source"] == "field"
    assert p3.metrics["min_pedestrian_distance_m"] == pytest.approx(3.0)


def test_rollout_reaches_the_goal_and_keeps_clear_of_a_pedestrian() -> None:
    f = make_field(np.zeros((20, 50)), np.zeros((20, 50)))
    cfg = PlanConfig()
    pr = build_problem(f, (2.0, 5.0), (22.0, 5.0), cfg)
    free_run = plan(pr, cfg, "rollout")
    assert np.hypot(*(free_run.xy[-1] - [22.0, 5.0])) <= cfg.rollout.goal_tolerance_m
    assert free_run.metrics["length_m"] < 21.0
    peds = Pedestrians(_tracks([(0.0, 1, 12.0, 5.0, 0.0, 0.0), (100.0, 1, 12.0, 5.0, 0.0, 0.0)]))
    p = plan(pr, cfg, "rollout", pedestrians=peds)
    assert p.metrics["min_pedestrian_distance_m"] >= cfg.robot_radius_m + cfg.rollout.pedestrian_radius_m
    assert p.metrics["length_m"] > free_run.metrics["length_m"]


def test_rollout_choose_refuses_arcs_into_obstacles() -> None:
    f = make_field(np.zeros((20, 20)), np.zeros((20, 20)), res=0.25)
    blocked = np.zeros((20, 20), bool)
    blocked[:, 12:] = True  # wall at x >= 3 m
    tr = RolloutPlanner(RolloutConfig(), f.grid, blocked, 0.3)
    best, world = tr.choose(np.array([2.0, 2.5, 0.0]), np.array([4.5, 2.5]), np.zeros((0, 2)), np.zeros((0, 2)))
    assert best >= 0
    iy, ix, inside = f.grid.index(world[best, :, 0], world[best, :, 1])
    assert inside.all() and not blocked[iy, ix].any()


def test_config_validation() -> None:
    from fipp_cli.config import config_from_dict

    with pytest.raises(BadInputError, match="connectivity"):
        config_from_dict({"plan": {"connectivity": 6}})
    with pytest.raises(BadInputError, match="drift_max_prob"):
        config_from_dict({"plan": {"drift_max_prob": 1.0}})
    with pytest.raises(BadInputError, match="not one of"):
        config_from_dict({"plan": {"planner": "dstar"}})
    assert config_from_dict({"plan": {"rollout": {"horizon_s": 3.0}}}).plan.rollout.horizon_s == 3.0
