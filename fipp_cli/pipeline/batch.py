"""``fipp run`` over many recordings: which recordings, where each session goes, the index page.

``run_batch`` runs the whole job on every recording, one session each; a recording that
fails is recorded and does not stop the others. With ``workers > 1`` the recordings run on a
local Dask cluster (``dask.distributed.LocalCluster``, one process per worker), with
``scheduler`` on an existing one (``dask scheduler`` / ``dask worker``; inputs and outputs on
a file system the workers share): each worker runs ``fipp_cli.pipeline.run`` on one
recording at a time, exactly as the serial loop does, so the sessions are the same.
"""

from __future__ import annotations

import glob
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import layout
from ..config import FippConfig
from ..errors import BadInputError, CheckFailedError, FippError, UsageError
from .runner import RunResult, StageBars, StageEvents

_GLOB_CHARS = set("*?[")

#: file name endings of recordings and tables: a folder's entry so named is an input even when its
#: content does not sniff (a damaged one fails with its cause instead of vanishing from the batch)
RECORDING_SUFFIXES = frozenset({".bag", ".mcap", ".db3", ".txt", ".csv", ".tsv"})


def _is_recording(p: Path, fmt: str | None = None) -> bool:
    from ..recordings.registry import detect_format

    if p.is_dir() and (p / layout.SESSION).is_file():
        return True
    try:
        detect_format(p, fmt)
        return True
    except FippError:
        return False


def _folder_inputs(folder: Path, fmt: str | None) -> list[Path]:
    """The recordings of a folder: entries that sniff as one (or are a session), and files named like one
    (``RECORDING_SUFFIXES``) whatever their content; every other entry is skipped with one warning
    naming them, never silently."""
    from ..notices import warn

    hits: list[Path] = []
    skipped: list[str] = []
    for c in sorted(folder.iterdir()):
        if c.name.startswith("."):
            continue
        if _is_recording(c, fmt) or (c.is_file() and c.suffix.lower() in RECORDING_SUFFIXES):
            hits.append(c)
        else:
            skipped.append(c.name + ("/" if c.is_dir() else ""))
    if hits and skipped:
        shown = ", ".join(skipped[:5]) + (f" and {len(skipped) - 5} more" if len(skipped) > 5 else "")
        warn(f"skipped {len(skipped)} entr{'y' if len(skipped) == 1 else 'ies'} that are not recordings "
             f"(bag, MCAP, ROS2 bag folder, table or session): {shown}; name a file to run it anyway", folder)
    return hits


def expand_inputs(args: tuple[str, ...], fmt: str | None = None) -> tuple[list[Path], bool]:
    """The recordings named by ``args`` (files, ROS2 bag folders, sessions, folders of them, globs),
    and whether they form a batch (several, or a folder/glob expanded) rather than one recording.

    Every path a glob matches is an input, recognised or not: one that is no recording fails with its
    cause and is listed with the others (a damaged table never silently drops out of the batch). A
    folder's entries are its recordings and the files named like one (``_folder_inputs``)."""
    found: list[Path] = []
    batch = len(args) > 1
    for a in args:
        p = Path(a)
        if not p.exists() and _GLOB_CHARS & set(a):
            hits = [Path(h) for h in sorted(glob.glob(a))]
            if not hits:
                raise UsageError(f"no recording matches {a!r}")
            found += hits
            batch = True
        elif p.is_dir() and not _is_recording(p, fmt):
            hits = _folder_inputs(p, fmt)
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


