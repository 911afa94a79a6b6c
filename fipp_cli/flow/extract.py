"""The extract stage: a session's tracks -> a per-frame ``FlowField`` (``SESSION/flow.npz``).

Per frame: pedestrians are mapped to grid cells, the chosen model (``fipp_cli.flow.models``)
gives a velocity at every cell with someone within ``h`` (fresh, in view or not: the tracker
sees them), visible cells with nobody near are zeroed (``paper``, or ``empty_cells: zero``)
or held, and a cell without a fresh estimate keeps its last one for ``memory_s`` seconds. Frames are
processed in time order, streaming: the extract stage hands each output frame to a
``FlowWriter`` as it is computed (``flow.npz``, a chunked store: one chunk in memory whatever
the recording's length); ``compute_field`` without a writer (validate's fields of subsets of
the tracks) holds the output frames in memory. With a mapper (``fipp run RECORDING --workers N``)
the frames are computed by time windows on a cluster (``plan_windows``, ``extract_window``): a
frame depends on the ``memory_s`` before it only, so each window, warmed up over that span,
gives the serial frames bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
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
from .fast import evaluate
from .field import FlowField
from .grid import Grid, check_cell_size
from .store import MAX_FLOW_SPEED_MPS, FlowWriter

Progress = Callable[[int, int], None]
#: ``map(fn, tasks)``: ``fn`` over ``tasks``, results in order (``fipp_cli.pipeline.split.Mapper.map``)
MapOrdered = Callable[[Callable[[Any], Any], Iterable[Any]], Iterator[Any]]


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
    mapper: MapOrdered | None = None,
) -> FlowField:
    """The flow field of a track table (any subset of rows) on ``grid``.

    ``times`` chooses the stored frames (default: every distinct stamp, thinned to
    ``cfg.output_rate_hz``); a stored frame at ``t`` is the state after all stamps <= t.
    ``visibility`` (the visibility map) tells which cells are seen empty in each frame
    (zeroed by ``paper`` and ``empty_cells: zero``); without it every cell counts as seen.
    With ``writer`` every output frame goes to it as it is computed and the result is the
    finished store, loaded lazily (``max_output_mb`` then caps its bytes on disk); without,
    the frames are held in memory (``max_output_mb`` caps their raw size).
    With ``mapper`` (``map(fn, tasks)`` yielding results in order, e.g. on a Dask cluster) the
    frames are computed by time windows (:func:`plan_windows`, :func:`extract_window`), the same
    frames bit for bit, and handed on in order as the windows come back.
    """
    try:
        return _compute_field(tracks, grid, cfg, visibility, times, progress, writer, mapper)
    except BaseException:
        if writer is not None:
            writer.abort()
        raise


@dataclass(frozen=True)
class _Stamps:
    """The usable rows sorted by time, and their distinct stamps (rows ``bounds[s]:bounds[s + 1]`` at ``stamps[s]``)."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    stamps: np.ndarray
    bounds: np.ndarray

    @staticmethod
    def of(t: np.ndarray, pos: np.ndarray, vel: np.ndarray) -> _Stamps:
        stamps, first = np.unique(t, return_index=True)
        return _Stamps(t, pos, vel, stamps, np.r_[first, len(t)].astype(np.int64))

    def cut(self, lo: int, hi: int) -> _Stamps:
        """The rows of stamps ``lo:hi``."""
        a, b = int(self.bounds[lo]), int(self.bounds[hi])
        return _Stamps(self.t[a:b], self.pos[a:b], self.vel[a:b], self.stamps[lo:hi], self.bounds[lo:hi + 1] - a)


