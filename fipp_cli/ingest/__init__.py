"""Recording or table -> session: tracks in the fixed frame, sensor poses, visibility."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..config import FippConfig
from ..session import Session
from .ingest import IngestResult
from .ingest import ingest as _ingest


def ingest_recording(path: str | Path, out_dir: str | Path, cfg: FippConfig, fmt: str | None = None,
                     progress: Callable[[int, int], None] | None = None) -> Session:
    """Ingest ``path`` into ``out_dir`` and return the session."""
    return _ingest(path, out_dir, cfg, fmt, progress).session


__all__ = ["IngestResult", "ingest_recording"]