@dataclass(frozen=True)
class BatchResult:
    """Every recording's run, the failures (recording, error), and the index page of a batch."""

    recordings: tuple[Path, ...]
    results: tuple[RunResult, ...]
    failures: tuple[tuple[Path, FippError], ...]
    index: Path | None
    is_batch: bool

    def summary(self) -> dict[str, Any]:
        """What ``fipp run --json`` prints."""
        return {"sessions": [r.summary() for r in self.results], "index": str(self.index) if self.index else None,
                "recordings": self.outcomes(),
                "failed": [{"recording": str(p), "error": str(e), "exit_code": e.exit_code} for p, e in self.failures]}

    def outcomes(self) -> list[dict[str, Any]]:
        """Every input of the batch in order, ``done`` or ``failed`` with its one-line causes."""
        causes: dict[Path, list[str]] = {}
        for p, e in self.failures:
            causes.setdefault(p, []).append(str(e))
        return [{"recording": str(p), "status": "failed" if p in causes else "done", "errors": causes.get(p, [])}
                for p in self.recordings]

    def raise_for_failures(self, check: bool = False) -> None:
        """The exit status as an error: the failed recordings (exit 2), else, with ``check``, the
        recordings that fail the validation check (exit 1)."""
        if self.failures:
            first = self.failures[0][1]
            if len(self.recordings) == 1:
                raise first
            msg = "; ".join(f"{p.name}: {e}" for p, e in self.failures)
            raise type(first)(f"{len({p for p, _ in self.failures})} of {len(self.recordings)} recordings failed: "
                              f"{msg}")
        failed_check = [r for r in self.results if r.validation_passed is False]
        if check and failed_check:
            raise CheckFailedError(f"{len(failed_check)} of {len(self.results)} recordings fail the validation "
                                   "check: " + ", ".join(str(r.session.path) for r in failed_check))


#: progress of a distributed batch: (recordings done, running, total, the recording just finished, its error)
BatchProgress = Callable[[int, int, int, Path, "FippError | None"], None]


def run_batch(recordings: tuple[str, ...], out: str | Path | None, cfg: FippConfig,
              start: tuple[float, float] | None = None, goal: tuple[float, float] | None = None,
              t: float | None = None, fmt: str | None = None,
              bars: Callable[[int], StageBars] | None = None,
              events: Callable[[int, Path], StageEvents] | None = None,
              on_recording: Callable[[int, int, Path, bool], None] | None = None,
              on_failure: Callable[[Path, FippError], None] | None = None,
              workers: int = 1, scheduler: str | None = None,
              on_progress: BatchProgress | None = None) -> BatchResult:
    """The whole job on every recording: one session each (``OUT/<name>/`` and ``OUT/index.html``
    for a batch). ``bars(i)``/``events(i, recording)`` give recording ``i``'s progress bars and
    event sink; ``on_recording(i, n, path, is_batch)`` is told when recording ``i`` of ``n`` starts,
    ``on_failure(path, error)`` when one fails as a whole.

    ``workers > 1`` runs the recordings on a local Dask cluster of that many worker processes,
    ``scheduler`` (an address) on an existing Dask cluster; then ``on_progress(done, running,
    total, recording, error)`` is told as each recording finishes (stage bars and events stay
    on the workers). A single recording runs here instead, its extract split by time windows
    over the cluster (``split.Mapper``; the same session as a serial run)."""
    from . import run

    if workers < 1:
        raise UsageError(f"--workers must be at least 1, not {workers}")
    if (start is None) != (goal is None):
        raise UsageError("give both --start and --goal, or neither (automatic query)")
    paths, is_batch = expand_inputs(recordings, fmt)
    if is_batch and out is not None:  # what this batch writes, matched by its own glob: not an input
        own = Path(out).resolve()
        ours = {own, own / layout.INDEX_HTML}
        paths = [p for p in paths if p not in ours]
        if not paths:
            raise UsageError(f"no recording in {' '.join(recordings)} besides this run's own output {own}")
    if is_batch and out is None:
        raise UsageError("several recordings need -o OUT (one session folder per recording goes inside)")
    outs: list[Path | None] = ([Path(out) / n for n in session_names(paths)] if is_batch and out is not None
                               else [Path(out) if out is not None else None])
    results: list[RunResult] = []
    failures: list[tuple[Path, FippError]] = []
    if (workers > 1 or scheduler is not None) and not is_batch:  # one recording: its time windows on the cluster
        return _run_split(paths[0], outs[0], cfg, start, goal, t, fmt, bars, events, on_recording, workers, scheduler)
    if workers > 1 or scheduler is not None:
        from .distributed import run_distributed

        done = run_distributed(paths, outs, cfg, start, goal, t, fmt, workers, scheduler, on_progress)
        for rec, item in zip(paths, done, strict=True):
            if isinstance(item, FippError):
                if not is_batch:
                    raise item
                failures.append((rec, item))
                if on_failure is not None:
                    on_failure(rec, item)
                continue
            results.append(item)
            for stage, stage_error in item.errors:
                failures.append((rec, type(stage_error)(f"{stage}: {stage_error.message}", stage_error.path)))
        failed = [(rec, e) for rec, e in zip(paths, done, strict=True) if isinstance(e, FippError)]
        index = write_index(Path(out), results, failed) if is_batch and out is not None else None
        return BatchResult(tuple(paths), tuple(results), tuple(failures), index, is_batch)
    whole: list[tuple[Path, FippError]] = []  # recordings that failed as a whole (no report)
    for i, (rec, dest) in enumerate(zip(paths, outs, strict=False)):
        if on_recording is not None:
            on_recording(i, len(paths), rec, is_batch)
        try:
            res = run(rec, dest, cfg, start, goal, t, fmt, bars(i) if bars else None,
                      events(i, rec) if events else None)
        except FippError as exc:
            if not is_batch:
                raise
            failures.append((rec, exc))
            whole.append((rec, exc))
            if on_failure is not None:
                on_failure(rec, exc)
            continue
        results.append(res)
        for stage, stage_error in res.errors:  # the report was written; the recording still counts as failed
            failures.append((rec, type(stage_error)(f"{stage}: {stage_error.message}", stage_error.path)))
    index = write_index(Path(out), results, whole) if is_batch and out is not None else None
    return BatchResult(tuple(paths), tuple(results), tuple(failures), index, is_batch)


