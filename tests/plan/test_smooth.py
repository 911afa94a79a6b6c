"""Grid paths pulled taut only where the straight segment stays free and costs no more."""

from __future__ import annotations

import numpy as np

from fipp_cli.plan.costs import flow_penalty
from fipp_cli.plan.smooth import _Field, _penalty, shortcut

RES = 0.25
PRM = np.array([2.0, 1.0, 1.5])  # flow weight, reference speed, saturation


def _centres(cells: list[tuple[int, int]]) -> np.ndarray:
    return np.array([[(ix + 0.5) * RES, (iy + 0.5) * RES] for iy, ix in cells])


def _elbow(n_diag: int, n_straight: int) -> list[tuple[int, int]]:
    """(iy, ix) cells: a diagonal leg, then a straight one along x."""
    cells = [(i, i) for i in range(n_diag + 1)]
    return cells + [(n_diag, n_diag + k) for k in range(1, n_straight + 1)]


def _cost(field: _Field, p: np.ndarray) -> float:
    return float(field.segments(p[:-1], p[1:])[1].sum())


def _length(p: np.ndarray) -> float:
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


def test_an_elbow_in_an_empty_area_becomes_the_straight_line() -> None:
    free = np.ones((30, 60), dtype=bool)
    pts = _centres(_elbow(10, 30))
    zero = np.zeros(free.shape)
    out = shortcut(pts, free, zero, zero, None, PRM, (0.0, 0.0), RES)
    np.testing.assert_array_equal(out, pts[[0, -1]])  # the ends kept, nothing between
    assert _length(out) < 0.95 * _length(pts)


def test_a_shortcut_never_crosses_a_blocked_cell() -> None:
    free = np.ones((30, 60), dtype=bool)
    free[3:12, 8:14] = False  # a block inside the elbow's corner
    cells = [(1, k) for k in range(17)] + [(1 + k, 16) for k in range(1, 14)] + [(14, 16 + k) for k in range(1, 25)]
    assert all(free[c] for c in cells)
    pts = _centres(cells)
    zero = np.zeros(free.shape)
    out = shortcut(pts, free, zero, zero, None, PRM, (0.0, 0.0), RES)
    assert len(out) > 2 and _length(out) < _length(pts)
    assert free[_cells_crossed(out)].all()


def _inside(path: np.ndarray, mask: np.ndarray) -> float:
    """Metres of ``path`` over cells of ``mask``."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    iy, ix = _cells_crossed(path)
    return float((mask[iy, ix].reshape(len(seg), -1).mean(axis=1) * seg).sum())


def _cells_crossed(path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.linspace(0.0, 1.0, 400)[None, :, None]
    samples = (path[:-1, None, :] + s * (path[1:] - path[:-1])[:, None, :]).reshape(-1, 2)
    return np.floor(samples[:, 1] / RES).astype(int), np.floor(samples[:, 0] / RES).astype(int)


def test_a_shortcut_against_the_flow_or_past_a_person_is_not_taken() -> None:
    """A detour along a lane that goes the robot's way, around a counter-flow band: pulling it
    straight would cross the band, which costs more, so the path keeps out of it."""
    free = np.ones((40, 60), dtype=bool)
    u = np.full(free.shape, 1.2)  # everybody walks +x ...
    v = np.zeros(free.shape)
    band = np.zeros(free.shape, dtype=bool)
    band[0:13, 20:40] = True
    u[band] = -1.2  # ... except in a counter-flow band across the straight line
    cells = [(5, k) for k in range(3)] + [(5 + k, 2 + k) for k in range(1, 18)]
    cells += [(22, 19 + k) for k in range(1, 22)] + [(22 - k, 40 + k) for k in range(1, 18)]
    cells += [(5, 57 + k) for k in range(1, 3)]
    pts = _centres(cells)
    flowless = np.zeros(free.shape)
    assert len(shortcut(pts, free, flowless, flowless, None, PRM, (0.0, 0.0), RES)) == 2  # without it: the line
    out = shortcut(pts, free, u, v, None, PRM, (0.0, 0.0), RES)
    assert len(out) > 2 and _length(out) < _length(pts)  # corners cut
    field = _Field(free, u, v, None, PRM, (0.0, 0.0), RES)
    assert _cost(field, out) <= _cost(field, pts) + 1e-9  # at no higher cost than the grid path's
    line = pts[[0, -1]]
    assert _inside(line, band) > 4.9 and _inside(out, band) < 0.5 * _inside(line, band)  # mostly around the band
    social = np.zeros(free.shape)
    social[band] = 5.0  # people on the line: the same detour, for the social cost
    around = shortcut(pts, free, flowless, flowless, social, PRM, (0.0, 0.0), RES)
    assert len(around) > 2 and _inside(around, band) < 0.5 * _inside(line, band)


def test_the_array_penalty_is_the_planners_flow_penalty() -> None:
    """The shortcut's cost must be the grid planner's, or it would take shortcuts the planner avoids."""
    rng = np.random.default_rng(7)
    fx, fy = rng.normal(0, 1.2, 200), rng.normal(0, 1.2, 200)
    fx[:5] = fy[:5] = 0.0  # no flow
    a = rng.uniform(-np.pi, np.pi, 200)
    ux, uy = np.cos(a), np.sin(a)
    got = _penalty(fx, fy, ux, uy, 1.0, 2.0)
    want = np.array([flow_penalty(*args, 1.0, 2.0) for args in zip(fx, fy, ux, uy, strict=True)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
