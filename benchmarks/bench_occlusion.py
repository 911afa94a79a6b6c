"""Cost of the experiment's occlusion test per frame, against the sensing without it (same run).

Frames of the ``chaotic`` social-force crowd (25, 50, 100 and 200 people in the 30 x 20 m
area, 200 frames each, the robot standing at a random point inside), sensed by
``experiment.world.Sensing`` with and without ``occlusion.Occlusion`` (body radius 0.25 m,
beams every 0.2 deg, the area's walls): milliseconds per frame of the whole sensing step
(detections + tracker), of the occlusion test alone, and the share of people hidden.
Last line: ``{"people": {"N": {"sensing_ms": ..., "sensing_occluded_ms": ..., "occlusion_ms": ...,
"hidden_share": ...}}}``.
"""

from __future__ import annotations

import dataclasses
import json
import time

import numpy as np

from fipp_cli.config import FippConfig
from fipp_cli.experiment.occlusion import Occlusion
from fipp_cli.experiment.world import Sensing
from fipp_cli.sim.crowd import SocialForceCrowd
from fipp_cli.sim.scenarios import area_for, groups_for

FRAMES = 200


def frames_of(people: int, seed: int) -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """``FRAMES`` crowd states (ids, positions) after a 5 s warm-up, and the robot's position."""
    cfg = FippConfig()
    ccfg = dataclasses.replace(cfg.simulate.crowd, pedestrians=people)
    area = area_for(ccfg)
    rng = np.random.default_rng(seed)
    robot = np.array([rng.uniform(area.x0 + 2, area.x1 - 2), rng.uniform(area.y0 + 2, area.y1 - 2)])
    crowd = SocialForceCrowd(ccfg, area, groups_for("chaotic", area, ccfg), rng, robot)
    out = []
    for k in range(50 + FRAMES):
        if k >= 50:
            st = crowd.state()
            out.append((st.ids.copy(), st.pos.copy()))
        crowd.step(0.1 * k, 0.1, robot)
    return out, robot


def ms_per_frame(sensing: Sensing, frames: list[tuple[np.ndarray, np.ndarray]], robot: np.ndarray) -> float:
    t0 = time.perf_counter()
    for k, (ids, pos) in enumerate(frames):
        sensing.step(0.1 * k, ids, pos, robot)
    return (time.perf_counter() - t0) * 1e3 / len(frames)


def main() -> None:
    cfg = FippConfig()
    area = area_for(cfg.simulate.crowd)
    occ = Occlusion(cfg.simulate.crowd.body_radius_m, area.walls(), cfg.experiment.occlusion_min_visible,
                    float(np.deg2rad(cfg.simulate.lidar.azimuth_step_deg)))
    result: dict[str, dict[str, float]] = {}
    for people in (25, 50, 100, 200):
        frames, robot = frames_of(people, people)
        plain = ms_per_frame(Sensing(cfg.simulate.tracker, np.random.default_rng(0), 0.9), frames, robot)
        occluded = ms_per_frame(Sensing(cfg.simulate.tracker, np.random.default_rng(0), 0.9, occ), frames, robot)
        t0 = time.perf_counter()
        hidden = [1.0 - occ.visible(robot, pos).mean() for _, pos in frames]
        test_ms = (time.perf_counter() - t0) * 1e3 / len(frames)
        result[str(people)] = {"sensing_ms": round(plain, 3), "sensing_occluded_ms": round(occluded, 3),
                               "occlusion_ms": round(test_ms, 3), "hidden_share": round(float(np.mean(hidden)), 3)}
        print(f"{people:4d} people: sensing {plain:6.3f} ms/frame, with occlusion {occluded:6.3f} ms/frame "
              f"(test alone {test_ms:6.3f} ms), {100 * np.mean(hidden):4.1f} % hidden")
    print(json.dumps({"people": result}))


if __name__ == "__main__":
    main()
