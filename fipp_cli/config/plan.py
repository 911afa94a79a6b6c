"""Settings of ``fipp plan``."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PlanConfig:
    """Settings for the plan stage (filled in by that stage)."""

    def validate(self) -> None:
        """Raise ValueError on a setting out of range."""
