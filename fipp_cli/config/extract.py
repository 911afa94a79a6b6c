"""Settings of ``fipp extract``: grid, model, neighbourhood, time memory and output rate.

Every interpretation of the paper's Active-Langevin equation that ``langevin`` makes is a
setting here; ``docs/flow-model.md`` gives the measurement that chose each default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

FlowModel = Literal["paper", "langevin", "kernel"]


@dataclass(frozen=True)
class ExtractConfig:
    """Settings for turning a session's tracks into a per-frame flow field."""

    model: FlowModel = "langevin"
    velocities: Literal["tracks", "positions"] = "positions"
    fill_gaps_s: float = 1.0
    resolution_m: float = 0.15
    margin_m: float = 2.0
    max_cells: int = 4_000_000
    radius_m: float = 1.0
    kernel_sigma_m: float = 0.1
    # which neighbours make a cell's velocity v (langevin, kernel; docs/flow-model.md "Dense crowds"):
    # distance = Gaussian in distance only; agreement = also exp(-|v_j - v_ref|^2 / (2 agreement_mps^2)),
    # v_ref the velocity of the cell's nearest pedestrian(s); nearest = the nearest pedestrian(s) only
    kernel_weighting: Literal["distance", "agreement", "nearest"] = "nearest"
    agreement_mps: float = 0.5  # m/s: width of the velocity agreement of kernel_weighting: agreement
    xi: float = 0.5
    v_rel: Literal["sum", "mean"] = "mean"
    alpha: Literal["vector", "speed"] = "speed"
    alpha_max: float = 1.0
    force_gain_s: float = 0.01
    max_speed_mps: float = 4.0
    empty_cells: Literal["hold", "zero"] = "hold"
    memory_s: float = 10.0
    output_rate_hz: float | None = None
    max_output_frames: int = 20_000
    max_output_mb: float = 2000.0
    # the map of dynamics (fipp_cli/flow/dynamics.py; docs/flow-model.md measures each)
    dynamics_resolution_m: float = 1.0  # m: cell size of the map
    dynamics_bins: int = 8  # direction sectors per cell (one mixture component each)
    dynamics_tau_s: float = 600.0  # s: an observation's weight decays as exp(-age / tau)
    dynamics_min_speed_mps: float = 0.1  # m/s: slower observations count as still (not in a direction)
    dynamics_beta_rad: float = 1.0  # rad: width of the heading agreement exp(-dtheta^2 / (2 beta^2))
    dynamics_speed_pull: float = 0.0  # share of the heading pull also applied to the speed (0 = keep the own speed)
    dynamics_prior_weight: float = 2.0  # observations: a cell's confidence is W / (W + this)
    dynamics_step_s: float = 0.4  # s: prediction step (the heading and speed are pulled once per step)
    dynamics_pull_gain: float = 0.2  # share of the agreed heading pull applied per step (1 = all the way, CLiFF-LHMP)
    dynamics_unknown: Literal["keep", "stop"] = "keep"  # a step into a cell nobody was seen in: keep going, or stop

    def validate(self) -> None:
        """Raise ValueError on a setting out of range."""
        if self.fill_gaps_s < 0:
            raise ValueError("fill_gaps_s must be >= 0")
        if self.resolution_m <= 0:
            raise ValueError("resolution_m must be > 0")
        if self.margin_m < 0:
            raise ValueError("margin_m must be >= 0")
        if self.max_cells < 1:
            raise ValueError("max_cells must be >= 1")
        if self.radius_m <= 0:
            raise ValueError("radius_m must be > 0")
        if self.radius_m / self.resolution_m > 200:
            raise ValueError("radius_m must be at most 200 cells (radius_m / resolution_m <= 200)")
        if self.kernel_sigma_m <= 0:
            raise ValueError("kernel_sigma_m must be > 0")
        if self.agreement_mps <= 0:
            raise ValueError("agreement_mps must be > 0")
        if self.alpha_max < 0:
            raise ValueError("alpha_max must be >= 0")
        if self.force_gain_s < 0:
            raise ValueError("force_gain_s must be >= 0")
        if self.max_speed_mps <= 0:
            raise ValueError("max_speed_mps must be > 0")
        if self.memory_s < 0:
            raise ValueError("memory_s must be >= 0")
        if self.output_rate_hz is not None and self.output_rate_hz <= 0:
            raise ValueError("output_rate_hz must be > 0 or null")
        if self.max_output_frames < 1:
            raise ValueError("max_output_frames must be >= 1")
        if self.max_output_mb <= 0:
            raise ValueError("max_output_mb must be > 0")
        if not (self.dynamics_resolution_m > 0 and self.dynamics_tau_s > 0 and self.dynamics_beta_rad > 0
                and self.dynamics_step_s > 0):
            raise ValueError("dynamics_resolution_m, dynamics_tau_s, dynamics_beta_rad, dynamics_step_s must be > 0")
        if not 1 <= self.dynamics_bins <= 360:
            raise ValueError("dynamics_bins must be 1..360")
        if not 0 <= self.dynamics_pull_gain <= 1:
            raise ValueError("dynamics_pull_gain must be in [0, 1]")
        if not 0 <= self.dynamics_speed_pull <= 1:
            raise ValueError("dynamics_speed_pull must be in [0, 1]")
        if self.dynamics_min_speed_mps < 0 or self.dynamics_prior_weight < 0:
            raise ValueError("dynamics_min_speed_mps and dynamics_prior_weight must be >= 0")