class _Out:
    """Where the frames go: rows of held arrays ``(T, n)`` (returned, or a window's), or one frame
    buffer handed to ``writer`` (streaming)."""

    def __init__(self, T: int, n: int, writer: FlowWriter | None) -> None:
        self.writer = writer
        held = 0 if writer is not None else T
        self.u = np.zeros((held, n), dtype=np.float32)
        self.v = np.zeros((held, n), dtype=np.float32)
        self.k = np.zeros((held, n), dtype=bool)
        self._frame = (np.zeros(n, np.float32), np.zeros(n, np.float32), np.zeros(n, bool))

    def buffers(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self._frame if self.writer is not None else (self.u[i], self.v[i], self.k[i])

    def done(self, i: int) -> None:
        if self.writer is not None:
            self.writer.add(*self._frame)

    def put(self, k0: int, u: np.ndarray, v: np.ndarray, known: np.ndarray) -> None:
        """Frames ``k0:k0 + len(u)`` computed elsewhere (a window's)."""
        if self.writer is None:
            self.u[k0:k0 + len(u)], self.v[k0:k0 + len(u)], self.k[k0:k0 + len(u)] = u, v, known
            return
        for i in range(len(u)):
            self.writer.add(u[i], v[i], known[i])

    def frames(self, ny: int, nx: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.u.reshape(-1, ny, nx), self.v.reshape(-1, ny, nx), self.k.reshape(-1, ny, nx)


def _stamp_range(stamps: np.ndarray, out_t: np.ndarray, cfg: ExtractConfig) -> tuple[int, int]:
    """The stamps that can influence the frames ``out_t`` through the memory (those before
    ``out_t[0] - memory_s`` leave every cell unknown by then)."""
    lo = int(np.searchsorted(stamps, out_t[0] - cfg.memory_s - 1e-9, side="left"))
    hi = int(np.searchsorted(stamps, out_t[-1] + 1e-9, side="right"))
    return lo, hi


def _compute_field(
    tracks: Tracks,
    grid: Grid,
    cfg: ExtractConfig,
    visibility: VisibilityMap | None,
    times: np.ndarray | None,
    progress: Progress | None,
    writer: FlowWriter | None,
    mapper: MapOrdered | None,
) -> FlowField:
    rows = _Stamps.of(*_rows(tracks, cfg))
    out_t = output_times(rows.stamps, cfg, times)
    T, n = len(out_t), grid.nx * grid.ny
    if writer is None:
        _check_held_size(T, n, cfg)
    out = _Out(T, n, writer)
    if T == 0:
        return _finish(writer, grid, out_t, out.frames(grid.ny, grid.nx), cfg.model, {})
    lo, hi = _stamp_range(rows.stamps, out_t, cfg)
    windows = plan_windows(rows.stamps, out_t, cfg, n) if mapper is not None else []
    if len(windows) > 1 and mapper is not None:
        capped = _split(rows, grid, cfg, visibility, out_t, windows, out, progress, mapper)
    else:
        capped = _run_stamps(rows, grid, cfg, _View(visibility, grid), out_t, (lo, hi, lo), out, progress)
    meta: dict[str, Any] = {"model": cfg.model, "extract": _section(cfg), "frames_processed": hi - lo}
    if capped:
        meta["capped"] = _capped_summary(capped)
    return _finish(writer, grid, out_t, out.frames(grid.ny, grid.nx), cfg.model, meta)


def _run_stamps(rows: _Stamps, grid: Grid, cfg: ExtractConfig, view: _View, out_t: np.ndarray,
                span: tuple[int, int, int], out: _Out, progress: Progress | None) -> list[tuple[float, int, float]]:
    """Process stamps ``lo:hi`` of ``rows`` (``span = (lo, hi, own)``) in time order, emitting every
    frame of ``out_t`` into ``out`` once the stamps up to it are in; the frames where the model
    diverged among stamps ``own:hi`` (a window's warm-up is another window's)."""
    lo, hi, own = span
    stamps, bounds = rows.stamps, rows.bounds
    T, n = len(out_t), grid.nx * grid.ny
    last_u = np.zeros(n, dtype=np.float32)  # the stored precision
    last_v = np.zeros(n, dtype=np.float32)
    last_t = np.full(n, -np.inf)
    k_out = 0
    hold = cfg.empty_cells == "hold"
    capped: list[tuple[float, int, float]] = []  # (stamp, cells capped, peak speed) of the frames the model diverged

    def emit_until(t_limit: float) -> None:
        nonlocal k_out
        while k_out < T and out_t[k_out] < t_limit:
            fu, fv, known = out.buffers(k_out)
            np.greater_equal(last_t, out_t[k_out] - cfg.memory_s - 1e-9, out=known)
            np.multiply(last_u, known, out=fu)
            np.multiply(last_v, known, out=fv)
            # -0.0 -> +0.0: an unknown cell is 0 whatever the sign of its last value, which a window
            # of a split extract never saw
            np.add(fu, np.float32(0.0), out=fu)
            np.add(fv, np.float32(0.0), out=fv)
            out.done(k_out)
            k_out += 1

    for s in range(lo, hi):
        ts = stamps[s]
        emit_until(ts - 1e-9)
        a, b = bounds[s], bounds[s + 1]
        res = evaluate(grid, rows.pos[a:b], rows.vel[a:b], cfg)
        if res.capped and s >= own:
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
        if progress is not None and s >= own:
            progress(s - own + 1, hi - own)
    emit_until(np.inf)
    return capped


# -- by time windows ------------------------------------------------------------------------------------

#: raw MB (u, v, known) of the frames one window returns: a few windows in flight stay within a few hundred MB
WINDOW_MB = 96.0
#: a window spans at least this many ``memory_s`` (its warm-up, computed twice, is at most ~1/8 of its work)
MIN_WINDOW_MEMORIES = 8.0
#: a recording is split only into at least this many windows (else the serial loop, without a cluster's overhead)
MIN_WINDOWS = 2


@dataclass(frozen=True)
class Window:
    """Frames ``k0:k1`` of the output, computed from stamps ``lo:hi`` (``lo:own`` is the warm-up)."""

    k0: int
    k1: int
    lo: int
    own: int
    hi: int


@dataclass(frozen=True)
class WindowTask:
    """What a worker needs for one window: its rows (stamps ``lo:hi``, rebased), frame times, the
    visibility frames over its stamps, grid and settings (picklable, no file read)."""

    window: Window
    rows: _Stamps
    out_t: np.ndarray
    grid: Grid
    cfg: ExtractConfig
    visibility: VisibilityMap | None


@dataclass(frozen=True)
class WindowResult:
    """A window's frames ``(k1 - k0, ny * nx)`` and where the model diverged in its own stamps."""

    u: np.ndarray
    v: np.ndarray
    known: np.ndarray
    capped: list[tuple[float, int, float]]


def splittable(cfg: ExtractConfig) -> bool:
    """Whether windows can give the serial frames: the state a frame depends on reaches back
    ``memory_s`` (``empty_cells`` hold or zero alike: a cell not refreshed within it is unknown,
    0), so an infinite memory depends on the whole past and stays serial. ``fill_gaps_s`` and
    the velocities are computed once, over the whole table, before the split."""
    return bool(np.isfinite(cfg.memory_s))


def plan_windows(stamps: np.ndarray, out_t: np.ndarray, cfg: ExtractConfig, ncells: int,
                 window_mb: float | None = None) -> list[Window]:
    """The windows of a split extract, in order: each of whole frames, at most ``window_mb`` of
    raw frames (default ``WINDOW_MB``; but spanning at least ``MIN_WINDOW_MEMORIES`` x ``memory_s``), its
    warm-up reaching ``memory_s`` before its first frame. Empty when the settings or the length
    do not allow a split worth its overhead."""
    T = len(out_t)
    if T == 0 or not splittable(cfg):
        return []
    mb = WINDOW_MB if window_mb is None else window_mb
    per = max(1, int(mb * 1e6 // max(9 * ncells, 1)))
    span = float(out_t[-1] - out_t[0])
    if span > 0 and T > 1:  # frames per memory_s, on average
        per = max(per, int(np.ceil(MIN_WINDOW_MEMORIES * cfg.memory_s * (T - 1) / span)))
    if T < MIN_WINDOWS * per:
        return []
    k0s = np.arange(0, T, per)
    k1s = np.r_[k0s[1:], T]
    los = np.searchsorted(stamps, out_t[k0s] - cfg.memory_s - 1e-9, side="left")
    # a window's stamps end where the serial loop emits its last frame: the first stamp ts with
    # out_t[k1 - 1] < ts - 1e-9 (the loop's own test); the last window ends where the serial range does
    his = np.searchsorted(stamps - 1e-9, out_t[k1s - 1], side="right")
    his[-1] = _stamp_range(stamps, out_t, cfg)[1]
    owns = np.r_[los[0], his[:-1]]
    return [Window(int(a), int(b), int(lo), int(min(own, hi)), int(hi))
            for a, b, lo, own, hi in zip(k0s, k1s, los, owns, his, strict=True)]


def window_tasks(rows: _Stamps, grid: Grid, cfg: ExtractConfig, visibility: VisibilityMap | None,
                 out_t: np.ndarray, windows: list[Window]) -> Iterator[WindowTask]:
    """One task per window (made as the mapper asks for them)."""
    for w in windows:
        vis = visibility
        if vis is not None and len(vis.stamps) and w.hi > w.lo:
            first, last = rows.stamps[w.lo], rows.stamps[w.hi - 1]
            a = max(int(np.searchsorted(vis.stamps, first + 1e-9, side="right")) - 1, 0)
            b = max(int(np.searchsorted(vis.stamps, last + 1e-9, side="right")), a + 1)
            vis = replace(vis, stamps=vis.stamps[a:b], observed=vis.observed[a:b])
        yield WindowTask(w, rows.cut(w.lo, w.hi), out_t[w.k0:w.k1], grid, cfg, vis)


def extract_window(task: WindowTask) -> WindowResult:
    """The frames of one window (on a worker): the serial loop over the window's stamps."""
    w, grid = task.window, task.grid
    out = _Out(w.k1 - w.k0, grid.nx * grid.ny, None)
    nst = w.hi - w.lo
    capped = _run_stamps(task.rows, grid, task.cfg, _View(task.visibility, grid), task.out_t,
                         (0, nst, w.own - w.lo), out, None)
    return WindowResult(out.u, out.v, out.k, capped)


def _split(rows: _Stamps, grid: Grid, cfg: ExtractConfig, visibility: VisibilityMap | None, out_t: np.ndarray,
           windows: list[Window], out: _Out, progress: Progress | None,
           mapper: MapOrdered) -> list[tuple[float, int, float]]:
    """Frames by windows through ``mapper``, written into ``out`` in order as they come back."""
    capped: list[tuple[float, int, float]] = []
    total = windows[-1].hi - windows[0].lo
    tasks = window_tasks(rows, grid, cfg, visibility, out_t, windows)
    for w, res in zip(windows, mapper(extract_window, tasks), strict=True):
        out.put(w.k0, res.u, res.v, res.known)
        capped += res.capped
        if progress is not None:
            progress(w.hi - windows[0].lo, total)
    return capped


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
            dest: str | Path | None = None, mapper: MapOrdered | None = None) -> FlowField:
    """Read a session's tracks (and visibility map) and compute its flow field: in memory
    (nothing written), or, with ``dest``, streamed into the chunked store ``dest`` (memory
    flat in the recording's length; ``extract.max_output_mb`` caps its size on disk) and
    returned loaded lazily from it. ``mapper`` computes it by time windows (``compute_field``)."""
    session.require()
    tracks = session.read_tracks()
    vis = session.read_visibility()
    grid = grid_for(tracks, cfg.extract, vis)

    def provenance() -> dict[str, Any]:  # no timing: the same inputs give the same bytes (the record has it)
        return {"config": cfg.to_dict()}

    writer = FlowWriter(dest, grid, cfg.extract.max_output_mb, provenance) if dest is not None else None
    field = compute_field(tracks, grid, cfg.extract, vis, progress=progress, writer=writer, mapper=mapper)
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
