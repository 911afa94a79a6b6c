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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import __version__
from ..config.simulate import SimulateConfig
from ..errors import BadInputError, UsageError
from ..recordings.pointcloud import array_to_cloud
from ..recordings.tables import read_table
from ..recordings.writers import RecordingWriter
from .crowd import CrowdState, ReplayCrowd, SocialForceCrowd
from .lidar import Lidar, World, capsule, cast, person_reflectivity
from .scenarios import Area, area_for, groups_for, robot_path_for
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
        tracks.append(Track(
            id=int(tid), age=float(age_l[i]), pos=Point(x=p[0], y=p[1], z=p[2]), vel=Vec(x=v[0], y=v[1], z=v[2]),
            pos_cov=np.ascontiguousarray(pc[i], dtype=np.float64), vel_cov=np.ascontiguousarray(vc[i], dtype=np.float64),
            associated=assoc,
        ))
    return T[TRACK_TYPE](header=w.header(ns, frame, seq), tracks=tracks)


def _to_frame(R: np.ndarray, origin: np.ndarray, out: TrackOutput) -> TrackOutput:
    """Express map-frame tracks in a frame with rotation ``R`` (3x3, frame->map) at ``origin``."""
    Rt = R.T
    return TrackOutput(
        out.ids, (out.pos - origin) @ R, out.vel @ R,
        Rt @ out.pos_cov @ R, Rt @ out.vel_cov @ R, out.age, out.gid,
        out.box_min, out.box_max, (out.centroid - origin) @ R,
    )


