"""``fipp run --workers N`` / ``--scheduler ADDRESS``: recordings on a Dask cluster.

Each recording is one task: ``run_one`` on a worker calls ``fipp_cli.pipeline.run`` on it
(the same stages, skip rule and files as the serial loop), with its session folder on a file
system the workers share, and sends back what ``BatchResult`` needs (the session's path, the
stage runs, the summaries and the errors: no flow field travels). A recording whose task
fails (an internal error, a worker that died) is a failed recording; the others go on. A
session is written stage by stage and every file atomically, so a worker killed mid-run
leaves no half-written file: the stage it was in simply has no record, and a rerun redoes it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ..config import FippConfig
from ..errors import FippError, UsageError
from ..session import Session
from ..stages import StageOutput
from .runner import RunResult, StageRun

#: seconds to wait for an existing scheduler to answer
CONNECT_TIMEOUT_S = 5.0

#: What fipp's local cluster runs with (and ``configs/dask/fipp.yaml`` gives a cluster of your own).
#: Dask sets ``MALLOC_TRIM_THRESHOLD_`` in its workers; set at all, it turns off glibc's adaptive
#: mmap threshold, so every large temporary array is mapped, faulted in and unmapped again: the
#: same leave-one-out took 18 % more CPU in a worker than in the main process (None unsets it).
#: Its housekeeping, slowed down: the statistical profiler sampling every worker's stack each
#: 10 ms and the 20 ms event-loop tick cost an idle local cluster 11 % of a core
#: (docs/flow-model.md, "One recording on several cores").
QUIET: dict[str, Any] = {
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "500ms",
}

#: (recordings done, running, total, the recording just finished, its error or None)
Progress = Callable[[int, int, int, Path, "FippError | None"], None]


class WorkerError(FippError):
    """A recording's task did not complete on its worker (died, or an internal error) (exit 2)."""

    exit_code = 2


def _error_tuple(exc: FippError) -> tuple[type[FippError], str, str | None]:
    return type(exc), exc.message, exc.path


def _error_of(t: tuple[type[FippError], str, str | None]) -> FippError:
    cls, message, path = t
    return cls(message, path)


def run_one(recording: str, dest: str | None, cfg: FippConfig, start: tuple[float, float] | None,
            goal: tuple[float, float] | None, t: float | None, fmt: str | None) -> dict[str, Any]:
    """The whole job on one recording, on a worker; a picklable account of it."""
    from . import run

    try:
        res = run(Path(recording), dest, cfg, start, goal, t, fmt)
    except FippError as exc:
        return {"error": _error_tuple(exc)}
    return {
        "session": str(res.session.path),
        "stages": res.stages,
        "outputs": {name: (o.outputs, o.summary) for name, o in res.outputs.items()},
        "errors": [(name, _error_tuple(e)) for name, e in res.errors],
    }


def _result_of(doc: dict[str, Any]) -> RunResult | FippError:
    if "error" in doc:
        return _error_of(doc["error"])
    stages: tuple[StageRun, ...] = tuple(doc["stages"])
    outputs = {name: StageOutput(tuple(o), dict(s)) for name, (o, s) in doc["outputs"].items()}
    errors = tuple((name, _error_of(e)) for name, e in doc["errors"])
    return RunResult(Session(doc["session"]), stages, outputs, errors)


@contextlib.contextmanager
def client_for(workers: int, scheduler: str | None) -> Iterator[Any]:
    """A Dask client: of the cluster at ``scheduler``, else of a new local cluster of ``workers``
    processes (one thread each: the stages use numpy/numba on one core); closed on exit."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:  # pragma: no cover - a dependency
        raise UsageError("--workers/--scheduler need dask[distributed] (pip install 'dask[distributed]')") from None
    import dask

    with dask.config.set({"distributed.worker.daemon": False, "distributed.logging.distributed": "error", **QUIET}):
        if scheduler is not None:
            try:
                client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise UsageError(f"cannot reach the Dask scheduler at {scheduler!r} ({type(exc).__name__}: "
                                 f"{str(exc).splitlines()[0] if str(exc) else 'no answer'})"[:300]) from None
            with client:
                yield client
            return
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        with cluster, Client(cluster) as client:
            yield client


def run_distributed(paths: list[Path], outs: list[Path | None], cfg: FippConfig, start: tuple[float, float] | None,
                    goal: tuple[float, float] | None, t: float | None, fmt: str | None, workers: int,
                    scheduler: str | None, on_progress: Progress | None = None) -> list[RunResult | FippError]:
    """Every recording as one task on the cluster; results in the order of ``paths``."""
    from dask.distributed import as_completed

    with client_for(workers, scheduler) as client:
        futures = []
        for i, (rec, dest) in enumerate(zip(paths, outs, strict=True)):
            futures.append(client.submit(run_one, str(rec), None if dest is None else str(Path(dest).resolve()), cfg,
                                         start, goal, t, fmt, pure=False, key=f"fipp-run-{i}-{rec.name}", retries=0))
        where = {f.key: (i, rec) for i, (f, rec) in enumerate(zip(futures, paths, strict=True))}
        out: list[RunResult | FippError | None] = [None] * len(paths)
        done = 0
        for fut in as_completed(futures):
            i, rec = where[fut.key]
            try:
                item: RunResult | FippError = _result_of(fut.result())
            except Exception as exc:  # the task raised on its worker, or its worker died
                kind = type(exc).__name__
                why = "its worker died" if kind in ("KilledWorker", "CommClosedError") else f"{kind}: {exc}"
                item = WorkerError(f"did not complete on the Dask cluster ({why})"[:300], rec)
            out[i] = item
            done += 1
            if on_progress is not None:
                pending = sum(1 for f in futures if f.status == "pending")
                on_progress(done, min(pending, _nworkers(client, workers)), len(paths), rec,
                            item if isinstance(item, FippError) else None)
    return [o if o is not None else WorkerError("no result", p) for o, p in zip(out, paths, strict=True)]


def _nworkers(client: Any, default: int) -> int:
    try:
        return max(1, len(client.scheduler_info().get("workers", {})))
    except Exception:
        return default
