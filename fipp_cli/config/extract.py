"""Settings of ``fipp extract``."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ExtractConfig:
    """Settings for the extract stage (filled in by that stage)."""

    def validate(self) -> None:
        """Raise ValueError on a setting out of range."""