def _rot(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def _setup(cfg: SimulateConfig, times: np.ndarray, rng: np.random.Generator) -> tuple[Area, Any, Any]:
    """Area, robot path and crowd for the scenario."""
    if cfg.scenario == "replay":
        rp = cfg.replay
        if rp.trajectories is None or rp.table_format is None:
            raise UsageError("--scenario replay needs --trajectories FILE and --table-format "
                             "(eth-ucy, hermes, thor or csv)")
        tracks = read_table(rp.trajectories, rp.table_format, rp.dt_s)
        crowd: Any = ReplayCrowd(tracks, rp.start_s, times, rp.trajectories)
        x0, y0, x1, y1 = crowd.box
        m = rp.margin_m
        area = Area(x0 - m, y0 - m, x1 + m, y1 + m)
        robot = robot_path_for("replay", area, cfg.robot.motion, cfg.robot.speed_mps, crowd.box)
        return area, robot, crowd
    if cfg.replay.trajectories is not None:
        raise UsageError(f"--trajectories is only used by --scenario replay, not {cfg.scenario}")
    area = area_for(cfg.crowd)
    robot = robot_path_for(cfg.scenario, area, cfg.robot.motion, cfg.robot.speed_mps)
    crowd = SocialForceCrowd(cfg.crowd, area, groups_for(cfg.scenario, area, cfg.crowd), rng, robot.pose(0.0)[:2])
    return area, robot, crowd


def simulate(cfg: SimulateConfig, out: str | Path, progress: Progress | None = None) -> SimulateResult:
    """Simulate ``cfg`` and write the recording to ``out`` (atomically)."""
    cfg.validate()
    out = Path(out)
    if out.exists():
        raise BadInputError("output exists already; remove it or choose another path", out)
    n_frames = max(1, int(round(cfg.duration_s * cfg.rate_hz)))
    dt = 1.0 / cfg.rate_hz
    times = np.arange(n_frames) * dt
    crowd_rng, lidar_rng, track_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(cfg.seed).spawn(3))
    area, robot, crowd = _setup(cfg, times, crowd_rng)

    use_lidar = cfg.lidar.model != "none"
    cc = cfg.crowd
    body = capsule(cc.body_radius_m, cc.body_height_m)
    lidar = Lidar(cfg.lidar) if use_lidar else None
    world = World(area, cc.wall_height_m) if use_lidar else None
    cloud_rate = cfg.lidar.cloud_rate_hz or cfg.rate_hz
    cloud_every = max(1, int(round(cfg.rate_hz / cloud_rate)))
    tracker = Tracker(cfg.tracker)
    mount = np.array(cfg.robot.mount_xyz_m, dtype=np.float64)
    start_ns = int(round(cfg.start_time_s * 1e9))
    substeps = cc.substeps
    counts = {TOPIC_TF_STATIC: 0, TOPIC_CONFIG: 0, TOPIC_TF: 0, TOPIC_CLOUD: 0, TOPIC_TRUTH: 0, TOPIC_TRACKS: 0}
    seen_ids: set[int] = set()
    n_points = n_tracked = n_present = 0
    cfg_json = json.dumps({"fipp_version": __version__, "simulate": dataclasses.asdict(cfg)}, sort_keys=True)
    gt_z = 0.5 * cc.body_height_m

    with RecordingWriter(out, cfg.format) as w:
        w.write(TOPIC_CONFIG, STRING_TYPE, start_ns, w.types[STRING_TYPE](data=cfg_json))
        w.write(TOPIC_TF_STATIC, TF_TYPE, start_ns, _tf(w, start_ns, BASE, SENSOR, tuple(mount), 0.0))
        counts[TOPIC_CONFIG] += 1
        counts[TOPIC_TF_STATIC] += 1
        for k, t in enumerate(times):
            ns = start_ns + int(round(t * 1e9))
            bx, by, byaw = robot.pose(float(t))
            R = _rot(byaw)
            s_origin = np.array([bx, by, 0.0]) + R @ mount
            state: CrowdState = crowd.state_at(k) if isinstance(crowd, ReplayCrowd) else crowd.state()
            n_present += len(state.ids)
            seen_ids.update(state.ids.tolist())
            w.write(TOPIC_TF, TF_TYPE, ns, _tf(w, ns, MAP, BASE, (bx, by, 0.0), byaw))
            counts[TOPIC_TF] += 1
            # sensing
            out_R, out_o = (R, s_origin) if cfg.tracker.frame == SENSOR else (np.eye(3), np.zeros(3))
            if use_lidar:
                assert lidar is not None and world is not None
                key = tuple(np.round([s_origin[0], s_origin[1], s_origin[2], byaw], 9).tolist())
                hits = cast(world, body, s_origin.astype(np.float32), lidar.world_dirs(byaw), state.pos, key,
                            cfg.lidar.rings)
                scan = lidar.measure(hits, lidar_rng, person_reflectivity(state.ids))
                if k % cloud_every == 0:
                    cloud = array_to_cloud(w.types, w.header(ns, SENSOR, k), scan.points, scan.intensity)
                    w.write(TOPIC_CLOUD, CLOUD_TYPE, ns, cloud)
                    counts[TOPIC_CLOUD] += 1
                    n_points += len(scan.points)
                pts_map = scan.points.astype(np.float64) @ R.T + s_origin
                box_pts = pts_map if cfg.tracker.frame == MAP else scan.points.astype(np.float64)
                det: Detections = detect_from_hits(
                    state.ids, scan.person, pts_map, box_pts, cfg.tracker.min_hits, s_origin[:2],
                    cfg.tracker.detection_range_m, track_rng, cfg.tracker.position_noise_m)
            else:
                det = detect_without_sensor(state.ids, state.pos, gt_z, s_origin[:2],
                                            cfg.tracker.detection_range_m, track_rng, cfg.tracker.position_noise_m)
            tr = tracker.step(float(t), dt if k else 0.0, det)
            n_tracked += len(tr.ids)
            # ground truth, map frame
            m = len(state.ids)
            gpos = np.concatenate([state.pos, np.full((m, 1), gt_z)], -1)
            gvel = np.concatenate([state.vel, np.zeros((m, 1))], -1)
            zeros = np.zeros((m, 3, 3))
            w.write(TOPIC_TRUTH, TRACK_TYPE, ns, _track_array(
                w, ns, MAP, state.ids, gpos, gvel, zeros, zeros, float(t) - state.born, None, k))
            counts[TOPIC_TRUTH] += 1
            pub = _to_frame(out_R, out_o, tr)
            w.write(TOPIC_TRACKS, TRACK_TYPE, ns + int(round(cfg.tracker.latency_s * 1e9)), _track_array(
                w, ns, cfg.tracker.frame, pub.ids, pub.pos, pub.vel, pub.pos_cov, pub.vel_cov, pub.age,
                (pub.box_min, pub.box_max, pub.centroid), k))
            counts[TOPIC_TRACKS] += 1
            # advance the crowd to the next frame
            if isinstance(crowd, SocialForceCrowd):
                h = dt / substeps
                for j in range(substeps):
                    tj = float(t) + j * h
                    crowd.step(tj, h, robot.pose(tj)[:2])
            if progress is not None:
                progress(k + 1, n_frames)

    if not use_lidar:
        counts.pop(TOPIC_CLOUD)
    return SimulateResult(
        path=str(out), format=cfg.format, scenario=cfg.scenario, duration_s=float(n_frames * dt),
        frames=n_frames, clouds=counts.get(TOPIC_CLOUD, 0), messages=counts, pedestrians=len(seen_ids),
        mean_present=n_present / n_frames, mean_tracked=n_tracked / n_frames,
        mean_points_per_cloud=(n_points / counts[TOPIC_CLOUD]) if counts.get(TOPIC_CLOUD) else 0.0,
        size_bytes=_size(out), config=dataclasses.asdict(cfg),
    )
