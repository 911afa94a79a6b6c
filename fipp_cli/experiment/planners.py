"""The experiment's planners in the loop: each gets an ``Observation`` every ``replan_s`` and
gives a (speed, turn rate) command every step.

=============  ================================================================================
``fipp``       A* on the fipp cost (flow term of the current field) plus the social term, on
               the field frozen at the current time; the robot follows the path (pure pursuit)
``fipp-lao``   Flow-Informed LAO* (drift model of ``fipp plan --planner lao``) on the same
               costs; the robot follows its most likely path
``fipp-time``  A* through time: the cost of entering a cell uses the field (and the predicted
               pedestrians) at the time the robot would get there (``fipp_cli.plan.timed``);
               with ``time_forecast: dynamics`` the map of dynamics predicts the pedestrians,
               with ``time_unknown: dynamics`` it fills the cells the current field does not know
``shortest``   flow-unaware A* (cost = length, no social term), followed the same way
``tr``         the trajectory-rollout planner of ``fipp plan --planner rollout``: one
               ``RolloutPlanner.choose`` per cycle on the tracks observed now
``orca``       ORCA (``baselines.py``): the velocity nearest the goal direction outside every
               tracked person's velocity obstacle and off the walls, every step
``sf``         a social-force robot (``baselines.py``): the crowd's own model drives it
=============  ================================================================================

With ``experiment.local_control: orca`` the follower of ``fipp``, ``fipp-lao`` and ``fipp-time``
(not ``shortest``'s) drives by ORCA toward the pure-pursuit target instead of the stop/slow layer.

With ``plan.cost: dynamics`` the grid planners (not ``shortest``) read their flow term from the
map of dynamics (``fipp_cli.plan.costs.dynamics_layer``; LAO*'s drift follows the lane the robot
is in, ``costs.lane_flow``); an empty map gives the ``fipp`` cost.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from ..config import FippConfig
from ..errors import UsageError
from ..flow import dynamics as D
from ..flow.fast import evaluate
from ..flow.grid import Grid
from ..plan import costs as C
from ..plan.lao import build_mdp, lao_star
from ..plan.rollout import FlowFrame, RolloutPlanner, predict
from ..plan.smooth import shortcut
from ..plan.timed import add_node_cost, social_map, timed_astar
from . import baselines as B
from .world import F64, Observation, Robot

GRID_PLANNERS = ("fipp", "fipp-lao", "fipp-time", "shortest")
BASELINE_PLANNERS = ("orca", "sf")
KNOWN_PLANNERS = (*GRID_PLANNERS, "tr", *BASELINE_PLANNERS)


class Controller(Protocol):
    """A planner in the loop."""

    name: str

    def replan(self, obs: Observation, robot: Robot, goal: F64) -> dict[str, int]:
        """Plan from the robot's pose with what ``obs`` holds; returns work counters."""

    def command(self, robot: Robot, goal: F64) -> tuple[float, float]:
        """(speed m/s, turn rate rad/s) for the next step."""


def wall_blocked(grid: Grid, area: tuple[float, float, float, float], radius: float) -> NDArray[np.bool_]:
    """Cells whose centre is within ``radius`` of a wall of the area (x0, y0, x1, y1), or outside it."""
    xs, ys = grid.mesh()
    x0, y0, x1, y1 = area
    clear = np.minimum.reduce([xs - x0, x1 - xs, ys - y0, y1 - ys])
    out: NDArray[np.bool_] = clear < radius
    return out


def area_walls(area: tuple[float, float, float, float]) -> F64:
    """The four sides of the area (x0, y0, x1, y1) as segments (4, 2, 2)."""
    x0, y0, x1, y1 = area
    c = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
    out: F64 = np.stack([c, np.roll(c, -1, axis=0)], axis=1)
    return out


