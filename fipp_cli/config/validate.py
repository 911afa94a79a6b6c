"""Settings of ``fipp validate``."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ValidateConfig:
    """Settings for the validate stage (filled in by that stage)."""

    def validate(self) -> None:
        """Raise ValueError on a setting out of range."""
