"""Settings of ``fipp run`` and ``fipp report``: the automatic query, the planner comparison,
the report's figures and the Foxglove MCAP."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class ReportConfig:
    """Settings for the whole-job command and the report it writes.

    ``compare_planners`` run on the same query as ``plan.planner`` (and its flow-unaware
    baseline, ``plan.baseline``) so the report can show the planner against the baselines.
    The automatic query (when ``fipp run`` gets no ``--start/--goal``) crosses the dominant
    flow: see ``fipp_cli.plan.stage.auto_query`` and docs/report.md.
    """

    compare_planners: tuple[Literal["astar", "lao", "shortest", "rollout"], ...] = ("rollout",)
    query_min_speed_mps: float = 0.2
    query_margin_m: float = 1.0
    query_min_length_m: float = 3.0
    flow_frames: int = 4
    mcap: bool = True
    mcap_arrows_per_axis: int = 30
    mcap_min_arrow_speed_mps: float = 0.05

    def validate(self) -> None:
        """Raise ValueError on a setting out of range."""
        if self.query_min_speed_mps < 0:
            raise ValueError("query_min_speed_mps must be >= 0")
        if self.query_margin_m < 0:
            raise ValueError("query_margin_m must be >= 0")
        if not self.query_min_length_m > 0:
            raise ValueError("query_min_length_m must be > 0")
        if not 1 <= self.flow_frames <= 12:
            raise ValueError("flow_frames must be in 1..12")
        if not 2 <= self.mcap_arrows_per_axis <= 200:
            raise ValueError("mcap_arrows_per_axis must be in 2..200")
        if self.mcap_min_arrow_speed_mps < 0:
            raise ValueError("mcap_min_arrow_speed_mps must be >= 0")
