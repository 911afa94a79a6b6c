"""The extract stage: a session's tracks -> a per-frame ``FlowField`` (``SESSION/flow.npz``).

Per frame: pedestrians are mapped to grid cells, the chosen model (``fipp_cli.flow.models``)
gives a velocity at every cell with someone within ``h`` (fresh, in view or not: the tracker
sees them), visible cells with nobody near are zeroed (``paper``, or ``empty_cells: zero``)
or held, and a cell without a fresh estimate keeps its last one for ``memory_s`` seconds. Frames are
processed in time order, streaming: the extract stage hands each output frame to a
``FlowWriter`` as it is computed (``flow.npz``, a chunked store: one chunk in memory whatever
the recording's length); ``compute_field`` without a writer (validate's fields of subsets of
the tracks) holds the output frames in memory.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .. import layout
from ..config import FippConfig
from ..config.extract import ExtractConfig
from ..errors import BadInputError, UsageError
from ..notices import warn
from ..schema import VisibilityMap
from ..session import Session
from ..tracks import Tracks, finite_difference_velocities
from .field import FlowField
from .grid import Grid, check_cell_size
from .models import MODELS, neighbours
from .store import MAX_FLOW_SPEED_MPS, FlowWriter

Progress = Callable[[int, int], None]


def grid_for(tracks: Tracks, cfg: ExtractConfig, visibility: VisibilityMap | None = None) -> Grid:
    """The flow grid: over the area ever observed (``visibility.observed_ever``), or,
    without a visibility map (tables), over the tracks' extent plus ``margin_m``.

    Raises BadInputError when there is nothing to lay a grid over, UsageError when the
    grid would exceed ``max_cells``."""
    box = None
    if visibility is not None:
        vgrid = visibility.grid
        rows, cols = np.nonzero(visibility.observed_ever)
        if len(rows):
            r = vgrid.resolution
            box = (
                vgrid.x0 + cols.min() * r,
                vgrid.x0 + (cols.max() + 1) * r,
                vgrid.y0 + rows.min() * r,
                vgrid.y0 + (rows.max() + 1) * r,
            )
    if box is None:
        xy = tracks.table[["x", "y"]].to_numpy(dtype=np.float64)
        xy = xy[np.isfinite(xy).all(axis=1)]
        if len(xy) == 0:
            raise BadInputError("no tracked positions to lay a flow grid over", layout.TRACKS)
        m = cfg.margin_m
        box = (xy[:, 0].min() - m, xy[:, 0].max() + m, xy[:, 1].min() - m, xy[:, 1].max() + m)
    check_cell_size(box, cfg.resolution_m, "extract.resolution_m")  # 1e308: one cell over all, no field
    grid = Grid.covering(*box, cfg.resolution_m, local=True)  # the same cells for an area moved by kilometres
    if grid.nx * grid.ny > cfg.max_cells:
        raise UsageError(
            f"a {cfg.resolution_m} m grid over {box[1] - box[0]:.0f} x {box[3] - box[2]:.0f} m has "
            f"{grid.nx * grid.ny} cells, more than extract.max_cells={cfg.max_cells}; use a coarser --resolution"
        )
    return grid


class _View:
    """Per-frame observed-cell masks of the visibility map, resampled to the flow grid."""

    def __init__(self, visibility: VisibilityMap | None, grid: Grid) -> None:
        self.all = np.ones(grid.nx * grid.ny, dtype=bool)
        self.stamps: np.ndarray | None = None
        if visibility is None:
            return
        vgrid = visibility.grid
        xs, ys = grid.mesh()
        iy, ix, inside = vgrid.index(xs.ravel(), ys.ravel())
        self.flat = np.where(inside, iy * vgrid.nx + ix, 0)
        self.inside = inside
        self.nv = vgrid.nx * vgrid.ny
        self.stamps = visibility.stamps
        self.observed = visibility.observed
        if len(self.stamps) != len(self.observed):
            raise BadInputError("visibility stamps and observed rows differ in number", layout.VISIBILITY)
        self._cache: tuple[int, np.ndarray] | None = None

    def mask(self, t: float) -> np.ndarray:
        """Cells in view at ``t``: those of the latest cloud frame at or before ``t`` (the first frame before it)."""
        if self.stamps is None or len(self.stamps) == 0:
            return self.all
        k = int(np.searchsorted(self.stamps, t + 1e-9, side="right")) - 1
        k = max(k, 0)
        if self._cache is not None and self._cache[0] == k:
            return self._cache[1]
        bits = np.unpackbits(self.observed[k])[: self.nv].astype(bool)
        m = bits[self.flat] & self.inside
        self._cache = (k, m)
        result: np.ndarray = m
        return result


def view_mask(visibility: VisibilityMap | None, grid: Grid) -> Callable[[float], np.ndarray] | None:
    """The cells of ``grid`` in view at a time (flat mask) as the extractor sees them; None
    without a visibility map (every cell counts as seen)."""
    return None if visibility is None else _View(visibility, grid).mask


def output_times(stamps: np.ndarray, cfg: ExtractConfig, times: np.ndarray | None) -> np.ndarray:
    """The frame times to store: ``times`` if given, else every stamp thinned to ``output_rate_hz``."""
    if times is not None:
        out = np.unique(np.asarray(times, dtype=np.float64).ravel())
        out = out[np.isfinite(out)]
    else:
        out = np.asarray(stamps, dtype=np.float64)
        if cfg.output_rate_hz is not None and len(out):
            slot = np.round((out - out[0]) * cfg.output_rate_hz).astype(np.int64)  # jitter-proof
            out = out[np.unique(slot, return_index=True)[1]]
    if len(out) > cfg.max_output_frames:
        raise UsageError(
            f"{len(out)} output frames exceed extract.max_output_frames={cfg.max_output_frames}; "
            "set extract.output_rate_hz (e.g. 2.0) to store fewer"
        )
    return out


def compute_field(
    tracks: Tracks,
    grid: Grid,
    cfg: ExtractConfig,
    visibility: VisibilityMap | None = None,
    times: np.ndarray | None = None,
    progress: Progress | None = None,
    writer: FlowWriter | None = None,
) -> FlowField:
    """The flow field of a track table (any subset of rows) on ``grid``.

    ``times`` chooses the stored frames (default: every distinct stamp, thinned to
    ``cfg.output_rate_hz``); a stored frame at ``t`` is the state after all stamps <= t.
    ``visibility`` (the visibility map) tells which cells are seen empty in each frame
    (zeroed by ``paper`` and ``empty_cells: zero``); without it every cell counts as seen.
    With ``writer`` every output frame goes to it as it is computed and the result is the
    finished store, loaded lazily (``max_output_mb`` then caps its bytes on disk); without,
    the frames are held in memory (``max_output_mb`` caps their raw size).
    """
    try:
        return _compute_field(tracks, grid, cfg, visibility, times, progress, writer)
    except BaseException:
        if writer is not None:
            writer.abort()
        raise


def _compute_field(
    tracks: Tracks,
    grid: Grid,
    cfg: ExtractConfig,
    visibility: VisibilityMap | None,
    times: np.ndarray | None,
    progress: Progress | None,
    writer: FlowWriter | None,
) -> FlowField:
    model = MODELS[cfg.model]
    t_all, pos_all, vel_all = _rows(tracks, cfg)
    stamps, first = np.unique(t_all, return_index=True)
    bounds = np.r_[first, len(t_all)]
    out_t = output_times(stamps, cfg, times)
    T, n = len(out_t), grid.nx * grid.ny
    if writer is None:
        _check_held_size(T, n, cfg)
    held = 0 if writer is not None else T  # frames held in memory (none when streaming to a store)
    U = np.zeros((held, grid.ny, grid.nx), dtype=np.float32)
    V = np.zeros((held, grid.ny, grid.nx), dtype=np.float32)
    K = np.zeros((held, grid.ny, grid.nx), dtype=bool)
    frame_u = np.zeros(n, dtype=np.float32)  # the frame being emitted, when streaming
    frame_v = np.zeros(n, dtype=np.float32)
    frame_k = np.zeros(n, dtype=bool)
    view = _View(visibility, grid)
    last_u = np.zeros(n, dtype=np.float32)  # the stored precision
    last_v = np.zeros(n, dtype=np.float32)
    last_t = np.full(n, -np.inf)
    if T == 0:
        return _finish(writer, grid, out_t, (U, V, K), cfg.model, {})
    # only stamps that can influence a stored frame through the memory
    lo = int(np.searchsorted(stamps, out_t[0] - cfg.memory_s - 1e-9, side="left"))
    hi = int(np.searchsorted(stamps, out_t[-1] + 1e-9, side="right"))
    k_out = 0
    total = hi - lo
    hold = cfg.empty_cells == "hold"
    capped: list[tuple[float, int, float]] = []  # (stamp, cells capped, peak speed) of the frames the model diverged

    def emit_until(t_limit: float) -> None:
        nonlocal k_out
        while k_out < T and out_t[k_out] < t_limit:
            tau = out_t[k_out]
            fu, fv, known = (frame_u, frame_v, frame_k) if writer is not None else (
                U[k_out].reshape(-1), V[k_out].reshape(-1), K[k_out].reshape(-1))
            np.greater_equal(last_t, tau - cfg.memory_s - 1e-9, out=known)
            np.multiply(last_u, known, out=fu)
            np.multiply(last_v, known, out=fv)
            if writer is not None:
                writer.add(fu, fv, known)
            k_out += 1

    for j, s in enumerate(range(lo, hi)):
        ts = stamps[s]
        emit_until(ts - 1e-9)
        a, b = bounds[s], bounds[s + 1]
        nb = neighbours(grid, pos_all[a:b], vel_all[a:b], cfg.radius_m)
        res = model(nb, cfg)
        if res.capped:
            capped.append((float(ts), res.capped, res.peak_mps))
        in_view = view.mask(ts)
        if res.everywhere or not hold:  # every visible cell is fresh, 0 unless touched
            last_u[in_view] = 0.0
            last_v[in_view] = 0.0
            last_t[in_view] = ts
        # cells near a tracked person are fresh even where the cloud shows no ground: the
        # tracker sees the person (whose body hides the ground under them)
        last_u[res.cells] = res.vel[:, 0]
        last_v[res.cells] = res.vel[:, 1]
        last_t[res.cells] = ts
        if progress is not None:
            progress(j + 1, total)
    emit_until(np.inf)
    meta: dict[str, Any] = {"model": cfg.model, "extract": _section(cfg), "frames_processed": total}
    if capped:
        meta["capped"] = _capped_summary(capped)
    return _finish(writer, grid, out_t, (U, V, K), cfg.model, meta)


def _check_held_size(T: int, n: int, cfg: ExtractConfig) -> None:
    """Refuse a field of ``T`` frames x ``n`` cells held in memory beyond ``extract.max_output_mb``."""
    mb = T * n * 9 / 1e6  # u, v float32 + known bool
    if mb > cfg.max_output_mb:
        raise UsageError(
            f"a field of {T} frames x {n} cells needs {mb:.0f} MB, more than extract.max_output_mb="
            f"{cfg.max_output_mb:g}; lower extract.output_rate_hz or use a coarser --resolution"
        )


def _capped_summary(capped: list[tuple[float, int, float]]) -> dict[str, Any]:
    """The frames where the model diverged, (stamp, cells capped, peak speed) each, in a few numbers."""
    return {"frames": len(capped), "cells": sum(c for _, c, _ in capped), "first_t": capped[0][0],
            "peak_mps": max(p for _, _, p in capped), "bound_mps": MAX_FLOW_SPEED_MPS}


def _finish(writer: FlowWriter | None, grid: Grid, times: np.ndarray,
            frames: tuple[np.ndarray, np.ndarray, np.ndarray], model: str,
            meta: dict[str, Any]) -> FlowField:
    """The field as computed (in memory), or, streamed to ``writer``, its finished store loaded lazily."""
    if writer is None:
        return FlowField(grid, times, frames[0], frames[1], frames[2], model, meta)
    writer.finish(times, model, meta)
    return FlowField.load(writer.dest)


def track_rows(tracks: Tracks, cfg: ExtractConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ids, times, positions and velocities of the usable rows, sorted by track and time: rows
    with a non-finite time or position dropped, velocities as ``cfg.velocities`` says (central
    differences of each track's positions, or the table's own)."""
    tab = tracks.table
    xy = tab[["x", "y"]].to_numpy(dtype=np.float64)
    t = tab["t"].to_numpy(dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(xy).all(axis=1)
    tab = tab[ok].sort_values(["id", "t"], kind="stable").reset_index(drop=True)
    t = tab["t"].to_numpy(dtype=np.float64)
    pos = tab[["x", "y"]].to_numpy(dtype=np.float64)
    if cfg.velocities == "positions":
        vel = finite_difference_velocities(tab)
    else:
        vel = tab[["vx", "vy"]].to_numpy(dtype=np.float64)
    return tab["id"].to_numpy(), t, pos, vel


def _rows(tracks: Tracks, cfg: ExtractConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times, positions and velocities of the usable rows, sorted by time.

    Rows with a non-finite time or position are dropped. With ``velocities: positions`` the
    velocities are central differences of each track's positions. With ``fill_gaps_s > 0``
    a track is also placed, linearly interpolated, at every other stamp between two of its
    observations at most that far apart, so asynchronous tables (THOR: every person on its
    own clock) give every frame all the people present.
    """
    ids, t, pos, vel = track_rows(tracks, cfg)
    if cfg.fill_gaps_s > 0 and len(t):
        stamps = np.unique(t)
        cut = np.flatnonzero(np.diff(ids)) + 1
        extra_t, extra_p, extra_v = [], [], []
        for a, b in zip(np.r_[0, cut], np.r_[cut, len(t)], strict=False):  # one numpy pass per track
            tt = t[a:b]
            if len(tt) < 2:
                continue
            s = stamps[(stamps > tt[0]) & (stamps < tt[-1])]
            j = np.searchsorted(tt, s)
            s_ok = (tt[np.minimum(j, len(tt) - 1)] != s) & (tt[j] - tt[j - 1] <= cfg.fill_gaps_s)
            s, j = s[s_ok], j[s_ok]
            if not len(s):
                continue
            w = ((s - tt[j - 1]) / (tt[j] - tt[j - 1]))[:, None]
            extra_t.append(s)
            extra_p.append((1 - w) * pos[a:b][j - 1] + w * pos[a:b][j])
            extra_v.append((1 - w) * vel[a:b][j - 1] + w * vel[a:b][j])
        if extra_t:
            t = np.concatenate([t, *extra_t])
            pos = np.concatenate([pos, *extra_p])
            vel = np.concatenate([vel, *extra_v])
    order = np.argsort(t, kind="stable")
    return t[order], pos[order], vel[order]


def _section(cfg: ExtractConfig) -> dict[str, Any]:
    result: dict[str, Any] = FippConfig(extract=cfg).to_dict()["extract"]
    return result


def extract(session: Session, cfg: FippConfig, progress: Progress | None = None,
            dest: str | Path | None = None) -> FlowField:
    """Read a session's tracks (and visibility map) and compute its flow field: in memory
    (nothing written), or, with ``dest``, streamed into the chunked store ``dest`` (memory
    flat in the recording's length; ``extract.max_output_mb`` caps its size on disk) and
    returned loaded lazily from it."""
    session.require()
    tracks = session.read_tracks()
    vis = session.read_visibility()
    grid = grid_for(tracks, cfg.extract, vis)

    def provenance() -> dict[str, Any]:  # no timing: the same inputs give the same bytes (the record has it)
        return {"config": cfg.to_dict()}

    writer = FlowWriter(dest, grid, cfg.extract.max_output_mb, provenance) if dest is not None else None
    field = compute_field(tracks, grid, cfg.extract, vis, progress=progress, writer=writer)
    if writer is None:
        field.meta.update(provenance())
    capped = field.meta.get("capped")
    if capped:
        warn(divergence_notice(cfg.extract.model, capped, int(field.meta.get("frames_processed", 0))),
             dest if dest is not None else session.file(layout.TRACKS))
    return field


def divergence_notice(model: str, capped: dict[str, Any], frames: int) -> str:
    """One line: the model diverged (in how many frames, from when, how fast), what was done, what to do."""
    advice = ("the printed equation is a force read as m/s and is no usable field on a real crowd "
              "(docs/flow-model.md); --model langevin (the default) or kernel gives one" if model == "paper" else
              "lower extract.max_speed_mps / extract.force_gain_s, or use --model kernel")
    return (f"the {model} model diverged in {capped['frames']} of {frames} frames (first at t = "
            f"{capped['first_t']:.2f} s; up to {capped['peak_mps']:.3g} m/s in {capped['cells']} cells): capped at "
            f"{capped['bound_mps']:g} m/s, keeping the direction; {advice}")


def write_flow(session: Session, field: FlowField) -> None:
    """Write ``SESSION/flow.npz`` atomically, a chunked store (the runner records the stage in session.json)."""
    field.save(session.file(layout.FLOW))
