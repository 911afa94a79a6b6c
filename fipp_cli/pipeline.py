"""Glue between stages: open a session or ingest a recording into one; load or compute
the flow field, recomputing only when its inputs or settings changed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from .config import FippConfig
from .errors import BadInputError
from .session import SESSION_FILE, TRACKS_FILE, Session, file_hash

Progress = Callable[[int, int], None]
FLOW_FILE = "flow.npz"


def default_session_dir(recording: str | Path) -> Path:
    """Where a session for a recording goes when no -o is given: ``./<name>.fipp``."""
    p = Path(recording)
    name = p.name.rstrip("/") or "session"
    return Path.cwd() / f"{Path(name).stem}.fipp"


def open_or_ingest(target: str | Path, out: str | Path | None, cfg: FippConfig, fmt: str | None = None,
                   progress: Progress | None = None) -> Session:
    """``target`` is a session folder (opened as is) or a recording/table (ingested into ``out``).

    A recording is re-ingested only when ``out`` holds no session made from the same
    input bytes with the same ingest settings.
    """
    target = Path(target)
    if target.is_dir() and (target / SESSION_FILE).is_file():
        if out is not None and Path(out).resolve() != target.resolve():
            raise BadInputError("is a session already; -o only applies when the input is a recording", target)
        return Session(target).require()
    if not target.exists():
        raise BadInputError("no such file or folder", target)
    out_dir = Path(out) if out is not None else default_session_dir(target)
    existing = Session(out_dir)
    if existing.exists():
        stage = existing.info.get("stages", {}).get("ingest", {})
        if stage.get("inputs_hash") == file_hash(target) and stage.get("config_hash") == cfg.section_hash("ingest"):
            return existing
    from .ingest import ingest_recording

    return ingest_recording(target, out_dir, cfg, fmt, progress)


def flow_is_current(session: Session, cfg: FippConfig) -> bool:
    """True when flow.npz exists and was made from the current tracks with these settings."""
    if not session.file(FLOW_FILE).is_file():
        return False
    rec = session.info.get("extract") or {}
    return (
        rec.get("config_hash") == cfg.section_hash("extract")
        and rec.get("tracks_hash") == file_hash(session.file(TRACKS_FILE))
    )


def ensure_flow(session: Session, cfg: FippConfig, progress: Progress | None = None):
    """The session's flow field: loaded when current, else extracted and saved."""
    from .flow.extract import extract, write_flow
    from .flow.field import FlowField

    if flow_is_current(session, cfg):
        return FlowField.load(session.file(FLOW_FILE))
    field = extract(session, cfg, progress)
    write_flow(session, field)
    return field
