"""Frames per second of the simulated VLP-16 (16 x 1800 rays) with 50 pedestrians.

Measures one frame of ``fipp simulate``'s sensing: raycasting (the fast path: cached
static world + one merged people scene per frame), sensor effects and detection, while
the social force crowd moves. The baseline, measured in the same run on the same
frames, rebuilds one scene per frame with ground, walls and one mesh per person
(``cast_naive``). The variants alternate and each keeps its best of ``--repeats`` runs
(the machine may be shared). Prints the ratio; the last line is one JSON object.

Run: .venv/bin/python benchmarks/bench_simulate.py [--frames N]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from fipp_cli.config.simulate import CrowdConfig, LidarConfig, SimulateConfig
from fipp_cli.sim.crowd import SocialForceCrowd
from fipp_cli.sim.lidar import Lidar, World, capsule, cast, cast_naive, person_reflectivity
from fipp_cli.sim.scenarios import area_for, groups_for
from fipp_cli.sim.simulate import simulate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--pedestrians", type=int, default=50)
    ap.add_argument("--repeats", type=int, default=3, help="alternating runs of each variant; the best counts")
    args = ap.parse_args()

    cc = CrowdConfig(pedestrians=args.pedestrians)
    area = area_for(cc)
    rng = np.random.default_rng(0)
    robot = np.array([1.5, -2.0])
    crowd = SocialForceCrowd(cc, area, groups_for("double-flow", area, cc), rng, robot)
    lidar = Lidar(LidarConfig())
    world = World(area, cc.wall_height_m)
    body = capsule(cc.body_radius_m, cc.body_height_m)
    origin = np.array([robot[0], robot[1], 1.0], np.float32)
    dirs = lidar.world_dirs(0.5)
    frames = []
    for k in range(args.frames):
        frames.append(crowd.state())
        crowd.step(k * 0.1, 0.1, robot)

    def run(naive: bool, moving: bool = False) -> tuple[float, int]:
        mrng = np.random.default_rng(1)
        pts = 0
        t0 = time.perf_counter()
        for k, st in enumerate(frames):
            # a moving sensor defeats the static-world cache: a new key every frame
            key = (float(k),) if moving else (1.5, -2.0, 1.0, 0.5)
            if naive:
                hits = cast_naive(world, body, origin, dirs, st.pos)
            else:
                hits = cast(world, body, origin, dirs, st.pos, key, lidar.cfg.rings)
            scan = lidar.measure(hits, mrng, person_reflectivity(st.ids))
            scan.hits_per_person(len(st.ids))
            pts += len(scan.points)
        return len(frames) / (time.perf_counter() - t0), pts

    run(False)  # warm up
    # the machine is shared: alternate the variants and keep each one's best of a few runs
    fast = moving = naive = 0.0
    pts = 0
    for _ in range(args.repeats):
        f, pts = run(False)
        m, _ = run(False, moving=True)
        n, _ = run(True)
        fast, moving, naive = max(fast, f), max(moving, m), max(naive, n)
    # end to end: crowd, raycasting, tracker, messages, a bag on disk (every cloud written)
    cfg = dataclasses.replace(SimulateConfig(duration_s=5.0, scenario="double-flow"),
                              crowd=CrowdConfig(pedestrians=args.pedestrians))
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        res = simulate(cfg, Path(tmp) / "bench.bag")
        e2e = res.frames / (time.perf_counter() - t0)
    print(f"vlp16 ({lidar.n_rays} rays), {args.pedestrians} pedestrians, {args.frames} frames, "
          f"{pts / len(frames):.0f} points per frame")
    print(f"fast path      {fast:8.1f} frames/s")
    print(f"moving robot   {moving:8.1f} frames/s (static world recast every frame)")
    print(f"naive baseline {naive:8.1f} frames/s (one scene per frame, one mesh per person)")
    print(f"ratio          {fast / naive:8.2f}x")
    print(f"end to end     {e2e:8.1f} frames/s (fipp simulate: crowd, LiDAR, tracker, bag with every cloud)")
    print(json.dumps({"frames_per_s": round(fast, 2), "moving_frames_per_s": round(moving, 2),
                      "naive_frames_per_s": round(naive, 2),
                      "ratio_vs_naive": round(fast / naive, 3),
                      "end_to_end_frames_per_s": round(e2e, 2), "pedestrians": args.pedestrians,
                      "rays_per_frame": lidar.n_rays}))


if __name__ == "__main__":
    main()
