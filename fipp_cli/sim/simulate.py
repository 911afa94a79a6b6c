"""Scenario + sensor -> recording: the ``fipp simulate`` stage.

Per frame (``rate_hz``), in this order and with these log times:

==================================  =========================================  ===========
topic                               type                                       log time
==================================  =========================================  ===========
``/tf``                             ``tf2_msgs/msg/TFMessage`` map->base_link  stamp
``/velodyne_points``                ``sensor_msgs/msg/PointCloud2`` (velodyne) stamp
``/fipp/ground_truth``              ``hdl_people_tracking/msg/TrackArray`` map stamp
``/hdl_people_tracking_nodelet/     ``hdl_people_tracking/msg/TrackArray``     stamp +
tracks``                            (``tracker.frame``, default velodyne)      latency_s
==================================  =========================================  ===========

plus, once at the start, ``/tf_static`` (base_link->velodyne) and ``/fipp/config``
(``std_msgs/msg/String``: the effective configuration as JSON). Clouds are published on
every ``rate_hz / cloud_rate_hz``-th frame; the tracker sees every frame's scan.

Track velocities are the velocity over the ground (map frame) expressed in the axes of
the message's frame, so transforming a track into ``map`` rotates its velocity by the
frame's rotation (no robot-motion term). Random streams for crowd, LiDAR and tracker
are split from ``seed``, so the same configuration gives the same messages.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import __version__
from ..config.simulate import SimulateConfig
from ..errors import BadInputError, UsageError
from ..recordings.pointcloud import array_to_cloud
from ..recordings.tables import read_table
from ..recordings.writers import RecordingWriter
from .clutter import ClutterObject, clutter_mesh, obstacle_circles, place_clutter
from .crowd import CrowdState, ReplayCrowd, SocialForceCrowd
from .lidar import BodyTemplate, Lidar, Scan, World, capsule, cast, person_reflectivity
from .scenarios import Area, RobotPath, area_for, groups_for, robot_path_for
from .tracker import Detections, Tracker, TrackOutput, detect_from_hits, detect_without_sensor

TOPIC_CLOUD = "/velodyne_points"
TOPIC_TRACKS = "/hdl_people_tracking_nodelet/tracks"
TOPIC_TRUTH = "/fipp/ground_truth"
TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"
TOPIC_CONFIG = "/fipp/config"
TRACK_TYPE = "hdl_people_tracking/msg/TrackArray"
CLOUD_TYPE = "sensor_msgs/msg/PointCloud2"
TF_TYPE = "tf2_msgs/msg/TFMessage"
STRING_TYPE = "std_msgs/msg/String"
MAP, BASE, SENSOR = "map", "base_link", "velodyne"

Progress = Callable[[int, int], None]


@dataclass
class SimulateResult:
    """What was written, for the CLI summary."""

    path: str
    format: str
    scenario: str
    duration_s: float
    frames: int
    clouds: int
    messages: dict[str, int]
    pedestrians: int
    mean_present: float
    mean_tracked: float
    mean_points_per_cloud: float
    size_bytes: int
    config: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (the ``--json`` summary)."""
        return dataclasses.asdict(self)


def _yaw_quat(types: Any, yaw: float) -> Any:
    return types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2)))


def _tf(w: RecordingWriter, ns: int, parent: str, child: str, xyz: tuple[float, float, float], yaw: float) -> Any:
    T = w.types
    ts = T["geometry_msgs/msg/TransformStamped"](
        header=w.header(ns, parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2])),
            rotation=_yaw_quat(T, yaw),
        ),
    )
    return T[TF_TYPE](transforms=[ts])


