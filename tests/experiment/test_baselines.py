"""The baselines: ORCA's half-planes and linear program, the social-force robot, both in the loop."""

from __future__ import annotations

import numpy as np
import pytest

from fipp_cli.config import FippConfig, config_from_dict
from fipp_cli.errors import UsageError
from fipp_cli.experiment import baselines as B
from fipp_cli.experiment.episode import EpisodeSpec, flow_grid, run_episode
from fipp_cli.experiment.planners import BaselineController, make_controller
from fipp_cli.experiment.world import Robot
from fipp_cli.sim.scenarios import area_for

NO_WALLS = np.zeros((0, 2, 2))


def _holonomic_orca(start: np.ndarray, goal: np.ndarray, p: B.OrcaParams, v_max: float, steps: int) -> np.ndarray:
    """Agents all running ORCA on each other (holonomic, exact velocities): positions (steps + 1, n, 2)."""
    pos, vel = start.astype(float).copy(), np.zeros_like(start, dtype=float)
    out = [pos.copy()]
    for _ in range(steps):
        new = np.zeros_like(vel)
        for i in range(len(pos)):
            others = np.arange(len(pos)) != i
            pref = B.preferred_velocity(pos[i], goal[i], v_max, 100.0, 0.0)
            new[i], _ = B.orca_velocity(pos[i], vel[i], pref, v_max, pos[others], vel[others], NO_WALLS, 0.0, p)
        vel = new
        pos = pos + p.step_s * vel
        out.append(pos.copy())
    return np.array(out)


def test_orca_head_on_swap_passes_without_collision() -> None:
    p = B.OrcaParams(radius_m=0.6, time_horizon_s=3.0, responsibility=0.5, step_s=0.1)
    start = np.array([[-5.0, 0.0], [5.0, 0.0]])
    goal = start[::-1].copy()
    traj = _holonomic_orca(start, goal, p, 1.0, 220)
    gap = np.hypot(*(traj[:, 0] - traj[:, 1]).T)
    assert gap.min() >= 0.6 - 0.02  # the two discs never overlap (2 cm of the time discretisation)
    # and both arrive (within one step's travel: the test's preferred velocity does not slow down)
    assert max(np.hypot(*(traj[:, k] - goal[k]).T).min() for k in range(2)) < 0.1
    assert np.abs(traj[:, :, 1]).max() > 0.2  # they swerved (not a pass through each other)


def test_orca_four_way_crossing_keeps_everyone_apart() -> None:
    p = B.OrcaParams(radius_m=0.6, responsibility=0.5, step_s=0.1)
    # four agents crossing the centre from four sides (not exactly symmetric: a perfectly symmetric
    # set-up is ORCA's known deadlock, which RVO2's examples break with a perturbation)
    ang = np.array([0.05, np.pi / 2 + 0.3, np.pi - 0.2, 1.5 * np.pi + 0.1])
    start = 4.0 * np.stack([np.cos(ang), np.sin(ang)], 1)
    traj = _holonomic_orca(start, -start, p, 1.0, 150)
    d = np.hypot(*(traj[:, :, None] - traj[:, None, :]).transpose(3, 0, 1, 2))
    d[:, np.arange(4), np.arange(4)] = np.inf
    assert d.min() >= 0.6 - 0.01
    assert max(np.hypot(*(traj[:, k] + start[k]).T).min() for k in range(4)) < 0.1


def test_orca_static_obstacle_agent_is_walked_around_with_full_responsibility() -> None:
    p = B.OrcaParams(radius_m=0.6, responsibility=1.0, step_s=0.1)
    xy, vel = np.array([-4.0, 0.02]), np.zeros(2)
    goal, obstacle = np.array([4.0, 0.0]), np.array([[0.0, 0.0]])
    gaps, to_goal = [], []
    for _ in range(150):
        pref = B.preferred_velocity(xy, goal, 1.0, 100.0, 0.0)
        vel, ok = B.orca_velocity(xy, vel, pref, 1.0, obstacle, np.zeros((1, 2)), NO_WALLS, 0.0, p)
        assert ok
        xy = xy + p.step_s * vel
        gaps.append(float(np.hypot(*(xy - obstacle[0]))))
        to_goal.append(float(np.hypot(*(xy - goal))))
    assert min(gaps) >= 0.6 - 0.01
    assert min(to_goal) < 0.1


