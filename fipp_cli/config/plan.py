"""Settings of ``fipp plan``: search space, action costs, LAO*'s drift model, the rollout baseline.

Units: metres, seconds, m/s, rad/s; weights are dimensionless. ``docs/planning.md``
gives the formulas these settings enter.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class RolloutConfig:
    """The trajectory-rollout (TR) local planner: sampled (v, omega) arcs, scored each cycle."""

    max_speed_mps: float = 1.0
    max_yaw_rate_rps: float = 1.5
    speed_samples: int = 6
    yaw_rate_samples: int = 15
    horizon_s: float = 2.0
    step_s: float = 0.1
    control_period_s: float = 0.3
    progress_weight: float = 1.0
    clearance_weight: float = 2.0
    social_distance_m: float = 1.0
    pedestrian_radius_m: float = 0.25
    goal_tolerance_m: float = 0.3
    max_time_s: float = 300.0
    prediction: Literal["field", "velocity"] = "field"

    def validate(self) -> None:
        """Raise ValueError on a setting out of range."""
        for name in ("max_speed_mps", "max_yaw_rate_rps", "horizon_s", "step_s", "control_period_s",
                     "goal_tolerance_m", "max_time_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"rollout.{name} must be > 0")
        if self.speed_samples < 2 or self.yaw_rate_samples < 3:
            raise ValueError("rollout needs speed_samples >= 2 and yaw_rate_samples >= 3")
        if self.step_s > self.horizon_s or self.step_s > self.control_period_s:
            raise ValueError("rollout.step_s must be <= horizon_s and <= control_period_s")
        for name in ("progress_weight", "clearance_weight", "social_distance_m", "pedestrian_radius_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"rollout.{name} must be >= 0")


@dataclass(frozen=True)
class PlanConfig:
    """Settings for planning a path on one frame of a flow field."""

    planner: Literal["astar", "lao", "shortest", "rollout"] = "astar"
    # fipp: length + flow term of the frame's mean flow; paper: the literal c_g + c_r + c_f; dynamics: the flow
    # term from the map of dynamics (per-cell direction components) where it is confident, fipp's elsewhere
    cost: Literal["fipp", "paper", "dynamics"] = "fipp"
    connectivity: int = 8
    robot_radius_m: float = 0.3
    flow_weight: float = 2.0
    flow_ref_speed_mps: float = 1.0
    flow_saturation_mps: float = 2.0
    counterflow_min_speed_mps: float = 0.2
    crowd_min_speed_mps: float = 0.2
    robot_speed_mps: float = 1.0
    drift_max_prob: float = 0.4
    drift_speed_mps: float = 1.0
    lao_epsilon: float = 1e-6
    lao_max_iterations: int = 1_000_000
    baseline: bool = True
    # A* through time (``fipp plan --through-time``, planner ``astar``): a move's flow cost uses the
    # field's frame at the time the robot, leaving at the plan time at robot_speed_mps, starts it
    through_time: bool = False
    time_horizon_s: float = 60.0  # s: through time, the frames up to this long after the plan's (then the last)
    max_sweep_times: int = 1000  # guard: most plan times of ``--time all|every:STEP`` (each plans the query twice)
    rollout: RolloutConfig = RolloutConfig()

    def validate(self) -> None:
        """Raise ValueError on a setting out of range."""
        if self.connectivity not in (4, 8, 16):
            raise ValueError("connectivity must be 4, 8 or 16")
        if self.robot_radius_m < 0:
            raise ValueError("robot_radius_m must be >= 0")
        if self.flow_weight < 0:
            raise ValueError("flow_weight must be >= 0")
        for name in ("flow_ref_speed_mps", "flow_saturation_mps", "robot_speed_mps", "drift_speed_mps",
                     "lao_epsilon"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if self.counterflow_min_speed_mps < 0 or self.crowd_min_speed_mps < 0:
            raise ValueError("counterflow_min_speed_mps and crowd_min_speed_mps must be >= 0")
        if not 0 <= self.drift_max_prob < 1:
            raise ValueError("drift_max_prob must be in [0, 1)")
        if self.time_horizon_s < 0:
            raise ValueError("time_horizon_s must be >= 0")
        if self.lao_max_iterations < 1:
            raise ValueError("lao_max_iterations must be >= 1")
        if self.max_sweep_times < 1:
            raise ValueError("max_sweep_times must be >= 1")
        self.rollout.validate()
