"""``fipp experiment``: every (scenario, planner, seed) episode, in parallel processes, then
the metrics, their aggregation and the outputs.

Episodes run in a ``ProcessPoolExecutor`` (spawn context: safe wherever numba and open3d
are loaded); each result is identified by its spec and the list is sorted by
(scenario, planner, seed) before anything is computed from it, so every output except the
timings is identical for any number of workers.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from .. import __version__
from ..config import FippConfig
from ..errors import BadInputError
from ..session import write_json_atomic, write_parquet_atomic
from .episode import EpisodeResult, EpisodeSpec, episode_summary, run_episode, setup_for
from .metrics import aggregate, episode_metrics, paired

Progress = Callable[[int, int], None]
FIPP_PLANNERS = ("fipp", "fipp-lao", "fipp-time")
BASELINE = "tr"
EXPERIMENT_JSON = "experiment.json"
EPISODES_DIR = "episodes"


@dataclass(frozen=True)
class ExperimentResult:
    """What ``run_experiment`` computed and wrote."""

    doc: dict[str, Any]  # experiment.json
    episodes: list[EpisodeResult]
    written: dict[str, str]
    wall_s: float


def specs_of(cfg: FippConfig) -> list[EpisodeSpec]:
    """Every episode of the configuration, in output order."""
    e = cfg.experiment
    seeds = range(e.first_seed, e.first_seed + e.seeds)
    return [EpisodeSpec(sc, pl, s) for sc in e.scenarios for pl in e.planners for s in seeds]


def _episode(args: tuple[FippConfig, EpisodeSpec]) -> EpisodeResult:
    cfg, spec = args
    return run_episode(cfg, spec)


def workers_of(cfg: FippConfig, n_jobs: int) -> int:
    """Processes to use: ``experiment.workers``, or one per core (0), never more than the jobs."""
    w = cfg.experiment.workers or (os.cpu_count() or 1)
    return max(1, min(w, n_jobs))


def run_episodes(cfg: FippConfig, specs: list[EpisodeSpec], progress: Progress | None = None) -> list[EpisodeResult]:
    """Run ``specs`` (in worker processes when there are several workers); results in spec order."""
    return run_jobs(cfg, _episode, [(cfg, s) for s in specs], specs, progress)


def run_jobs(cfg: FippConfig, fn: Callable[[Any], EpisodeResult], jobs: list[Any], specs: list[EpisodeSpec],
             progress: Progress | None = None) -> list[EpisodeResult]:
    """``fn(job)`` for every job (``specs[i]`` is job i's episode), in worker processes when there
    are several workers; results in spec order."""
    tick = progress or (lambda done, total: None)
    n = workers_of(cfg, len(jobs))
    order = {s: i for i, s in enumerate(specs)}
    out: list[EpisodeResult] = []
    tick(0, len(jobs))
    if n == 1:
        for i, job in enumerate(jobs):
            out.append(fn(job))
            tick(i + 1, len(jobs))
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=n, mp_context=ctx) as ex:
            futures = [ex.submit(fn, job) for job in jobs]
            for i, f in enumerate(as_completed(futures)):
                out.append(f.result())
                tick(i + 1, len(jobs))
    out.sort(key=lambda r: order[r.spec])
    return out


def summarise(cfg: FippConfig, episodes: list[EpisodeResult]) -> dict[str, Any]:
    """experiment.json's content: per scenario and planner the aggregate, FIPP minus TR paired by seed,
    and every episode's metrics."""
    e = cfg.experiment
    rows = [{**episode_summary(r), **episode_metrics(r, e.violation_distance_m, e.step_s)} for r in episodes]
    scenarios: dict[str, Any] = {}
    diffs: dict[str, Any] = {}
    for sc in e.scenarios:
        by_pl = {pl: [r for r in rows if r["scenario"] == sc and r["planner"] == pl] for pl in e.planners}
        scenarios[sc] = {pl: aggregate(rs, e.bootstrap_resamples) for pl, rs in by_pl.items()}
        if BASELINE in by_pl:
            diffs[sc] = {f"{pl}_minus_{BASELINE}": paired(by_pl[pl], by_pl[BASELINE], e.bootstrap_resamples)
                         for pl in e.planners if pl in (*FIPP_PLANNERS, "orca", "sf")}
        if "orca" in by_pl:  # the second bar: FIPP no worse than ORCA
            diffs.setdefault(sc, {}).update({f"{pl}_minus_orca": paired(by_pl[pl], by_pl["orca"], e.bootstrap_resamples)
                                             for pl in e.planners if pl in FIPP_PLANNERS})
    return {
        "fipp_version": __version__,
        "violation_distance_m": e.violation_distance_m,
        "seeds": [e.first_seed, e.first_seed + e.seeds - 1],
        "reactive": e.reactive,
        "scenarios": scenarios,
        "paired_differences": diffs,
        "episodes": rows,
        "config": cfg.to_dict(),
    }


def episode_table(r: EpisodeResult) -> pd.DataFrame:
    """``t, agent, x, y`` of every step: ``robot`` and each pedestrian's ground-truth id as text."""
    t = pd.Series(r.t, dtype="float64")
    robot = pd.DataFrame({"t": t, "agent": "robot", "x": r.robot_xy[:, 0], "y": r.robot_xy[:, 1]})
    peds = pd.DataFrame({"t": r.t[r.ped_step], "agent": r.ped_id.astype(str), "x": r.ped_xy[:, 0],
                         "y": r.ped_xy[:, 1]})
    return pd.concat([robot, peds], ignore_index=True).sort_values(["t", "agent"], kind="stable",
                                                                    ignore_index=True)


def episode_name(spec: EpisodeSpec) -> str:
    return f"{spec.scenario}_{spec.planner}_{spec.seed}.parquet"


def check_sizes(cfg: FippConfig, area: tuple[float, float, float, float], crowd: bool = True) -> None:
    """The size guards that need the area ``(x0, y0, x1, y1)``, before any episode runs: the
    planners' flow grid (``experiment.flow_resolution_m`` within ``extract.max_cells`` and at least
    ``MIN_CELLS_ACROSS`` cells across) and, for a simulated ``crowd``, the people the walled area
    holds without bodies overlapping (``(2 * body_radius_m)^2`` each: 2400 in the default 30 x 20 m)."""
    from ..config import SettingError
    from ..flow.grid import check_cell_size

    e, x0, y0, x1, y1 = cfg.experiment, *area
    check_cell_size((x0, x1, y0, y1), e.flow_resolution_m, "experiment.flow_resolution_m",
                    max_cells=cfg.extract.max_cells, max_setting="extract.max_cells")
    if not crowd:
        return
    body = 2 * cfg.simulate.crowd.body_radius_m
    room = int((x1 - x0) * (y1 - y0) / (body * body))
    most = e.people if e.people is not None else e.people_max
    if most > room:
        setting = "experiment.people" if e.people is not None else "experiment.people_max"
        raise SettingError(setting, f"{most} people do not fit in the {x1 - x0:g} x {y1 - y0:g} m area without "
                           f"overlapping (at most {room} bodies of {body:g} m; simulate.crowd.area_*_m)", value=most)


def run_experiment(cfg: FippConfig, out: str | Path, progress: Progress | None = None) -> ExperimentResult:
    """Run every episode and write ``OUT/experiment.json``, ``OUT/episodes/*.parquet``, the report
    and the MCAP (see docs/experiment.md). Every size is guarded before the first episode."""
    cfg.experiment.validate()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInputError("output exists and is not a folder", out)
    from ..sim.scenarios import area_for

    a = area_for(cfg.simulate.crowd)
    check_sizes(cfg, (a.x0, a.y0, a.x1, a.y1))
    specs = specs_of(cfg)
    for sc in cfg.experiment.scenarios:  # bad starts and goals fail before any work
        setup_for(cfg, sc, cfg.experiment.first_seed)
    t0 = time.perf_counter()
    episodes = run_episodes(cfg, specs, progress)
    wall = time.perf_counter() - t0
    doc = summarise(cfg, episodes)
    doc["wall_s"] = round(wall, 3)
    doc["workers"] = workers_of(cfg, len(specs))
    written = write_outputs(cfg, out, doc, episodes)
    return ExperimentResult(doc, episodes, written, wall)


def write_outputs(cfg: FippConfig, out: Path, doc: dict[str, Any], episodes: list[EpisodeResult]) -> dict[str, str]:
    """experiment.json, one parquet per episode, the report and the MCAP."""
    (out / EPISODES_DIR).mkdir(parents=True, exist_ok=True)
    for r in episodes:
        write_parquet_atomic(out / EPISODES_DIR / episode_name(r.spec), episode_table(r))
    written = {"episodes": str(out / EPISODES_DIR)}
    if cfg.experiment.report:
        from .report import write_report

        written.update(write_report(cfg, out, doc, episodes))
    if cfg.experiment.mcap:
        from .foxglove import write_experiment_mcap

        written["mcap"] = str(write_experiment_mcap(cfg, out, episodes))
    write_json_atomic(out / EXPERIMENT_JSON, {**doc, "outputs": {**written, "json": str(out / EXPERIMENT_JSON)}})
    written["json"] = str(out / EXPERIMENT_JSON)
    return written


def run_replay(cfg: FippConfig, session_path: str | Path, out: str | Path,
               progress: Progress | None = None) -> ExperimentResult:
    """The planners among a session's recorded pedestrians (``experiment/replay.py``): one query per
    seed (``experiment.replay_queries`` of them from ``first_seed``), every planner on each; the
    same metrics and outputs as ``run_experiment``, the recording's name as the scenario."""
    from .replay import draw_queries, load_recorded, replay_job

    cfg.experiment.validate()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise BadInputError("output exists and is not a folder", out)
    session_path = Path(session_path)
    name = session_path.name.removesuffix(".fipp")
    e = dataclasses.replace(cfg.experiment, scenarios=(name,), seeds=cfg.experiment.replay_queries, reactive=False)
    rcfg = dataclasses.replace(cfg, experiment=e)
    rec = load_recorded(str(session_path), name)
    check_sizes(rcfg, rec.area, crowd=False)
    queries = draw_queries(rec, rcfg)
    specs = [EpisodeSpec(name, pl, q.seed) for pl in e.planners for q in queries]
    by_seed = {q.seed: q for q in queries}
    jobs = [(rcfg, str(session_path), name, s, by_seed[s.seed]) for s in specs]
    t0 = time.perf_counter()
    episodes = run_jobs(rcfg, replay_job, jobs, specs, progress)
    wall = time.perf_counter() - t0
    doc = summarise(rcfg, episodes)
    doc["replay"] = {
        "recording": name, "session": str(session_path), "people_react": False,
        "area": list(rec.area), "frames": len(rec.times), "people": len(rec.ids),
        "queries": [{"seed": q.seed, "t0_s": q.t0, "start": list(q.start), "goal": list(q.goal)} for q in queries],
    }
    doc["wall_s"] = round(wall, 3)
    doc["workers"] = workers_of(rcfg, len(specs))
    written = write_outputs(rcfg, out, doc, episodes)
    return ExperimentResult(doc, episodes, written, wall)
