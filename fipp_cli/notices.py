"""Warnings a stage gives without printing: one line each, naming the file, shown by the CLI.

Stage functions never print; they call :func:`warn` and go on. The CLI installs a sink
(``fipp: warning: <file>: <message>`` on stderr); without one, warnings are kept in the
list :func:`collect` yields (the tests use it) and, in any case, in the list of the
innermost :func:`collect` so that a stage can record them (ingest writes them into
``session.json``).

A warning given without a path names the input the command is working on
(:func:`set_input`, set by the CLI per recording), so that no line on stderr is without a file.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path

Sink = Callable[[str], None]

_sinks: list[Sink] = []
_collected: list[list[str]] = []
_input: list[str | None] = [None]


def set_input(path: str | Path | None) -> None:
    """The input being processed (a recording, session or table): named by warnings without a path."""
    _input[0] = None if path is None else str(path)


def current_input() -> str | None:
    """The input being processed, or None (set by :func:`set_input`)."""
    return _input[0]


def format_notice(message: str, path: str | Path | None = None) -> str:
    return f"{path}: {message}" if path is not None else message


def warn(message: str, path: str | Path | None = None) -> None:
    """One warning line (``path: message``) to the installed sink and every open collection."""
    line = format_notice(message, path)
    for bucket in _collected:
        bucket.append(line)
    shown = line if path is not None else format_notice(message, _input[0])
    for sink in _sinks[-1:]:
        sink(shown)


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
