"""Warnings a stage gives without printing: one line each, naming the file, shown by the CLI.

Stage functions never print; they call :func:`warn` and go on. The CLI installs a sink
(``fipp: warning: <file>: <message>`` on stderr); without one, warnings are kept in the
list :func:`collect` yields (the tests use it) and, in any case, in the list of the
innermost :func:`collect` so that a stage can record them (ingest writes them into
``session.json``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path

Sink = Callable[[str], None]

_sinks: list[Sink] = []
_collected: list[list[str]] = []


def format_notice(message: str, path: str | Path | None = None) -> str:
    return f"{path}: {message}" if path is not None else message


def warn(message: str, path: str | Path | None = None) -> None:
    """One warning line (``path: message``) to the installed sink and every open collection."""
    line = format_notice(message, path)
    for bucket in _collected:
        bucket.append(line)
    for sink in _sinks[-1:]:
        sink(line)


@contextlib.contextmanager
def collect() -> Iterator[list[str]]:
    """Collect the warnings given inside the block (they still reach the sink)."""
    bucket: list[str] = []
    _collected.append(bucket)
    try:
        yield bucket
    finally:
        _collected.remove(bucket)


@contextlib.contextmanager
def sink(fn: Sink) -> Iterator[None]:
    """Send warnings given inside the block to ``fn`` (the CLI prints them on stderr)."""
    _sinks.append(fn)
    try:
        yield
    finally:
        _sinks.remove(fn)
