"""Settings of ``fipp experiment``: the closed-loop study of the paper (robot among a simulated
crowd, planners replanning on what the tracker reports), its metrics and outputs.

Units: metres, seconds, m/s, m/s^2, rad/s. ``docs/experiment.md`` explains every setting
and the measurements that chose the planner settings (on seeds 0-19).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

EXPERIMENT_SCENARIOS: tuple[str, ...] = ("chaotic", "single-flow", "double-flow", "intersection")
EXPERIMENT_PLANNERS: tuple[str, ...] = ("fipp", "fipp-lao", "fipp-time", "tr", "shortest", "orca", "sf")


@dataclass(frozen=True)
class ExperimentConfig:
    """One experiment: scenarios x planners x seeds, each an episode from a random start to a goal."""

    scenarios: tuple[str, ...] = EXPERIMENT_SCENARIOS
    planners: tuple[str, ...] = ("fipp", "fipp-lao", "tr", "shortest")
    seeds: int = 10
    first_seed: int = 0
    people: int | None = None
    people_min: int = 25
    people_max: int = 50
    reactive: bool = True
    robot_radius_m: float = 0.3
    max_speed_mps: float = 1.0
    max_accel_mps2: float = 2.0
    max_yaw_rate_rps: float = 1.5
    step_s: float = 0.1
    replan_s: float = 0.5
    warmup_s: float = 5.0
    time_limit_s: float = 90.0
    goal_tolerance_m: float = 0.3
    violation_distance_m: float = 0.5
    start: tuple[float, float] | None = None
    goal: tuple[float, float] | None = None
    wall_margin_m: float = 2.0
    min_start_goal_m: float = 12.0
    flow_resolution_m: float = 0.25
    lookahead_m: float = 1.0
    safety_horizon_s: float = 1.0
    social_weight: float = 0.5  # chosen on seeds 0-19 with local_control orca (docs/experiment.md, "Local control")
    social_sigma_m: float = 0.6
    social_horizon_s: float = 1.0
    time_frame_s: float = 1.0
    time_horizon_s: float = 8.0
    time_forecast: Literal["field", "dynamics"] = "field"
    time_unknown: Literal["zero", "dynamics"] = "zero"
    occlusion: bool = True  # the tracker sees only people not hidden behind others or walls (experiment/occlusion.py)
    occlusion_min_visible: float = 0.5  # share of a person's angular width in view for a detection
    # baselines (ORCA, social force)
    orca_time_horizon_s: float = 3.0  # ORCA: avoid each tracked person for this long
    orca_wall_horizon_s: float = 1.0  # ORCA: and the walls for this long
    orca_neighbour_m: float = 6.0  # ORCA: people farther away are ignored
    orca_max_neighbours: int = 10  # ORCA: the nearest ones only
    orca_margin_m: float = 0.05  # ORCA: added to robot_radius_m + plan.rollout.pedestrian_radius_m
    orca_responsibility: float = 1.0  # ORCA: the robot's share of each avoidance (0.5 reciprocal, 1 = VO)
    # local control
    local_control: Literal["safety", "orca"] = "orca"  # grid planners' follower: stop/slow layer or ORCA to the path
    #: the flow term's weight of the grid planners in the loop (None: plan.flow_weight, fipp plan's)
    flow_weight: float | None = 0.25
    #: the grid planners' path pulled taut where a straight segment costs no more (plan/smooth.py)
    smooth_path: bool = False
    workers: int = 0
    bootstrap_resamples: int = 2000
    mcap: bool = True
    report: bool = True
    replay_queries: int = 10
    replay_min_people: int = 3
    # guards, checked before any episode runs (docs/robustness.md)
    max_people: int = 200  # pedestrians per episode: the social force costs people^2 pair forces per step
    max_episodes: int = 10_000  # scenarios x planners x seeds (replay: planners x replay_queries)
    max_episode_steps: int = 100_000  # (warmup_s + time_limit_s) / step_s of one episode

    def validate(self) -> None:
        """Raise ValueError on a setting out of range (names and choices are checked by the CLI)."""
        if self.flow_weight is not None and not (math.isfinite(self.flow_weight) and self.flow_weight >= 0):
            raise ValueError("flow_weight must be >= 0 (or null: plan.flow_weight)")
        unknown = [s for s in self.scenarios if s not in EXPERIMENT_SCENARIOS]
        if unknown or not self.scenarios:
            raise ValueError(f"unknown scenario(s) {', '.join(unknown) or '(none)'}; known: "
                             f"{', '.join(EXPERIMENT_SCENARIOS)}")
        bad = [p for p in self.planners if p not in EXPERIMENT_PLANNERS]
        if bad or not self.planners:
            raise ValueError(f"unknown planner(s) {', '.join(bad) or '(none)'}; known: "
                             f"{', '.join(EXPERIMENT_PLANNERS)}")
        if self.seeds < 1:
            raise ValueError("seeds must be >= 1")
        if self.first_seed < 0:
            raise ValueError("first_seed must be >= 0")
        if self.people is not None and self.people < 1:
            raise ValueError("people must be >= 1")
        if not 1 <= self.people_min <= self.people_max:
            raise ValueError("people_min and people_max must satisfy 1 <= people_min <= people_max")
        for name in ("robot_radius_m", "max_speed_mps", "max_accel_mps2", "max_yaw_rate_rps", "step_s", "replan_s",
                     "time_limit_s", "goal_tolerance_m", "violation_distance_m", "flow_resolution_m", "lookahead_m",
                     "social_sigma_m", "time_frame_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        for name in ("warmup_s", "wall_margin_m", "min_start_goal_m", "social_weight", "social_horizon_s",
                     "safety_horizon_s", "time_horizon_s"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")
        if not 0 < self.occlusion_min_visible <= 1:
            raise ValueError("occlusion_min_visible must be in (0, 1]")
        if (min(self.orca_time_horizon_s, self.orca_wall_horizon_s, self.orca_neighbour_m) <= 0
                or self.orca_max_neighbours < 1 or self.orca_margin_m < 0):
            raise ValueError("orca horizons and orca_neighbour_m must be > 0, orca_max_neighbours >= 1, "
                             "orca_margin_m >= 0")
        if not 0 < self.orca_responsibility <= 1:
            raise ValueError("orca_responsibility must be in (0, 1]")
        if self.replan_s < self.step_s - 1e-9:
            raise ValueError("replan_s must be >= step_s")
        if self.workers < 0:
            raise ValueError("workers must be >= 0 (0 = one per core)")
        if self.bootstrap_resamples < 100:
            raise ValueError("bootstrap_resamples must be >= 100")
        if self.replay_queries < 1 or self.replay_min_people < 1:
            raise ValueError("replay_queries and replay_min_people must be >= 1")
        self._check_sizes()

    def _check_sizes(self) -> None:
        """The guards: people, episodes and steps per episode within their limits (before any work)."""
        if min(self.max_people, self.max_episodes, self.max_episode_steps) < 1:
            raise ValueError("max_people, max_episodes and max_episode_steps must be >= 1")
        if self.people is not None and self.people > self.max_people:
            raise ValueError(f"people must be <= max_people = {self.max_people}, got {self.people} (the social "
                             "force costs people^2 pair forces per step; raise experiment.max_people for more)")
        if self.people is None and self.people_max > self.max_people:
            raise ValueError(f"people_max must be <= max_people = {self.max_people}, got {self.people_max}")
        if self.bootstrap_resamples > 1_000_000:
            raise ValueError(f"bootstrap_resamples must be <= 1000000, got {self.bootstrap_resamples}")
        grid = len(self.scenarios) * len(self.planners)
        if grid * self.seeds > self.max_episodes:
            raise ValueError(f"seeds must be <= {max(self.max_episodes // grid, 1)} here, got {self.seeds}: "
                             f"{len(self.scenarios)} scenario(s) x {len(self.planners)} planner(s) x {self.seeds} "
                             f"seeds = {grid * self.seeds:.4g} episodes, more than max_episodes = {self.max_episodes}")
        if len(self.planners) * self.replay_queries > self.max_episodes:
            raise ValueError(f"replay_queries must be <= {max(self.max_episodes // len(self.planners), 1)}, got "
                             f"{self.replay_queries}: more than max_episodes = {self.max_episodes} replayed episodes")
        steps = (self.warmup_s + self.time_limit_s) / self.step_s
        if steps > self.max_episode_steps:
            raise ValueError(f"time_limit_s must be <= {self.max_episode_steps * self.step_s - self.warmup_s:.6g} s "
                             f"at step_s = {self.step_s:g} s, got {self.time_limit_s:g}: (warmup_s + time_limit_s) / "
                             f"step_s = {steps:.4g} steps per episode, more than max_episode_steps = "
                             f"{self.max_episode_steps}")