def _track_array(w: RecordingWriter, ns: int, frame: str, ids: np.ndarray, pos: np.ndarray, vel: np.ndarray,
                 pos_cov: np.ndarray, vel_cov: np.ndarray, age: np.ndarray,
                 boxes: tuple[np.ndarray, np.ndarray, np.ndarray] | None, seq: int) -> Any:
    """One TrackArray (a Python loop per track: message objects cannot be vectorised)."""
    T = w.types
    Point, Vec = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Vector3"]
    Track, Cluster = T["hdl_people_tracking/msg/Track"], T["hdl_people_tracking/msg/Cluster"]
    pos_l, vel_l, age_l = pos.tolist(), vel.tolist(), age.tolist()
    pc, vc = pos_cov.reshape(-1, 9), vel_cov.reshape(-1, 9)
    tracks = []
    for i, tid in enumerate(ids.tolist()):
        assoc = []
        if boxes is not None and np.isfinite(boxes[0][i]).all():
            lo, hi, c = boxes[0][i].tolist(), boxes[1][i].tolist(), boxes[2][i].tolist()
            assoc = [Cluster(
                is_human=True, min_pt=Point(x=lo[0], y=lo[1], z=lo[2]), max_pt=Point(x=hi[0], y=hi[1], z=hi[2]),
                size=Vec(x=hi[0] - lo[0], y=hi[1] - lo[1], z=hi[2] - lo[2]), centroid=Point(x=c[0], y=c[1], z=c[2]),
            )]
        p, v = pos_l[i], vel_l[i]
        tracks.append(
            Track(
                id=int(tid),
                age=float(age_l[i]),
                pos=Point(x=p[0], y=p[1], z=p[2]),
                vel=Vec(x=v[0], y=v[1], z=v[2]),
                pos_cov=np.ascontiguousarray(pc[i], dtype=np.float64),
                vel_cov=np.ascontiguousarray(vc[i], dtype=np.float64),
                associated=assoc,
            )
        )
    return T[TRACK_TYPE](header=w.header(ns, frame, seq), tracks=tracks)


def _to_frame(R: np.ndarray, origin: np.ndarray, out: TrackOutput) -> TrackOutput:
    """Express map-frame tracks in a frame with rotation ``R`` (3x3, frame->map) at ``origin``."""
    Rt = R.T
    return TrackOutput(
        out.ids,
        (out.pos - origin) @ R,
        out.vel @ R,
        Rt @ out.pos_cov @ R,
        Rt @ out.vel_cov @ R,
        out.age,
        out.gid,
        out.box_min,
        out.box_max,
        (out.centroid - origin) @ R,
    )


