"""Ingest speed against a bare rosbags read + deserialize loop over the same file.

Writes a 300-frame recording with ~30k points per frame (a VLP-16-like scan of ground,
walls and 30 people, LZ4-compressed ROS1 bag with /tf, /tf_static and tracks), then
times, in the same run and on the same file:

- baseline: rosbags' AnyReader reading and deserializing every message;
- fipp: ``fipp ingest`` as a library call (both passes, visibility map, outputs), the input's
  hash included as in a fresh process (``session.file_hash`` keeps digests per process: the
  cache is emptied before every call, else every run after the first would skip the hash).

``--rounds N`` (default 5) times the two in turn, N rounds, and prints the ratio of each
round to its own baseline as min-median-max with the load average (the machine is shared:
the ratio of one round is what to read, not a time). ``--parts`` also times each part of
ingest alone against its own floor (the read, the SHA-256, the scan reduction, the replay,
the write; wall and CPU seconds). The last line is one JSON object (target ratio <= 1.3).
``--resolution`` / ``--max-range`` set ``ingest.visibility.resolution_m`` / ``max_range_m``
(a coarser or smaller stencil: other results, so an option, never the default).
Usage: python benchmarks/bench_ingest.py [--frames 300] [--points 30000] [--format bag] [--rounds 5] [--parts]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fipp_cli import session as fipp_session  # noqa: E402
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
    fipp_session._DIGESTS.clear()  # a fresh process hashes the input: so does every timed call
    t = time.perf_counter()
    ingest(path, out, cfg or FippConfig())
    return time.perf_counter() - t


def _timed(fn: Callable[[], object]) -> tuple[float, float]:
    """(wall, CPU of the whole process, every thread) seconds of ``fn()``."""
    t, c = time.perf_counter(), time.process_time()
    fn()
    return time.perf_counter() - t, time.process_time() - c


def parts(path: Path, d: Path, cfg: FippConfig) -> dict[str, tuple[float, float]]:
    """Each part of ingest alone (best of 3, wall and CPU s): the read is the floor of the pass."""
    from fipp_cli.ingest.visibility import VisibilitySpool
    from fipp_cli.recordings.pointcloud import cloud_points
    from fipp_cli.recordings.registry import detect_format
    from fipp_cli.session import file_hash, write_npz_streamed

    form = detect_format(path, None)
    assert form.opener is not None
    clouds: list[np.ndarray] = []

    def read(keep: bool = False) -> None:
        assert form.opener is not None
        with form.opener(path) as r:
            for m in r.messages([t.name for t in r.topics()]):
                if keep and m.msgtype == "sensor_msgs/msg/PointCloud2":
                    clouds.append(cloud_points(m.msg))

    def hashed() -> None:
        fipp_session._DIGESTS.clear()
        file_hash(path)

    read(keep=True)
    vis = cfg.ingest.visibility
    poses = [(k / 10, np.eye(3), np.array([0.03 * k, 0.0, 0.8])) for k in range(len(clouds))]  # the scene's robot
    spools: list[VisibilitySpool] = []

    def reduce() -> None:
        spool = VisibilitySpool(vis, len(clouds), spool_dir=d)
        for (t, R, p), a in zip(poses, clouds, strict=True):
            spool.add(t, R, p, a["x"], a["y"], a["z"])
        spool.sync()
        spools.append(spool)

    reduce()
    from fipp_cli.flow.grid import Grid

    x0, x1, y0, y1 = spools[0].extent()
    grid = Grid.covering(x0, x1, y0, y1, vis.resolution_m)
    out: list[tuple[dict[str, np.ndarray], dict[str, tuple[Path, np.dtype[Any], tuple[int, ...]]]]] = []

    def replay() -> None:
        out.append(spools[0].finish(grid, lambda t: np.zeros((0, 2))))

    def write() -> None:
        write_npz_streamed(d / "visibility.npz", *out[-1])

    best: dict[str, tuple[float, float]] = {}
    for name, fn in (("rosbags read+deserialize", lambda: baseline(path)),
                     ("fipp ingest, all of it", lambda: ours(path, d / "session", cfg)),
                     ("bare read (fipp's reader)", read), ("SHA-256 of the file", hashed),
                     ("scan reduction (kernel, worker)", reduce), ("replay onto the grid", replay),
                     ("visibility.npz write", write)):
        runs = [_timed(fn) for _ in range(3)]
        best[name] = (min(r[0] for r in runs), min(r[1] for r in runs))
    for spool in spools:
        spool.close()
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--points", type=int, default=30000)
    ap.add_argument("--format", default="bag", choices=["bag", "ros2"])
    ap.add_argument("--rounds", type=int, default=5, help="rounds of baseline and fipp in turn")
    ap.add_argument("--parts", action="store_true", help="time each part of ingest alone as well")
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
        baseline(rec)
        ours(rec, Path(d) / "session", cfg)  # warm: numba's cache, the imports
        load0 = os.getloadavg()[0]
        rounds = []
        for _ in range(max(1, a.rounds)):
            base = baseline(rec)
            mine = ours(rec, Path(d) / "session", cfg)
            rounds.append((base, mine, mine / base))
        load1 = os.getloadavg()[0]
        split = parts(rec, Path(d), cfg) if a.parts else {}
    ratios = sorted(r[2] for r in rounds)
    lo, med, hi = ratios[0], statistics.median(ratios), ratios[-1]
    for k, (base, mine, ratio) in enumerate(rounds):
        print(f"round {k + 1}: rosbags read+deserialize {base:.3f} s   fipp ingest {mine:.3f} s   ratio {ratio:.2f}")
    print(f"ratio min-median-max {lo:.2f}-{med:.2f}-{hi:.2f} over {len(rounds)} rounds (target <= 1.3); "
          f"load average {load0:.1f} -> {load1:.1f} on {os.cpu_count()} cores")
    if split:
        read_cpu = split["rosbags read+deserialize"][1]
        print(f"{'part, alone (best of 3)':34s} {'wall s':>7s} {'CPU s':>7s} {'CPU / baseline':>14s}")
        for name, (w, c) in split.items():
            print(f"{name:34s} {w:7.3f} {c:7.3f} {c / read_cpu:14.2f}")
        named = sum(c for k, (_, c) in split.items() if k not in ("rosbags read+deserialize", "fipp ingest, all of it"))
        rest = split["fipp ingest, all of it"][1] - named
        print(f"{'the rest (tracks, tf, queue, files)':34s} {'':7s} {rest:7.3f} {rest / read_cpu:14.2f}")
    print(json.dumps({"ratio_vs_rosbags": round(med, 3), "ratio_min": round(lo, 3), "ratio_max": round(hi, 3),
                      "ingest_s": round(min(r[1] for r in rounds), 3),
                      "rosbags_s": round(min(r[0] for r in rounds), 3), "load_average": round(load1, 2),
                      "frames": a.frames, "points_per_frame": a.points, "resolution_m": vis.resolution_m,
                      "max_range_m": vis.max_range_m,
                      "parts_s": {k: {"wall": round(w, 4), "cpu": round(c, 4)} for k, (w, c) in split.items()}}))


if __name__ == "__main__":
    main()
