"""Analytic flow fields and track tables for the validation tests."""

from __future__ import annotations

import numpy as np
import pytest

from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid
from fipp_cli.tracks import Tracks, make_table


def uniform_field(u: float, v: float, times: np.ndarray, grid: Grid | None = None) -> FlowField:
    """The same velocity everywhere and always."""
    grid = grid or Grid(-20.0, -20.0, 0.5, 80, 80)
    shape = (len(times), grid.ny, grid.nx)
    return FlowField(grid, np.asarray(times, float), np.full(shape, u, np.float32), np.full(shape, v, np.float32),
                     np.ones(shape, bool), "uniform")


def rotating_field(omega: float, times: np.ndarray, grid: Grid | None = None) -> FlowField:
    """Rigid rotation about the origin: (u, v) = omega * (-y, x) (linear, so bilinear sampling is exact)."""
    grid = grid or Grid(-6.0, -6.0, 0.5, 24, 24)
    xs, ys = grid.mesh()
    T = len(times)
    u = np.broadcast_to((-omega * ys).astype(np.float32), (T, *grid.shape)).copy()
    v = np.broadcast_to((omega * xs).astype(np.float32), (T, *grid.shape)).copy()
    return FlowField(grid, np.asarray(times, float), u, v, np.ones(u.shape, bool), "rotating")


def straight_tracks(n: int = 5, dt: float = 0.4, steps: int = 30, vel: tuple[float, float] = (1.0, 0.5),
                    stagger: int = 2) -> Tracks:
    """``n`` pedestrians walking straight at ``vel``, starting ``stagger`` frames apart."""
    t, ids, x, y = [], [], [], []
    for i in range(n):
        k = np.arange(i * stagger, i * stagger + steps)
        tt = k * dt
        t.append(tt)
        ids.append(np.full(len(k), i + 1))
        x.append(-5.0 + i * 0.7 + vel[0] * (tt - tt[0]))
        y.append(-3.0 + i * 0.9 + vel[1] * (tt - tt[0]))
    table, src = make_table(np.concatenate(t), np.concatenate(ids), np.concatenate(x), np.concatenate(y))
    return Tracks(table, "world", src)


@pytest.fixture
def tracks() -> Tracks:
    return straight_tracks()