def test_orca_halfplane_excludes_the_collision_velocity_and_keeps_the_safe_one() -> None:
    p = B.OrcaParams(radius_m=0.5, time_horizon_s=2.0, responsibility=1.0)
    n, b = B.orca_halfplanes(np.array([[3.0, 0.0]]), np.array([1.0, 0.0]), np.zeros((1, 2)), p)
    # 3 m ahead, standing: within 2 s contact needs v_x > (3 - 0.5) / 2 = 1.25 (the cut-off circle's
    # nearest point to the current velocity 1 m/s, which is outside the obstacle: kept as is)
    assert np.allclose(n[0], [1.0, 0.0], atol=1e-9) and b[0] == pytest.approx(1.25, abs=1e-9)
    assert n[0] @ np.array([1.5, 0.0]) > b[0]  # 1.5 m/s straight at it: touches within 1.67 s, excluded
    assert n[0] @ np.array([0.0, 1.0]) <= b[0] + 1e-9  # sideways: allowed
    # far away and moving apart: the preferred velocity is feasible and returned unchanged
    n, b = B.orca_halfplanes(np.array([[30.0, 0.0]]), np.array([-1.0, 0.0]), np.zeros((1, 2)), p)
    v, ok = B.solve_velocity(n, b, np.array([-1.0, 0.0]), 1.0)
    assert ok and np.allclose(v, [-1.0, 0.0], atol=1e-9)


def test_solve_velocity_is_the_nearest_point_of_the_feasible_set() -> None:
    # |v| <= 1, v_x <= 0.2, v_y <= 0.1: from (1, 1) the nearest feasible point is the corner (0.2, 0.1)
    n, b = np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([0.2, 0.1])
    v, ok = B.solve_velocity(n, b, np.array([1.0, 1.0]), 1.0)
    assert ok and np.allclose(v, [0.2, 0.1], atol=1e-9)
    # the disc binds: v_x >= 0.6 (n = -x) from (0, 2): the circle point at x = 0.6 is (0.6, 0.8)
    v, ok = B.solve_velocity(np.array([[-1.0, 0.0]]), np.array([-0.6]), np.array([0.0, 2.0]), 1.0)
    assert ok and np.allclose(v, [0.6, 0.8], atol=1e-9)
    # infeasible (v_x >= 2 beyond the disc): the least violation is full speed along +x
    v, ok = B.solve_velocity(np.array([[-1.0, 0.0]]), np.array([-2.0]), np.array([0.0, 0.0]), 1.0)
    assert not ok and np.allclose(v, [1.0, 0.0], atol=1e-9)


def test_walls_bound_the_velocity_toward_them() -> None:
    walls = area_for(FippConfig().simulate.crowd).walls()
    x0 = float(walls[:, :, 0].min())
    xy = np.array([x0 + 0.8, 0.0])
    n, b = B.wall_halfplanes(xy, walls, 0.3, 1.0)
    v, ok = B.solve_velocity(n, b, np.array([-1.0, 0.0]), 1.0)
    assert ok and np.isclose(v[0], -(0.8 - 0.3) / 1.0, atol=1e-9)  # reaches the wall's margin in 1 s, no sooner


