"""Settings of ``fipp ingest``: topic choice, time, frames, tables and the visibility map."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

#: s: the accepted frame period of a table (``dt_s``, ``--dt``): 10 kHz to one frame an hour
DT_RANGE_S = (1e-4, 3600.0)


#: class labels that are people (``ingest.person_classes``; compared case-insensitively). Names only: numeric
#: class ids mean different classes in different detectors (person is 0 in YOLO's and Detectron2's COCO index,
#: 1 in COCO's own ids and torchvision's, Car is 1 and Pedestrian 2 in OpenPCDet's KITTI models), so a numeric
#: default would take cars for people somewhere; name yours (``--person-class 0``) when the error lists them
PERSON_CLASSES: tuple[str, ...] = ("person", "pedestrian", "human", "walker")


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
    max_cells: int = 16_000_000  # refuse visibility grids with more cells than this (memory guard)

    def validate(self) -> None:
        _finite(self, "resolution_m", "max_range_m", "ground_max_z_m", "obstacle_max_z_m", "person_clearance_m",
                "static_min_hit_ratio", "margin_m")
        if self.resolution_m <= 0:
            raise ValueError("resolution_m must be > 0")
        if self.max_range_m <= 0:
            raise ValueError("max_range_m must be > 0")
        if self.azimuth_bins < 8:
            raise ValueError("azimuth_bins must be >= 8")
        if self.azimuth_bins > 1_000_000:
            raise ValueError("azimuth_bins must be <= 1000000")
        if self.margin_m < 0:
            raise ValueError("margin_m must be >= 0")
        if not 1 <= self.max_cells <= 2_000_000_000:
            raise ValueError("max_cells must be in [1, 2000000000]")
        # the sensor's stencil (every cell within max_range_m of it) is built before any grid: guard it too
        side = 2 * math.ceil(self.max_range_m / self.resolution_m) + 1
        if side * side > self.max_cells:
            reach = (math.isqrt(self.max_cells) - 1) // 2  # cells from the sensor to the stencil's edge
            advice = f"use resolution_m >= {self.max_range_m / reach:.4g} m" if reach else "raise max_cells"
            raise ValueError(
                f"resolution_m = {self.resolution_m:g} m over max_range_m = {self.max_range_m:g} m makes a stencil of "
                f"{side} x {side} cells, more than max_cells = {self.max_cells}; {advice}")
        if not 0 < self.static_min_hit_ratio <= 1:
            raise ValueError("static_min_hit_ratio must be in (0, 1]")


@dataclass(frozen=True)
class TrackSmoothingConfig:
    """How recorded tracks are cleaned (``ingest.smoothing``; docs/validation.md "Noisy tracker output")."""

    #: m/s: a step between consecutive rows of a track faster than this is a tracker's jump
    max_step_mps: float = 5.0
    #: a run of at most this many rows between jumps (or a jump and the track's end) is rejected
    max_outlier_rows: int = 2
    #: a jump left between kept rows starts a new track (new id; the read one in ``id_raw``)
    split_jumps: bool = True
    #: RTS-smooth the kept rows (else they keep their positions; rejected rows are still filled)
    smooth: bool = True
    #: m: position noise of the recorded tracks (the filter's measurement noise)
    meas_sigma_m: float = 0.05
    #: m/s^2: white acceleration of the constant-velocity model
    accel_sigma_mps2: float = 2.0
    #: m/s: velocity uncertainty at a track's first row
    init_speed_sigma_mps: float = 100.0

    def validate(self) -> None:
        for name in ("max_step_mps", "meas_sigma_m", "accel_sigma_mps2", "init_speed_sigma_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value}")
        if self.max_outlier_rows < 0:
            raise ValueError("max_outlier_rows must be >= 0")


@dataclass(frozen=True)
class IngestConfig:
    """Settings for turning a recording or table into a session."""

    #: where people come from: auto = the recorded track topic when there is one (ground truth aside), else
    #: people detected in the point-cloud topic, else in a LaserScan topic; topic | clouds | scan force one
    #: (docs/detection.md)
    tracker: Literal["auto", "topic", "clouds", "scan"] = "auto"
    tracks_topic: str | None = None
    cloud_topic: str | None = None
    scan_topic: str | None = None  # LaserScan topic for --tracker scan (default: auto-detected)
    fixed_frame: str | None = None
    time_source: Literal["header", "log"] = "header"
    dt_s: float | None = None
    track_velocity: Literal["ground", "frame"] = "ground"
    tf_tolerance_s: float = 0.5
    #: m/s: a tf or odometry link that moves faster than this (over 0.1 s at least) is a teleport: refused
    max_link_speed_mps: float = 50.0
    min_track_points: int = 2
    #: class labels that are people (case-insensitive): entries of a labelled people message (Detection3DArray,
    #: Autoware objects, ...) with another label are dropped before placing (docs/ingest.md, "Person classes")
    person_classes: tuple[str, ...] = PERSON_CLASSES
    # values checked at the door (docs/ingest.md, "Values at the door")
    #: m: positions farther than this from the sensor (tracks in a frame other than the fixed one) are dropped
    max_track_range_m: float = 200.0
    #: m: positions farther than this from the median position are dropped
    max_track_extent_m: float = 5000.0
    #: m/s: a position reached from both neighbours faster than this is dropped; faster velocities are recomputed
    max_person_speed_mps: float = 12.0
    #: refuse the input when more than this share of its positions is dropped
    max_dropped_share: float = 0.1
    #: s: track messages whose header stamp is off the log time by more than this beyond the median offset are dropped
    max_stamp_jitter_s: float = 2.0
    #: header stamps running backwards: sort them (with a warning) or refuse
    backward_stamps: Literal["sort", "refuse"] = "sort"
    #: read a cut recording up to the damage (every complete message; damaged MCAP chunks skipped), with a warning
    salvage: bool = False
    # guards, checked before the work (docs/robustness.md)
    max_people_per_frame: int = 10_000  # refuse a frame with more people than this
    max_frames: int = 2_000_000  # refuse more distinct track stamps than this
    max_duration_s: float = 604_800.0  # s: refuse tracks spanning more than this (a week)
    #: recorded tracks (a track topic or a table): raw = as read; smoothed = a tracker's jumps rejected or split and
    #: the tracks RTS-smoothed, the raw values kept in tracks.parquet's x_raw, y_raw, id_raw (docs/validation.md)
    recorded_tracks: Literal["raw", "smoothed"] = "smoothed"
    smoothing: TrackSmoothingConfig = TrackSmoothingConfig()
    visibility: VisibilityConfig = VisibilityConfig()

    def validate(self) -> None:
        _finite(self, "tf_tolerance_s", "max_link_speed_mps", "max_track_range_m", "max_track_extent_m",
                "max_person_speed_mps", "max_dropped_share", "max_stamp_jitter_s", "max_duration_s")
        if self.dt_s is not None and not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ValueError("dt_s must be > 0 and finite")
        if self.dt_s is not None and not DT_RANGE_S[0] <= self.dt_s <= DT_RANGE_S[1]:
            raise ValueError(f"dt_s must be between {DT_RANGE_S[0]:g} and {DT_RANGE_S[1]:g} s (the seconds between "
                             f"consecutive frame numbers of a table, e.g. 0.4 for zara01), got {self.dt_s:g}")
        if self.tf_tolerance_s < 0:
            raise ValueError("tf_tolerance_s must be >= 0")
        if self.min_track_points < 1:
            raise ValueError("min_track_points must be >= 1")
        if not self.person_classes or not all(isinstance(c, str) and c.strip() for c in self.person_classes):
            raise ValueError("person_classes must be a list of one or more non-empty class labels")
        for name in ("max_link_speed_mps", "max_track_range_m", "max_track_extent_m", "max_person_speed_mps",
                     "max_stamp_jitter_s", "max_duration_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        if not 0 <= self.max_dropped_share <= 1:
            raise ValueError("max_dropped_share must be in [0, 1]")
        self.smoothing.validate()
        for name in ("max_people_per_frame", "max_frames"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1")


def _finite(obj: object, *names: str) -> None:
    """Raise ValueError naming the first of ``names`` that is NaN or infinite."""
    for name in names:
        value = getattr(obj, name)
        if value is not None and not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number, got {value}")
