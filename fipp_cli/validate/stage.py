"""The validate stage on a session: build the fields, run the protocols, write the outputs."""

from __future__ import annotations

import time
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import layout
from ..config import FippConfig
from ..flow.dynamics import dynamics_forecaster
from ..flow.field import FlowField
from ..flow.stage import MAPPER, shared_field
from ..schema import VisibilityMap
from ..session import Session, file_hash, write_parquet_atomic
from ..stages import StageContext, StageOutput
from ..tracks import Tracks
from .cliff import CliffComparison, compare_cliff, read_cliff, track_directions_vs_cliff
from .protocols import PROTOCOLS, FieldBuilder, Progress, TaskMap, ValidationResult, run_validation

VALIDATION_FILE = layout.VALIDATION


@dataclass(frozen=True)
class ValidateRequest:
    """What ``fipp validate`` asks beyond the settings: which protocols, a CLiFF-map to compare
    with (and its hash, so a changed map reruns the stage), whether to draw the figures."""

    protocols: tuple[str, ...] = PROTOCOLS
    cliff_path: str | None = None
    cliff_hash: str | None = None
    figures: bool = True

    @classmethod
    def make(cls, protocols: Collection[str] = PROTOCOLS, cliff_path: str | Path | None = None,
             figures: bool = True) -> ValidateRequest:
        cliff = None if cliff_path is None else str(cliff_path)
        digest = file_hash(cliff) if cliff is not None and Path(cliff).is_file() else None
        return cls(tuple(protocols), cliff, digest, figures)


#: the key of this run's reconstruction paths in ``StageContext.shared`` (``protocols.PathSet``)
PATHS = "validation_paths"


def compute(ctx: StageContext) -> StageOutput:
    """Run the protocols, write validation.parquet and the figures; the summary is recorded."""
    from ..report.figures.validate import validation_figures

    t0 = time.perf_counter()
    request = ctx.params if isinstance(ctx.params, ValidateRequest) else ValidateRequest()
    field = shared_field(ctx)
    # one recording on a cluster (fipp run RECORDING --workers N): its tracks and origins there
    result = validate_session(ctx.session, field, ctx.cfg, request.protocols, ctx.progress, ctx.shared.get(MAPPER))
    cliff = cliff_ref = None
    if request.cliff_path is not None:
        cliff = cliff_for(field, request.cliff_path, ctx.cfg)
        cliff_ref = cliff_reference(ctx.session.read_tracks(), request.cliff_path, ctx.cfg)
    figures = (validation_figures(result, field, ctx.session.path, cliff, ctx.cfg.validate.figure_tracks)
               if request.figures else None)
    summary = write_validation(ctx.session, result, cliff, figures, time.perf_counter() - t0, cliff_ref)
    ctx.shared[PATHS] = result.paths  # the report's fipp.mcap shows them (not integrated twice)
    outputs = (VALIDATION_FILE, *[p.name for p in figures or []])
    return StageOutput(outputs, summary, result)


def extract_builder(field: FlowField, cfg: FippConfig, visibility: VisibilityMap | None) -> FieldBuilder:
    """Fields of subsets of the tracks on ``field``'s grid, with the extract settings."""
    from ..flow.extract import compute_field

    grid = field.grid

    def build(tracks: Tracks, times: np.ndarray) -> FlowField:
        return compute_field(tracks, grid, cfg.extract, visibility, times)

    return build


def validate_session(
    session: Session,
    field: FlowField,
    cfg: FippConfig,
    protocols: Collection[str] = PROTOCOLS,
    progress: Progress | None = None,
    tasks: TaskMap | None = None,
) -> ValidationResult:
    """Run the protocols on a session's tracks against its flow field (nothing written); ``tasks``
    (a cluster) runs the leave-one-out tracks and forecast origins."""
    session.require()
    from ..flow.extract import view_mask

    tracks = session.read_tracks()
    visibility = session.read_visibility()
    builder = extract_builder(field, cfg, visibility)
    return run_validation(
        tracks, field, cfg.validate, builder, protocols, progress,
        effective_config=cfg.to_dict(), source=str(session.path),
        forecaster=dynamics_forecaster(field.grid, cfg.extract),
        extract=cfg.extract, view=view_mask(visibility, field.grid), tasks=tasks,
    )


def write_validation(
    session: Session, result: ValidationResult, cliff: CliffComparison | None = None,
    figures: list[Path] | None = None, seconds: float | None = None,
    cliff_ref: CliffComparison | None = None,
) -> dict[str, Any]:
    """Write ``SESSION/validation.parquet``; return the summary the runner records."""
    write_parquet_atomic(session.file(VALIDATION_FILE), result.rows)
    summary = result.summary()
    summary["output"] = VALIDATION_FILE
    if cliff is not None:
        summary["cliff"] = cliff.summary()
    if cliff_ref is not None:
        summary["cliff_tracks_reference"] = cliff_ref.summary()
    if figures is not None:
        summary["figures"] = [p.name for p in figures]
    if seconds is not None:
        summary["seconds"] = round(seconds, 3)
    return summary


def cliff_for(field: FlowField, path: str | Path, cfg: FippConfig) -> CliffComparison:
    """Read a CLiFF-map CSV and compare it with ``field``."""
    return compare_cliff(field, read_cliff(path), cfg.validate.cliff_min_speed_mps)


def cliff_reference(tracks: Tracks, path: str | Path, cfg: FippConfig) -> CliffComparison:
    """The same comparison for the tracks' own mean directions per CLiFF cell (the ceiling)."""
    return track_directions_vs_cliff(tracks, read_cliff(path), cfg.validate.cliff_min_speed_mps)