def test_to_unicycle_turns_first_and_never_reverses() -> None:
    v, w = B.to_unicycle(np.array([0.0, 1.0]), 0.0, 1.0, 1.5)
    assert abs(v) < 1e-9 and w == pytest.approx(1.5)
    v, w = B.to_unicycle(np.array([-1.0, 0.0]), 0.0, 1.0, 1.5)
    assert v == 0.0
    v, w = B.to_unicycle(np.array([2.0, 0.0]), 0.0, 1.0, 1.5)
    assert v == pytest.approx(1.0) and w == pytest.approx(0.0)


def _empty_world(tiny: FippConfig) -> FippConfig:
    return config_from_dict({"experiment": {"people": 1, "start": [-8.0, -5.0], "goal": [8.0, 4.0],
                                            "time_limit_s": 30.0}}, tiny)


@pytest.mark.parametrize("planner", ["orca", "sf"])
def test_baseline_reaches_the_goal_in_an_almost_empty_world(tiny: FippConfig, planner: str) -> None:
    cfg = _empty_world(tiny)  # one pedestrian (the least the experiment allows), walls around
    r = run_episode(cfg, EpisodeSpec("chaotic", planner, 0))
    assert r.reached
    straight = float(np.hypot(16.0, 9.0))
    length = float(np.hypot(*np.diff(r.robot_xy, axis=0).T).sum())
    assert length < 1.1 * straight  # about the straight line
    assert r.time_to_goal_s is not None and r.time_to_goal_s < 1.3 * straight / cfg.experiment.max_speed_mps + 3.0


@pytest.mark.parametrize("planner", ["orca", "sf"])
def test_baseline_keeps_its_distance_from_a_crossing_walker(tiny: FippConfig, planner: str) -> None:
    """A walker crossing the robot's way at right angles (seen exactly, constant velocity): ORCA lets it
    pass at more than the violation distance, the social-force robot at least moves aside."""
    cfg = _empty_world(tiny)
    e = cfg.experiment
    area = (-15.0, -10.0, 15.0, 10.0)
    ctrl = make_controller(planner, cfg, flow_grid(area_for(cfg.simulate.crowd), 1.0), area)
    assert isinstance(ctrl, BaselineController)
    robot, goal = Robot(-6.0, 0.0, 0.0), np.array([6.0, 0.0])
    walker, wv = np.array([0.0, -7.5]), np.array([0.0, 1.2])  # unseen, it would pass within 0.06 m of the robot
    gaps = []
    from fipp_cli.experiment.world import FieldSnapshot, Observation

    grid = flow_grid(area_for(cfg.simulate.crowd), 1.0)
    snap = FieldSnapshot(grid, 0.0, np.zeros(grid.shape), np.zeros(grid.shape), np.zeros(grid.shape, bool))
    for i in range(200):
        if i % 5 == 0:
            ctrl.replan(Observation(i * e.step_s, np.array([7]), walker[None].copy(), wv[None].copy(), snap),
                        robot, goal)
        v, w = ctrl.command(robot, goal)
        robot.drive(v, w, e.step_s, e)
        walker = walker + wv * e.step_s
        gaps.append(float(np.hypot(*(robot.xy - walker))))
    if planner == "orca":
        assert min(gaps) > e.violation_distance_m
    else:
        # the social force (the crowd's own, not tuned for a robot) pushes the robot aside but not past the
        # violation distance: 0.41 m measured, against 0.06 m for a robot that does not see the walker
        assert min(gaps) > 0.06 + 0.2
    assert np.hypot(*(robot.xy - goal)) < 1.0  # and it still gets there


def test_unknown_planner_name_is_refused_naming_the_known_ones(tiny: FippConfig) -> None:
    grid = flow_grid(area_for(tiny.simulate.crowd), 1.0)
    with pytest.raises(UsageError) as err:
        make_controller("rvo", tiny, grid, (-15.0, -10.0, 15.0, 10.0))
    msg = str(err.value)
    assert "\n" not in msg and "'rvo'" in msg
    for known in ("fipp", "tr", "orca", "sf", "shortest"):
        assert known in msg
    assert err.value.exit_code == 2
