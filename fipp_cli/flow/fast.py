"""Compiled (numba) kernels of the flow: the ``langevin`` model in one pass, and the bilinear read
of a few points of a frame with a model's cells on top (``between.TrackedSampler``).

``models.langevin`` on ``models.neighbours`` builds the pedestrian-cell pairs and sums them with
``np.bincount``: about twenty small array operations per frame, which cost more in numpy's
per-call overhead than in arithmetic. Validation evaluates the model hundreds of thousands of
times (every stamp of every leave-one-out field, every time an integration step asks for a time
between frames), so that overhead was most of ``fipp validate --protocol all``'s time. Measured
on 60 people spread over a 230 x 160 grid (``h`` 1 m, 0.15 m cells): 1.36 ms numpy, 0.40 ms here.

``langevin_values`` gives the same ``CellValues`` as ``langevin(neighbours(...))``: the same cells,
and velocities equal to the last bits. The same pairs in the same order (pedestrian by pedestrian,
stencil offset by offset), the same sequential sums as ``np.bincount``, the same operations per
cell in the same order; the distance weights are computed by numpy once per stencil (the per-pair
distances are those stencil values), the frame's mean speed by numpy as before. The one change:
a speed is ``sqrt(x*x + y*y)`` where numpy calls ``hypot`` (which avoids an overflow the bounded
velocities never reach, at three times the cost): at most an ulp apart (1e-12 m/s in the tests).
``kernel_weighting: agreement`` (an ``exp`` per pair) keeps the numpy path (``evaluate``).
Tested against both in ``tests/flow/test_fast.py``.
"""

from __future__ import annotations

import math
import threading
from functools import lru_cache

import numba
import numpy as np

from ..config.extract import ExtractConfig
from .grid import Grid
from .models import MODELS, OUT_BOUND, V_EPS, CellValues, clean_inputs, disk_stencil, neighbours
from .store import MAX_FLOW_SPEED_MPS

#: kernel weightings the compiled pass implements (``agreement`` needs an exp per pair: numpy)
FAST_WEIGHTINGS = ("distance", "nearest")


@lru_cache(maxsize=32)
def _stencil(radius_cells: float, resolution: float, sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                                            np.ndarray]:
    """(dy, dx, distance m, distance weight) of the disk stencil, as ``neighbours`` and
    ``_kernel_weights`` compute them per pair (the same elementwise operations)."""
    sdy, sdx, sd = disk_stencil(radius_cells)
    dist = sd * resolution
    w = np.exp(-0.5 * (dist / sigma) ** 2)
    return sdy, sdx, dist, w


_SCRATCH = threading.local()


def _slots(ncells: int) -> np.ndarray:
    """This thread's scratch of ``_pairs`` for a grid of ``ncells`` cells (-1 everywhere)."""
    slot: np.ndarray | None = getattr(_SCRATCH, "slot", None)
    if slot is None or len(slot) != ncells:
        slot = np.full(ncells, -1, dtype=np.int64)
        _SCRATCH.slot = slot
    return slot


def fast_path(cfg: ExtractConfig) -> bool:
    """Whether ``evaluate`` takes the compiled pass for these settings."""
    return cfg.model == "langevin" and cfg.kernel_weighting in FAST_WEIGHTINGS


def evaluate(grid: Grid, pos: np.ndarray, vel: np.ndarray, cfg: ExtractConfig,
             frame_vel: np.ndarray | None = None) -> CellValues:
    """``MODELS[cfg.model](neighbours(grid, pos, vel, cfg.radius_m, frame_vel), cfg)``, compiled
    where ``fast_path`` says (the same cells, velocities to the last bits: module docstring)."""
    if not fast_path(cfg):
        return MODELS[cfg.model](neighbours(grid, pos, vel, cfg.radius_m, frame_vel), cfg)
    return langevin_values(grid, pos, vel, cfg, frame_vel)


def _frame_speed(everybody: np.ndarray, cfg: ExtractConfig) -> float:
    """The frame's mean speed (``alpha: speed``) or mean velocity's length (``vector``), as ``langevin``."""
    if not len(everybody):
        return 0.0
    if cfg.alpha == "vector":
        return float(np.hypot(*everybody.mean(axis=0)))
    return float(np.hypot(everybody[:, 0], everybody[:, 1]).mean())


