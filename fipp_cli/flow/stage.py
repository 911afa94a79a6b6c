"""The extract stage: a session's tracks (and visibility map) -> ``flow.npz`` (a chunked store) and its figures."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from .. import layout
from ..stages import StageContext, StageOutput
from .extract import extract
from .field import FlowField

#: the key of the flow field in ``StageContext.shared``
_SHARED = "field"
#: the key of the run's mapper in ``StageContext.shared`` (``fipp_cli.pipeline.split.Mapper``: the cluster of
#: ``fipp run RECORDING --workers N``), absent for a serial run
MAPPER = "mapper"


@dataclass(frozen=True)
class ExtractRequest:
    """What ``fipp extract`` asks beyond the settings: whether to draw the figures."""

    figures: bool = True


def flow_summary(field: FlowField, radius_m: float) -> dict[str, Any]:
    """What session.json records of a flow field (the report and ``fipp extract`` show it)."""
    g = field.grid
    return {
        "model": field.model,
        "output": layout.FLOW,
        "frames": int(len(field.times)),
        "grid": {"origin": [g.x0, g.y0], "resolution": g.resolution, "shape": [g.ny, g.nx]},
        "grid_shape": [g.ny, g.nx],
        "resolution_m": g.resolution,
        "radius_m": radius_m,
        "known_share": round(field.known_share(), 4) if len(field.times) else 0.0,
        "config": field.meta.get("extract", {}),
        **({"capped": field.meta["capped"]} if field.meta.get("capped") else {}),  # the model diverged (warned)
    }


def shared_field(ctx: StageContext) -> FlowField:
    """The session's flow field for a stage after extract: the one extract computed in this run, else loaded
    once (from ``flow.npz``) and shared with the stages that follow."""
    if _SHARED not in ctx.shared:
        ctx.shared[_SHARED] = FlowField.load(ctx.session.file(layout.FLOW))
    field: FlowField = ctx.shared[_SHARED]
    return field


def compute(ctx: StageContext) -> StageOutput:
    """Extract the field, write flow.npz (and flow_frame.png, flow_mean.png); result: the field."""
    request = ctx.params if isinstance(ctx.params, ExtractRequest) else ExtractRequest()
    mapper = ctx.shared.get(MAPPER)  # windows on the cluster, the same flow.npz
    field = extract(ctx.session, ctx.cfg, ctx.progress, dest=ctx.session.file(layout.FLOW), mapper=mapper)
    ctx.shared[_SHARED] = field
    outputs = [layout.FLOW]
    if request.figures:
        from ..report.figures.field import field_figures

        outputs += [p.name for p in field_figures(field, ctx.session.path)]
    return StageOutput(tuple(outputs), flow_summary(field, ctx.cfg.extract.radius_m), field)
