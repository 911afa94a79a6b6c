"""Settings of ``fipp simulate``."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SimulateConfig:
    """Settings for the simulate stage (filled in by that stage)."""

    def validate(self) -> None:
        """Raise ValueError on a setting out of range."""
