"""Any-angle shortcuts of a grid path where they cost no more (``experiment.smooth_path``).

A path on an 8-connected grid runs in steps of 45 degrees: between two points it may follow an
"elbow" (a diagonal leg, then a straight one) up to 8 % longer than the line joining them, and a
path follower aiming 1 m ahead drives that elbow. Replanning every half second from a new
position redraws the elbow somewhere else, so the robot weaves (docs/experiment.md, "Path
shortcuts").

``shortcut`` pulls the path taut, greedily: from the first point it jumps to the farthest later
point whose straight segment (1) crosses free cells only (sampled every quarter cell, the
walls inflated by the robot as the planner has them) and (2) costs no more than the path it
replaces, both measured by the same sampler: per metre ``1 + w * pen(d, f) + social`` with
``pen`` the ``fipp`` cost model's flow penalty (``plan.costs.flow_penalty``) of the segment's
direction ``d`` through the flow of the cell under each sample, and ``social`` the planner's
social cost of that cell. A shortcut that leaves a lane for a cell against the flow, or cuts
close to a person, costs more and is not taken; in an empty, flowless area the result is the
straight line. The path's ends are kept. Vectorised over the candidate end points of each jump.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]

#: samples per cell along a segment (a quarter cell: no corner of a blocked cell is cut by more)
SAMPLES_PER_CELL = 4
#: relative slack of the cost comparison (rounding of the two samplings)
COST_SLACK = 1e-9


def _penalty(fx: F64, fy: F64, ux: F64, uy: F64, ref: float, sat: float) -> F64:
    """``plan.costs.flow_penalty`` over arrays (0 where there is no flow)."""
    m = np.hypot(fx, fy)
    along = fx * ux + fy * uy
    with np.errstate(invalid="ignore", divide="ignore"):
        pen = np.where(m > 0, (m - along) / (2.0 * np.where(m > 0, m, 1.0)) * np.minimum(m, sat) / ref, 0.0)
    out: F64 = pen
    return out


class _Field:
    """What the sampler reads on the planner's grid: free cells, flow, social cost, weights."""

    def __init__(self, free: NDArray[np.bool_], u: F64, v: F64, social: F64 | None, prm: F64,
                 origin: tuple[float, float], res: float) -> None:
        self.free, self.u, self.v = free, u, v
        self.social = np.zeros(free.shape) if social is None else social
        self.w, self.ref, self.sat = float(prm[0]), float(prm[1]), float(prm[2])
        self.x0, self.y0 = origin
        self.res = res

    def segments(self, a: F64, b: F64) -> tuple[NDArray[np.bool_], F64]:
        """For segments ``a[k] -> b[k]`` (k, 2): whether each stays on free cells, and its cost."""
        d = b - a
        length = np.hypot(d[:, 0], d[:, 1])
        n = np.maximum(1, np.ceil(length / self.res * SAMPLES_PER_CELL).astype(np.int64))
        N = int(n.max())
        s = (np.arange(N)[None, :] + 0.5) / n[:, None]  # sample midpoints, (k, N)
        valid = s < 1.0
        px = a[:, 0:1] + s * d[:, 0:1]
        py = a[:, 1:2] + s * d[:, 1:2]
        ny, nx = self.free.shape
        ix = np.clip(np.floor((px - self.x0) / self.res).astype(np.int64), 0, nx - 1)
        iy = np.clip(np.floor((py - self.y0) / self.res).astype(np.int64), 0, ny - 1)
        ok: NDArray[np.bool_] = np.asarray((self.free[iy, ix] | ~valid).all(axis=1))
        with np.errstate(invalid="ignore", divide="ignore"):
            ux = np.where(length > 0, d[:, 0] / np.where(length > 0, length, 1.0), 0.0)[:, None]
            uy = np.where(length > 0, d[:, 1] / np.where(length > 0, length, 1.0), 0.0)[:, None]
        pen = _penalty(self.u[iy, ix], self.v[iy, ix], ux, uy, self.ref, self.sat)
        per_m = 1.0 + self.w * pen + self.social[iy, ix]
        cost: F64 = np.where(valid, per_m, 0.0).sum(axis=1) * (length / n)
        return ok, cost


def shortcut(points: F64, free: NDArray[np.bool_], u: F64, v: F64, social: F64 | None, prm: F64,
             origin: tuple[float, float], res: float) -> F64:
    """``points`` (n, 2) m, a path on the grid (``free`` (ny, nx), flow ``u, v`` m/s, ``social``
    cost per metre, ``prm`` the planner's (flow weight, reference speed, saturation); grid
    ``origin`` (x0, y0) and cell size ``res``) pulled taut where that costs no more (module docstring)."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) <= 2:
        return pts
    field = _Field(free, u, v, social, prm, origin, res)
    _, edge = field.segments(pts[:-1], pts[1:])
    cum = np.r_[0.0, np.cumsum(edge)]  # the path's own cost from its start, by the same sampler
    out = [pts[0]]
    i = 0
    n = len(pts)
    while i < n - 1:
        js = np.arange(i + 2, n)
        j = i + 1
        if len(js):
            ok, cost = field.segments(np.broadcast_to(pts[i], (len(js), 2)), pts[js])
            better = ok & (cost <= (cum[js] - cum[i]) * (1.0 + COST_SLACK) + COST_SLACK)
            if better.any():
                j = int(js[np.flatnonzero(better)[-1]])
        out.append(pts[j])
        i = j
    return np.array(out)
