"""Settings of ``fipp simulate``: crowd, robot, LiDAR, tracker and recording.

The crowd follows a social force model (Helbing & Molnar 1995, exponential form of
Helbing et al. 2000); the LiDAR is raycast with open3d; the tracker turns what the
LiDAR sees into ``hdl_people_tracking/TrackArray`` messages. ``docs/simulation.md``
explains every setting.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Scenario = Literal["chaotic", "single-flow", "double-flow", "intersection", "replay"]
SCENARIOS: tuple[str, ...] = ("chaotic", "single-flow", "double-flow", "intersection", "replay")
RecordingFormat = Literal["bag", "ros2", "ros2-sqlite3", "mcap", "mcap-ros1"]
#: static objects of person-like size that a naive people detector mistakes for people (``sim/clutter.py``)
CLUTTER_KINDS: tuple[str, ...] = ("pole", "bin", "table", "bush", "bicycle")


@dataclass(frozen=True)
class CrowdConfig:
    """The walled area and the social force model moving the generated pedestrians."""

    pedestrians: int = 40
    area_length_m: float = 30.0
    area_width_m: float = 20.0
    wall_height_m: float = 2.0
    body_height_m: float = 1.7
    body_radius_m: float = 0.25
    desired_speed_mps: float = 1.34
    desired_speed_std_mps: float = 0.26
    max_speed_factor: float = 1.3
    relaxation_s: float = 0.5
    person_strength_mps2: float = 2.1
    person_range_m: float = 0.3
    anisotropy: float = 0.35
    contact_stiffness_ps2: float = 50.0
    wall_strength_mps2: float = 10.0
    wall_range_m: float = 0.2
    robot_strength_mps2: float = 5.0
    robot_radius_m: float = 0.35
    noise_mps2: float = 0.3
    lane_width_m: float = 6.0
    substeps: int = 2

    def validate(self) -> None:
        if self.pedestrians < 1:
            raise ValueError("pedestrians must be >= 1")
        if self.area_length_m < 4 or self.area_width_m < 4:
            raise ValueError("area_length_m and area_width_m must be >= 4")
        if not 0 < self.body_radius_m < 1 or not 0.5 < self.body_height_m < 2.5:
            raise ValueError("body_radius_m must be in (0, 1) and body_height_m in (0.5, 2.5)")
        if self.desired_speed_mps <= 0 or self.desired_speed_std_mps < 0:
            raise ValueError("desired_speed_mps must be > 0 and desired_speed_std_mps >= 0")
        if self.max_speed_factor < 1:
            raise ValueError("max_speed_factor must be >= 1")
        if self.relaxation_s <= 0 or self.person_range_m <= 0 or self.wall_range_m <= 0:
            raise ValueError("relaxation_s, person_range_m and wall_range_m must be > 0")
        if not 0 <= self.anisotropy <= 1:
            raise ValueError("anisotropy must be in [0, 1]")
        if min(self.person_strength_mps2, self.wall_strength_mps2, self.robot_strength_mps2,
               self.contact_stiffness_ps2, self.noise_mps2) < 0:
            raise ValueError("strengths, contact_stiffness_ps2 and noise_mps2 must be >= 0")
        if self.lane_width_m <= 0 or self.lane_width_m > min(self.area_length_m, self.area_width_m):
            raise ValueError("lane_width_m must be > 0 and fit in the area")
        if not 1 <= self.substeps <= 20:
            raise ValueError("substeps must be in 1..20")


@dataclass(frozen=True)
class RobotConfig:
    """Where the robot carrying the LiDAR stands or drives."""

    motion: Literal["static", "moving"] = "static"
    speed_mps: float = 0.6
    mount_xyz_m: tuple[float, float, float] = (0.05, 0.0, 1.0)

    def validate(self) -> None:
        if not 0 < self.speed_mps <= 3:
            raise ValueError("speed_mps must be in (0, 3]")
        if not 0.2 <= self.mount_xyz_m[2] <= 3:
            raise ValueError("mount_xyz_m height must be in [0.2, 3]")


@dataclass(frozen=True)
class LidarConfig:
    """A spinning multi-ring LiDAR; the defaults are a Velodyne VLP-16."""

    model: Literal["vlp16", "none"] = "vlp16"
    rings: int = 16
    min_elevation_deg: float = -15.0
    max_elevation_deg: float = 15.0
    azimuth_step_deg: float = 0.2
    min_range_m: float = 0.4
    max_range_m: float = 100.0
    range_noise_m: float = 0.03
    range_resolution_m: float = 0.002
    dropout: float = 0.02
    cloud_rate_hz: float | None = None

    def validate(self) -> None:
        if not 1 <= self.rings <= 256:
            raise ValueError("rings must be in 1..256")
        if not -90 < self.min_elevation_deg <= self.max_elevation_deg < 90:
            raise ValueError("elevations must satisfy -90 < min_elevation_deg <= max_elevation_deg < 90")
        if self.rings > 1 and self.min_elevation_deg == self.max_elevation_deg:
            raise ValueError("several rings need min_elevation_deg < max_elevation_deg")
        if not 0.01 <= self.azimuth_step_deg <= 10:
            raise ValueError("azimuth_step_deg must be in [0.01, 10]")
        if not 0 <= self.min_range_m < self.max_range_m:
            raise ValueError("need 0 <= min_range_m < max_range_m")
        if self.range_noise_m < 0 or self.range_resolution_m < 0:
            raise ValueError("range_noise_m and range_resolution_m must be >= 0")
        if not 0 <= self.dropout < 1:
            raise ValueError("dropout must be in [0, 1)")
        if self.cloud_rate_hz is not None and self.cloud_rate_hz <= 0:
            raise ValueError("cloud_rate_hz must be > 0")


@dataclass(frozen=True)
class TrackerConfig:
    """How the simulated people tracker turns LiDAR hits into tracks."""

    #: write the tracker's output topic; false makes a raw-LiDAR recording (clouds, tf and ground truth only),
    #: whose people ``fipp ingest`` detects itself (docs/detection.md)
    output: bool = True
    frame: Literal["velodyne", "map"] = "velodyne"
    min_hits: int = 10
    confirm_frames: int = 3
    max_missed_s: float = 1.0
    position_noise_m: float = 0.05
    process_noise_mps2: float = 1.0
    detection_range_m: float = 30.0
    association: Literal["nearest", "identity"] = "nearest"
    gate_m: float = 1.0
    latency_s: float = 0.03

    def validate(self) -> None:
        if self.min_hits < 1:
            raise ValueError("min_hits must be >= 1")
        if self.confirm_frames < 1:
            raise ValueError("confirm_frames must be >= 1")
        if self.max_missed_s < 0 or self.position_noise_m < 0 or self.process_noise_mps2 <= 0:
            raise ValueError("max_missed_s, position_noise_m must be >= 0 and process_noise_mps2 > 0")
        if self.detection_range_m <= 0:
            raise ValueError("detection_range_m must be > 0")
        if self.gate_m <= 0:
            raise ValueError("gate_m must be > 0")
        if self.latency_s < 0:
            raise ValueError("latency_s must be >= 0")


@dataclass(frozen=True)
class ReplayConfig:
    """The ``replay`` scenario: pedestrians move along a real trajectory table."""

    trajectories: str | None = None
    table_format: Literal["eth-ucy", "hermes", "thor", "csv"] | None = None
    dt_s: float | None = None
    start_s: float = 0.0
    margin_m: float = 3.0

    def validate(self) -> None:
        if self.dt_s is not None and self.dt_s <= 0:
            raise ValueError("dt_s must be > 0")
        if self.start_s < 0:
            raise ValueError("start_s must be >= 0")
        if self.margin_m < 1:
            raise ValueError("margin_m must be >= 1 (the robot drives inside the margin)")


@dataclass(frozen=True)
class ClutterConfig:
    """Static clutter of person size (poles, bins, tables, bushes, parked bicycles), raycast like the
    walls and never in the ground truth; the generated crowds walk around it."""

    count: int = 0  # objects placed (0 = none, as before)
    kinds: tuple[str, ...] = CLUTTER_KINDS  # drawn round robin, in this order
    min_gap_m: float = 1.2  # m: free space between objects, and from the robot's stand and route

    def validate(self) -> None:
        if not 0 <= self.count <= 200:
            raise ValueError("clutter.count must be in 0..200")
        if not self.kinds or any(k not in CLUTTER_KINDS for k in self.kinds):
            raise ValueError(f"clutter.kinds must be a non-empty list of {', '.join(CLUTTER_KINDS)}")
        if not 0.5 <= self.min_gap_m <= 5:
            raise ValueError("clutter.min_gap_m must be in [0.5, 5]")


@dataclass(frozen=True)
class SimulateConfig:
    """Settings for making a simulated crowd recording."""

    scenario: Scenario = "single-flow"
    duration_s: float = 30.0
    rate_hz: float = 10.0
    seed: int = 0
    format: RecordingFormat = "bag"
    start_time_s: float = 1_700_000_000.0
    crowd: CrowdConfig = CrowdConfig()
    robot: RobotConfig = RobotConfig()
    lidar: LidarConfig = LidarConfig()
    tracker: TrackerConfig = TrackerConfig()
    replay: ReplayConfig = ReplayConfig()
    clutter: ClutterConfig = ClutterConfig()

    def validate(self) -> None:
        """Raise ValueError on a setting out of range or settings that contradict."""
        if not 0 < self.duration_s <= 3600:
            raise ValueError("duration_s must be in (0, 3600]")
        if not 0.5 <= self.rate_hz <= 100:
            raise ValueError("rate_hz must be in [0.5, 100]")
        if self.seed < 0:
            raise ValueError("seed must be >= 0")
        if self.start_time_s < 0:
            raise ValueError("start_time_s must be >= 0")
        if self.tracker.latency_s >= 1.0 / self.rate_hz:
            raise ValueError("tracker.latency_s must be shorter than one frame (1 / rate_hz)")
        if self.lidar.cloud_rate_hz is not None and self.lidar.cloud_rate_hz > self.rate_hz:
            raise ValueError("lidar.cloud_rate_hz must be <= rate_hz (clouds are a subset of the frames)")
        if self.clutter.count and self.scenario == "replay":
            raise ValueError("clutter is for the generated scenarios: replayed pedestrians cannot walk around it")
        for part in (self.crowd, self.robot, self.lidar, self.tracker, self.replay, self.clutter):
            part.validate()