def _rot(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def _setup(cfg: SimulateConfig, times: np.ndarray, rng: np.random.Generator,
           clutter_rng: np.random.Generator | None = None) -> tuple[Area, Any, Any, list[ClutterObject]]:
    """Area, robot path, crowd and static clutter for the scenario (clutter from its own stream)."""
    if cfg.scenario == "replay":
        rp = cfg.replay
        if rp.trajectories is None or rp.table_format is None:
            raise UsageError(
                "--scenario replay needs --trajectories FILE and --table-format (eth-ucy, hermes, thor or csv)"
            )
        tracks = read_table(rp.trajectories, rp.table_format, rp.dt_s)
        crowd: Any = ReplayCrowd(tracks, rp.start_s, times, rp.trajectories)
        x0, y0, x1, y1 = crowd.box
        m = rp.margin_m
        area = Area(x0 - m, y0 - m, x1 + m, y1 + m)
        robot = robot_path_for("replay", area, cfg.robot.motion, cfg.robot.speed_mps, crowd.box)
        return area, robot, crowd, []
    if cfg.replay.trajectories is not None:
        raise UsageError(f"--trajectories is only used by --scenario replay, not {cfg.scenario}")
    area = area_for(cfg.crowd)
    robot = robot_path_for(cfg.scenario, area, cfg.robot.motion, cfg.robot.speed_mps)
    objects: list[ClutterObject] = []
    if cfg.clutter.count:
        objects = place_clutter(cfg.clutter, area, robot, clutter_rng or np.random.default_rng(cfg.seed))
    crowd = SocialForceCrowd(cfg.crowd, area, groups_for(cfg.scenario, area, cfg.crowd), rng, robot.pose(0.0)[:2],
                             obstacle_circles(objects) if objects else None)
    return area, robot, crowd, objects


@dataclass(frozen=True)
class _Clock:
    """The frames of the recording: their times from 0 (s), spacing and the first stamp (ns)."""

    times: NDArray[np.float64]
    dt: float
    start_ns: int

    @classmethod
    def of(cls, cfg: SimulateConfig) -> _Clock:
        n_frames = max(1, int(round(cfg.duration_s * cfg.rate_hz)))
        dt = 1.0 / cfg.rate_hz
        times: NDArray[np.float64] = np.arange(n_frames, dtype=np.float64) * dt
        return cls(times, dt, int(round(cfg.start_time_s * 1e9)))

    @property
    def n_frames(self) -> int:
        return len(self.times)

    def stamp_ns(self, t: float) -> int:
        """The stamp of the frame at ``t`` (s from the start)."""
        return self.start_ns + int(round(t * 1e9))


@dataclass(frozen=True)
class _Rig:
    """The robot's sensors: the LiDAR and the world it sees (None with ``lidar.model: none``),
    the tracker, where the sensor sits on the robot, and the random streams of LiDAR and tracker."""

    body: BodyTemplate
    lidar: Lidar | None
    world: World | None
    cloud_every: int  # a cloud is published every this many frames
    tracker: Tracker
    mount: NDArray[np.float64]  # sensor position in base_link (m)
    lidar_rng: np.random.Generator
    track_rng: np.random.Generator

    @classmethod
    def of(
        cls, cfg: SimulateConfig, area: Area, lidar_rng: np.random.Generator, track_rng: np.random.Generator,
        clutter: list[ClutterObject] | None = None,
    ) -> _Rig:
        use_lidar = cfg.lidar.model != "none"
        crowd = cfg.crowd
        body = capsule(crowd.body_radius_m, crowd.body_height_m)
        lidar = Lidar(cfg.lidar) if use_lidar else None
        mesh = clutter_mesh(clutter) if clutter else None
        world = World(area, crowd.wall_height_m, mesh) if use_lidar else None
        cloud_rate = cfg.lidar.cloud_rate_hz or cfg.rate_hz
        cloud_every = max(1, int(round(cfg.rate_hz / cloud_rate)))
        return cls(
            body,
            lidar,
            world,
            cloud_every,
            Tracker(cfg.tracker),
            np.array(cfg.robot.mount_xyz_m, dtype=np.float64),
            lidar_rng,
            track_rng,
        )


@dataclass(frozen=True)
class _Pose:
    """The robot at one frame: base_link in map and the sensor's origin in map."""

    x: float
    y: float
    yaw: float
    rotation: NDArray[np.float64]  # 3x3, base_link (and sensor) -> map
    sensor_origin: NDArray[np.float64]  # (3,)

    @classmethod
    def at(cls, robot: RobotPath, t: float, mount: NDArray[np.float64]) -> _Pose:
        x, y, yaw = robot.pose(t)
        rotation = _rot(yaw)
        return cls(x, y, yaw, rotation, np.array([x, y, 0.0]) + rotation @ mount)


@dataclass
class _Tally:
    """Messages written per topic, and what the summary averages over frames."""

    messages: dict[str, int] = field(
        default_factory=lambda: {
            TOPIC_TF_STATIC: 0,
            TOPIC_CONFIG: 0,
            TOPIC_TF: 0,
            TOPIC_CLOUD: 0,
            TOPIC_TRUTH: 0,
            TOPIC_TRACKS: 0,
        }
    )
    pedestrians: set[int] = field(default_factory=set)
    present: int = 0
    tracked: int = 0
    cloud_points: int = 0

    def write(self, w: RecordingWriter, topic: str, msgtype: str, log_ns: int, msg: Any) -> None:
        """Write one message and count it."""
        w.write(topic, msgtype, log_ns, msg)
        self.messages[topic] += 1


def simulate(cfg: SimulateConfig, out: str | Path, progress: Progress | None = None) -> SimulateResult:
    """Simulate ``cfg`` and write the recording to ``out`` (atomically)."""
    cfg.validate()
    out = Path(out)
    if out.exists():
        raise BadInputError("output exists already; remove it or choose another path", out)
    clock = _Clock.of(cfg)
    crowd_rng, lidar_rng, track_rng, clutter_rng = _streams(cfg.seed)
    area, robot, crowd, objects = _setup(cfg, clock.times, crowd_rng, clutter_rng)
    rig = _Rig.of(cfg, area, lidar_rng, track_rng, objects)
    tally = _Tally()
    with RecordingWriter(out, cfg.format) as w:
        _write_preamble(w, cfg, clock.start_ns, rig.mount, tally)
        for frame, t in enumerate(clock.times):
            state = _crowd_state(crowd, frame)
            _write_frame(w, cfg, rig, robot, state, frame, float(t), clock, tally)
            _advance_crowd(crowd, robot, float(t), clock.dt, cfg.crowd.substeps)
            if progress is not None:
                progress(frame + 1, clock.n_frames)
    return _result(cfg, out, clock, rig, tally)


def _streams(seed: int) -> tuple[np.random.Generator, ...]:
    """Crowd, LiDAR, tracker and clutter streams split from ``seed`` (the first three as before
    clutter existed: ``SeedSequence.spawn`` children depend on their index only)."""
    return tuple(np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))


@dataclass(frozen=True)
class SensedFrame:
    """One frame of ``sensed_frames``: the cloud in map (float32, the points a recording's cloud
    holds, put through the sensor's pose), the sensor's pose in map and the true pedestrians."""

    t: float
    points: NDArray[np.float32]  # (n, 3) map
    sensor_pose: tuple[float, float, float, float]  # x, y, z, yaw in map
    ids: NDArray[np.int64]
    xy: NDArray[np.float64]  # (p, 2) map