def langevin_values(grid: Grid, pos: np.ndarray, vel: np.ndarray, cfg: ExtractConfig,
                    frame_vel: np.ndarray | None = None) -> CellValues:
    """The ``langevin`` model's cells and velocities for one frame (module docstring)."""
    pos, vel = clean_inputs(pos, vel)
    everybody = vel if frame_vel is None else clean_inputs(np.zeros((len(frame_vel), 2)), frame_vel)[1]
    if len(pos) == 0:
        return CellValues(np.zeros(0, dtype=np.int64), np.zeros((0, 2)))
    lim = 1e12
    ix = np.floor(np.clip((pos[:, 0] - grid.x0) / grid.resolution, -lim, lim)).astype(np.int64)
    iy = np.floor(np.clip((pos[:, 1] - grid.y0) / grid.resolution, -lim, lim)).astype(np.int64)
    sdy, sdx, dist, w = _stencil(cfg.radius_m / grid.resolution, grid.resolution, cfg.kernel_sigma_m)
    params = np.array([_frame_speed(everybody, cfg), cfg.alpha_max, cfg.xi, cfg.force_gain_s, cfg.max_speed_mps,
                       MAX_FLOW_SPEED_MPS, OUT_BOUND, V_EPS])
    cells, out, capped, peak = _langevin(ix, iy, vel, int(grid.nx), int(grid.ny), sdy, sdx, dist, w,
                                         cfg.kernel_weighting == "nearest", cfg.v_rel == "mean", params,
                                         _slots(int(grid.nx) * int(grid.ny)))
    return CellValues(cells, out, False, int(capped), float(peak))


