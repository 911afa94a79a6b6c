"""``fipp experiment -o OUT [--scenario ...] [--planner ...] [--seeds N]``."""

from __future__ import annotations

from typing import Any

import click

from ..config.experiment import EXPERIMENT_PLANNERS, EXPERIMENT_SCENARIOS
from ..errors import UsageError
from .common import (
    OutputPath,
    config_option,
    configure,
    default,
    dt_option,
    echo_json,
    format_option,
    json_option,
    parse_point,
    processing,
    progress_bar,
)
from .render import experiment_lines


def _scenarios(value: str) -> tuple[str, ...]:
    return EXPERIMENT_SCENARIOS if value == "all" else (value,)


def _planners(value: str) -> tuple[str, ...]:
    names = tuple(p.strip() for p in value.split(",") if p.strip())
    bad = [p for p in names if p not in EXPERIMENT_PLANNERS]
    if bad or not names:
        raise UsageError(f"--planner: unknown planner(s) {', '.join(bad) or '(none)'}; known: "
                         f"{', '.join(EXPERIMENT_PLANNERS)}")
    return names


#: option -> setting
SETTINGS: dict[str, Any] = {
    "scenario": ("experiment.scenarios", _scenarios),
    "planner": ("experiment.planners", _planners),
    "seeds": "experiment.seeds",
    "first_seed": "experiment.first_seed",
    "people": "experiment.people",
    "non_reactive": ("experiment.reactive", lambda flag: False if flag else None),
    "workers": "experiment.workers",
    "start": ("experiment.start", lambda p: list(parse_point(p, "start"))),
    "goal": ("experiment.goal", lambda p: list(parse_point(p, "goal"))),
    "no_mcap": ("experiment.mcap", lambda flag: False if flag else None),
    "no_occlusion": ("experiment.occlusion", lambda flag: False if flag else None),
    "queries": "experiment.replay_queries",
    "dt": "ingest.dt_s",
}


@click.command("experiment")
@click.option("-o", "--output", "out", required=True, type=OutputPath("folder"),
              help="Folder for experiment.json, episodes/*.parquet, report.html/.md and experiment.mcap.")
@click.option("--scenario", type=click.Choice([*EXPERIMENT_SCENARIOS, "all"]), default=None,
              help="Crowd scenario (default all four).")
@click.option("--planner", default=None, metavar="LIST",
              help=f"Comma-separated planners among {', '.join(EXPERIMENT_PLANNERS)} "
                   f"(default {default('experiment.planners')}).")
@click.option("--seeds", type=int, default=None, help=f"Seeds per scenario (default {default('experiment.seeds')}).")
@click.option("--first-seed", type=int, default=None,
              help="First seed (default 0; seeds first..first+N-1). The docs report seeds 100-119.")
@click.option("--people", type=int, default=None,
              help=f"Pedestrians in the area (default: drawn per seed in {default('experiment.people_min')}.."
                   f"{default('experiment.people_max')}).")
@click.option("--non-reactive", is_flag=True, help="Pedestrians ignore the robot (default: they avoid it).")
@click.option("--start", default=None, metavar="X,Y", help="Fixed robot start in metres (default: random per seed).")
@click.option("--goal", default=None, metavar="X,Y", help="Fixed goal in metres (with --start).")
@click.option("--workers", type=int, default=None, help="Worker processes (default: one per core).")
@click.option("--no-mcap", is_flag=True, help="Do not write experiment.mcap.")
@click.option("--no-occlusion", is_flag=True,
              help="The robot's sensor sees through people and walls (default: only the people in view are "
                   "tracked, experiment.occlusion).")
@click.option("--recording", default=None, metavar="REC|SESSION", type=click.Path(),
              help="Replay: the planners among the recorded pedestrians of this recording or session (ingested "
                   "into OUT/<name>.fipp first) instead of a simulated crowd. The recorded people cannot react to "
                   "the robot. --queries start/goal pairs and departure times drawn where and when people are "
                   "present (seeded by --first-seed); --scenario, --seeds, --people, --start, --goal do not apply.")
@click.option("--queries", type=int, default=None,
              help="Replay: queries (start, goal, departure time) per recording "
                   f"(default {default('experiment.replay_queries')}).")
@format_option
@dt_option
@config_option
@json_option
def command(out: str, scenario: str | None, planner: str | None, seeds: int | None, first_seed: int | None,
            people: int | None, non_reactive: bool, start: str | None, goal: str | None, workers: int | None,
            no_mcap: bool, no_occlusion: bool, recording: str | None, queries: int | None, fmt: str | None,
            dt: float | None, config_path: str | None, as_json: bool) -> None:
    """The paper's closed-loop study: a robot crosses a simulated crowd with each planner.

    Per scenario and seed: the social-force crowd of `fipp simulate` (25-50 people unless
    --people), a random start and goal shared by every planner (a paired comparison), the
    simulated tracker on the robot, which sees only the people not hidden behind others or
    walls (--no-occlusion: everyone in range). Every replan_s the planner gets the tracks
    reported so far and the flow field extracted from them (never the ground truth); the robot follows
    within its speed, acceleration and turn-rate limits; pedestrians avoid it unless
    --non-reactive.

    Metrics per episode: social violations (entries of a pedestrian within
    violation_distance_m = 0.5 m of the robot), time in violation, minimum distance,
    success, time to goal, path length, efficiency (path length / time), planning time;
    time in the intimate (< 0.45 m) and personal (< 1.2 m) zones, path irregularity (rad/m),
    jerk. Per scenario and planner: means with 95 % bootstrap intervals, success rate,
    minimum-distance quantiles, and FIPP minus TR paired by seed. See docs/experiment.md.

    With --recording REC|SESSION the crowd is a real recording replayed as it was
    (counterfactual: would the planner have kept more distance from these people than
    TR?); the planners see the recorded tracks up to the current time only (of the people
    in view from the robot, unless --no-occlusion) and the field extracted from them so far.
    A table needs --dt (ETH/UCY: 0.4).

    Errors (exit 2): an unknown scenario or planner, zero seeds, a start or goal outside
    the scenario's area; a recording without tracked people or with too few to draw queries.
    """
    from ..experiment.run import run_experiment, run_replay

    cfg = configure(config_path, SETTINGS, locals())
    processing(recording if recording is not None else out)
    if recording is not None:
        from pathlib import Path

        from ..pipeline import open_or_ingest
        from ..pipeline.runner import is_session_dir

        name = Path(recording).name.split(".")[0] or "recording"
        into = None if is_session_dir(Path(recording)) else Path(out) / f"{name}.fipp"  # a session is used as is
        session = open_or_ingest(recording, into, cfg, fmt)
        with progress_bar("episodes", enabled=not as_json) as bar:
            res = run_replay(cfg, session.path, out, bar)
    else:
        with progress_bar("episodes", enabled=not as_json) as bar:
            res = run_experiment(cfg, out, bar)
    if as_json:
        doc = res.doc
        echo_json({"violation_distance_m": doc["violation_distance_m"], "scenarios": doc["scenarios"],
                   "paired_differences": doc["paired_differences"], "wall_s": doc["wall_s"],
                   "workers": doc["workers"], "outputs": res.written})
        return
    for line in experiment_lines(res.doc, res.written):
        click.echo(line)
