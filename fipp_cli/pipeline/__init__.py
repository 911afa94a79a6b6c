"""The job as stages: a registry of stages (``registry``), one runner (``runner``) and the
batch of ``fipp run`` over many recordings (``batch``).

``run`` is the whole job on one recording or session (ingest, extract, validate, plan,
report), skipping every stage that is current; ``open_or_ingest`` and ``ensure_flow`` are
the first stages alone, for scripts.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..config import FippConfig
from ..session import Session
from ..stages import STAGE_NAMES, STAGES, Stage, StageContext, StageOutput, digest, settings_hash
from .runner import (
    RunResult,
    StageBars,
    StageEvent,
    StageEvents,
    StageRun,
    default_session_dir,
    is_current,
    run_stages,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..flow.field import FlowField

__all__ = [
    "STAGES",
    "STAGE_NAMES",
    "RunResult",
    "Stage",
    "StageBars",
    "StageContext",
    "StageEvent",
    "StageEvents",
    "StageOutput",
    "StageRun",
    "default_session_dir",
    "digest",
    "ensure_flow",
    "is_current",
    "open_or_ingest",
    "run",
    "run_stages",
    "settings_hash",
]


def run(target: str | Path, out: str | Path | None, cfg: FippConfig, start: tuple[float, float] | None = None,
        goal: tuple[float, float] | None = None, t: float | None = None, fmt: str | None = None,
        bars: StageBars | None = None, events: StageEvents | None = None, mapper: Any = None) -> RunResult:
    """The whole job on one recording (or session): ingest, extract, validate, plan, report.

    Every stage that is current is skipped. ``start``/``goal`` give the query (else the
    automatic query crossing the dominant flow), ``t`` its flow frame time. A failed
    validation check does not stop the job (the report shows it); nor does a validate or
    plan stage that cannot run on this input: its error is recorded in session.json, shown
    in the report and returned in ``RunResult.errors``, and the stage is retried next time.
    ``mapper`` (``split.Mapper``) computes what splits by time windows (extract) on its cluster.
    """
    from ..plan.stage import PlanRequest

    return run_stages(target, cfg, until="report", out=out, fmt=fmt, keep_going=True, bars=bars, events=events,
                      params={"plan": PlanRequest(start, goal, t)}, mapper=mapper)


def open_or_ingest(target: str | Path, out: str | Path | None, cfg: FippConfig, fmt: str | None = None,
                   bars: StageBars | None = None) -> Session:
    """``target`` is a session (opened as is) or a recording, ingested into ``out`` unless
    ``out`` holds a current session of it."""
    return run_stages(target, cfg, until="ingest", out=out, fmt=fmt, bars=bars).session


def ensure_flow(session: Session, cfg: FippConfig, bars: StageBars | None = None) -> FlowField:
    """The session's flow field: loaded when current, else extracted and written."""
    res = run_stages(session, cfg, until="extract", bars=bars)
    if "extract" in res.outputs:
        field: FlowField = res.outputs["extract"].result
        return field
    from .. import layout
    from ..flow.field import FlowField

    return FlowField.load(session.file(layout.FLOW))
