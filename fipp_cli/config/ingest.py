"""Settings of ``fipp ingest``: topic choice, time, frames, tables and the visibility map."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class VisibilityConfig:
    """How point clouds become per-frame maps of observed cells and static obstacles."""

    resolution_m: float = 0.25
    max_range_m: float = 30.0
    azimuth_bins: int = 720
    ground_max_z_m: float = 0.25
    obstacle_max_z_m: float = 2.0
    person_clearance_m: float = 0.6
    static_min_hit_ratio: float = 0.5
    margin_m: float = 2.0

    def validate(self) -> None:
        if self.resolution_m <= 0:
            raise ValueError("resolution_m must be > 0")
        if self.max_range_m <= 0:
            raise ValueError("max_range_m must be > 0")
        if self.azimuth_bins < 8:
            raise ValueError("azimuth_bins must be >= 8")
        if not 0 < self.static_min_hit_ratio <= 1:
            raise ValueError("static_min_hit_ratio must be in (0, 1]")


@dataclass(frozen=True)
class IngestConfig:
    """Settings for turning a recording or table into a session."""

    tracks_topic: str | None = None
    cloud_topic: str | None = None
    fixed_frame: str | None = None
    time_source: Literal["header", "log"] = "header"
    dt_s: float | None = None
    track_velocity: Literal["ground", "frame"] = "ground"
    tf_tolerance_s: float = 0.5
    min_track_points: int = 2
    visibility: VisibilityConfig = VisibilityConfig()

    def validate(self) -> None:
        if self.dt_s is not None and self.dt_s <= 0:
            raise ValueError("dt_s must be > 0")
        if self.tf_tolerance_s < 0:
            raise ValueError("tf_tolerance_s must be >= 0")