@numba.njit(cache=True, nogil=True)
def _pairs(ix: np.ndarray, iy: np.ndarray, nx: int, ny: int, sdy: np.ndarray, sdx: np.ndarray,
           slot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """(pair cell index into the distinct cells, pair stencil index, pair pedestrian) in
    ``neighbours``' order, and the distinct cells ascending. ``slot`` (nx * ny,) is -1
    everywhere on entry and on return (scratch: a cell's index into the distinct cells)."""
    n, S = ix.shape[0], sdy.shape[0]
    cell = np.empty(n * S, dtype=np.int64)
    sidx = np.empty(n * S, dtype=np.int64)
    ped = np.empty(n * S, dtype=np.int64)
    seen = np.empty(n * S, dtype=np.int64)
    P = 0
    m = 0
    for p in range(n):
        for s in range(S):
            cy = iy[p] + sdy[s]
            cx = ix[p] + sdx[s]
            if cx >= 0 and cx < nx and cy >= 0 and cy < ny:
                c = cy * nx + cx
                if slot[c] < 0:
                    slot[c] = 0
                    seen[m] = c
                    m += 1
                cell[P] = c
                sidx[P] = s
                ped[P] = p
                P += 1
    # the distinct cells ascending: a scan of their bounding rows where that is cheaper than a sort
    lo, hi = ny * nx, -1
    for j in range(m):
        lo = min(lo, seen[j])
        hi = max(hi, seen[j])
    if m and hi - lo + 1 <= 16 * m:
        cells = np.empty(m, dtype=np.int64)
        j = 0
        for c in range(lo, hi + 1):
            if slot[c] == 0:
                cells[j] = c
                j += 1
    else:
        cells = np.sort(seen[:m])
    for j in range(m):
        slot[cells[j]] = j
    for q in range(P):
        cell[q] = slot[cell[q]]
    for j in range(m):
        slot[cells[j]] = -1
    return cell[:P], sidx[:P], ped[:P], cells


@numba.njit(cache=True, nogil=True)
def _finite(x: float, bound: float) -> float:  # pragma: no cover - compiled
    """``np.clip(np.nan_to_num(x, nan=0, posinf=bound, neginf=-bound), -bound, bound)``."""
    if np.isnan(x):
        return 0.0
    return min(max(x, -bound), bound)


@numba.njit(cache=True, nogil=True)
def _sums(pc: np.ndarray, sidx: np.ndarray, ped: np.ndarray, m: int, vel: np.ndarray, sdist: np.ndarray,
          sw: np.ndarray, nearest: bool) -> np.ndarray:  # pragma: no cover - compiled
    """Per cell (8, m): weight sum, weighted vx, vy sums, neighbour count, distance sum and
    maximum, neighbour vx, vy sums (``np.bincount``'s sequential order over the pairs)."""
    P = pc.shape[0]
    dmin = np.full(m, np.inf)
    if nearest:
        for q in range(P):
            d = sdist[sidx[q]]
            if d < dmin[pc[q]]:
                dmin[pc[q]] = d
    acc = np.zeros((8, m))
    for q in range(P):
        c = pc[q]
        d = sdist[sidx[q]]
        w = sw[sidx[q]]
        if nearest and not d <= dmin[c] + 1e-9:
            w = 0.0
        vx = vel[ped[q], 0]
        vy = vel[ped[q], 1]
        acc[0, c] += w
        acc[1, c] += vx * w
        acc[2, c] += vy * w
        if d > 0:
            acc[3, c] += 1.0
            acc[4, c] += d
            if d > acc[5, c]:
                acc[5, c] = d
            acc[6, c] += vx
            acc[7, c] += vy
    return acc


@numba.njit(cache=True, nogil=True)
def _langevin(ix: np.ndarray, iy: np.ndarray, vel: np.ndarray, nx: int, ny: int, sdy: np.ndarray, sdx: np.ndarray,
              sdist: np.ndarray, sw: np.ndarray, nearest: bool, mean: bool, params: np.ndarray,
              slot: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, float]:  # pragma: no cover - compiled
    s_avg, alpha_max, xi, gain, vmax, flow_max, bound, v_eps = (params[0], params[1], params[2], params[3],
                                                                params[4], params[5], params[6], params[7])
    pc, sidx, ped, cells = _pairs(ix, iy, nx, ny, sdy, sdx, slot)
    m = cells.shape[0]
    acc = _sums(pc, sidx, ped, m, vel, sdist, sw, nearest)
    wsum, sx, sy, cnt, dsum, dmax, rx, ry = acc[0], acc[1], acc[2], acc[3], acc[4], acc[5], acc[6], acc[7]
    keep = 0
    for c in range(m):
        if wsum[c] > 0:
            keep += 1
    out_cells = np.empty(keep, dtype=np.int64)
    out = np.empty((keep, 2))
    capped = 0
    peak = 0.0
    j = 0
    for c in range(m):
        if not wsum[c] > 0:
            continue
        vcx = sx[c] / wsum[c]
        vcy = sy[c] / wsum[c]
        if cnt[c] > 0 and dmax[c] > 0:
            mu = 1.0 - dsum[c] / max(cnt[c], 1.0) / dmax[c]
        else:
            mu = 0.0
        vrx, vry = rx[c], ry[c]
        if mean:
            vrx = vrx / max(cnt[c], 1.0)
            vry = vry / max(cnt[c], 1.0)
        alpha = min(math.sqrt(vrx * vrx + vry * vry) / s_avg, alpha_max) if s_avg > v_eps else 0.0
        g = xi - mu + alpha
        fx = g * vcx - alpha * vrx
        fy = g * vcy - alpha * vry
        ux = vcx + gain * fx
        uy = vcy + gain * fy
        s = math.sqrt(ux * ux + uy * uy)
        if s > vmax:
            scale = vmax / s
            ux = ux * scale
            uy = uy * scale
        # models._bounded: finite, within OUT_BOUND, capped at the storable speed
        ux = _finite(ux, bound)
        uy = _finite(uy, bound)
        s = math.sqrt(ux * ux + uy * uy)
        if s > peak:
            peak = s
        if s > flow_max:
            scale = flow_max / s
            ux = ux * scale
            uy = uy * scale
            capped += 1
        out_cells[j] = cells[c]
        out[j, 0] = ux
        out[j, 1] = uy
        j += 1
    return out_cells, out, capped, peak


@numba.njit(cache=True, nogil=True)
def _corner(c: int, fu: np.ndarray, fv: np.ndarray, cells: np.ndarray, cvel: np.ndarray, in_view: np.ndarray,
            zero: bool) -> tuple[float, float]:  # pragma: no cover - compiled
    """The field at flat cell ``c``: frame value, 0 if zeroed in view, the model's (float32) where it gave one."""
    u, v = fu[c], fv[c]
    if zero and in_view[c]:
        u, v = np.float32(0.0), np.float32(0.0)
    j = np.searchsorted(cells, c)
    if j < cells.shape[0] and cells[j] == c:
        u, v = cvel[j, 0], cvel[j, 1]
    return float(u), float(v)


@numba.njit(cache=True, nogil=True)
def local_bilinear(x: np.ndarray, y: np.ndarray, x0: float, y0: float, res: float, nx: int, ny: int,
                   fu: np.ndarray, fv: np.ndarray, cells: np.ndarray, cvel: np.ndarray, in_view: np.ndarray,
                   zero: bool) -> np.ndarray:  # pragma: no cover - compiled
    """(m, 2) at points: ``field.bilinear_rows`` (the same operations in the same order) over the
    cells of a frame ``fu, fv`` (flat float32) with a model's ``cells`` (ascending) and float32
    velocities ``cvel`` on top, after zeroing the cells ``in_view`` if ``zero``."""
    m = x.shape[0]
    out = np.zeros((m, 2))
    for i in range(m):
        fx = (x[i] - x0) / res - 0.5
        fy = (y[i] - y0) / res - 0.5
        ix0 = int(np.floor(fx))
        iy0 = int(np.floor(fy))
        ax = fx - ix0
        ay = fy - iy0
        ix0c = min(max(ix0, 0), nx - 1)
        ix1c = min(max(ix0 + 1, 0), nx - 1)
        iy0c = min(max(iy0, 0), ny - 1) * nx
        iy1c = min(max(iy0 + 1, 0), ny - 1) * nx
        inside = x[i] >= x0 and x[i] <= x0 + nx * res and y[i] >= y0 and y[i] <= y0 + ny * res
        if not inside:
            continue
        for comp in range(2):
            a00 = _corner(iy0c + ix0c, fu, fv, cells, cvel, in_view, zero)[comp]
            a01 = _corner(iy0c + ix1c, fu, fv, cells, cvel, in_view, zero)[comp]
            a10 = _corner(iy1c + ix0c, fu, fv, cells, cvel, in_view, zero)[comp]
            a11 = _corner(iy1c + ix1c, fu, fv, cells, cvel, in_view, zero)[comp]
            out[i, comp] = a00 * (1 - ax) * (1 - ay) + a01 * ax * (1 - ay) + a10 * (1 - ax) * ay + a11 * ax * ay
    return out
