"""``experiment.local_control: orca``: the grid planners' path follower driven by ORCA toward its
pure-pursuit target (keeps off a crossing walker, follows the path, deterministic)."""

from __future__ import annotations

import numpy as np
import pytest

from fipp_cli.config import FippConfig, config_from_dict
from fipp_cli.experiment.episode import EpisodeSpec, flow_grid, run_episode
from fipp_cli.experiment.planners import GridController, PathFollower, area_walls
from fipp_cli.experiment.world import FieldSnapshot, Observation, Robot
from fipp_cli.sim.scenarios import area_for

AREA = (-15.0, -10.0, 15.0, 10.0)


def _orca(tiny: FippConfig, **experiment: object) -> FippConfig:
    return config_from_dict({"experiment": {"local_control": "orca", **experiment}}, tiny)


def _empty_world(tiny: FippConfig) -> FippConfig:
    return _orca(tiny, people=1, start=[-8.0, -5.0], goal=[8.0, 4.0], time_limit_s=30.0)


def _crossing(cfg: FippConfig, local: str, seen: bool = True) -> tuple[list[float], Robot, np.ndarray]:
    """The follower on the straight path (-6, 0) -> (6, 0) while a walker crosses it at right angles
    (seen exactly, constant velocity, tracks refreshed every 0.5 s; ``seen`` False: no tracks): gaps
    per step, robot, goal."""
    e = cfg.experiment
    f = PathFollower(cfg, area_walls(AREA), local)
    robot, goal = Robot(-6.0, 0.0, 0.0), np.array([6.0, 0.0])
    f.path = np.stack([robot.xy, goal])
    walker, wv = np.array([0.0, -7.5]), np.array([0.0, 1.2])  # at (0, 0) when the robot would be (6.25 s)
    gaps = []
    for i in range(200):
        if i % 5 == 0:
            f.peds = (walker[None].copy(), wv[None].copy()) if seen else (np.zeros((0, 2)), np.zeros((0, 2)))
        v, w = f.command(robot, goal)
        robot.drive(v, w, e.step_s, e)
        walker = walker + wv * e.step_s
        gaps.append(float(np.hypot(*(robot.xy - walker))))
    return gaps, robot, goal


def test_orca_follower_keeps_clear_of_a_walker_crossing_the_path(tiny: FippConfig) -> None:
    cfg = _orca(tiny)
    gaps, robot, goal = _crossing(cfg, "orca")
    assert min(gaps) > cfg.experiment.violation_distance_m  # > 0.5 m centre to centre
    assert np.hypot(*(robot.xy - goal)) < 1.0  # and it still gets there
    blind, _, _ = _crossing(cfg, "orca", seen=False)
    assert min(blind) < 0.2  # the walker is hit when not seen: the test is not vacuous


def test_config_default_is_orca_and_the_safety_layer_is_chosen_by_name(tiny: FippConfig) -> None:
    assert tiny.experiment.local_control == "orca"  # chosen on seeds 0-9 (docs/experiment.md, "Local control")
    assert PathFollower(tiny).local == "orca"
    safety = config_from_dict({"experiment": {"local_control": "safety"}}, tiny)
    assert PathFollower(safety).local == "safety"


def _to_polyline(p: np.ndarray, path: np.ndarray) -> float:
    """Distance (m) from the point ``p`` to the polyline ``path`` (k, 2)."""
    seg = np.diff(path, axis=0)
    w = np.clip(((p - path[:-1]) * seg).sum(1) / np.maximum((seg**2).sum(1), 1e-12), 0.0, 1.0)
    return float(np.hypot(*(path[:-1] + w[:, None] * seg - p).T).min())


