"""Ingest speed against a bare rosbags read + deserialize loop over the same file.

Writes a 300-frame recording with ~30k points per frame (a VLP-16-like scan of ground,
walls and 30 people, LZ4-compressed ROS1 bag with /tf, /tf_static and tracks), then
times, in the same run and on the same file:

- baseline: rosbags' AnyReader reading and deserializing every message;
- fipp: ``fipp ingest`` as a library call (both passes, visibility map, outputs).

Prints both times and their ratio (target <= 1.3); the last line is one JSON object.
``--resolution`` / ``--max-range`` set ``ingest.visibility.resolution_m`` / ``max_range_m``
(a coarser or smaller stencil: other results, so an option, never the default).
Usage: python benchmarks/bench_ingest.py [--frames 300] [--points 30000] [--format bag]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fipp_cli.config import FippConfig  # noqa: E402
from fipp_cli.ingest.ingest import ingest  # noqa: E402
from fipp_cli.recordings.pointcloud import array_to_cloud  # noqa: E402
from fipp_cli.recordings.writers import RecordingWriter  # noqa: E402

T0 = 1_700_000_000_000_000_000


def make(path: Path, fmt: str, frames: int, points: int, people: int = 30, compress: bool = True) -> None:
    rng = np.random.default_rng(0)
    rings = 16
    az = points // rings
    elev = np.deg2rad(np.linspace(-15, 15, rings))
    azim = np.linspace(-np.pi, np.pi, az, endpoint=False)
    E, A = np.meshgrid(elev, azim, indexing="ij")
    dirs = np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], -1).reshape(-1, 3)
    p0 = rng.uniform(-15, 15, (people, 2))
    v = rng.normal(0, 0.8, (people, 2))
    with RecordingWriter(path, fmt, compress=compress) as w:  # type: ignore[arg-type]
        T = w.types
        V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]

        def tf(parent: str, child: str, ns: int, x: float, z: float):
            tr = T["geometry_msgs/msg/Transform"](translation=V3(x=x, y=0, z=z), rotation=Q(x=0, y=0, z=0, w=1))
            return T["tf2_msgs/msg/TFMessage"](transforms=[T["geometry_msgs/msg/TransformStamped"](
                header=w.header(ns, parent), child_frame_id=child, transform=tr)])

        w.write("/tf_static", "tf2_msgs/msg/TFMessage", T0, tf("base_link", "velodyne", T0, 0.0, 0.8))
        for k in range(frames):
            t = k / 10
            ns = T0 + k * 100_000_000
            rx = 0.3 * t
            w.write("/tf", "tf2_msgs/msg/TFMessage", ns, tf("map", "base_link", ns, rx, 0.0))
            # ranges: ground for downward rings, a 20 m wall box otherwise, plus noise
            rng_ground = np.where(dirs[:, 2] < -1e-3, -0.8 / np.minimum(dirs[:, 2], -1e-3), np.inf)
            rng_wall = np.minimum(20 / np.maximum(np.abs(dirs[:, 0]), 1e-3), 20 / np.maximum(np.abs(dirs[:, 1]), 1e-3))
            r = np.minimum(rng_ground, rng_wall) + rng.normal(0, 0.02, len(dirs))
            pts = dirs * r[:, None]
            pts[rng.random(len(pts)) < 0.02] = np.nan
            w.write("/velodyne_points", "sensor_msgs/msg/PointCloud2", ns,
                    array_to_cloud(T, w.header(ns, "velodyne"), pts, rng.random(len(pts)) * 100))
            # people walk straight and turn back at the walls of the 40 m box (a triangle wave)
            pos = np.abs((p0 + 20 + v * t) % 80 - 40) - 20
            tracks = [T["hdl_people_tracking/msg/Track"](
                id=i, age=t, pos=T["geometry_msgs/msg/Point"](x=pos[i, 0], y=pos[i, 1], z=0.0),
                vel=V3(x=v[i, 0], y=v[i, 1], z=0.0), pos_cov=np.zeros(9), vel_cov=np.zeros(9), associated=[])
                for i in range(people)]
            w.write("/hdl_people_tracking_nodelet/tracks", "hdl_people_tracking/msg/TrackArray", ns,
                    T["hdl_people_tracking/msg/TrackArray"](header=w.header(ns, "map"), tracks=tracks))


def baseline(path: Path) -> float:
    from rosbags.highlevel import AnyReader

    t = time.perf_counter()
    with AnyReader([path]) as r:
        for conn, _, raw in r.messages():
            r.deserialize(raw, conn.msgtype)
    return time.perf_counter() - t


def ours(path: Path, out: Path, cfg: FippConfig | None = None) -> float:
    shutil.rmtree(out, ignore_errors=True)
    t = time.perf_counter()
    ingest(path, out, cfg or FippConfig())
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--points", type=int, default=30000)
    ap.add_argument("--format", default="bag", choices=["bag", "ros2"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--resolution", type=float, default=None, help="ingest.visibility.resolution_m (m)")
    ap.add_argument("--max-range", type=float, default=None, help="ingest.visibility.max_range_m (m)")
    a = ap.parse_args()
    cfg = FippConfig()
    vis = cfg.ingest.visibility
    vis = replace(vis, resolution_m=a.resolution or vis.resolution_m, max_range_m=a.max_range or vis.max_range_m)
    cfg = replace(cfg, ingest=replace(cfg.ingest, visibility=vis))
    with tempfile.TemporaryDirectory() as d:
        rec = Path(d) / ("rec.bag" if a.format == "bag" else "rec")
        make(rec, a.format, a.frames, a.points)
        size = sum(p.stat().st_size for p in ([rec] if rec.is_file() else rec.rglob("*")) if p.is_file())
        print(f"recording: {a.frames} frames x {a.points} points, {size / 1e6:.1f} MB ({a.format})")
        base = min(baseline(rec) for _ in range(a.repeat))
        mine = min(ours(rec, Path(d) / "session", cfg) for _ in range(a.repeat))
    ratio = mine / base
    print(f"rosbags read+deserialize: {base:.3f} s   fipp ingest: {mine:.3f} s   ratio {ratio:.2f} (target <= 1.3)")
    print(json.dumps({"ratio_vs_rosbags": round(ratio, 3), "ingest_s": round(mine, 3), "rosbags_s": round(base, 3),
                      "frames": a.frames, "points_per_frame": a.points, "resolution_m": vis.resolution_m,
                      "max_range_m": vis.max_range_m}))


if __name__ == "__main__":
    main()