def _run_split(rec: Path, dest: Path | None, cfg: FippConfig, start: tuple[float, float] | None,
               goal: tuple[float, float] | None, t: float | None, fmt: str | None,
               bars: Callable[[int], StageBars] | None, events: Callable[[int, Path], StageEvents] | None,
               on_recording: Callable[[int, int, Path, bool], None] | None, workers: int,
               scheduler: str | None) -> BatchResult:
    """One recording with a cluster: its stages here (bars and events as a serial run), the work
    that splits by time windows (extract) on the cluster (``split.Mapper``); a task whose workers
    died fails the recording with a ``WorkerError`` naming it, its stage having written nothing."""
    from . import run
    from .distributed import WorkerError, client_for
    from .split import Mapper

    with client_for(workers, scheduler) as client:  # an unreachable scheduler: one line, nothing announced
        if on_recording is not None:
            on_recording(0, 1, rec, False)
        try:
            res = run(rec, dest, cfg, start, goal, t, fmt, bars(0) if bars else None,
                      events(0, rec) if events else None, mapper=Mapper(client))
        except WorkerError as exc:
            raise WorkerError(exc.message, exc.path or rec) from None
    failures = tuple((rec, type(e)(f"{stage}: {e.message}", e.path)) for stage, e in res.errors)
    return BatchResult((rec,), (res,), failures, None, False)


def write_index(out: Path, results: list[RunResult],
                failures: list[tuple[Path, FippError]] | None = None) -> Path:
    """OUT/index.html linking every recording's report, with its main metrics, and a row per
    recording of ``failures`` (those that failed as a whole: no report) with its error."""
    from ..report.html import write_index as write_index_html

    entries: list[dict[str, Any]] = []
    for rec, exc in failures or []:
        entries.append({"name": rec.name, "report": None, "metrics": {}, "labels": {}, "error": str(exc)})
    for r in results:
        m = r.session.file(layout.METRICS)
        doc: dict[str, Any] = {}
        if m.is_file():
            try:
                doc = json.loads(m.read_text())
            except (OSError, ValueError):
                doc = {}
        entries.append({"name": doc.get("recording", r.session.path.name), "report": r.session.file(layout.REPORT_HTML),
                        "metrics": doc.get("metrics", {}), "labels": doc.get("labels", {}),
                        "stage_errors": [f"{stage}: {e}" for stage, e in r.errors]})
    failed = entries[:len(entries) - len(results)]
    return write_index_html(entries[len(failed):] + failed, out / layout.INDEX_HTML)
