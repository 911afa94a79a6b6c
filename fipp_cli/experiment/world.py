"""What an episode's planners see and the world they move in.

- ``IncrementalField``: the extract stage's per-frame update (``fipp_cli.flow.extract.compute_field``:
  neighbours, the model, hold or zero, memory) applied one frame at a time as tracks arrive,
  so a cycle costs one frame's work, never a recomputation of all frames; beside it the map
  of dynamics of everything tracked so far (``fipp_cli.flow.dynamics``, advanced each frame).
- ``Sensing``: the simulated tracker (``fipp_cli.sim.tracker``, no LiDAR: everyone within
  range and not hidden behind others or walls (``occlusion.Occlusion``, unless
  ``experiment.occlusion`` is off) is detected at their true position plus noise) on the
  robot; its tracks are all a planner is given.
- ``Robot``: a unicycle disc with speed, acceleration and turn-rate limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..config.experiment import ExperimentConfig
from ..config.extract import ExtractConfig
from ..config.simulate import TrackerConfig
from ..flow.dynamics import DynamicsMap, dynamics_grid
from ..flow.fast import evaluate
from ..flow.grid import Grid
from ..sim.tracker import Detections, Tracker, detect_without_sensor
from .occlusion import Occlusion

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class FieldSnapshot:
    """The flow field as known at ``time`` (u, v m/s; cells without an estimate hold 0), and
    the map of dynamics of the tracks up to ``time`` (None when not kept)."""

    grid: Grid
    time: float
    u: F64
    v: F64
    known: NDArray[np.bool_]
    dynamics: DynamicsMap | None = None


class IncrementalField:
    """The extract stage's field, updated one tracker frame at a time (causal by construction).

    Velocities are the tracker's (Kalman) velocities: the extract default (``velocities:
    positions``) takes central differences, which need the next frame.
    """

    def __init__(self, grid: Grid, cfg: ExtractConfig, dynamics: bool = True) -> None:
        self.grid = grid
        self.cfg = cfg
        n = grid.nx * grid.ny
        self.last_u = np.zeros(n, dtype=np.float32)
        self.last_v = np.zeros(n, dtype=np.float32)
        self.last_t = np.full(n, -np.inf)
        self.time = -np.inf
        self.frames = 0
        # the map of dynamics, kept only for the planners that use it (``uses_dynamics``)
        self.dynamics = DynamicsMap.empty(dynamics_grid(grid, cfg), cfg) if dynamics else None

    def update(self, t: float, pos: F64, vel: F64) -> None:
        """Add the tracks of one frame at ``t`` (every cell counts as in view: no occlusion model)."""
        if t < self.time:
            raise ValueError("IncrementalField.update: frames must arrive in time order")
        res = evaluate(self.grid, pos, vel, self.cfg)
        if res.everywhere or self.cfg.empty_cells != "hold":
            self.last_u[:] = 0.0
            self.last_v[:] = 0.0
            self.last_t[:] = t
        self.last_u[res.cells] = res.vel[:, 0]
        self.last_v[res.cells] = res.vel[:, 1]
        self.last_t[res.cells] = t
        self.remember(t, pos, vel)
        self.time = t
        self.frames += 1

    def remember(self, t: float, pos: F64, vel: F64) -> None:
        """Add one frame at ``t`` to the map of dynamics only (also a recording's past before the
        field starts being fed: the memory of the crowd, not its current state); nothing without a map."""
        if self.dynamics is not None:
            pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
            self.dynamics = self.dynamics.advance(np.full(len(pos), float(t)), pos, vel, float(t))

    def snapshot(self) -> FieldSnapshot:
        """The field now: cells updated within ``memory_s`` are known, the others hold 0."""
        known = self.last_t >= self.time - self.cfg.memory_s - 1e-9
        shape = self.grid.shape
        u = np.where(known, self.last_u, 0.0).astype(np.float64).reshape(shape)
        v = np.where(known, self.last_v, 0.0).astype(np.float64).reshape(shape)
        return FieldSnapshot(self.grid, float(self.time), u, v, known.reshape(shape), self.dynamics)


def uses_dynamics(planner: str, cfg: ExperimentConfig, cost: str = "fipp") -> bool:
    """Whether ``planner`` reads the map of dynamics (``fipp-time`` with a ``dynamics`` forecast, or
    a grid planner but ``shortest`` on the ``dynamics`` cost, ``plan.cost``)."""
    if cost == "dynamics" and planner in ("fipp", "fipp-lao", "fipp-time"):
        return True
    return planner == "fipp-time" and "dynamics" in (cfg.time_forecast, cfg.time_unknown)


@dataclass(frozen=True)
class Observation:
    """What a planner gets at a cycle: the time, the tracker's published tracks (map frame)
    and the field extracted from all tracks published so far."""

    time: float
    track_ids: NDArray[np.int64]
    track_xy: F64
    track_v: F64
    field: FieldSnapshot


def occlusion_for(cfg: ExperimentConfig, body_radius_m: float, walls: F64, azimuth_step_deg: float) -> Occlusion | None:
    """The sensor's occlusion model (people as discs of ``body_radius_m``, ``walls`` (m, 2, 2), beams
    every ``azimuth_step_deg``), or None when ``experiment.occlusion`` is off."""
    if not cfg.occlusion:
        return None
    return Occlusion(body_radius_m, np.asarray(walls, dtype=np.float64).reshape(-1, 2, 2), cfg.occlusion_min_visible,
                     float(np.deg2rad(azimuth_step_deg)))


class Sensing:
    """The tracker on the robot: detections within range and in view (true position + noise),
    CV-Kalman tracks."""

    def __init__(self, cfg: TrackerConfig, rng: np.random.Generator, body_z: float,
                 occlusion: Occlusion | None = None) -> None:
        self.cfg = cfg
        self.tracker = Tracker(cfg)
        self.rng = rng
        self.z = body_z
        self.occlusion = occlusion
        self.t_last: float | None = None

    def step(self, t: float, ids: NDArray[np.int64], pos: F64, sensor_xy: F64) -> tuple[NDArray[np.int64], F64, F64]:
        """Published tracks (ids, xy, velocity) of the frame at ``t``."""
        det = detect_without_sensor(ids, pos, self.z, sensor_xy, self.cfg.detection_range_m, self.rng,
                                    self.cfg.position_noise_m)
        if self.occlusion is not None:  # after the noise draw: the same noise stream with or without occlusion
            seen = np.isin(det.gid, ids[self.occlusion.visible(sensor_xy, pos)])
            det = Detections(det.gid[seen], det.xyz[seen], det.box_min[seen], det.box_max[seen])
        dt = 0.0 if self.t_last is None else t - self.t_last
        self.t_last = t
        out = self.tracker.step(t, dt, det)
        return out.ids.copy(), out.pos[:, :2].copy(), out.vel[:, :2].copy()


@dataclass
class Robot:
    """A unicycle disc: pose (x, y, yaw), forward speed; limits from the experiment settings."""

    x: float
    y: float
    yaw: float
    speed: float = 0.0

    @property
    def xy(self) -> F64:
        return np.array([self.x, self.y])

    def drive(self, v_cmd: float, w_cmd: float, dt: float, cfg: ExperimentConfig) -> None:
        """Apply a (speed, turn rate) command for ``dt`` within the limits (exact arc)."""
        v_cmd = float(np.clip(v_cmd, 0.0, cfg.max_speed_mps))
        dv = np.clip(v_cmd - self.speed, -cfg.max_accel_mps2 * dt, cfg.max_accel_mps2 * dt)
        self.speed = float(np.clip(self.speed + dv, 0.0, cfg.max_speed_mps))
        w = float(np.clip(w_cmd, -cfg.max_yaw_rate_rps, cfg.max_yaw_rate_rps))
        if abs(w) < 1e-9:
            self.x += self.speed * dt * np.cos(self.yaw)
            self.y += self.speed * dt * np.sin(self.yaw)
        else:
            y1 = self.yaw + w * dt
            self.x += self.speed / w * (np.sin(y1) - np.sin(self.yaw))
            self.y += -self.speed / w * (np.cos(y1) - np.cos(self.yaw))
            self.yaw = float(np.mod(y1 + np.pi, 2 * np.pi) - np.pi)
