"""One closed-loop episode: a scenario's crowd (the social force model of ``fipp simulate``),
a robot going from a start to a goal with one planner, the tracker and the flow field
updated every step, the planner called every ``replan_s``.

Per step of ``step_s`` (the crowd's frame): the tracker observes the crowd (ground truth ->
the people in view of the robot's sensor (``experiment.occlusion``) -> detections ->
tracks), the field takes that frame's tracks, the state is recorded; every ``replan_s``
the planner gets an ``Observation`` (tracks and field so far, nothing else);
the robot applies the command within its limits; the crowd moves ``substeps`` times with
the robot as an obstacle it avoids (``reactive``; ``--non-reactive`` hides the robot from
it). Before the robot departs the crowd runs ``warmup_s`` with the robot standing at its
start, so the tracker and the field have seen something.

Everything random comes from ``(seed, scenario)``; the start, goal and people count do not
depend on the planner (a paired comparison), and nothing depends on the process running it.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config import FippConfig
from ..config.experiment import EXPERIMENT_SCENARIOS, ExperimentConfig
from ..errors import BadInputError
from ..flow.grid import Grid
from ..sim.crowd import SocialForceCrowd
from ..sim.scenarios import Area, area_for, groups_for
from .planners import Controller, make_controller
from .world import F64, IncrementalField, Observation, Robot, Sensing, occlusion_for, uses_dynamics

FAR = np.array([1e6, 1e6])  # where a non-reactive crowd believes the robot is


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode's identity: scenario, planner, seed (start, goal and people follow from it)."""

    scenario: str
    planner: str
    seed: int


@dataclass(frozen=True)
class Setup:
    """What a seed fixes for every planner: people, start, goal, and the random streams' seeds."""

    people: int
    start: tuple[float, float]
    goal: tuple[float, float]
    area: Area
    crowd_seed: np.random.SeedSequence
    track_seed: np.random.SeedSequence


@dataclass
class EpisodeResult:
    """An episode's record (every step) and its counters; metrics are computed from the record."""

    spec: EpisodeSpec
    people: int
    start: tuple[float, float]
    goal: tuple[float, float]
    t: F64  # (steps,) s since departure
    robot_xy: F64  # (steps, 2)
    ped_step: NDArray[np.int64]  # (rows,) step index of each pedestrian row
    ped_id: NDArray[np.int64]  # (rows,) ground-truth id
    ped_xy: F64  # (rows, 2)
    reached: bool
    time_to_goal_s: float | None
    planning_ms: F64  # (cycles,)
    expanded: int
    cycles: int
    observations: list[Observation] = field(default_factory=list)  # kept only when asked (tests)


def scenario_index(name: str) -> int:
    """A stable number per scenario (for seeding)."""
    return EXPERIMENT_SCENARIOS.index(name) if name in EXPERIMENT_SCENARIOS else 100 + sum(map(ord, name))


def _check_point(name: str, p: tuple[float, float], area: Area, margin: float, where: str) -> None:
    x, y = p
    if not (np.isfinite(x) and np.isfinite(y)) or not (area.x0 + margin <= x <= area.x1 - margin
                                                     and area.y0 + margin <= y <= area.y1 - margin):
        raise BadInputError(
            f"{name} ({x:g}, {y:g}) m is not inside the scenario's area x [{area.x0 + margin:g}, "
            f"{area.x1 - margin:g}], y [{area.y0 + margin:g}, {area.y1 - margin:g}] (walls minus the robot radius)",
            where)


def setup_for(cfg: FippConfig, scenario: str, seed: int) -> Setup:
    """People count, start and goal of ``(scenario, seed)``: the same for every planner."""
    e = cfg.experiment
    crowd_ss, track_ss, query_ss = np.random.SeedSequence([seed, scenario_index(scenario)]).spawn(3)
    rng = np.random.default_rng(query_ss)
    people = e.people if e.people is not None else int(rng.integers(e.people_min, e.people_max + 1))
    area = area_for(cfg.simulate.crowd)
    where = "experiment"
    if e.start is not None and e.goal is not None:
        start, goal = (float(e.start[0]), float(e.start[1])), (float(e.goal[0]), float(e.goal[1]))
        for name, p in (("start", start), ("goal", goal)):
            _check_point(name, p, area, e.robot_radius_m + 0.05, where)
    elif e.start is not None or e.goal is not None:
        raise BadInputError("give both experiment start and goal, or neither (random per seed)", where)
    else:
        m = e.wall_margin_m
        lo, hi = np.array([area.x0 + m, area.y0 + m]), np.array([area.x1 - m, area.y1 - m])
        if np.any(hi <= lo):
            raise BadInputError(f"wall_margin_m = {m:g} leaves no room for a start in the area", where)
        for _ in range(1000):
            a, b = lo + rng.random(2) * (hi - lo), lo + rng.random(2) * (hi - lo)
            if np.hypot(*(a - b)) >= e.min_start_goal_m:
                break
        else:
            raise BadInputError(f"no start and goal {e.min_start_goal_m:g} m apart fit in the area "
                                f"(lower experiment.min_start_goal_m)", where)
        start, goal = (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))
    return Setup(people, start, goal, area, crowd_ss, track_ss)


