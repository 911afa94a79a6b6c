"""``experiment.mcap``: one episode per scenario (the first seed, the first planner of the list)
as Foxglove scenes, played one after the other (each starts 2 s after the previous ends).

| topic | schema | what | when |
|---|---|---|---|
| ``/experiment/robot`` | foxglove.SceneUpdate | the robot (disc of its radius, blue), its trail, a label | every step |
| ``/experiment/people`` | SceneUpdate | every pedestrian (grey; red when within violation_distance_m) | every step |
| ``/experiment/query`` | foxglove.SceneUpdate | start (red) and goal (green) | at each episode's start |

Frame ``map``; JSON messages with jsonschema schemas (the ones of ``fipp report``'s MCAP).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from .. import __version__
from ..config import FippConfig
from ..report.foxglove import BLUE, RED, SCENE_UPDATE_SCHEMA, _entity, _line, _sphere, _text
from ..session import atomic_path
from .episode import EpisodeResult

MCAP_NAME = "experiment.mcap"
GREY = {"r": 0.55, "g": 0.55, "b": 0.55, "a": 1.0}
GREEN = {"r": 0.17, "g": 0.63, "b": 0.17, "a": 1.0}


def chosen_episodes(cfg: FippConfig, episodes: list[EpisodeResult]) -> list[EpisodeResult]:
    """The episode drawn per scenario: the first seed with the first planner."""
    e = cfg.experiment
    out = []
    for sc in e.scenarios:
        for r in episodes:
            if r.spec.scenario == sc and r.spec.seed == e.first_seed and r.spec.planner == e.planners[0]:
                out.append(r)
                break
    return out


def _messages(cfg: FippConfig, eps: list[EpisodeResult]) -> Iterator[tuple[int, str, dict[str, Any]]]:
    e = cfg.experiment
    offset = 0.0
    for r in eps:
        label = f"{r.spec.scenario} / {r.spec.planner} / seed {r.spec.seed}"
        ns0 = int(round(offset * 1e9))
        yield ns0, "/experiment/query", {"deletions": [], "entities": [_entity(
            ns0, "map", "query", spheres=[_sphere(*r.start, 0.2, 0.5, RED), _sphere(*r.goal, 0.2, 0.5, GREEN)],
            texts=[_text(*r.start, "start", RED), _text(*r.goal, "goal", GREEN)])]}
        bounds = np.searchsorted(r.ped_step, np.arange(len(r.t) + 1))
        for i, t in enumerate(r.t):
            ns = int(round((offset + float(t)) * 1e9))
            x, y = r.robot_xy[i]
            trail = r.robot_xy[: i + 1]
            lines = [_line(trail, BLUE, 0.05)] if len(trail) >= 2 else []
            yield ns, "/experiment/robot", {"deletions": [], "entities": [_entity(
                ns, "map", "robot", spheres=[_sphere(x, y, 0.3, 2 * e.robot_radius_m, BLUE)], lines=lines,
                texts=[_text(x, y, label, BLUE)])]}
            sl = slice(bounds[i], bounds[i + 1])
            pxy = r.ped_xy[sl]
            near = np.hypot(*(pxy - r.robot_xy[i]).T) < e.violation_distance_m if len(pxy) else np.zeros(0, bool)
            spheres = [_sphere(px, py, 0.9, 0.5, RED if n else GREY) for (px, py), n in zip(pxy, near, strict=True)]
            yield ns, "/experiment/people", {"deletions": [], "entities": [_entity(ns, "map", "people",
                                                                                     spheres=spheres)]}
        offset += float(r.t[-1]) + 2.0 if len(r.t) else 2.0


def write_experiment_mcap(cfg: FippConfig, out: Path, episodes: list[EpisodeResult]) -> Path:
    """Write ``OUT/experiment.mcap`` atomically."""
    dest = out / MCAP_NAME
    eps = chosen_episodes(cfg, episodes)
    with atomic_path(dest) as tmp, open(tmp, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True)
        w.start(profile="", library=f"fipp {__version__}")
        schema = w.register_schema("foxglove.SceneUpdate", "jsonschema", json.dumps(SCENE_UPDATE_SCHEMA).encode())
        channels: dict[str, int] = {}
        seq: dict[str, int] = {}
        for ns, topic, msg in _messages(cfg, eps):
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "json", schema)
                seq[topic] = 0
            payload = json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
            w.add_message(channels[topic], log_time=ns, data=payload, publish_time=ns, sequence=seq[topic])
            seq[topic] += 1
        w.add_metadata("fipp", {"fipp_version": __version__, "episodes": ", ".join(
            f"{r.spec.scenario}/{r.spec.planner}/{r.spec.seed}" for r in eps)})
        w.finish()  # type: ignore[no-untyped-call]  # mcap's Writer.finish has no annotations
    return dest