def sensed_frames(cfg: SimulateConfig) -> tuple[list[SensedFrame], list[ClutterObject]]:
    """The clouds and the ground truth ``simulate`` would write for ``cfg`` (same streams, same
    frames), without writing a recording or running the tracker: for training and tests."""
    cfg.validate()
    if cfg.lidar.model == "none":
        raise UsageError("sensed_frames needs a LiDAR (lidar.model vlp16)")
    clock = _Clock.of(cfg)
    crowd_rng, lidar_rng, track_rng, clutter_rng = _streams(cfg.seed)
    area, robot, crowd, objects = _setup(cfg, clock.times, crowd_rng, clutter_rng)
    rig = _Rig.of(cfg, area, lidar_rng, track_rng, objects)
    assert rig.lidar is not None and rig.world is not None
    frames = []
    for frame, t in enumerate(clock.times):
        state = _crowd_state(crowd, frame)
        pose = _Pose.at(robot, float(t), rig.mount)
        scan = _scan(rig.lidar, rig.world, rig.body, pose, state, cfg.lidar.rings, rig.lidar_rng)
        if frame % rig.cloud_every == 0:
            pts = (scan.points.astype(np.float64) @ pose.rotation.T + pose.sensor_origin).astype(np.float32)
            o = pose.sensor_origin
            frames.append(SensedFrame(float(t), pts, (float(o[0]), float(o[1]), float(o[2]), pose.yaw),
                                      state.ids.copy(), state.pos.copy()))
        _advance_crowd(crowd, robot, float(t), clock.dt, cfg.crowd.substeps)
    return frames, objects


def _write_preamble(
    w: RecordingWriter, cfg: SimulateConfig, start_ns: int, mount: NDArray[np.float64], tally: _Tally
) -> None:
    """What is written once at the start: the effective configuration and base_link->velodyne."""
    settings = dataclasses.asdict(cfg)
    if not cfg.clutter.count:  # recorded only when used: recordings without clutter stay as they were
        settings.pop("clutter")
    cfg_json = json.dumps({"fipp_version": __version__, "simulate": settings}, sort_keys=True)
    tally.write(w, TOPIC_CONFIG, STRING_TYPE, start_ns, w.types[STRING_TYPE](data=cfg_json))
    tally.write(w, TOPIC_TF_STATIC, TF_TYPE, start_ns, _tf(w, start_ns, BASE, SENSOR, tuple(mount), 0.0))


def _crowd_state(crowd: SocialForceCrowd | ReplayCrowd, frame: int) -> CrowdState:
    """The pedestrians present at ``frame``: replayed ones by frame, simulated ones as they are now."""
    return crowd.state_at(frame) if isinstance(crowd, ReplayCrowd) else crowd.state()


def _write_frame(
    w: RecordingWriter,
    cfg: SimulateConfig,
    rig: _Rig,
    robot: RobotPath,
    state: CrowdState,
    frame: int,
    t: float,
    clock: _Clock,
    tally: _Tally,
) -> None:
    """One frame's messages: the robot's tf, the cloud (on cloud frames), the ground truth
    and the tracker's output (published ``latency_s`` late)."""
    ns = clock.stamp_ns(t)
    pose = _Pose.at(robot, t, rig.mount)
    tally.present += len(state.ids)
    tally.pedestrians.update(state.ids.tolist())
    tally.write(w, TOPIC_TF, TF_TYPE, ns, _tf(w, ns, MAP, BASE, (pose.x, pose.y, 0.0), pose.yaw))
    detections = _sense(w, cfg, rig, pose, state, frame, ns, tally)
    tracks = rig.tracker.step(t, clock.dt if frame else 0.0, detections)
    tally.tracked += len(tracks.ids)
    tally.write(w, TOPIC_TRUTH, TRACK_TYPE, ns, _ground_truth(w, ns, state, 0.5 * cfg.crowd.body_height_m, t, frame))
    if not cfg.tracker.output:  # a raw-LiDAR recording: no tracker output
        return
    if cfg.tracker.frame == SENSOR:
        published = _to_frame(pose.rotation, pose.sensor_origin, tracks)
    else:
        published = _to_frame(np.eye(3), np.zeros(3), tracks)
    tally.write(
        w,
        TOPIC_TRACKS,
        TRACK_TYPE,
        ns + int(round(cfg.tracker.latency_s * 1e9)),
        _track_array(
            w,
            ns,
            cfg.tracker.frame,
            published.ids,
            published.pos,
            published.vel,
            published.pos_cov,
            published.vel_cov,
            published.age,
            (published.box_min, published.box_max, published.centroid),
            frame,
        ),
    )