@pytest.mark.parametrize("planner", ["fipp", "fipp-lao", "fipp-time"])
def test_orca_follower_drives_along_the_planned_path_to_the_goal(tiny: FippConfig, planner: str) -> None:
    """Nobody in view, a still field: the grid planner's path, replanned every 0.5 s, is followed within
    0.25 m (its 0.25 m cells' zig-zags cut by the look-ahead) and the goal is reached."""
    cfg = _orca(tiny)
    e = cfg.experiment
    area = area_for(cfg.simulate.crowd)
    box = (area.x0, area.y0, area.x1, area.y1)
    grid = flow_grid(area, e.flow_resolution_m)
    ctrl = GridController(planner, cfg, grid, box)
    assert ctrl.follower.local == "orca"
    z = np.zeros(grid.shape)
    snap = FieldSnapshot(grid, 0.0, z, z, np.zeros(grid.shape, bool))
    none = np.zeros((0, 2))
    robot, goal = Robot(-8.0, -5.0, float(np.arctan2(9.0, 16.0))), np.array([8.0, 4.0])
    off, reached = [], False
    for i in range(400):
        if i % 5 == 0:
            ctrl.replan(Observation(i * e.step_s, np.zeros(0, np.int64), none, none, snap), robot, goal)
        v, w = ctrl.command(robot, goal)
        robot.drive(v, w, e.step_s, e)
        off.append(_to_polyline(robot.xy, ctrl.follower.path))
        if np.hypot(*(robot.xy - goal)) <= e.goal_tolerance_m:
            reached = True
            break
    assert reached
    assert max(off) < 0.25
    assert i * e.step_s < 1.3 * float(np.hypot(16.0, 9.0)) / e.max_speed_mps + 3.0


def test_orca_follower_reaches_the_goal_in_an_episode(tiny: FippConfig) -> None:
    cfg = _empty_world(tiny)  # one pedestrian (the least the experiment allows), walls around
    r = run_episode(cfg, EpisodeSpec("chaotic", "fipp", 0))
    assert r.reached
    straight = float(np.hypot(16.0, 9.0))
    assert float(np.hypot(*np.diff(r.robot_xy, axis=0).T).sum()) < 1.15 * straight


def test_orca_follower_is_deterministic(tiny: FippConfig) -> None:
    cfg = _orca(tiny, people=12)
    a = run_episode(cfg, EpisodeSpec("double-flow", "fipp", 3))
    b = run_episode(cfg, EpisodeSpec("double-flow", "fipp", 3))
    np.testing.assert_array_equal(a.robot_xy, b.robot_xy)  # bit-identical: no randomness, no timing in the loop
    np.testing.assert_array_equal(a.ped_xy, b.ped_xy)
    assert a.time_to_goal_s == b.time_to_goal_s


def test_smoothed_paths_are_straight_in_an_empty_world_and_drive_shorter(tiny: FippConfig) -> None:
    """``smooth_path``: nobody in view, a still field: the replanned grid path is the straight line
    to the goal (two points), and the episode drives less far than with the grid's 45-degree legs."""
    cfg = config_from_dict({"experiment": {"smooth_path": True}}, _empty_world(tiny))
    e = cfg.experiment
    area = area_for(cfg.simulate.crowd)
    grid = flow_grid(area, e.flow_resolution_m)
    ctrl = GridController("fipp", cfg, grid, (area.x0, area.y0, area.x1, area.y1))
    z = np.zeros(grid.shape)
    none = np.zeros((0, 2))
    robot, goal = Robot(-8.0, -5.0, 0.0), np.array([8.0, 4.0])
    ctrl.replan(Observation(0.0, np.zeros(0, np.int64), none, none,
                            FieldSnapshot(grid, 0.0, z, z, np.zeros(grid.shape, bool))), robot, goal)
    np.testing.assert_allclose(ctrl.follower.path, [robot.xy, goal], atol=1e-9)
    lengths = []
    for c in (cfg, _empty_world(tiny)):
        r = run_episode(c, EpisodeSpec("chaotic", "fipp", 0))
        assert r.reached
        lengths.append(float(np.hypot(*np.diff(r.robot_xy, axis=0).T).sum()))
    straight = float(np.hypot(16.0, 9.0))
    assert lengths[0] < 1.05 * straight and lengths[0] < lengths[1]