def nearest_free(free: NDArray[np.bool_], cell: tuple[int, int]) -> tuple[int, int]:
    """``cell`` if free, else the nearest free cell (the robot may stand in an inflated margin)."""
    if free[cell]:
        return cell
    iy, ix = np.nonzero(free)
    j = int(np.argmin((iy - cell[0]) ** 2 + (ix - cell[1]) ** 2))
    return int(iy[j]), int(ix[j])


class PathFollower:
    """Pure pursuit on a polyline: head for the point ``lookahead_m`` beyond the nearest one.

    The local layer (``local_control``): ``safety`` scales pure pursuit's speed by ``safe_speed``;
    ``orca`` gives ORCA the preferred velocity toward that target at pure pursuit's speed (its
    heading factor left to ``to_unicycle``) among the tracks (moved at constant velocity between
    cycles, as ``BaselineController``) and the walls, and drives as the ``orca`` baseline does."""

    def __init__(self, cfg: FippConfig, walls: F64 | None = None, local_control: str | None = None) -> None:
        self.e = cfg.experiment
        self.ped_radius = cfg.plan.rollout.pedestrian_radius_m
        self.local = self.e.local_control if local_control is None else local_control
        self.walls: F64 = np.zeros((0, 2, 2)) if walls is None else walls
        self.orca = orca_params(cfg)
        self.infeasible = 0  # ORCA steps whose linear program was empty
        self.path: F64 = np.zeros((0, 2))
        self.peds: tuple[F64, F64] = (np.zeros((0, 2)), np.zeros((0, 2)))  # tracks now (moved at CV)

    def safe_speed(self, robot: Robot, v: float, w: float, ped_xy: F64, ped_v: F64) -> float:
        """The largest of ``v`` x (1, 1/2, 1/4, 0) whose arc keeps ``robot_radius_m + pedestrian_radius_m``
        from every pedestrian (moved at constant velocity) over ``safety_horizon_s``; the one
        with the most clearance when none does."""
        e = self.e
        if e.safety_horizon_s <= 0 or len(ped_xy) == 0:
            return v
        n = max(1, int(round(e.safety_horizon_s / e.step_s)))
        tau = e.step_s * np.arange(1, n + 1)
        scales = np.array([1.0, 0.5, 0.25, 0.0])
        th = robot.yaw + w * tau
        if abs(w) < 1e-9:
            dx, dy = np.cos(robot.yaw) * tau, np.sin(robot.yaw) * tau
        else:
            dx, dy = (np.sin(th) - np.sin(robot.yaw)) / w, -(np.cos(th) - np.cos(robot.yaw)) / w
        rx = robot.x + scales[:, None] * v * dx[None]  # (4, n)
        ry = robot.y + scales[:, None] * v * dy[None]
        px = ped_xy[:, 0][None, :] + ped_v[:, 0][None, :] * tau[:, None]  # (n, m)
        py = ped_xy[:, 1][None, :] + ped_v[:, 1][None, :] * tau[:, None]
        clear = np.hypot(rx[:, :, None] - px[None], ry[:, :, None] - py[None]).min(axis=(1, 2))
        ok = np.flatnonzero(clear >= e.robot_radius_m + self.ped_radius)
        return float(scales[ok[0]] * v) if len(ok) else float(scales[int(np.argmax(clear))] * v)

    def target(self, robot: Robot, goal: F64) -> F64:
        """The pure-pursuit target: ``lookahead_m`` along the path beyond its point nearest the robot."""
        e = self.e
        path = self.path if len(self.path) >= 2 else np.stack([robot.xy, goal])
        seg = np.diff(path, axis=0)
        L2 = np.maximum((seg**2).sum(axis=1), 1e-12)
        w = np.clip(((robot.xy - path[:-1]) * seg).sum(axis=1) / L2, 0.0, 1.0)
        near = path[:-1] + w[:, None] * seg
        j = int(np.argmin(((near - robot.xy) ** 2).sum(axis=1)))
        cum = np.r_[0.0, np.cumsum(np.sqrt(L2))]
        s = cum[j] + w[j] * np.sqrt(L2[j]) + e.lookahead_m
        s = min(s, cum[-1])
        out: F64 = np.array([np.interp(s, cum, path[:, 0]), np.interp(s, cum, path[:, 1])])
        return out

    def stop_speed(self, robot: Robot, goal: F64) -> float:
        """Pure pursuit's speed limit near the goal: stop there within ``max_accel_mps2``."""
        e = self.e
        dist_goal = float(np.hypot(*(goal - robot.xy)))
        return min(e.max_speed_mps,
                   float(np.sqrt(2.0 * e.max_accel_mps2 * max(dist_goal - 0.5 * e.goal_tolerance_m, 0.0))) + 0.05)

    def orca_command(self, robot: Robot, goal: F64) -> tuple[float, float]:
        """ORCA toward the pure-pursuit target (see the class docstring), as a unicycle command."""
        e = self.e
        d = self.target(robot, goal) - robot.xy
        dist = float(np.hypot(*d))
        pref = d * (self.stop_speed(robot, goal) / dist) if dist > 1e-9 else np.zeros(2)
        v_now = robot.speed * np.array([np.cos(robot.yaw), np.sin(robot.yaw)])
        xy, pv = self.peds
        n, b, hard = B.orca_constraints(robot.xy, v_now, xy, pv, self.walls, e.robot_radius_m, self.orca)
        v_des, ok = B.solve_velocity(n, b, pref, e.max_speed_mps, hard)
        self.infeasible += not ok
        v, w = B.to_unicycle(v_des, robot.yaw, e.max_speed_mps, e.max_yaw_rate_rps)
        return B.speed_along(robot.yaw + w * e.step_s, v, e.max_speed_mps, n, b, hard), w

    def command(self, robot: Robot, goal: F64) -> tuple[float, float]:
        e = self.e
        xy, pv = self.peds
        if self.local == "orca":
            v, w_cmd = self.orca_command(robot, goal)
        else:
            d = self.target(robot, goal) - robot.xy
            err = float(np.mod(np.arctan2(d[1], d[0]) - robot.yaw + np.pi, 2 * np.pi) - np.pi)
            w_cmd = float(np.clip(2.5 * err, -e.max_yaw_rate_rps, e.max_yaw_rate_rps))
            v = min(e.max_speed_mps * max(0.0, np.cos(err)) ** 2, self.stop_speed(robot, goal))
            v = self.safe_speed(robot, v, w_cmd, xy, pv)
        self.peds = (xy + pv * e.step_s, pv)
        return v, w_cmd


