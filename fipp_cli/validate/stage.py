"""The validate stage on a session: build the fields, run the protocols, write the outputs."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Collection

import numpy as np

from ..config import FippConfig
from ..flow.field import FlowField
from ..session import Session, write_parquet_atomic
from ..tracks import Tracks
from .cliff import CliffComparison, compare_cliff, read_cliff, track_directions_vs_cliff
from .protocols import PROTOCOLS, FieldBuilder, Progress, ValidationResult, run_validation

VALIDATION_FILE = "validation.parquet"


def extract_builder(field: FlowField, cfg: FippConfig, visibility: dict | None) -> FieldBuilder:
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
) -> ValidationResult:
    """Run the protocols on a session's tracks against its flow field (nothing written)."""
    session.require()
    tracks = session.read_tracks()
    builder = extract_builder(field, cfg, session.read_visibility())
    return run_validation(
        tracks, field, cfg.validate, builder, protocols, progress,
        effective_config=cfg.to_dict(), source=str(session.path),
    )


def write_validation(
    session: Session, result: ValidationResult, cliff: CliffComparison | None = None,
    figures: list[Path] | None = None, seconds: float | None = None,
    cliff_ref: CliffComparison | None = None,
) -> dict[str, Any]:
    """Write ``SESSION/validation.parquet`` and the summary into session.json; return the summary."""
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
    session.update_info(validate=summary)
    return summary


def cliff_for(field: FlowField, path: str | Path, cfg: FippConfig) -> CliffComparison:
    """Read a CLiFF-map CSV and compare it with ``field``."""
    return compare_cliff(field, read_cliff(path), cfg.validate.cliff_min_speed_mps)


def cliff_reference(tracks: Tracks, path: str | Path, cfg: FippConfig) -> CliffComparison:
    """The same comparison for the tracks' own mean directions per CLiFF cell (the ceiling)."""
    return track_directions_vs_cliff(tracks, read_cliff(path), cfg.validate.cliff_min_speed_mps)


