"""One recording on several cores: ``Mapper``, a function over tasks, results in order.

``fipp run RECORDING --workers N`` (one recording) runs its stages in this process and hands
the work that splits by time windows (extract: ``flow.extract.plan_windows``) to a ``Mapper``
on the Dask cluster ``--workers/--scheduler`` names: each window is one task, at most a few
in flight, their results taken back in order (so ``flow.npz`` is written here, frame after
frame, as a serial run writes it). A task whose worker died is retried by Dask on another
worker; one that keeps killing its workers (``KilledWorker``) fails the recording with a
``WorkerError`` naming the task, and the stage writes nothing (its writer is aborted).

A stage takes the mapper as ``ctx.shared[flow.stage.MAPPER]`` (a ``map(fn, tasks)`` callable;
None or absent: serial). The same object serves any stage whose work is a list of independent tasks: validate runs its
leave-one-out tracks and forecast origins on it, the state they share sent to every worker once
(``share``).
"""

from __future__ import annotations

import uuid
from collections import deque
from collections.abc import Callable, Generator, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import closing
from typing import Any, TypeVar

from .distributed import WorkerError

T = TypeVar("T")
R = TypeVar("R")

#: exception kinds Dask raises when a task's worker went away
_LOST = ("KilledWorker", "CommClosedError", "FutureCancelledError", "CancelledError")


class Mapper:
    """Map a picklable module-level function over picklable tasks, results in task order.

    ``client`` (a ``dask.distributed.Client``): each task one Dask task; else ``threads > 1``:
    a thread pool in this process (for work that releases the GIL); else one after the other
    here. ``in_flight`` bounds the tasks submitted and not yet taken back (default: workers
    + 1), so memory stays a few results whatever the number of tasks; tasks are drawn from
    the iterable only as they are submitted.
    """

    def __init__(self, client: Any = None, threads: int = 1, in_flight: int | None = None) -> None:
        if threads < 1:
            raise ValueError("threads must be >= 1")
        self.client = client
        self.threads = threads
        self.in_flight = max(1, in_flight if in_flight is not None else self.workers + 1)

    @property
    def workers(self) -> int:
        """Tasks that run at the same time: the cluster's worker threads, the threads, or 1."""
        if self.client is None:
            return self.threads
        try:
            info = self.client.scheduler_info().get("workers", {})
            return max(1, sum(int(w.get("nthreads", 1)) for w in info.values()))
        except Exception:
            return 1

    @property
    def parallel(self) -> bool:
        """Whether tasks may run side by side (a caller may then choose to split its work)."""
        return self.client is not None or self.threads > 1

    def share(self, obj: Any) -> Any:
        """``obj`` as tasks should hold it: sent once to every worker of the cluster (a Dask future
        that a task's arguments may hold, resolved there), or ``obj`` itself without a cluster."""
        if self.client is None:
            return obj
        return self.client.scatter(obj, broadcast=True, hash=False)

    def map(self, fn: Callable[[T], R], tasks: Iterable[T], label: str | None = None,
            ahead: int | None = None) -> Iterator[R]:
        """``fn(task)`` for every task, yielded in order. A task's exception is raised as it is
        (a ``FippError`` stays one); a task whose workers died raises ``WorkerError``. Tasks not
        yet taken back are cancelled when the caller stops early. ``label`` names the tasks in
        errors and Dask keys (default: ``fn``'s name). ``ahead``: tasks in flight for this call
        instead of ``in_flight``; tasks with small results of uneven length want many, or a long
        one at the head of the queue leaves the other workers idle while they wait on it."""
        bound = self.in_flight if ahead is None else max(1, ahead)
        if self.client is not None:
            return self._dask(fn, tasks, label or str(getattr(fn, "__name__", "task")), bound)
        if self.threads > 1:
            return self._threads(fn, tasks, bound)
        return (fn(t) for t in tasks)

    def __call__(self, fn: Callable[[T], R], tasks: Iterable[T]) -> Iterator[R]:
        return self.map(fn, tasks)

    def _dask(self, fn: Callable[[T], R], tasks: Iterable[T], label: str, bound: int) -> Iterator[R]:
        run = uuid.uuid4().hex[:8]
        stem = f"fipp-{label.replace(' ', '-')}-{run}"

        def submit(i: int, task: T) -> Any:
            return self.client.submit(fn, task, key=f"{stem}-{i}", pure=False, retries=0)

        with closing(self._in_order(submit, tasks, bound)) as futures:  # an early stop cancels the rest here
            for n, fut in futures:
                yield self._result(fut, n, label)

    def _result(self, fut: Any, n: int, label: str) -> Any:
        try:
            return fut.result()
        except Exception as exc:
            kind = type(exc).__name__
            if kind not in _LOST:
                raise
            raise WorkerError(f"{label}: task {n + 1} did not complete on the Dask cluster (its worker died: "
                              f"{kind})") from None

    def _threads(self, fn: Callable[[T], R], tasks: Iterable[T], bound: int) -> Iterator[R]:
        with ThreadPoolExecutor(self.threads) as pool, \
                closing(self._in_order(lambda _i, task: pool.submit(fn, task), tasks, bound)) as futures:
            for _, fut in futures:  # closed (the rest cancelled) before the pool waits for its threads
                yield fut.result()

    @staticmethod
    def _in_order(submit: Callable[[int, T], Any], tasks: Iterable[T],
                  bound: int) -> Generator[tuple[int, Any], None, None]:
        """``(i, future)`` of the tasks in order, at most ``bound`` submitted and not yet taken
        back (tasks drawn from the iterable only as they are submitted); the ones not taken back
        are cancelled when the caller stops early."""
        pending: deque[tuple[int, Any]] = deque()
        it = iter(tasks)
        i = 0
        try:
            while True:
                while len(pending) < bound:
                    task = next(it, _END)
                    if task is _END:
                        break
                    pending.append((i, submit(i, task)))
                    i += 1
                if not pending:
                    return
                yield pending.popleft()
        finally:
            for _, fut in pending:
                fut.cancel()


_END: Any = object()