class GridController:
    """``fipp``, ``fipp-lao``, ``fipp-time`` and ``shortest``: a grid plan each cycle, followed by pure pursuit."""

    def __init__(self, name: str, cfg: FippConfig, grid: Grid, area: tuple[float, float, float, float]) -> None:
        self.name = name
        self.cfg = cfg
        self.grid = grid
        self.free = ~wall_blocked(grid, area, cfg.experiment.robot_radius_m)
        self.moves = C.moves(cfg.plan.connectivity)
        e = cfg.experiment
        w = 0.0 if name == "shortest" else (cfg.plan.flow_weight if e.flow_weight is None else e.flow_weight)
        self.prm = np.array([w, cfg.plan.flow_ref_speed_mps, cfg.plan.flow_saturation_mps])
        local = "safety" if name == "shortest" else cfg.experiment.local_control
        self.follower = PathFollower(cfg, area_walls(area), local)
        self.dynamics = cfg.plan.cost == "dynamics" and name != "shortest"

    def _cells(self, robot: Robot, goal: F64) -> tuple[tuple[int, int], tuple[int, int]]:
        g = self.grid
        iy, ix, _ = g.index(np.array([robot.x, goal[0]]), np.array([robot.y, goal[1]]))
        iy = np.clip(iy, 0, g.ny - 1)
        ix = np.clip(ix, 0, g.nx - 1)
        return nearest_free(self.free, (int(iy[0]), int(ix[0]))), nearest_free(self.free, (int(iy[1]), int(ix[1])))

    def _frames(self, obs: Observation) -> tuple[F64, F64, F64]:
        """Flow and social frames (T, ny, nx): T = 1 frozen, else forecast every ``time_frame_s``."""
        e = self.cfg.experiment
        f = obs.field
        social_w = 0.0 if self.name == "shortest" else e.social_weight
        if self.name != "fipp-time":
            xy = obs.track_xy
            if e.social_horizon_s > 0 and len(xy):
                xy = np.concatenate([xy, xy + obs.track_v * e.social_horizon_s])
            S = social_map(self.grid, xy, social_w, e.social_sigma_m)
            return f.u[None], f.v[None], S[None]
        T = max(1, int(round(e.time_horizon_s / e.time_frame_s)) + 1)
        U = np.repeat(f.u[None], T, axis=0)
        V = np.repeat(f.v[None], T, axis=0)
        S = np.zeros((T, *self.grid.shape))
        S[0] = social_map(self.grid, obs.track_xy, social_w, e.social_sigma_m)
        if T > 1 and e.time_unknown == "dynamics" and f.dynamics is not None:
            # beyond the frame observed now: where it knows nothing, the crowd's usual motion
            mf = f.dynamics.to_flow_field(self.grid)
            U[1:] = np.where(f.known, f.u, mf.u[0])
            V[1:] = np.where(f.known, f.v, mf.v[0])
        if T > 1 and len(obs.track_xy):
            steps = T - 1
            if e.time_forecast == "dynamics" and f.dynamics is not None:
                leads = np.arange(1, T) * e.time_frame_s
                fut = D.predict(f.dynamics, obs.track_xy, obs.track_v, leads, self.cfg.extract).transpose(1, 0, 2)
            else:
                flow = FlowFrame(self.grid, f.u, f.v, f.known)
                fut = predict(obs.track_xy, obs.track_v, steps, e.time_frame_s, flow)  # (steps, m, 2)
            vel = np.diff(np.concatenate([obs.track_xy[None], fut]), axis=0) / e.time_frame_s
            n = self.grid.nx * self.grid.ny
            for k in range(1, T):  # one model evaluation per forecast frame
                res = evaluate(self.grid, fut[k - 1], vel[k - 1], self.cfg.extract)
                uk, vk = U[k].reshape(n), V[k].reshape(n)
                uk[res.cells] = res.vel[:, 0]
                vk[res.cells] = res.vel[:, 1]
                S[k] = social_map(self.grid, fut[k - 1], social_w, e.social_sigma_m)
        return U, V, S

    def _layer(self, obs: Observation) -> C.DynamicsLayer | None:
        """The map of dynamics on the grid for ``plan.cost: dynamics`` (None: the fipp cost)."""
        f, pc = obs.field, self.cfg.plan
        if not self.dynamics or f.dynamics is None:
            return None
        return C.dynamics_layer(f.dynamics, self.grid, pc.flow_ref_speed_mps, pc.flow_saturation_mps,
                                self.cfg.extract.dynamics_prior_weight)

    def replan(self, obs: Observation, robot: Robot, goal: F64) -> dict[str, int]:
        e = self.cfg.experiment
        m = self.moves
        start, gcell = self._cells(robot, goal)
        self.follower.peds = (obs.track_xy.copy(), obs.track_v.copy())
        U, V, S = self._frames(obs)
        res = self.grid.resolution
        layer = self._layer(obs)
        if self.name == "fipp-lao":
            g = self.grid
            if layer is not None:
                costs = C.dynamics_edge_cost_array(self.free.astype(np.uint8), U[0], V[0], layer.terms, m.table,
                                                   m.length, m.ux, m.uy, self.prm, res)
            else:
                costs = C.edge_cost_array(self.free.astype(np.uint8), U[0], V[0], np.ones((1, 1)), m.table, m.length,
                                          m.ux, m.uy, C.MODE_FIPP, self.prm, g.x0, g.y0, res, *start, *gcell)
            if S[0].any():
                costs = add_node_cost(costs, S[0], m.table, m.length, res)
            lanes = C.lane_flow(layer, U[0], V[0], m) if layer is not None else None
            mdp = build_mdp(costs, U[0], V[0], m.table, m.ux, m.uy, self.cfg.plan.drift_max_prob,
                            self.cfg.plan.drift_speed_mps, lanes)
            r = lao_star(mdp, start, gcell, C.H_OCTILE, res, 1.0, float(m.length.max() * res),
                         self.cfg.plan.lao_epsilon, self.cfg.plan.lao_max_iterations)
            cells, expanded, ok = r.cells, r.expanded, r.found
        else:
            tr = timed_astar(self.free, U, V, S, e.time_frame_s, e.max_speed_mps, m.table, m.length, m.ux, m.uy,
                             self.prm, res, start, gcell, layer.terms if layer is not None else None)
            cells, expanded, ok = tr.cells, tr.expanded, tr.found
        if ok and len(cells):
            g = self.grid
            xy = np.stack([g.x0 + (cells[:, 1] + 0.5) * res, g.y0 + (cells[:, 0] + 0.5) * res], axis=1)
            if e.smooth_path and self.name != "fipp-time" and layer is None:  # a timed path keeps its steps
                xy = shortcut(xy, self.free, U[0], V[0], S[0], self.prm, (g.x0, g.y0), res)
            self.follower.path = np.concatenate([robot.xy[None], xy[1:-1], goal[None]]) if len(xy) > 1 else \
                np.stack([robot.xy, goal])
        return {"expanded": int(expanded)}

    def command(self, robot: Robot, goal: F64) -> tuple[float, float]:
        return self.follower.command(robot, goal)


