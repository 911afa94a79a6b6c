"""The ingest stage: a recording or table -> a session (tracks, poses, visibility map)."""

from __future__ import annotations

from typing import Any

from .. import layout, notices
from ..errors import BadInputError
from ..stages import StageContext, StageOutput
from .ingest import ingest


def compute(ctx: StageContext) -> StageOutput:
    """Ingest ``ctx.source`` into ``ctx.session``'s folder; the result is the ``IngestResult``."""
    if ctx.source is None:
        raise BadInputError("ingest needs a recording", ctx.session.path)
    with notices.collect() as warnings:
        res = ingest(ctx.source, ctx.session.path, ctx.cfg, ctx.fmt, ctx.progress)
    written = tuple(n for n in (layout.TRACKS, layout.POSES, layout.VISIBILITY) if ctx.session.file(n).is_file())
    info = res.session.info
    summary: dict[str, Any] = {"format": info.source.format, "people": info.tracks.people, "rows": info.tracks.rows,
                               "cloud_frames": info.cloud.frames if info.cloud else 0}
    if res.salvage:
        summary["salvage"] = list(res.salvage)
    if warnings:
        summary["warnings"] = warnings
    return StageOutput(written, summary, res)
