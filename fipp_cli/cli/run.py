"""``fipp run RECORDING... -o OUT``: the whole job, one session per recording, skipping what is current."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import click

from .common import (
    OptionTable,
    OutputPath,
    config_option,
    configure,
    detector_model_option,
    dt_option,
    echo_json,
    format_option,
    json_option,
    model_path,
    parse_point,
    processing,
    stage_bars,
)
from .ingest import person_class_option
from .render import batch_lines

#: option -> setting
SETTINGS: OptionTable = {"dt": "ingest.dt_s", "tracker": "ingest.tracker",
                         "detector_model": ("detect.model_path", model_path),
                         "person_class": ("ingest.person_classes", tuple)}


@click.command("run")
@click.argument("recordings", metavar="RECORDING...", nargs=-1, required=True)
@click.option("-o", "--output", "out", type=OutputPath("folder"), default=None,
              help="Output folder: the session of a single recording, or one sub-folder per recording plus "
                   "index.html for several (default: ./<name>.fipp for a single recording).")
@click.option("--start", default=None, metavar="X,Y", help="Robot start in metres in the fixed frame (with --goal).")
@click.option("--goal", default=None, metavar="X,Y", help="Goal in metres in the fixed frame (with --start).")
@click.option("--time", "t", type=float, default=None,
              help="Plan a given query on the flow frame nearest this time (s, recording clock; default: the last).")
@format_option
@dt_option
@click.option("--tracker", type=click.Choice(["auto", "topic", "clouds", "scan"]), default=None,
              help="Where people come from (default auto: tracker output, else detected in clouds or scans; "
                   "see fipp ingest --help).")
@person_class_option
@detector_model_option
@click.option("--check", is_flag=True, help="Exit 1 when a recording fails the validation check (after the report).")
@click.option("--workers", type=int, default=1, show_default=True, metavar="N",
              help="Run the recordings N at a time on a local Dask cluster (N worker processes; 1: one after the "
                   "other in this process); a single recording runs here with its extract split by time windows "
                   "over the cluster (the same flow.npz).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="Run the recordings on an existing Dask cluster (e.g. tcp://host:8786, started with "
                   "'dask scheduler' and 'dask worker ADDRESS'); inputs and -o OUT on a file system the workers share.")
@config_option
@json_option
def command(recordings: tuple[str, ...], out: str | None, start: str | None, goal: str | None, t: float | None,
            fmt: str | None, dt: float | None, tracker: str | None, person_class: tuple[str, ...],
            detector_model: str | None, check: bool,
            workers: int, scheduler: str | None,
            config_path: str | None, as_json: bool) -> None:
    """Ingest, extract, validate, plan and report every RECORDING.

    RECORDING is a recording (ROS1 bag, MCAP, ROS2 bag folder, trajectory table), a session,
    a folder of them or a glob ('sample_data/*.mcap'). One session per recording; with
    several, OUT/<name>/ each and OUT/index.html linking their reports.

    Without --start/--goal the query crosses the dominant flow: start and goal on either
    side of the crowd flow of the time-averaged field, perpendicular to its main axis,
    planned on the frame with the most known cells (docs/report.md). The plan is compared
    with the flow-unaware shortest path and report.compare_planners (trajectory rollout).

    A stage whose inputs and settings did not change since its last run is skipped (hashes
    in session.json "stages"); changing a setting reruns only the stages downstream of it.
    A failed validation check does not stop the job; --check turns it into exit 1. A
    validate or plan stage that cannot run (no track long enough, no flow to cross, no
    path) is shown in the report and makes the command exit 2 after writing it.

    With --workers N (N > 1) the recordings run N at a time on a local Dask cluster, with
    --scheduler on an existing one; the sessions are the same as a serial run's, a recording
    that fails is listed (index.html, exit 2) and the others go on, and progress shows the
    recordings done and running.

    Example: fipp run sample_data/single_flow.bag -o out/demo
    """
    from ..pipeline.batch import run_batch

    cfg = configure(config_path, SETTINGS, locals())
    p0 = parse_point(start, "start") if start is not None else None
    p1 = parse_point(goal, "goal") if goal is not None else None
    say = _say(as_json)
    batch = run_batch(recordings, out, cfg, p0, p1, t, fmt,
                      bars=lambda i: stage_bars(not as_json, prefix="  "),
                      events=lambda i, rec: _stage_printer(say, as_json),
                      on_recording=_announce(say),
                      on_failure=lambda rec, exc: say(f"  failed: {exc}"),
                      workers=workers, scheduler=scheduler, on_progress=_progress_printer(say))
    if as_json:
        doc = batch.summary()
        for entry, res in zip(doc["sessions"], batch.results, strict=True):
            entry["track_doubts"] = _track_doubts(res)
        echo_json(doc)
    else:
        for line in batch_lines(batch):
            click.echo(line)
        for res in batch.results:  # again here: an unchanged ingest is skipped and warns no more
            for doubt in _track_doubts(res):
                click.echo(f"doubt    {res.session.path.name}: {doubt}")
    batch.raise_for_failures(check)


def _track_doubts(res: Any) -> list[str]:
    """The doubts about tracks fipp detected itself (``detection.doubts`` of session.json; detect/sanity.py)."""
    doubts = (res.session.info.detection or {}).get("doubts") or {}
    return [str(w) for w in doubts.get("warnings") or []]


def _announce(say: Callable[[str], None]) -> Callable[[int, int, Any, bool], None]:
    """Say which recording starts (``[i/n] rec`` in a batch); warnings without a file name it."""

    def announce(i: int, n: int, rec: Any, batch: bool) -> None:
        processing(rec)
        say(f"[{i + 1}/{n}] {rec}" if batch else str(rec))

    return announce


def _progress_printer(say: Callable[[str], None]) -> Callable[..., None]:
    """One line on stderr per recording finished on the cluster: done and running counts."""

    def progress(done: int, running: int, total: int, rec: Any, error: Any) -> None:
        what = "ok" if error is None else f"failed: {error}"
        say(f"[{done}/{total} done, {running} running] {rec}: {what}")

    return progress


def _say(quiet: bool) -> Callable[[str], None]:
    def say(text: str) -> None:
        if not quiet:
            click.echo(text, err=True)

    return say


def _stage_printer(say: Callable[[str], None], as_json: bool) -> Any:
    """One line on stderr per stage: done in N s, unchanged, or could not run."""
    from ..pipeline import StageEvent

    def events(ev: StageEvent) -> None:
        if ev.kind == "failed":
            say(f"  {ev.stage:<9}could not run: {ev.error}")
        elif ev.kind == "done":
            verb = "unchanged, skipped" if ev.status == "skipped" else f"done in {ev.seconds:.1f} s"
            say(f"  {ev.stage:<9}{verb}")
        elif ev.kind == "start" and sys.stderr.isatty() and not as_json:
            click.echo(f"  {ev.stage:<9}...", err=True)

    return events