class RolloutController:
    """``tr``: the rollout planner's one-cycle decision on the tracks observed now, held for a cycle."""

    name = "tr"

    def __init__(self, cfg: FippConfig, grid: Grid, area: tuple[float, float, float, float]) -> None:
        e = cfg.experiment
        rc = dataclasses.replace(cfg.plan.rollout, max_speed_mps=e.max_speed_mps, max_yaw_rate_rps=e.max_yaw_rate_rps,
                                 control_period_s=max(e.replan_s, cfg.plan.rollout.step_s))
        self.grid = grid
        self.planner = RolloutPlanner(rc, grid, wall_blocked(grid, area, e.robot_radius_m), e.robot_radius_m)
        self.use_field = rc.prediction == "field"
        self.cmd = (0.0, 0.0)

    def replan(self, obs: Observation, robot: Robot, goal: F64) -> dict[str, int]:
        f = obs.field
        self.planner.flow = FlowFrame(self.grid, f.u, f.v, f.known) if self.use_field else None
        pose = np.array([robot.x, robot.y, robot.yaw])
        best, _ = self.planner.choose(pose, goal, obs.track_xy, obs.track_v)
        self.cmd = (0.0, 0.0) if best < 0 else (float(self.planner.v[best]), float(self.planner.w[best]))
        return {"expanded": len(self.planner.v)}

    def command(self, robot: Robot, goal: F64) -> tuple[float, float]:
        return self.cmd