def _sense(
    w: RecordingWriter,
    cfg: SimulateConfig,
    rig: _Rig,
    pose: _Pose,
    state: CrowdState,
    frame: int,
    ns: int,
    tally: _Tally,
) -> Detections:
    """The tracker's detections of this frame: from the LiDAR returns on each person (the
    cloud written on cloud frames), or from the true positions in range without a LiDAR."""
    tcfg = cfg.tracker
    origin = pose.sensor_origin
    if rig.lidar is None or rig.world is None:
        return detect_without_sensor(
            state.ids,
            state.pos,
            0.5 * cfg.crowd.body_height_m,
            origin[:2],
            tcfg.detection_range_m,
            rig.track_rng,
            tcfg.position_noise_m,
        )
    scan = _scan(rig.lidar, rig.world, rig.body, pose, state, cfg.lidar.rings, rig.lidar_rng)
    if frame % rig.cloud_every == 0:
        cloud = array_to_cloud(w.types, w.header(ns, SENSOR, frame), scan.points, scan.intensity)
        tally.write(w, TOPIC_CLOUD, CLOUD_TYPE, ns, cloud)
        tally.cloud_points += len(scan.points)
    points_map = scan.points.astype(np.float64) @ pose.rotation.T + origin
    box_points = points_map if tcfg.frame == MAP else scan.points.astype(np.float64)
    return detect_from_hits(
        state.ids,
        scan.person,
        points_map,
        box_points,
        tcfg.min_hits,
        origin[:2],
        tcfg.detection_range_m,
        rig.track_rng,
        tcfg.position_noise_m,
    )


def _scan(
    lidar: Lidar, world: World, body: BodyTemplate, pose: _Pose, state: CrowdState, rings: int, rng: np.random.Generator
) -> Scan:
    """One revolution from the sensor's pose through the walls and the pedestrians (sensor frame)."""
    origin = pose.sensor_origin
    # the cast's cache key: the sensor pose, rounded so equal poses share their static rays
    key = tuple(np.round([origin[0], origin[1], origin[2], pose.yaw], 9).tolist())
    hits = cast(world, body, origin.astype(np.float32), lidar.world_dirs(pose.yaw), state.pos, key, rings)
    return lidar.measure(hits, rng, person_reflectivity(state.ids))


def _ground_truth(w: RecordingWriter, ns: int, state: CrowdState, z: float, t: float, frame: int) -> Any:
    """The true pedestrians as a TrackArray in map (at height ``z``, no covariance, no cluster)."""
    n = len(state.ids)
    pos = np.concatenate([state.pos, np.full((n, 1), z)], -1)
    vel = np.concatenate([state.vel, np.zeros((n, 1))], -1)
    zeros = np.zeros((n, 3, 3))
    return _track_array(w, ns, MAP, state.ids, pos, vel, zeros, zeros, t - state.born, None, frame)


def _advance_crowd(crowd: SocialForceCrowd | ReplayCrowd, robot: RobotPath, t: float, dt: float, substeps: int) -> None:
    """Move a simulated crowd to the next frame in ``substeps`` steps (a replay needs none)."""
    if not isinstance(crowd, SocialForceCrowd):
        return
    step_s = dt / substeps
    for step in range(substeps):
        step_t = t + step * step_s
        crowd.step(step_t, step_s, robot.pose(step_t)[:2])


def _result(cfg: SimulateConfig, out: Path, clock: _Clock, rig: _Rig, tally: _Tally) -> SimulateResult:
    """The summary of what was written (the cloud topic counted only when there is a LiDAR)."""
    counts = dict(tally.messages)
    if rig.lidar is None:
        counts.pop(TOPIC_CLOUD)
    n_frames = clock.n_frames
    return SimulateResult(
        path=str(out),
        format=cfg.format,
        scenario=cfg.scenario,
        duration_s=float(n_frames * clock.dt),
        frames=n_frames,
        clouds=counts.get(TOPIC_CLOUD, 0),
        messages=counts,
        pedestrians=len(tally.pedestrians),
        mean_present=tally.present / n_frames,
        mean_tracked=tally.tracked / n_frames,
        mean_points_per_cloud=(tally.cloud_points / counts[TOPIC_CLOUD]) if counts.get(TOPIC_CLOUD) else 0.0,
        size_bytes=_size(out),
        config=dataclasses.asdict(cfg),
    )
