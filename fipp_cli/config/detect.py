"""Settings of people detection and tracking from raw LiDAR (``fipp_cli.detect``).

Three sections: ``cloud`` (3D point clouds: ground, background, clustering, the person
test), ``laser`` (2D ``sensor_msgs/LaserScan``: segments, legs, pairs) and ``tracking``
(Kalman filter, assignment, track life, smoothing, re-linking). ``docs/detection.md``
explains each setting, how its default was chosen and what it was measured on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class CloudDetectConfig:
    """3D point clouds (points already in the fixed frame) -> person detections."""

    # ---- range: points are used only this far from the sensor (horizontal distance, m)
    min_range_m: float = 0.5  # nearer returns are the robot itself
    max_range_m: float = 25.0  # a VLP-16 puts < 10 points on a person beyond ~25 m
    # ---- ground: a plane fitted per scan to the lowest point of coarse cells, then a
    # per-cell correction where the cell's lowest point lies near that plane (slopes)
    ground_cell_m: float = 2.0  # coarse cell for the lowest-point samples
    ground_fit_iterations: int = 3  # trimmed least-squares refits
    ground_inlier_m: float = 0.15  # sample residual (m) kept by each refit
    ground_local_m: float = 0.1  # a cell's lowest point within this of the plane is its local ground
    obstacle_min_height_m: float = 0.2  # points at least this far above the ground are obstacles
    obstacle_max_height_m: float = 2.3  # ... and at most this (heads up to ~2 m, plus plane error)
    # ---- static background (pass 1 over the recording)
    background_cell_m: float = 0.2  # fixed-frame grid of the occupancy ratio
    background_ratio: float = 0.5  # a cell occupied in at least this share of the scans that observed it is static
    background_min_observed: int = 5  # ... and observed at least this many times
    background_azimuth_bins: int = 1440  # polar bins for free space (rays pass through cells before the first return)
    background_dilate_cells: int = 1  # grow the static cells by this many cells before removing points
    # ---- clustering: connected components on a 2D occupancy raster
    cluster_cell_m: float = 0.1  # raster cell; 8-connected cells form one cluster
    cluster_min_points: int = 3  # smaller clusters are not reported at all
    # ---- the person test: "model" = the learned classifier over the clusters' shape features
    # (detect/cloud_features.py; is_person = score >= the model's threshold), "rules" = the thresholds below
    classifier: str = "model"
    # ---- the rules (classifier: rules; every threshold must pass for is_person)
    person_min_points: int = 5
    person_min_height_m: float = 0.9  # top of the cluster above ground (near people's heads are above the top ring)
    person_max_height_m: float = 2.2
    person_min_size_m: float = 0.1  # size = longest side of the cluster's rotated footprint (principal axes)
    person_max_size_m: float = 1.0
    person_max_width_m: float = 0.8  # the footprint's shorter side
    person_min_vertical_m: float = 0.3  # vertical extent of the cluster's points
    # person-height clusters longer than this are split into ~0.6 m parts (people side by side)
    split_size_m: float = 1.1
    # ---- the centroid of a body's visible side lies in front of its axis: move it away
    # from the sensor by this (m); ~pi/4 of a 0.25 m torso radius
    centre_offset_m: float = 0.15

    def validate(self) -> None:
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError("need 0 <= min_range_m < max_range_m")
        for name in ("ground_cell_m", "ground_inlier_m", "background_cell_m", "cluster_cell_m"):
            if getattr(self, name) <= 0:
                raise ValueError(f"{name} must be > 0")
        if self.ground_local_m < 0:
            raise ValueError("ground_local_m must be >= 0")
        if not 1 <= self.ground_fit_iterations <= 20:
            raise ValueError("ground_fit_iterations must be in 1..20")
        if not 0 <= self.obstacle_min_height_m < self.obstacle_max_height_m:
            raise ValueError("need 0 <= obstacle_min_height_m < obstacle_max_height_m")
        if not 0 < self.background_ratio <= 1:
            raise ValueError("background_ratio must be in (0, 1]")
        if self.background_min_observed < 1:
            raise ValueError("background_min_observed must be >= 1")
        if self.background_azimuth_bins < 8:
            raise ValueError("background_azimuth_bins must be >= 8")
        if self.background_dilate_cells < 0:
            raise ValueError("background_dilate_cells must be >= 0")
        if self.cluster_min_points < 1 or self.person_min_points < 1:
            raise ValueError("cluster_min_points and person_min_points must be >= 1")
        if not 0 <= self.person_min_height_m < self.person_max_height_m:
            raise ValueError("need 0 <= person_min_height_m < person_max_height_m")
        if not 0 <= self.person_min_size_m < self.person_max_size_m:
            raise ValueError("need 0 <= person_min_size_m < person_max_size_m")
        if self.person_max_width_m <= 0 or self.person_min_vertical_m < 0:
            raise ValueError("person_max_width_m must be > 0 and person_min_vertical_m >= 0")
        if self.split_size_m <= 0:
            raise ValueError("split_size_m must be > 0")
        if not 0 <= self.centre_offset_m < 1:
            raise ValueError("centre_offset_m must be in [0, 1)")
        if self.classifier not in ("model", "rules"):
            raise ValueError("classifier must be model or rules")


@dataclass(frozen=True)
class LaserDetectConfig:
    """2D laser scans -> leg segments -> person detections."""

    #: "model": segments scored by the learned leg classifier (``detect/model.py``; the packaged one
    #: unless ``detect.model_path`` names another); "rules": today's width/depth thresholds
    classifier: str = "model"
    segment_dist_m: float = 0.13  # model: consecutive returns farther apart than this start a new segment
    leg_threshold: float = 0.0  # model: a segment scoring at least this is a leg (0: the model's own threshold)
    occupancy: bool = True  # model: no leg where the occupancy map of the returns that are not legs is occupied
    occupancy_max_score: float = 0.1  # model: the map counts the returns of segments scoring below this
    occupancy_dilate_cells: int = 0  # model: grow the map's occupied cells by this many cells
    track_min_score: float = 0.5  # model: tracks scoring below this (or the leg threshold if lower) are dropped
    fill_gaps_s: float = 1.0  # a track's unseen scans between two detections at most this far apart get rows
    jump_m: float = 0.08  # a segment ends where consecutive ranges differ by more than this ...
    jump_ratio: float = 0.01  # ... plus this share of the range (beams spread with range)
    max_range_m: float = 15.0  # beyond, legs get < 3 beams at 0.25 deg
    min_points: int = 2  # beams in a leg segment (a far or half-hidden leg gets 2)
    leg_min_width_m: float = 0.02  # segment width (first to last point)
    leg_max_width_m: float = 0.3
    leg_max_depth_m: float = 0.15  # a leg is short in range too: range spread within the segment
    pair_max_m: float = 0.6  # two legs closer than this (centre to centre) are one person
    #: "scan_pairs": legs paired in each scan (above); "leg_tracks": legs tracked, leg tracks that move together
    #: paired into people (``detect/legs.py``, docs/detection.md "Both legs: leg tracks")
    people_from: str = "scan_pairs"
    single_leg_is_person: bool = True  # an unpaired leg (the other occluded) is a person detection, scored lower
    single_leg_weight: float = 0.5  # ... its score is its leg's times this (a pair's: its legs' mean)
    leg_centre_offset_m: float = 0.04  # move a leg's centroid away from the sensor (visible arc in front of its axis)
    background_cell_m: float = 0.15
    background_ratio: float = 0.5
    background_min_observed: int = 5
    background_dilate_cells: int = 1

    def validate(self) -> None:
        if self.classifier not in ("model", "rules"):
            raise ValueError("classifier must be 'model' or 'rules'")
        if self.people_from not in ("scan_pairs", "leg_tracks"):
            raise ValueError("people_from must be 'scan_pairs' or 'leg_tracks'")
        if not (math.isfinite(self.segment_dist_m) and self.segment_dist_m > 0):
            raise ValueError("segment_dist_m must be > 0")
        if not (math.isfinite(self.leg_threshold) and 0 <= self.leg_threshold <= 1):
            raise ValueError("leg_threshold must be in [0, 1] (0: the model's own)")
        for name in ("occupancy_max_score", "track_min_score", "single_leg_weight"):
            if not (math.isfinite(getattr(self, name)) and 0 <= getattr(self, name) <= 1):
                raise ValueError(f"{name} must be in [0, 1]")
        if self.occupancy_dilate_cells < 0 or not (math.isfinite(self.fill_gaps_s) and self.fill_gaps_s >= 0):
            raise ValueError("occupancy_dilate_cells and fill_gaps_s must be >= 0")
        if self.jump_m <= 0 or self.jump_ratio < 0:
            raise ValueError("jump_m must be > 0 and jump_ratio >= 0")
        if self.max_range_m <= 0:
            raise ValueError("max_range_m must be > 0")
        if self.min_points < 1:
            raise ValueError("min_points must be >= 1")
        if not 0 <= self.leg_min_width_m < self.leg_max_width_m:
            raise ValueError("need 0 <= leg_min_width_m < leg_max_width_m")
        if self.leg_max_depth_m <= 0 or self.pair_max_m <= 0:
            raise ValueError("leg_max_depth_m and pair_max_m must be > 0")
        if not 0 <= self.leg_centre_offset_m < 0.5:
            raise ValueError("leg_centre_offset_m must be in [0, 0.5)")
        if self.background_cell_m <= 0 or not 0 < self.background_ratio <= 1:
            raise ValueError("background_cell_m must be > 0 and background_ratio in (0, 1]")
        if self.background_min_observed < 1 or self.background_dilate_cells < 0:
            raise ValueError("background_min_observed must be >= 1 and background_dilate_cells >= 0")


@dataclass(frozen=True)
class TrackingConfig:
    """Detections -> tracks: constant-velocity Kalman filter, GNN assignment, RTS smoothing."""

    accel_sigma_mps2: float = 3.0  # process noise: white acceleration (m/s^2); people turn and dodge
    meas_sigma_m: float = 0.15  # measurement noise of a detection's x and y (m)
    init_speed_sigma_mps: float = 1.0  # velocity uncertainty of a new track
    gate_chi2: float = 9.21  # Mahalanobis gate (chi-square, 2 dof, 99 %)
    gate_max_m: float = 1.2  # and never farther than this (m)
    confirm_hits: int = 3  # a tentative track becomes a track after this many detections ...
    tentative_max_gap_s: float = 0.25  # ... with no gap longer than this (else it is dropped)
    max_coast_s: float = 1.0  # a confirmed track unseen for longer ends
    min_score: float = 0.0  # detections below this score are not used
    min_travel_m: float = 0.3  # tracks whose positions never spread further than this are dropped (static clutter)
    min_track_score: float = 0.0  # tracks whose detections' mean score is below this are dropped (2D: laser's own)
    smooth: bool = True  # Rauch-Tung-Striebel backward pass
    relink_max_gap_s: float = 5.0  # join a track ending and one starting within this ...
    relink_gate_m: float = 1.0  # ... when the first's constant-velocity prediction lies within this (+ growth) ...
    relink_gate_growth_mps: float = 0.5  # ... growing by this per second of gap
    relink_max_speed_mps: float = 2.5  # and the implied speed across the gap is at most this

    def validate(self) -> None:
        if self.accel_sigma_mps2 <= 0 or self.meas_sigma_m <= 0 or self.init_speed_sigma_mps <= 0:
            raise ValueError("accel_sigma_mps2, meas_sigma_m and init_speed_sigma_mps must be > 0")
        if self.gate_chi2 <= 0 or self.gate_max_m <= 0:
            raise ValueError("gate_chi2 and gate_max_m must be > 0")
        if self.confirm_hits < 1:
            raise ValueError("confirm_hits must be >= 1")
        if self.tentative_max_gap_s <= 0 or self.max_coast_s <= 0:
            raise ValueError("tentative_max_gap_s and max_coast_s must be > 0")
        if not (math.isfinite(self.min_track_score) and 0 <= self.min_track_score <= 1):
            raise ValueError("min_track_score must be in [0, 1]")
        if self.min_travel_m < 0 or self.relink_max_gap_s < 0:
            raise ValueError("min_travel_m and relink_max_gap_s must be >= 0")
        if self.relink_gate_m <= 0 or self.relink_gate_growth_mps < 0 or self.relink_max_speed_mps <= 0:
            raise ValueError("relink_gate_m and relink_max_speed_mps must be > 0, relink_gate_growth_mps >= 0")


@dataclass(frozen=True)
class DetectConfig:
    """People detection and tracking from raw LiDAR: one section per part."""

    cloud: CloudDetectConfig = CloudDetectConfig()
    laser: LaserDetectConfig = LaserDetectConfig()
    tracking: TrackingConfig = TrackingConfig()
    #: m: a track and a truth position farther apart than this never match when scoring (CLEAR-MOT's gate)
    score_gate_m: float = 0.5
    #: a detector model file (``fipp train-detector``) used instead of the packaged one of its feature set
    #: (2D leg segments or 3D clusters); "" = the packaged models
    model_path: str = ""

    def validate(self) -> None:
        if not (math.isfinite(self.score_gate_m) and self.score_gate_m > 0):
            raise ValueError("score_gate_m must be > 0")
        self.cloud.validate()
        self.laser.validate()
        self.tracking.validate()


#: the defaults, shared (frozen) as the default argument of the detect functions
DEFAULT_CONFIG = DetectConfig()
