"""Validation of a flow field against the tracks it should explain.

See :mod:`fipp_cli.validate.protocols` for the protocols (the paper's reconstruction,
leave-one-out, forecast against the constant-velocity model) and
:mod:`fipp_cli.validate.cliff` for the cross-check against a published CLiFF-map.
"""

from .cliff import CliffComparison, compare_cliff, dominant_directions, read_cliff
from .integrate import field_velocity, integrate_paths
from .protocols import (
    PROTOCOLS,
    DenseTracks,
    ErrorSummary,
    FieldBuilder,
    HorizonSummary,
    PathRows,
    PathSet,
    ValidationResult,
    observed_until,
    run_validation,
)
from .ragged import RaggedTracks
from .stage import VALIDATION_FILE, cliff_for, cliff_reference, extract_builder, validate_session, write_validation

__all__ = [
    "PROTOCOLS",
    "VALIDATION_FILE",
    "CliffComparison",
    "DenseTracks",
    "ErrorSummary",
    "FieldBuilder",
    "HorizonSummary",
    "PathRows",
    "PathSet",
    "RaggedTracks",
    "ValidationResult",
    "cliff_for",
    "cliff_reference",
    "compare_cliff",
    "dominant_directions",
    "extract_builder",
    "field_velocity",
    "integrate_paths",
    "observed_until",
    "read_cliff",
    "run_validation",
    "validate_session",
    "write_validation",
]
