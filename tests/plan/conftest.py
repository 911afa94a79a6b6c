"""Flow fields built by hand for the planner tests."""

from __future__ import annotations

import numpy as np

from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid
from fipp_cli.schema import VisibilityMap


def make_field(u: np.ndarray, v: np.ndarray, res: float = 0.5, x0: float = 0.0, y0: float = 0.0,
               known: np.ndarray | None = None) -> FlowField:
    """A one-frame field from (ny, nx) arrays of velocity."""
    ny, nx = u.shape
    k = np.ones((1, ny, nx), bool) if known is None else known[None]
    return FlowField(Grid(x0, y0, res, nx, ny), np.array([0.0]), u[None].astype(np.float32),
                     v[None].astype(np.float32), k)


def lanes(ny: int = 40, nx: int = 60, speed: float = 1.2) -> FlowField:
    """Lower half flows +x, upper half -x."""
    u = np.zeros((ny, nx))
    u[: ny // 2] = speed
    u[ny // 2:] = -speed
    return make_field(u, np.zeros((ny, nx)))


def visibility_for(field: FlowField, obstacles: np.ndarray) -> VisibilityMap:
    """A visibility map with static obstacles on the field's own grid."""
    return VisibilityMap.static(field.grid, obstacles)
