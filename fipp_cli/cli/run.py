"""``fipp run RECORDING... -o OUT``: the whole job, one session per recording, skipping what is current."""

from __future__ import annotations

import glob
import sys
from pathlib import Path
from typing import Any

import click

from ..config import replace_path
from ..errors import BadInputError, CheckFailedError, FippError, UsageError
from .common import config_option, dt_option, echo_json, format_option, json_option, load, progress_bar
from .plan import _point

_GLOB_CHARS = set("*?[")


def expand_inputs(args: tuple[str, ...]) -> tuple[list[Path], bool]:
    """The recordings named by ``args`` (files, ROS2 bag folders, sessions, folders of them, globs),
    and whether they form a batch (several, or a folder/glob expanded) rather than one recording."""
    from ..recordings.registry import detect_format
    from ..session import SESSION_FILE

    def is_recording(p: Path) -> bool:
        if p.is_dir() and (p / SESSION_FILE).is_file():
            return True
        try:
            detect_format(p)
            return True
        except FippError:
            return False

    found: list[Path] = []
    batch = len(args) > 1
    for a in args:
        p = Path(a)
        if not p.exists() and _GLOB_CHARS & set(a):
            hits = [Path(h) for h in sorted(glob.glob(a))]
            hits = [h for h in hits if is_recording(h)]
            if not hits:
                raise UsageError(f"no recording matches {a!r}")
            found += hits
            batch = True
        elif p.is_dir() and not is_recording(p):
            hits = [c for c in sorted(p.iterdir()) if not c.name.startswith(".") and is_recording(c)]
            if not hits:
                raise BadInputError("folder holds no recording (bag, MCAP, ROS2 bag folder, table or session)", p)
            found += hits
            batch = True
        elif not p.exists():
            raise BadInputError("no such file or folder", p)
        else:
            found.append(p)
    unique = list(dict.fromkeys(q.resolve() for q in found))
    return [Path(q) for q in unique], batch or len(unique) > 1


def session_names(paths: list[Path]) -> list[str]:
    """One folder name per recording (its name without extension; duplicates numbered)."""
    names: list[str] = []
    for p in paths:
        base = Path(p.name).stem or "session"
        name, i = base, 2
        while name in names:
            name, i = f"{base}_{i}", i + 1
        names.append(name)
    return names


@click.command("run")
@click.argument("recordings", metavar="RECORDING...", nargs=-1, required=True)
@click.option("-o", "--output", "out", type=click.Path(file_okay=False), default=None,
              help="Output folder: the session of a single recording, or one sub-folder per recording plus "
                   "index.html for several (default: ./<name>.fipp for a single recording).")
@click.option("--start", default=None, metavar="X,Y", help="Robot start in metres in the fixed frame (with --goal).")
@click.option("--goal", default=None, metavar="X,Y", help="Goal in metres in the fixed frame (with --start).")
@click.option("--time", "t", type=float, default=None,
              help="Plan a given query on the flow frame nearest this time (s, recording clock; default: the last).")
@format_option
@dt_option
@click.option("--check", is_flag=True, help="Exit 1 when a recording fails the validation check (after the report).")
@config_option
@json_option
def command(recordings: tuple[str, ...], out: str | None, start: str | None, goal: str | None, t: float | None,
            fmt: str | None, dt: float | None, check: bool, config_path: str | None, as_json: bool) -> None:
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

    Example: fipp run sample_data/single_flow.bag -o out/demo
    """
    from ..pipeline import run

    cfg = load(config_path)
    if dt is not None:
        cfg = replace_path(cfg, "ingest.dt_s", dt)
    if (start is None) != (goal is None):
        raise UsageError("give both --start and --goal, or neither (automatic query)")
    p0 = _point(start, "start") if start is not None else None
    p1 = _point(goal, "goal") if goal is not None else None
    paths, batch = expand_inputs(recordings)
    if batch and out is None:
        raise UsageError("several recordings need -o OUT (one session folder per recording goes inside)")
    outs: list[Path | None]
    if batch:
        assert out is not None
        outs = [Path(out) / n for n in session_names(paths)]
    else:
        outs = [Path(out) if out is not None else None]

    def say(text: str) -> None:
        if not as_json:
            click.echo(text, err=True)

    results: list[Any] = []
    failures: list[tuple[Path, FippError]] = []
    for i, (rec, dest) in enumerate(zip(paths, outs)):
        tag = f"[{i + 1}/{len(paths)}] " if batch else ""
        say(f"{tag}{rec}")

        def events(stage: str, what: str, data: dict) -> None:
            if what == "failed":
                say(f"  {stage:<9}could not run: {data['error']}")
            elif what == "done" and data["status"] == "failed":
                pass
            elif what == "done":
                verb = "unchanged, skipped" if data["status"] == "skipped" else f"done in {data['seconds']:.1f} s"
                say(f"  {stage:<9}{verb}")
            elif sys.stderr.isatty() and not as_json:
                click.echo(f"  {stage:<9}...", err=True)

        def bars(stage: str):  # noqa: ANN202 - a context manager of a progress callback
            return progress_bar(f"  {stage}", enabled=not as_json)

        try:
            res = run(rec, dest, cfg, p0, p1, t, fmt, bars, events)
        except FippError as exc:
            if not batch:
                raise
            failures.append((rec, exc))
            say(f"  failed: {exc}")
            continue
        results.append(res)
        for stage, exc in res.errors:  # the report was written; the recording still counts as failed
            failures.append((rec, type(exc)(f"{stage}: {exc.message}", exc.path)))
    index = None
    if batch and results:
        index = _write_index(Path(out), results)  # type: ignore[arg-type]
    if as_json:
        echo_json({"sessions": [r.summary() for r in results], "index": str(index) if index else None,
                   "failed": [{"recording": str(p), "error": str(e), "exit_code": e.exit_code} for p, e in failures]})
    else:
        for r in results:
            verdict = {True: "PASS", False: "FAIL", None: "n/a"}[r.validation_passed]
            click.echo(f"report   {r.report.get('report.html', r.session.path)}  (validation {verdict})")
            if not batch and "fipp.mcap" in r.report:
                click.echo(f"foxglove {r.report['fipp.mcap']}  (open with the recording in Foxglove)")
                click.echo(f"metrics  {r.report.get('metrics.json', '')}")
        if index:
            click.echo(f"index    {index}")
    if failures:
        first = failures[0][1]
        if len(paths) == 1:
            raise first
        msg = "; ".join(f"{p.name}: {e}" for p, e in failures)
        raise type(first)(f"{len({p for p, _ in failures})} of {len(paths)} recordings failed: {msg}")
    failed_check = [r for r in results if r.validation_passed is False]
    if check and failed_check:
        raise CheckFailedError(f"{len(failed_check)} of {len(results)} recordings fail the validation check: "
                               + ", ".join(str(r.session.path) for r in failed_check))


def _write_index(out: Path, results: list[Any]) -> Path:
    from ..report.html import write_index
    from ..report.metrics import METRICS_FILE

    entries = []
    for r in results:
        m = r.session.file(METRICS_FILE)
        doc: dict[str, Any] = {}
        if m.is_file():
            import json

            doc = json.loads(m.read_text())
        entries.append({"name": doc.get("recording", r.session.path.name), "report": r.session.file("report.html"),
                        "metrics": doc.get("metrics", {}), "labels": doc.get("labels", {})})
    return write_index(entries, out / "index.html")
