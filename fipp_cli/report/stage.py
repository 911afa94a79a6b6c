"""The report stage: report.html, report.md, metrics.json and fipp.mcap from what the stages wrote."""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass

from .. import layout
from ..flow.stage import shared_field
from ..stages import StageContext, StageOutput
from ..validate.stage import PATHS
from . import write_report


@dataclass(frozen=True)
class ReportRequest:
    """Where the configuration shown in the report came from (a line of the report)."""

    config_source: str = "the settings of this fipp run"


def compute(ctx: StageContext) -> StageOutput:
    """Write the report files; the result is ``{role: path}`` of every file written."""
    request = ctx.params if isinstance(ctx.params, ReportRequest) else ReportRequest()
    field = shared_field(ctx) if ctx.session.recorded(layout.FLOW) else None
    written = write_report(ctx.session, ctx.cfg, field=field, progress=ctx.progress,
                           config_source=request.config_source, paths=ctx.shared.get(PATHS))
    summary = {
        "outputs": {role: p.name for role, p in written.items()},
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "config": ctx.cfg.to_dict()["report"],
    }
    return StageOutput(tuple(p.name for p in written.values()), summary, written)
