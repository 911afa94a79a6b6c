"""Settings of ``fipp validate``: the paper's reconstruction check and the honest protocols."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class ValidateConfig:
    """Settings for moving pedestrians through a flow field and scoring the result.

    Units: metres, seconds, m/s. ``horizons_s`` are the forecast horizons; the pass/fail
    check is the paper's in-sample reconstruction (overall mean <= ``threshold_m``).
    """

    threshold_m: float = 0.20
    min_duration_s: float = 2.0
    integrator: Literal["rk4", "rk2"] = "rk4"
    max_step_s: float = 0.1
    time_sampling: Literal["linear", "hold", "advect", "tracks"] = "tracks"
    sampling: Literal["plain", "normalised"] = "plain"
    horizons_s: tuple[float, ...] = (4.8, 20.0)
    forecast_stride_s: float = 4.0
    forecast_history_s: float = 0.0
    velocity_window_s: float = 0.4
    # filtered: what a forecast from t0 starts from and builds its field of are the causal positions ingest
    # stores beside the smoothed ones (x_filtered, y_filtered); smoothed: the smoothed x, y (they use rows
    # after t0). Tracks without filtered positions (raw ingest, fipp's own, older sessions) are read as x, y.
    forecast_positions: Literal["filtered", "smoothed"] = "filtered"
    blend_tau_s: float = 2.0
    loo_max_tracks: int = 0
    figure_tracks: int = 40
    worst_tracks: int = 10
    departure_m: float = 0.5
    jump_speed_mps: float = 3.0
    gap_s: float = 1.0
    crowd_m: float = 1.0
    cliff_min_speed_mps: float = 0.05
    workers: int = 1

    def validate(self) -> None:
        """Raise ValueError on a setting out of range."""
        if not self.threshold_m > 0:
            raise ValueError("threshold_m must be > 0")
        if self.min_duration_s < 0:
            raise ValueError("min_duration_s must be >= 0")
        if not self.max_step_s >= 1e-4:
            raise ValueError("max_step_s must be >= 0.0001 (a guard: smaller steps multiply the work without bound)")
        if not self.horizons_s:
            raise ValueError("horizons_s must name at least one horizon")
        if any(not 0 < h <= 86_400 for h in self.horizons_s):
            raise ValueError("horizons_s must all be > 0 and at most 86400 s")
        if not self.forecast_stride_s > 0:
            raise ValueError("forecast_stride_s must be > 0")
        if self.forecast_history_s < 0:
            raise ValueError("forecast_history_s must be >= 0")
        if not self.velocity_window_s > 0:
            raise ValueError("velocity_window_s must be > 0")
        if not self.blend_tau_s > 0:
            raise ValueError("blend_tau_s must be > 0")
        if self.loo_max_tracks < 0:
            raise ValueError("loo_max_tracks must be >= 0 (0 = every track)")
        if self.figure_tracks < 0:
            raise ValueError("figure_tracks must be >= 0")
        if self.worst_tracks < 0:
            raise ValueError("worst_tracks must be >= 0")
        if not (self.departure_m > 0 and self.jump_speed_mps > 0 and self.gap_s > 0 and self.crowd_m >= 0):
            raise ValueError("departure_m, jump_speed_mps and gap_s must be > 0, crowd_m >= 0")
        if not 1 <= self.workers <= 64:
            raise ValueError("workers must be 1..64 (threads for leave-one-out tracks and forecast origins)")
        if self.cliff_min_speed_mps < 0:
            raise ValueError("cliff_min_speed_mps must be >= 0")