def orca_params(cfg: FippConfig) -> B.OrcaParams:
    """ORCA's settings: ``experiment.orca_*`` (the defaults of ``OrcaParams`` where a setting is absent)."""
    e, d = cfg.experiment, B.OrcaParams()
    margin = float(getattr(e, "orca_margin_m", 0.05))
    return B.OrcaParams(
        radius_m=e.robot_radius_m + cfg.plan.rollout.pedestrian_radius_m + margin,
        time_horizon_s=float(getattr(e, "orca_time_horizon_s", d.time_horizon_s)),
        wall_horizon_s=float(getattr(e, "orca_wall_horizon_s", d.wall_horizon_s)),
        neighbour_m=float(getattr(e, "orca_neighbour_m", d.neighbour_m)),
        max_neighbours=int(getattr(e, "orca_max_neighbours", d.max_neighbours)),
        responsibility=float(getattr(e, "orca_responsibility", d.responsibility)),
        step_s=e.step_s,
    )


def social_force_params(cfg: FippConfig) -> B.SocialForceParams:
    """The crowd's social force (``simulate.crowd``) for the robot: people push it as hard as it pushes them."""
    c, r = cfg.simulate.crowd, cfg.experiment.robot_radius_m
    return B.SocialForceParams(
        relaxation_s=c.relaxation_s, strength_mps2=c.robot_strength_mps2, range_m=c.person_range_m,
        anisotropy=c.anisotropy, contact_stiffness_ps2=c.contact_stiffness_ps2,
        wall_strength_mps2=c.wall_strength_mps2, wall_range_m=c.wall_range_m, radius_m=r + c.body_radius_m,
        robot_radius_m=r,
    )


