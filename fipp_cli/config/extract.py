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
