"""Figure of ``fipp plan``: paths over the frozen flow frame they were planned on."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from ...flow.field import FlowField
from ...flow.grid import Grid
from ...session import atomic_path
from .field import draw_field

if TYPE_CHECKING:  # pragma: no cover
    from ...plan.planner import Plan, PlanProblem

_STYLE = {
    "astar": ("tab:red", "-"),
    "lao": ("cyan", "-"),
    "shortest": ("black", "--"),
    "rollout": ("tab:orange", ":"),
    "astar:paper": ("magenta", "-."),
    "lao:paper": ("tab:pink", "-."),
}


def draw_frame(
    ax: Axes,
    grid: Grid,
    u: np.ndarray,
    v: np.ndarray,
    known: np.ndarray,
    obstacles: np.ndarray | None = None,
    blocked: np.ndarray | None = None,
    time: float = 0.0,
    model: str = "flow",
) -> None:
    """The frozen flow frame with the extract stage's ``draw_field`` (speed, arrows), then the
    inflation margin (light grey) and the static obstacles (dark grey) on top."""
    frame = FlowField(
        grid, np.array([time]), u[None].astype(np.float32), v[None].astype(np.float32), known[None].astype(bool), model
    )
    draw_field(ax, frame, 0)
    if blocked is not None and blocked.any():
        ax.imshow(
            np.where(blocked, 1.0, np.nan),
            origin="lower",
            extent=grid.extent,
            cmap="Greys",
            vmin=0,
            vmax=2,
            alpha=0.6,
            interpolation="nearest",
        )
    if obstacles is not None and obstacles.any():
        ax.imshow(
            np.where(obstacles, 1.0, np.nan),
            origin="lower",
            extent=grid.extent,
            cmap="Greys",
            vmin=0,
            vmax=1.2,
            interpolation="nearest",
        )


def plan_figure(
    problem: PlanProblem, plans: Sequence[Plan], dest: str | Path, title: str = "", model: str = "flow"
) -> Path:
    """Write a PNG of the plans (``fipp_cli.plan.planner.Plan``) over ``problem``'s flow frame."""
    fig, ax = plt.subplots(figsize=(8, 7))
    try:
        draw_frame(
            ax,
            problem.grid,
            problem.u,
            problem.v,
            problem.known,
            problem.obstacles,
            problem.blocked,
            problem.time,
            model,
        )
        for p in plans:
            color, ls = _STYLE.get(f"{p.planner}:{p.cost_model}", _STYLE.get(p.planner, ("tab:cyan", "-")))
            m = p.metrics
            ax.plot(
                p.xy[:, 0],
                p.xy[:, 1],
                color=color,
                ls=ls,
                lw=2,
                label=f"{p.planner} ({p.cost_model}): {m['length_m']:.1f} m, flow cost {m['flow_cost']:.1f}, "
                f"against flow {m['counterflow_m']:.1f} m",
            )
        ax.plot(*problem.start_xy, "o", color="tab:red", ms=9, label="start")
        ax.plot(*problem.goal_xy, "o", color="tab:green", ms=9, label="goal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_aspect("equal")
        ax.set_title(title or f"plan on the flow frame at t = {problem.time:.2f} s", fontsize=9)
        # below the map, so it never hides the start, the goal or a path
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=7, frameon=False)
        fig.tight_layout()
        dest = Path(dest)
        with atomic_path(dest) as tmp:
            fig.savefig(tmp, dpi=110, format="png", bbox_inches="tight")
    finally:
        plt.close(fig)
    return dest
