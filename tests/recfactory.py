"""Tiny synthetic recordings with known ground truth, in every container fipp reads.

A robot drives along +x at ``robot_speed`` m/s in ``map``; the LiDAR frame ``velodyne``
sits 0.5 m above ``base_link``. Three people walk straight lines at known velocities;
a wall segment stands at x in [6, 7], y = 4. Tracks are published in ``tracks_frame``,
with velocities over the ground (or, ``relative_velocity``, relative to that frame).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fipp_cli.recordings.pointcloud import array_to_cloud
from fipp_cli.recordings.writers import RecordingWriter

T0 = 1_700_000_000_000_000_000
PEOPLE_P0 = np.array([[2.0, -3.0], [8.0, 2.0], [-2.0, 1.0]])
PEOPLE_V = np.array([[0.0, 1.0], [-1.0, 0.0], [0.8, 0.6]])
MOUNT_Z = 0.5
WALL = ((6.0, 7.0), 4.0)


@dataclass(frozen=True)
class Truth:
    stamps_s: np.ndarray
    people_xy: np.ndarray  # (frames, people, 2) in map
    people_v: np.ndarray  # (people, 2) in map
    robot_x: np.ndarray  # (frames,)


def robot_x(t: np.ndarray, speed: float) -> np.ndarray:
    return speed * t


def make_recording(path: Path, fmt: str = "bag", *, track_type: str = "hdl", tracks_frame: str = "velodyne",
                   tf: str = "tf", clouds: bool = True, frames: int = 20, rate: float = 10.0,
                   robot_speed: float = 0.5, with_velocity: bool = True, extra_track_topic: bool = False,
                   relative_velocity: bool = False) -> Truth:
    """Write a recording at ``path`` and return the ground truth."""
    ts = np.arange(frames) / rate
    rx = robot_x(ts, robot_speed)
    people = PEOPLE_P0[None] + ts[:, None, None] * PEOPLE_V[None]
    with RecordingWriter(path, fmt) as w:  # type: ignore[arg-type]
        T = w.types
        P = T["geometry_msgs/msg/Point"]
        V3 = T["geometry_msgs/msg/Vector3"]
        Q = T["geometry_msgs/msg/Quaternion"]

        def tf_msg(parent: str, child: str, ns: int, xyz) -> object:
            tr = T["geometry_msgs/msg/Transform"](
                translation=V3(x=xyz[0], y=xyz[1], z=xyz[2]), rotation=Q(x=0, y=0, z=0, w=1)
            )
            ts_ = T["geometry_msgs/msg/TransformStamped"](
                header=w.header(ns, parent), child_frame_id=child, transform=tr
            )
            return T["tf2_msgs/msg/TFMessage"](transforms=[ts_])

        if tf == "tf":
            w.write("/tf_static", "tf2_msgs/msg/TFMessage", T0, tf_msg("base_link", "velodyne", T0, (0, 0, MOUNT_Z)))
        for k, t in enumerate(ts):
            ns = T0 + int(round(t * 1e9))
            if tf == "tf":
                w.write("/tf", "tf2_msgs/msg/TFMessage", ns, tf_msg("map", "base_link", ns, (rx[k], 0, 0)))
            elif tf == "odom":
                pose = T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=P(x=rx[k], y=0, z=MOUNT_Z), orientation=Q(x=0, y=0, z=0, w=1)
                    ),
                    covariance=np.zeros(36),
                )
                tw = T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](linear=V3(x=robot_speed, y=0, z=0), angular=V3(x=0, y=0, z=0)),
                    covariance=np.zeros(36),
                )
                odom = T["nav_msgs/msg/Odometry"](
                    header=w.header(ns, "map"), child_frame_id="velodyne", pose=pose, twist=tw
                )
                w.write("/odom", "nav_msgs/msg/Odometry", ns, odom)
            if tracks_frame == "velodyne":
                off = np.array([rx[k], 0.0])
                vel = PEOPLE_V - np.array([robot_speed, 0.0]) if relative_velocity else PEOPLE_V
                z = -MOUNT_Z
            else:
                off = np.zeros(2)
                vel = PEOPLE_V
                z = 0.0
            pos = people[k] - off
            topic_type = _track_msg(w, track_type, ns, tracks_frame, pos, vel, z, with_velocity)
            w.write("/tracks", topic_type[0], ns, topic_type[1])
            if extra_track_topic:
                gt = _track_msg(w, "hdl", ns, "map", people[k], PEOPLE_V, 0.0, True)
                w.write("/fipp/ground_truth", gt[0], ns, gt[1])
            if clouds:
                pts = _cloud_points(people[k], rx[k])
                w.write(
                    "/velodyne_points",
                    "sensor_msgs/msg/PointCloud2",
                    ns,
                    array_to_cloud(T, w.header(ns, "velodyne"), pts, np.ones(len(pts))),
                )
    return Truth(ts, people, PEOPLE_V, rx)


def _track_msg(
    w: RecordingWriter, kind: str, ns: int, frame: str, pos: np.ndarray, vel: np.ndarray, z: float, with_velocity: bool
) -> tuple[str, object]:
    T = w.types
    P = T["geometry_msgs/msg/Point"]
    V3 = T["geometry_msgs/msg/Vector3"]
    Q = T["geometry_msgs/msg/Quaternion"]
    n = len(pos)
    vv = vel if with_velocity else np.zeros_like(vel)
    if kind in ("hdl", "hdl2"):  # the same Track under its ROS1 and its ROS2 package name
        pkg = "hdl_people_tracking" if kind == "hdl" else "hdl_people_tracking_msgs"
        tracks = [
            T[f"{pkg}/msg/Track"](
                id=i + 1,
                age=0.0,
                pos=P(x=pos[i, 0], y=pos[i, 1], z=z),
                vel=V3(x=vv[i, 0], y=vv[i, 1], z=0),
                pos_cov=np.zeros(9),
                vel_cov=np.zeros(9),
                associated=[],
            )
            for i in range(n)
        ]
        return f"{pkg}/msg/TrackArray", T[f"{pkg}/msg/TrackArray"](header=w.header(ns, frame), tracks=tracks)
    if kind == "spencer":
        dur = T["builtin_interfaces/msg/Duration"](sec=0, nanosec=0)
        tracks = [
            T["spencer_tracking_msgs/msg/TrackedPerson"](
                track_id=i + 1,
                is_occluded=False,
                is_matched=True,
                detection_id=i,
                age=dur,
                pose=T["geometry_msgs/msg/PoseWithCovariance"](
                    pose=T["geometry_msgs/msg/Pose"](
                        position=P(x=pos[i, 0], y=pos[i, 1], z=z), orientation=Q(x=0, y=0, z=0, w=1)
                    ),
                    covariance=np.zeros(36),
                ),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](
                    twist=T["geometry_msgs/msg/Twist"](
                        linear=V3(x=vv[i, 0], y=vv[i, 1], z=0), angular=V3(x=0, y=0, z=0)
                    ),
                    covariance=np.zeros(36),
                ),
            )
            for i in range(n)
        ]
        return "spencer_tracking_msgs/msg/TrackedPersons", T["spencer_tracking_msgs/msg/TrackedPersons"](
            header=w.header(ns, frame), tracks=tracks
        )
    if kind == "people":
        people = [
            T["people_msgs/msg/Person"](
                name=str(i + 1),
                position=P(x=pos[i, 0], y=pos[i, 1], z=z),
                velocity=P(x=vv[i, 0], y=vv[i, 1], z=0),
                reliability=1.0,
                tagnames=[],
                tags=[],
            )
            for i in range(n)
        ]
        return "people_msgs/msg/People", T["people_msgs/msg/People"](header=w.header(ns, frame), people=people)
    raise ValueError(kind)


def _cloud_points(people_xy: np.ndarray, rx: float) -> np.ndarray:
    """Points in the velodyne frame: a ground disc, the wall, a column per person."""
    ang = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    rings = []
    for r in (2.0, 4.0, 8.0, 12.0):
        rings.append(np.c_[r * np.cos(ang) + rx, r * np.sin(ang), np.zeros_like(ang)])
    wx = np.linspace(*WALL[0], 20)
    for z in (0.5, 1.0, 1.5):
        rings.append(np.c_[wx, np.full_like(wx, WALL[1]), np.full_like(wx, z)])
    for p in people_xy:
        zs = np.linspace(0.3, 1.7, 8)
        rings.append(np.c_[np.full_like(zs, p[0]), np.full_like(zs, p[1]), zs])
    world = np.vstack(rings)
    return world - np.array([rx, 0.0, MOUNT_Z])