def flow_grid(area: Area, resolution: float) -> Grid:
    """The planners' grid: the walled area at ``resolution``."""
    return Grid.covering(area.x0, area.x1, area.y0, area.y1, resolution)


def replan_timed(ctrl: Controller, obs: Observation, robot: Robot, goal: F64, plan_ms: list[float]) -> int:
    """One planning cycle, its wall time appended to ``plan_ms`` (ms); the states it expanded."""
    t0 = time.perf_counter()
    work = ctrl.replan(obs, robot, goal)
    plan_ms.append((time.perf_counter() - t0) * 1e3)
    return int(work.get("expanded", 0))


def drive_within(ctrl: Controller, robot: Robot, goal: F64, e: ExperimentConfig,
                 box: tuple[float, float, float, float]) -> None:
    """One step of the controller's command, the robot's centre kept a radius inside ``box`` (x0, y0, x1, y1)."""
    v_cmd, w_cmd = ctrl.command(robot, goal)
    robot.drive(v_cmd, w_cmd, e.step_s, e)
    r = e.robot_radius_m
    robot.x = float(np.clip(robot.x, box[0] + r, box[2] - r))
    robot.y = float(np.clip(robot.y, box[1] + r, box[3] - r))


def run_episode(cfg: FippConfig, spec: EpisodeSpec, keep_observations: bool = False) -> EpisodeResult:
    """Run one episode (see the module docstring)."""
    e = cfg.experiment
    s = setup_for(cfg, spec.scenario, spec.seed)
    ccfg = dataclasses.replace(cfg.simulate.crowd, pedestrians=s.people, robot_radius_m=e.robot_radius_m)
    area = s.area
    crowd = SocialForceCrowd(ccfg, area, groups_for(spec.scenario, area, ccfg), np.random.default_rng(s.crowd_seed),
                             np.array(s.start))
    occ = occlusion_for(e, ccfg.body_radius_m, area.walls(), cfg.simulate.lidar.azimuth_step_deg)
    sensing = Sensing(cfg.simulate.tracker, np.random.default_rng(s.track_seed), 0.5 * ccfg.body_height_m, occ)
    grid = flow_grid(area, e.flow_resolution_m)
    ext = dataclasses.replace(cfg.extract, resolution_m=e.flow_resolution_m)
    fld = IncrementalField(grid, ext, uses_dynamics(spec.planner, e, cfg.plan.cost))
    box = (area.x0, area.y0, area.x1, area.y1)
    ctrl: Controller = make_controller(spec.planner, cfg, grid, box)
    goal = np.array(s.goal)
    yaw0 = float(np.arctan2(goal[1] - s.start[1], goal[0] - s.start[0]))
    robot = Robot(s.start[0], s.start[1], yaw0)
    dt = e.step_s
    sub = ccfg.substeps

    def sense(t: float) -> tuple[NDArray[np.int64], F64, F64]:
        st = crowd.state()
        ids, xy, v = sensing.step(t, st.ids, st.pos, robot.xy)
        fld.update(t, xy, v)
        return ids, xy, v

    def advance(t: float) -> None:
        for k in range(sub):
            crowd.step(t + k * dt / sub, dt / sub, robot.xy if e.reactive else FAR)

    n_warm = int(round(e.warmup_s / dt))
    for i in range(n_warm):
        t = (i - n_warm) * dt
        sense(t)
        advance(t)
    every = max(1, int(round(e.replan_s / dt)))
    n_steps = int(round(e.time_limit_s / dt)) + 1
    ts, rxy, p_step, p_id, p_xy = [], [], [], [], []
    plan_ms: list[float] = []
    observations: list[Observation] = []
    reached, t_goal, expanded = False, None, 0
    for i in range(n_steps):
        t = i * dt
        ids, xy, v = sense(t)
        st = crowd.state()
        ts.append(t)
        rxy.append(robot.xy)
        p_step.append(np.full(len(st.ids), i, dtype=np.int64))
        p_id.append(st.ids)
        p_xy.append(st.pos)
        if np.hypot(*(goal - robot.xy)) <= e.goal_tolerance_m:
            reached, t_goal = True, t
            break
        if i == n_steps - 1:
            break
        if i % every == 0:
            obs = Observation(t, ids, xy, v, fld.snapshot())
            if keep_observations:
                observations.append(obs)
            expanded += replan_timed(ctrl, obs, robot, goal, plan_ms)
        drive_within(ctrl, robot, goal, e, box)
        advance(t)
    return EpisodeResult(
        spec, s.people, s.start, s.goal, np.asarray(ts), np.asarray(rxy), np.concatenate(p_step),
        np.concatenate(p_id), np.concatenate(p_xy), reached, t_goal, np.asarray(plan_ms), expanded, len(plan_ms),
        observations,
    )


def episode_summary(res: EpisodeResult) -> dict[str, Any]:
    """The episode's identity (for tables and file names)."""
    s = res.spec
    return {"scenario": s.scenario, "planner": s.planner, "seed": s.seed, "people": res.people,
            "start": list(res.start), "goal": list(res.goal)}