class BaselineController:
    """``orca`` and ``sf``: a velocity every step from the tracks of the last cycle (moved at constant
    velocity between cycles, as the safety layer does), turned into a unicycle command."""

    def __init__(self, name: str, cfg: FippConfig, area: tuple[float, float, float, float]) -> None:
        self.name = name
        self.e = cfg.experiment
        self.walls = area_walls(area)
        self.orca = orca_params(cfg)
        self.sf = social_force_params(cfg)
        self.peds: tuple[F64, F64] = (np.zeros((0, 2)), np.zeros((0, 2)))
        self.next: F64 | None = None  # the velocity computed in the cycle's replan (so it is timed)
        self.infeasible = 0  # ORCA steps whose linear program was empty
        self.lines: tuple[F64, F64, NDArray[np.bool_]] = (np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool))

    def replan(self, obs: Observation, robot: Robot, goal: F64) -> dict[str, int]:
        self.peds = (obs.track_xy.copy(), obs.track_v.copy())
        self.next = self.velocity(robot, goal)
        return {"expanded": len(obs.track_xy)}

    def velocity(self, robot: Robot, goal: F64) -> F64:
        """The holonomic velocity the baseline wants now (ORCA: its half-planes kept in ``self.lines``)."""
        e = self.e
        xy, pv = self.peds
        v = robot.speed * np.array([np.cos(robot.yaw), np.sin(robot.yaw)])
        pref = B.preferred_velocity(robot.xy, goal, e.max_speed_mps, e.max_accel_mps2, e.goal_tolerance_m)
        if self.name == "orca":
            n, b, hard = B.orca_constraints(robot.xy, v, xy, pv, self.walls, e.robot_radius_m, self.orca)
            self.lines = (n, b, hard)
            out, ok = B.solve_velocity(n, b, pref, e.max_speed_mps, hard)
            self.infeasible += not ok
            return out
        return B.social_force_velocity(robot.xy, v, goal, float(np.hypot(*pref)), e.max_speed_mps, e.max_accel_mps2,
                                       e.step_s, xy, self.walls, self.sf)

    def command(self, robot: Robot, goal: F64) -> tuple[float, float]:
        e = self.e
        v_des, self.next = (self.velocity(robot, goal) if self.next is None else self.next), None
        v, w = B.to_unicycle(v_des, robot.yaw, e.max_speed_mps, e.max_yaw_rate_rps)
        if self.name == "orca":  # the speed along the heading the robot will have keeps the half-planes
            v = B.speed_along(robot.yaw + w * e.step_s, v, e.max_speed_mps, *self.lines)
        xy, pv = self.peds
        self.peds = (xy + pv * e.step_s, pv)
        return v, w


def make_controller(name: str, cfg: FippConfig, grid: Grid, area: tuple[float, float, float, float]) -> Controller:
    """The controller of an experiment planner name (UsageError naming the known ones otherwise)."""
    if name == "tr":
        return RolloutController(cfg, grid, area)
    if name in BASELINE_PLANNERS:
        return BaselineController(name, cfg, area)
    if name in GRID_PLANNERS:
        return GridController(name, cfg, grid, area)
    raise UsageError(f"unknown planner {name!r}; known: {', '.join(KNOWN_PLANNERS)}")
