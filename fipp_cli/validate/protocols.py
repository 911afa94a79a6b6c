"""The validation protocols: the paper's reconstruction, leave-one-out and forecasting.

- **reconstruction** (the paper's check, in-sample): every track lasting at least
  ``min_duration_s`` starts at its first tracked position and is moved through the field
  built from *all* tracks until its last stamp; its error is the mean distance to the
  tracked positions at the tracked stamps after the first. Passes when the mean over
  tracks is at most ``threshold_m``.
- **loo** (leave-one-out): the same, through a field built without that pedestrian,
  computed only on the frames of that track's lifespan.
- **forecast**: at origins ``t0`` every ``forecast_stride_s``, a field built only from
  rows with ``t <= t0`` (velocities re-derived from those rows, so no future position
  leaks in) predicts each pedestrian's next ``H`` s from its position; compared on the
  very same cases with the constant-velocity model (CVM) and with a blend of the
  pedestrian's own velocity (weight ``exp(-lead/blend_tau_s)``) and the flow (the rest,
  falling back to the own velocity where the field has no estimate). ADE and FDE. A
  ``static`` predictor (the pedestrian stays at ``p(t0)``) is reported beside them: what a
  predictor that merely stops would score.

The current velocity at ``t0`` is the backward difference of positions over
``velocity_window_s`` (never a central difference, which would use ``t0 + dt``).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ..config.extract import ExtractConfig
from ..config.validate import ValidateConfig
from ..errors import BadInputError, FippError, UsageError
from ..flow.between import ViewMask
from ..flow.field import FlowField, bilinear_rows, frame_of
from ..tracks import FILTERED_COLUMNS, Tracks, finite_difference_velocities
from .integrate import VelocityFn, field_velocity, integrate_paths, integrate_rows, known_sampler
from .ragged import RaggedTracks, RowIndex

PROTOCOLS: tuple[str, ...] = ("reconstruction", "loo", "forecast")
PREDICTORS: tuple[str, ...] = ("flow", "cvm", "blend", "static", "dynamics")

#: ``builder(tracks, times) -> FlowField``: a field from a subset of the tracks, on ``times`` only.
FieldBuilder = Callable[[Tracks, np.ndarray], FlowField]
#: ``forecaster(observed, t0, start (m, 2), velocity (m, 2), leads (L,)) -> positions (m, L, 2)``: the
#: map-of-dynamics predictor, given only the rows observed up to ``t0``.
Forecaster = Callable[[Tracks, float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
Progress = Callable[[int, int], None]

ROW_COLUMNS: tuple[str, ...] = (
    "protocol", "id", "t0_s", "horizon_s", "n_points",
    "flow_ade_m", "flow_fde_m", "flow_max_m",
    "cvm_ade_m", "cvm_fde_m", "blend_ade_m", "blend_fde_m", "static_ade_m", "static_fde_m",
    "dynamics_ade_m", "dynamics_fde_m",
)
_EPS = 1e-6


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class ErrorSummary:
    """Per-track errors of one protocol, summarised over tracks (metres)."""

    tracks: int
    mean_error_m: float | None
    median_error_m: float | None
    p90_error_m: float | None
    mean_final_error_m: float | None

    @classmethod
    def of(cls, ade: np.ndarray, fde: np.ndarray) -> ErrorSummary:
        ade = ade[np.isfinite(ade)]
        fde = fde[np.isfinite(fde)]
        if ade.size == 0:
            return cls(0, None, None, None, None)
        return cls(
            int(ade.size), float(ade.mean()), float(np.median(ade)), float(np.percentile(ade, 90)),
            float(fde.mean()) if fde.size else None,
        )


@dataclass(frozen=True)
class HorizonSummary:
    """Forecast errors at one horizon, every predictor on the same cases (metres)."""

    horizon_s: float
    cases: int
    flow_ade_m: float | None
    cvm_ade_m: float | None
    blend_ade_m: float | None
    flow_fde_m: float | None
    cvm_fde_m: float | None
    blend_fde_m: float | None
    static_ade_m: float | None = None
    static_fde_m: float | None = None
    dynamics_ade_m: float | None = None
    dynamics_fde_m: float | None = None

    @property
    def flow_beats_cvm(self) -> bool | None:
        if self.flow_ade_m is None or self.cvm_ade_m is None:
            return None
        return self.flow_ade_m < self.cvm_ade_m

    @property
    def blend_beats_cvm(self) -> bool | None:
        if self.blend_ade_m is None or self.cvm_ade_m is None:
            return None
        return self.blend_ade_m < self.cvm_ade_m

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["flow_beats_cvm"] = self.flow_beats_cvm
        d["blend_beats_cvm"] = self.blend_beats_cvm
        return d


class PathRows:
    """Paths stored per track (rows ``offsets[j]:offsets[j+1]`` at stamps ``k``) read as the
    (n, K, 2) NaN-padded array they used to be: ``[j]`` is track ``j`` over every stamp,
    ``[:, k]`` every track at stamp ``k``; nothing of size n x K is ever held."""

    def __init__(self, pos: np.ndarray, offsets: np.ndarray, k: np.ndarray, n_stamps: int) -> None:
        self.pos, self.offsets, self.k, self.n_stamps = pos, offsets, k, n_stamps
        self._by_stamp: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    @property
    def shape(self) -> tuple[int, int, int]:
        return (len(self.offsets) - 1, self.n_stamps, 2)

    def __len__(self) -> int:
        return len(self.offsets) - 1

    def row(self, j: int) -> np.ndarray:
        """(K, 2) track ``j`` at every stamp (NaN where it has no row)."""
        out = np.full((self.n_stamps, 2), np.nan)
        a, b = int(self.offsets[j]), int(self.offsets[j + 1])
        out[self.k[a:b]] = self.pos[a:b]
        return out

    def column(self, k: int) -> np.ndarray:
        """(n, 2) every track at stamp ``k`` (NaN where a track has no row there)."""
        if self._by_stamp is None:
            order = np.argsort(self.k, kind="stable")
            track = np.repeat(np.arange(len(self)), np.diff(self.offsets))[order]
            self._by_stamp = (order, track, np.searchsorted(self.k[order], np.arange(self.n_stamps + 1)))
        order, track, bounds = self._by_stamp
        out = np.full((len(self), 2), np.nan)
        sl = slice(int(bounds[k]), int(bounds[k + 1]))
        out[track[sl]] = self.pos[order[sl]]
        return out

    def __getitem__(self, key: Any) -> np.ndarray:
        if isinstance(key, tuple) and len(key) == 2 and key[0] == slice(None) and isinstance(key[1], (int, np.integer)):
            return self.column(int(key[1]))
        if isinstance(key, (int, np.integer)):
            return self.row(int(key))
        raise TypeError(f"PathRows reads [j] or [:, k], not {key!r}")

    def __iter__(self) -> Iterator[np.ndarray]:
        return (self.row(j) for j in range(len(self)))


@dataclass(frozen=True)
class PathSet:
    """Tracked and reconstructed paths of some tracks, for figures: read as (n, K, 2)
    NaN-padded (``PathRows``), stored per track (the reconstruction at the tracked stamps)."""

    ids: np.ndarray
    times: np.ndarray
    tracked: PathRows
    predicted: PathRows
    error_m: np.ndarray  # (n,) mean error per track


@dataclass(frozen=True)
class ValidationResult:
    """Everything ``fipp validate`` measured: per-case rows, summaries, paths for figures."""

    rows: pd.DataFrame
    reconstruction: ErrorSummary | None
    loo: ErrorSummary | None
    forecast: dict[float, HorizonSummary]
    lead_curve: pd.DataFrame  # lead_s, cases, flow_m, cvm_m, blend_m
    threshold_m: float
    protocols: tuple[str, ...]
    paths: PathSet | None
    model: str
    config: dict[str, Any] = field(default_factory=dict)
    forecast_origins: int = 0
    worst: tuple[dict[str, Any], ...] = ()
    forecast_positions: str = ""  # what forecasts started from (``forecast_positions_used``)

    @property
    def passed(self) -> bool | None:
        """The paper's check: reconstruction mean <= threshold (None when not run or no track)."""
        r = self.reconstruction
        if r is None or r.mean_error_m is None:
            return None
        return r.mean_error_m <= self.threshold_m

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (what ``--json`` prints and session.json records)."""
        r = self.reconstruction or ErrorSummary(0, None, None, None, None)
        lo = self.loo
        return {
            "model": self.model,
            "protocols": list(self.protocols),
            "threshold_m": self.threshold_m,
            "passed": self.passed,
            "tracks": r.tracks,
            "mean_error_m": r.mean_error_m,
            "median_error_m": r.median_error_m,
            "p90_error_m": r.p90_error_m,
            "mean_final_error_m": r.mean_final_error_m,
            "loo_tracks": None if lo is None else lo.tracks,
            "loo_mean_error_m": None if lo is None else lo.mean_error_m,
            "loo_median_error_m": None if lo is None else lo.median_error_m,
            "loo_p90_error_m": None if lo is None else lo.p90_error_m,
            "forecast_origins": self.forecast_origins,
            "forecast_positions": self.forecast_positions,
            "worst_tracks": [dict(w) for w in self.worst],
            "forecast": {_hkey(h): s.to_dict() for h, s in sorted(self.forecast.items())},
            "config": self.config,
        }


def _hkey(h: float) -> str:
    return f"{h:g}"


# ---------------------------------------------------------------------------- tracks, dense
@dataclass(frozen=True)
class DenseTracks:
    """Tracks on one time axis: positions (n, K, 2), NaN where a track has no row."""

    times: np.ndarray  # (K,)
    ids: np.ndarray  # (n,)
    pos: np.ndarray  # (n, K, 2)
    first: np.ndarray  # (n,) index of first tracked stamp
    last: np.ndarray  # (n,) index of last tracked stamp

    @property
    def tracked(self) -> np.ndarray:
        result: np.ndarray = np.isfinite(self.pos[..., 0])
        return result

    @property
    def duration(self) -> np.ndarray:
        result: np.ndarray = self.times[self.last] - self.times[self.first]
        return result

    @classmethod
    def of(cls, tracks: Tracks) -> DenseTracks:
        df = tracks.table
        times = np.unique(df["t"].to_numpy())
        ids = np.unique(df["id"].to_numpy())
        k = np.searchsorted(times, df["t"].to_numpy())
        i = np.searchsorted(ids, df["id"].to_numpy())
        pos = np.full((len(ids), len(times), 2), np.nan)
        pos[i, k, 0] = df["x"].to_numpy()
        pos[i, k, 1] = df["y"].to_numpy()
        first = np.full(len(ids), len(times), dtype=np.int64)
        last = np.full(len(ids), -1, dtype=np.int64)
        np.minimum.at(first, i, k)
        np.maximum.at(last, i, k)
        return cls(times, ids, pos, first, last)


T = TypeVar("T")
R = TypeVar("R")
#: the task the forked worker processes of ``_parallel`` run (set just before they fork)
_TASK: Callable[[Any], Any] | None = None


def _run_task(item: Any) -> Any:
    assert _TASK is not None
    return _TASK(item)


class TaskMap(Protocol):
    """Where independent tasks may run side by side: ``fipp_cli.pipeline.split.Mapper`` (the Dask
    cluster of ``fipp run RECORDING --workers N``), duck-typed so that this floor imports no pipeline."""

    @property
    def parallel(self) -> bool: ...

    def share(self, obj: Any) -> Any: ...

    def map(self, fn: Callable[[Any], Any], tasks: Iterable[Any], label: str | None = None,
            ahead: int | None = None) -> Iterator[Any]: ...


def _apply(task: tuple[Callable[[Any], Any], Any]) -> Any:
    """``fn(item)`` of a ``(shared fn, item)`` task (module level: what a cluster's worker runs)."""
    fn, item = task
    return fn(item)


def _parallel(fn: Callable[[T], R], items: list[T], workers: int, tasks: TaskMap | None = None,
              label: str = "task", ahead: int = 32) -> Iterator[R]:
    """``fn`` over ``items`` in order: on ``tasks`` when it is parallel (``fn``, with everything it
    holds, sent once to every worker, then one small task per item, at most ``ahead`` of them in
    flight, so that a long one does not leave the other workers waiting); else on ``workers`` processes
    forked from this one (they share its arrays copy-on-write and return small results); 1, or
    where this process may not fork (a daemon, e.g. a Dask worker; no ``fork`` on this platform),
    one after the other here."""
    global _TASK
    if tasks is not None and tasks.parallel and len(items) > 1:
        shared = tasks.share(fn)
        yield from tasks.map(_apply, ((shared, item) for item in items), label, ahead)
        return
    if workers <= 1 or len(items) <= 1 or not _may_fork():
        yield from map(fn, items)
        return
    _TASK = fn
    try:
        with ProcessPoolExecutor(max_workers=min(workers, len(items)),
                                 mp_context=multiprocessing.get_context("fork")) as pool:
            yield from pool.map(_run_task, items, chunksize=1)
    finally:
        _TASK = None


def _may_fork() -> bool:
    return "fork" in multiprocessing.get_all_start_methods() and not multiprocessing.current_process().daemon


def _stamp_period(tracks: RaggedTracks) -> float:
    """Median spacing between consecutive rows of the same track (s)."""
    return tracks.stamp_period()


def _row_errors(
    pred: np.ndarray, truth: np.ndarray, offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``_errors`` on rows stored per track (``offsets``): mean, final and max distance over
    each track's rows after its first, and their counts."""
    n = len(offsets) - 1
    d = np.linalg.norm(pred - truth, axis=-1)
    sizes = np.diff(offsets)
    track = np.repeat(np.arange(n), sizes)
    ok = np.isfinite(d)
    ok[offsets[:-1][sizes > 0]] = False  # the start: error 0 by construction, not counted
    cnt = np.bincount(track[ok], minlength=n).astype(np.int64)
    total = np.bincount(track[ok], weights=d[ok], minlength=n)
    mx = np.full(n, -np.inf)
    np.maximum.at(mx, track[ok], d[ok])
    lastrow = np.full(n, -1, dtype=np.int64)
    np.maximum.at(lastrow, track[ok], np.flatnonzero(ok))
    with np.errstate(invalid="ignore"):
        mean = np.where(cnt > 0, total / np.maximum(cnt, 1), np.nan)
    fde = d[np.maximum(lastrow, 0)] if len(d) else np.zeros(n)
    return mean, np.where(lastrow >= 0, fde, np.nan), np.where(cnt > 0, mx, np.nan), cnt


def _sub_rows(tracks: RaggedTracks, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Row indices of tracks ``sel`` (in that order) and their offsets from 0."""
    sizes = tracks.counts[sel]
    offsets = np.r_[0, np.cumsum(sizes)].astype(np.int64)
    rows = np.arange(int(offsets[-1])) - np.repeat(offsets[:-1], sizes) + np.repeat(tracks.offsets[sel], sizes)
    return rows, offsets


def _errors(
    pred: np.ndarray, truth: np.ndarray, start: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean, final and max distance per particle over tracked stamps after each start; and counts."""
    d = np.linalg.norm(pred - truth, axis=-1)  # (n, K) NaN where either is missing
    K = d.shape[1]
    after = np.arange(K)[None, :] > start[:, None]
    d = np.where(after, d, np.nan)
    ok = np.isfinite(d)
    cnt = ok.sum(axis=1)
    with np.errstate(invalid="ignore"):
        mean = np.where(cnt > 0, np.where(ok, d, 0.0).sum(axis=1) / np.maximum(cnt, 1), np.nan)
        mx = np.where(cnt > 0, np.where(ok, d, -np.inf).max(axis=1), np.nan)
    lastk = np.where(ok, np.arange(K)[None, :], -1).max(axis=1)
    fde = np.where(lastk >= 0, d[np.arange(len(d)), np.maximum(lastk, 0)], np.nan)
    return mean, fde, mx, cnt


def _empty_rows() -> pd.DataFrame:
    return pd.DataFrame(
        {
            c: pd.Series(dtype="string" if c == "protocol" else ("int64" if c in ("id", "n_points") else "float64"))
            for c in ROW_COLUMNS
        }
    )


def _rows(protocol: str, **cols: np.ndarray) -> pd.DataFrame:
    n = len(cols["id"])
    data: dict[str, Any] = {"protocol": pd.array([protocol] * n, dtype="string")}
    for c in ROW_COLUMNS[1:]:
        if c in cols:
            data[c] = np.asarray(cols[c], dtype=np.int64 if c in ("id", "n_points") else np.float64)
        else:
            data[c] = np.full(n, np.nan)
    return pd.DataFrame(data)


def _track_rows(protocol: str, tracks: RaggedTracks, sel: np.ndarray, ade: np.ndarray, fde: np.ndarray,
                mx: np.ndarray, cnt: np.ndarray) -> pd.DataFrame:
    """One row per track of ``sel`` (reconstruction, leave-one-out): the whole track is the horizon."""
    return _rows(protocol, id=tracks.ids[sel], t0_s=tracks.times[tracks.first[sel]], horizon_s=tracks.duration[sel],
                 n_points=cnt, flow_ade_m=ade, flow_fde_m=fde, flow_max_m=mx)


# ---------------------------------------------------------------------------- protocols
@dataclass(frozen=True)
class Between:
    """What ``time_sampling: tracks`` needs beyond a field and its tracks: the extract
    settings the field was built with and the cells in view at a time (None: all)."""

    extract: ExtractConfig | None = None
    view: ViewMask | None = None

    def velocity(self, field: FlowField, tracks: Tracks | None, cfg: ValidateConfig) -> VelocityFn:
        """``field_velocity`` of ``field`` (built from ``tracks``) as ``cfg`` samples it."""
        return field_velocity(field, cfg.time_sampling, cfg.sampling, tracks, self.extract, self.view)


def between_for(field: FlowField, extract: ExtractConfig | None, view: ViewMask | None,
                cfg: ValidateConfig, source: str | None) -> Between:
    """The ``Between`` of a validation: ``extract`` if given, else the settings the field
    records (``meta["extract"]``, written by the extractor). ``time_sampling: tracks`` on a
    field that records none and without ``extract`` is a usage error (no silent default)."""
    if extract is None and cfg.time_sampling == "tracks":
        recorded = field.meta.get("extract") if isinstance(field.meta, dict) else None
        if isinstance(recorded, dict):
            from ..config import FippConfig, config_from_dict

            try:
                extract = config_from_dict({"extract": recorded}, FippConfig()).extract
            except FippError as exc:
                raise UsageError(
                    f"validate.time_sampling: tracks: the field's recorded extract settings: {exc}") from exc
        else:
            raise UsageError(
                "validate.time_sampling: tracks evaluates the extract model between frames, and this field "
                f"records no extract settings{'' if source is None else f' ({source})'}; "
                "use time_sampling advect or linear")
    return Between(extract, view)


def reconstruct(
    field: FlowField, dense: RaggedTracks, sel: np.ndarray, cfg: ValidateConfig,
    tracks: Tracks | None = None, between: Between | None = None,
) -> tuple[pd.DataFrame, ErrorSummary, PathSet]:
    """The paper's protocol on tracks ``sel`` (indices into ``dense``), all integrated at once
    (``tracks``, the rows the field was built from, and ``between``: for ``time_sampling: tracks``),
    kept at the tracked stamps only."""
    rows, offsets = _sub_rows(dense, sel)
    pred = integrate_rows(
        (between or Between()).velocity(field, tracks, cfg),
        dense.pos[dense.offsets[sel]],
        dense.times,
        dense.first[sel],
        dense.last[sel],
        dense.k[rows],
        offsets,
        cfg.integrator,
        cfg.max_step_s,
    )
    truth = dense.pos[rows]
    ade, fde, mx, cnt = _row_errors(pred, truth, offsets)
    out = _track_rows("reconstruction", dense, sel, ade, fde, mx, cnt)
    K = len(dense.times)
    paths = PathSet(dense.ids[sel], dense.times, PathRows(truth, offsets, dense.k[rows], K),
                    PathRows(pred, offsets, dense.k[rows], K), ade)
    return out, ErrorSummary.of(ade, fde), paths


def worst_tracks(
    paths: PathSet, dense: RaggedTracks, sel: np.ndarray, cfg: ValidateConfig
) -> tuple[dict[str, Any], ...]:
    """The ``worst_tracks`` reconstructions with the largest mean error, worst first, and
    where they went wrong: ``left_at_s`` / ``left_x_m, left_y_m`` is the first tracked stamp
    (and the tracked position there) from which the reconstruction stays farther than
    ``departure_m`` from the track (None when it never does); ``largest_gap_s`` the longest
    time between two rows of the track, ``fastest_step_mps`` its fastest step between rows,
    ``nearest_other_m`` the distance from the track to the nearest other tracked pedestrian
    at the last stamp before it was left. ``cause`` reads these: ``jump`` (a step faster than
    ``jump_speed_mps`` up to the departure), ``gap`` (a gap longer than ``gap_s`` ends within
    one gap before it), ``crowd`` (somebody within ``crowd_m`` when it was left), else ``field``."""
    n = min(cfg.worst_tracks, len(sel))
    if n == 0:
        return ()
    err = np.where(np.isfinite(paths.error_m), paths.error_m, -np.inf)
    order = np.argsort(-err, kind="stable")[:n]
    return tuple(_worst_one(paths, dense, int(j), int(sel[j]), cfg) for j in order)


def _worst_one(paths: PathSet, dense: RaggedTracks, j: int, i: int, cfg: ValidateConfig) -> dict[str, Any]:
    """One ``worst_tracks`` entry: reconstruction ``j`` of track ``i``."""
    times = dense.times
    a, b = int(dense.offsets[i]), int(dense.offsets[i + 1])
    k = dense.k[a:b]
    own = dense.pos[a:b]
    pa, pb = int(paths.predicted.offsets[j]), int(paths.predicted.offsets[j + 1])
    d = np.linalg.norm(paths.predicted.pos[pa:pb] - own, axis=1)
    far = ~(d <= cfg.departure_m)  # NaN counts as far
    stays = np.flatnonzero(far & np.flip(np.logical_and.accumulate(np.flip(far))))
    left = int(k[stays[0]]) if stays.size else None
    dt = np.diff(times[k])
    steps = np.linalg.norm(np.diff(own, axis=0), axis=1) / np.where(dt > 0, dt, np.inf)
    upto = len(k) - 1 if left is None else max(int(stays[0]), 1)
    row_before = max(int(stays[0]) - 1, 0) if stays.size else len(k) - 1
    at = dense.rows_at_stamp(int(k[row_before]))
    others = np.linalg.norm(dense.pos[at] - own[row_before], axis=1)
    others = others[dense.row_track[at] != i]
    nearest = float(np.nanmin(others)) if np.isfinite(others).any() else None
    gap_end = times[k[1:]][dt > cfg.gap_s]
    gap_len = dt[dt > cfg.gap_s]
    if left is None:
        cause = "none"
    elif steps[:upto].size and float(steps[:upto].max()) > cfg.jump_speed_mps:
        cause = "jump"
    elif np.any((gap_end <= times[left] + _EPS) & (times[left] - gap_end <= gap_len + _EPS)):
        cause = "gap"
    elif nearest is not None and nearest <= cfg.crowd_m:
        cause = "crowd"
    else:
        cause = "field"
    left_row = None if left is None else int(stays[0])
    return {
        "id": int(dense.ids[i]),
        "error_m": float(paths.error_m[j]),
        "final_error_m": float(d[-1]) if np.isfinite(d[-1]) else None,
        "start_s": float(times[k[0]]),
        "end_s": float(times[k[-1]]),
        "left_at_s": None if left is None else float(times[left]),
        "left_x_m": None if left_row is None else float(own[left_row, 0]),
        "left_y_m": None if left_row is None else float(own[left_row, 1]),
        "largest_gap_s": float(dt.max()) if dt.size else 0.0,
        "fastest_step_mps": float(steps.max()) if steps.size else 0.0,
        "nearest_other_m": nearest,
        "cause": cause,
    }


#: MB of field frames a leave-one-out field may hold at once: a long track's lifespan is built
#: and integrated in consecutive windows of frames of at most this size (the same numbers)
LOO_CHUNK_MB = 160.0

#: leave-one-out tasks a cluster holds in flight (each result is four numbers)
LOO_AHEAD = 256


@dataclass(frozen=True)
class _Rows:
    """Cuts the track table to what a field over a time window depends on (``RowIndex``):
    the rows within ``memory_s`` (plus ``forecast_history_s``) before the window and a
    ``fill_gaps_s`` pad either side, with ``MARGIN_ROWS`` more of every track in it.
    Without the extract settings (a builder of unknown reach) every row is kept."""

    tracks: Tracks
    index: RowIndex | None
    extract: ExtractConfig | None

    @classmethod
    def of(cls, tracks: Tracks, extract: ExtractConfig | None) -> _Rows:
        return cls(tracks, RowIndex.of(tracks.table) if extract is not None else None, extract)

    def window(self, t_lo: float, t_hi: float, drop_id: Any = None, history_s: float = 0.0) -> Tracks:
        """The rows a field with frames in ``[t_lo, t_hi]`` is built from (``drop_id``'s left out)."""
        if self.index is None or self.extract is None:
            table = self.tracks.table
            if drop_id is not None:
                table = table[table["id"].to_numpy() != drop_id].reset_index(drop=True)
            return Tracks(table, self.tracks.frame_id, self.tracks.velocity_source)
        pad = max(self.extract.fill_gaps_s, 1.0) + 1.0
        rows = self.index.window_rows(t_lo - history_s - self.extract.memory_s - pad, t_hi + pad, drop_id)
        return self.index.tracks(rows, self.tracks)


def _loo_chunks(a: int, b: int, frames: int) -> list[tuple[int, int]]:
    """Stamp ranges ``[c0, c1]`` covering ``[a, b]``, consecutive ones sharing their end stamp."""
    step = max(frames - 1, 1)
    starts = list(range(a, b, step)) or [a]
    return [(c, min(c + step, b)) for c in starts]


def _loo_one(
    rows: _Rows, dense: RaggedTracks, i: int, builder: FieldBuilder, cfg: ValidateConfig,
    between: Between, frames: int,
) -> tuple[float, float, float, int]:
    """Leave-one-out of track ``i``: its lifespan in chunks of ``frames`` frames, each field
    built without it from the rows that reach it; (ade, fde, max, count)."""
    a, b = int(dense.first[i]), int(dense.last[i])
    r0, r1 = int(dense.offsets[i]), int(dense.offsets[i + 1])
    own_k = dense.k[r0:r1]
    pred = np.full((r1 - r0, 2), np.nan)
    q = dense.pos[r0 : r0 + 1]
    pred[0] = q[0]
    for c0, c1 in _loo_chunks(a, b, frames):
        times = dense.times[c0 : c1 + 1]
        others = rows.window(float(times[0]), float(times[-1]), dense.ids[i])
        f = builder(others, times)
        path = integrate_paths(between.velocity(f, others, cfg), q, times, np.array([0]), np.array([c1 - c0]),
                               cfg.integrator, cfg.max_step_s)
        inside = (own_k > c0) & (own_k <= c1)
        pred[inside] = path[0, own_k[inside] - c0]
        q = path[0, c1 - c0 : c1 - c0 + 1]
        del f, others  # before the next window's field is built: one window's frames at a time, not two
    e = _row_errors(pred, dense.pos[r0:r1], np.array([0, r1 - r0]))
    return float(e[0][0]), float(e[1][0]), float(e[2][0]), int(e[3][0])


def leave_one_out(
    tracks: Tracks,
    dense: RaggedTracks,
    sel: np.ndarray,
    builder: FieldBuilder,
    cfg: ValidateConfig,
    progress: Progress | None = None,
    done0: int = 0,
    total: int = 0,
    between: Between | None = None,
    cells: int = 0,
    extract: ExtractConfig | None = None,
    tasks: TaskMap | None = None,
) -> tuple[pd.DataFrame, ErrorSummary]:
    """Each track of ``sel`` through a field built without it, on its lifespan's frames only
    (in windows of at most ``LOO_CHUNK_MB`` of frames of ``cells`` cells; 0: the whole lifespan),
    from the rows that field can depend on (``extract``: the settings it is built with)."""
    frames = max(2, int(LOO_CHUNK_MB * 1e6 / (cells * 9))) if cells > 0 else len(dense.times) + 1
    rows = _Rows.of(tracks, extract)
    ade = np.full(len(sel), np.nan)
    fde = np.full(len(sel), np.nan)
    mx = np.full(len(sel), np.nan)
    cnt = np.zeros(len(sel), dtype=np.int64)
    work = between or Between()
    # longest lifespans first, so that the last tasks are short ones (a track's result does not
    # depend on when it runs); results are small: many in flight
    order = np.argsort(-(dense.last[sel] - dense.first[sel]), kind="stable")
    for n, (j, result) in enumerate(zip(order, _parallel(
            lambda i: _loo_one(rows, dense, int(i), builder, cfg, work, frames), list(sel[order]), cfg.workers,
            tasks, "leave-one-out", ahead=LOO_AHEAD), strict=True)):
        ade[j], fde[j], mx[j], cnt[j] = result
        if progress is not None:
            progress(done0 + n + 1, total)
    return _track_rows("loo", dense, sel, ade, fde, mx, cnt), ErrorSummary.of(ade, fde)


def forecast_origins(dense: RaggedTracks | DenseTracks, cfg: ValidateConfig) -> np.ndarray:
    """Indices into ``dense.times`` of the forecast origins, one every ``forecast_stride_s``."""
    t = dense.times
    if len(t) < 2:
        return np.zeros(0, dtype=np.int64)
    lo = t[0] + cfg.velocity_window_s
    hi = t[-1] - min(cfg.horizons_s)
    if hi < lo:
        return np.zeros(0, dtype=np.int64)
    targets = np.arange(lo, hi + _EPS, cfg.forecast_stride_s)
    k = np.clip(np.searchsorted(t, targets - _EPS), 0, len(t) - 1)
    return np.unique(k)


def forecast_positions_used(tracks: Tracks, cfg: ValidateConfig) -> str:
    """Which positions a forecast starts from and builds its field of: ``filtered`` (the causal
    ``x_filtered, y_filtered`` ingest keeps beside the smoothed ``x, y``), ``smoothed`` (chosen), or
    ``x, y`` where the table has no filtered ones: tracks ingest did not clean (raw), fipp's own
    (smoothed by its tracker) and sessions of earlier versions."""
    if cfg.forecast_positions == "smoothed":
        return "smoothed"
    if not set(FILTERED_COLUMNS) <= set(tracks.table.columns):
        return "x, y (the tracks hold no filtered positions)"
    return "filtered"


def forecast_view(tracks: Tracks, dense: RaggedTracks, cfg: ValidateConfig) -> tuple[Tracks, RaggedTracks]:
    """The tracks a forecast from ``t0`` reads its past from, and their ragged positions (the rows
    of ``dense``, in its order): with ``filtered`` positions, ``x, y`` replaced by them; the truth it
    is scored against stays ``dense`` (the smoothed positions)."""
    if forecast_positions_used(tracks, cfg) != "filtered":
        return tracks, dense
    table = tracks.table
    seen = Tracks(table.assign(x=table[FILTERED_COLUMNS[0]].to_numpy(np.float64),
                               y=table[FILTERED_COLUMNS[1]].to_numpy(np.float64)),
                  tracks.frame_id, tracks.velocity_source)
    seen_dense = RaggedTracks.of(seen)
    assert np.array_equal(seen_dense.offsets, dense.offsets) and np.array_equal(seen_dense.k, dense.k)
    return seen, seen_dense


def observed_until(tracks: Tracks, t0: float) -> Tracks:
    """Rows with ``t <= t0``; velocities re-derived backward from those rows unless the
    tracker supplied them (``velocity_source == "message"``, causal by construction)."""
    df = tracks.table
    keep = df["t"].to_numpy() <= t0 + _EPS
    # one copy of each column (a recording's whole table near its end), not two
    sub = pd.DataFrame({c: df[c].to_numpy()[keep] for c in df.columns}, copy=False)
    if tracks.velocity_source != "message" and len(sub):
        v = finite_difference_velocities(sub)
        sub["vx"] = v[:, 0]
        sub["vy"] = v[:, 1]
    return Tracks(sub, tracks.frame_id, tracks.velocity_source)


def forecast_field(
    builder: FieldBuilder, observed: Tracks, times: np.ndarray, t0: float, history_s: float
) -> FlowField:
    """The field a forecast from ``t0`` moves through: the frame at ``t0`` (``history_s`` 0)
    or the per-cell mean of the frames in ``[t0 - history_s, t0]``; one frame at ``t0``."""
    if history_s <= 0:
        return builder(observed, np.array([t0]))
    win = times[(times >= t0 - history_s - _EPS) & (times <= t0 + _EPS)]
    f = builder(observed, win if len(win) else np.array([t0]))
    u, v, known = f.mean()
    return FlowField(f.grid, np.array([t0]), u[None], v[None], known[None], f.model, f.meta)


@dataclass(frozen=True)
class _OriginCases:
    """The pedestrians forecast from one origin, on the stamps of its longest horizon.

    Stamp indices named ``*_offset`` count from the origin (0 is ``t0``) into ``window_times``.
    """

    origin: int  # index of t0 in dense.times
    t0: float
    tracks: NDArray[np.int64]  # (m,) indices into dense of the pedestrians forecast
    start: NDArray[np.float64]  # (m, 2) their positions at t0
    velocity: NDArray[np.float64]  # (m, 2) their backward-difference velocity at t0
    window_times: NDArray[np.float64]  # (L,) dense.times from t0 to t0 + longest horizon
    last_offset: NDArray[np.int64]  # (m,) last stamp offset each pedestrian is forecast to
    truth: NDArray[np.float64]  # (m, L, 2) their tracked positions on the window, NaN where untracked

    @property
    def lead(self) -> NDArray[np.float64]:
        """Time since the origin of every window stamp (s)."""
        return self.window_times - self.t0


@dataclass
class _LeadCurve:
    """Mean error of every predictor against lead time, binned by the stamp period."""

    period: float
    sums: dict[str, NDArray[np.float64]]
    counts: NDArray[np.int64]

    @classmethod
    def empty(cls, period: float, longest_horizon_s: float) -> _LeadCurve:
        bins = math.ceil(longest_horizon_s / period) + 2 if period > 0 else math.inf
        if not bins <= 10_000_000:
            raise BadInputError(f"the forecast lead curve would need {bins:.3g} bins of the stamp period {period:g} s "
                                f"up to {longest_horizon_s:g} s; lower validate.horizons_s")
        n_bins = int(bins)
        return cls(period, {p: np.zeros(n_bins) for p in PREDICTORS}, np.zeros(n_bins, dtype=np.int64))

    def add(self, lead: NDArray[np.float64], errors: Mapping[str, NDArray[np.float64]]) -> None:
        """Add the errors of one origin's cases at every stamp after the origin with a flow estimate."""
        counted = np.isfinite(errors["flow"])
        counted[:, 0] = False
        n_bins = len(self.counts)
        lead_bin = np.clip(np.rint(lead / self.period).astype(np.int64), 0, n_bins - 1)
        bins = np.broadcast_to(lead_bin[None, :], counted.shape)[counted]
        np.add.at(self.counts, bins, 1)
        for p in PREDICTORS:
            np.add.at(self.sums[p], bins, errors[p][counted])

    def frame(self) -> pd.DataFrame:
        """``lead_s, cases, <predictor>_m`` for the bins holding at least one case."""
        keep = self.counts > 0
        with np.errstate(invalid="ignore"):
            return pd.DataFrame(
                {
                    "lead_s": (np.arange(len(self.counts)) * self.period)[keep],
                    "cases": self.counts[keep],
                    **{f"{p}_m": (self.sums[p] / np.maximum(self.counts, 1))[keep] for p in PREDICTORS},
                }
            )


def forecast(
    tracks: Tracks,
    dense: RaggedTracks,
    builder: FieldBuilder,
    cfg: ValidateConfig,
    origins: NDArray[np.int64],
    progress: Progress | None = None,
    done0: int = 0,
    total: int = 0,
    forecaster: Forecaster | None = None,
    extract: ExtractConfig | None = None,
    tasks: TaskMap | None = None,
) -> tuple[pd.DataFrame, dict[float, HorizonSummary], pd.DataFrame]:
    """Flow, CVM and blended forecasts from each origin, all pedestrians of an origin at once;
    the origins on ``cfg.workers`` workers (each one's field from the rows that reach it:
    ``extract``, the settings it is built with). The past they read is ``forecast_view``'s."""
    period = _stamp_period(dense)
    horizons = sorted({float(h) for h in cfg.horizons_s})
    half_period = 0.5 * period + _EPS  # how far an FDE stamp may lie from t0 + horizon
    curve = _LeadCurve.empty(period, horizons[-1])
    tracks, seen = forecast_view(tracks, dense, cfg)
    rows_of = _Rows.of(tracks, extract)
    frames: list[pd.DataFrame] = []

    def one(origin: int) -> tuple[_OriginCases, dict[str, NDArray[np.float64]]] | None:
        window_stamp = _velocity_window_stamp(dense, origin, cfg)
        if window_stamp < 0:
            return None  # no stamp a velocity window back (and, as ever, no progress tick)
        cases = _origin_cases(dense, origin, window_stamp, horizons, half_period, seen)
        if cases is None:
            return None
        return cases, _predictor_errors(tracks, rows_of, dense.times, builder, cfg, cases, forecaster)

    results = _parallel(one, [int(o) for o in origins], cfg.workers, tasks, "forecast")
    for n_done, (origin, got) in enumerate(zip(origins, results, strict=True), start=1):
        if _velocity_window_stamp(dense, int(origin), cfg) < 0:
            continue
        if got is not None:
            cases, errors = got
            curve.add(cases.lead, errors)
            for horizon_s in horizons:
                rows = _horizon_rows(dense, cases, errors, horizon_s, half_period)
                if rows is not None:
                    frames.append(rows)
        if progress is not None:
            progress(done0 + n_done, total)
    rows = pd.concat(frames, ignore_index=True) if frames else _empty_rows()
    return rows, _horizon_summaries(rows, horizons), curve.frame()


def _origin_cases(
    dense: RaggedTracks,
    origin: int,
    window_stamp: int,
    horizons: list[float],
    half_period: float,
    seen: RaggedTracks | None = None,
) -> _OriginCases | None:
    """The pedestrians tracked at the origin, seen a velocity window before it and tracked
    until at least the shortest horizon; None when there is none. Their start and velocity are
    ``seen``'s positions (``dense``'s rows; default ``dense``), their truth ``dense``'s."""
    past = dense if seen is None else seen
    times = dense.times
    t0 = times[origin]
    at = dense.rows_at_stamp(origin)
    present = dense.row_track[at]
    previous = dense.last_at_or_before(present, window_stamp)
    ok = (previous >= 0) & (times[dense.last[present]] >= t0 + horizons[0] - half_period)
    chosen, at, previous = present[ok], at[ok], previous[ok]
    if not chosen.size:
        return None
    before = past.pos[dense.row_at(chosen, previous)]
    velocity = (past.pos[at] - before) / (t0 - times[previous])[:, None]
    window_end = int(np.searchsorted(times, t0 + horizons[-1] + half_period, side="right")) - 1
    last_offset = np.minimum(dense.last[chosen], window_end) - origin
    return _OriginCases(
        origin=origin,
        t0=t0,
        tracks=chosen,
        start=past.pos[at],
        velocity=velocity,
        window_times=times[origin : window_end + 1],
        last_offset=last_offset,
        truth=dense.window(chosen, origin, window_end + 1 - origin),
    )


def _velocity_window_stamp(dense: RaggedTracks, origin: int, cfg: ValidateConfig) -> int:
    """Index of the last stamp at least ``velocity_window_s`` before the origin (-1 when none)."""
    t0 = dense.times[origin]
    return int(np.searchsorted(dense.times, t0 - cfg.velocity_window_s + _EPS, side="right")) - 1


def _blended_velocity(
    flow_velocity: VelocityFn,
    known_share: Callable[[np.ndarray, float], np.ndarray],
    own_velocity: NDArray[np.float64],
    is_blend: NDArray[np.bool_],
    t0: float,
    blend_tau_s: float,
) -> VelocityFn:
    """The velocity of particles moved by the flow, and of the blend particles (``is_blend``):
    own velocity with weight ``exp(-lead/blend_tau_s)``, the rest from the flow where it is
    known and from the own velocity where it is not."""

    def velocity(q: np.ndarray, t: float, idx: np.ndarray) -> np.ndarray:
        out = flow_velocity(q, t, idx)
        blend = is_blend[idx]
        if not blend.any():
            return out
        own_weight = math.exp(-(t - t0) / blend_tau_s)
        known = known_share(q[blend], t)[:, None]
        own = own_velocity[idx[blend]]
        out[blend] = own_weight * own + (1.0 - own_weight) * (known * out[blend] + (1.0 - known) * own)
        return out

    return velocity


def _one_frame_velocity(
    field: FlowField,
    own_velocity: NDArray[np.float64],
    is_blend: NDArray[np.bool_],
    t0: float,
    blend_tau_s: float,
) -> VelocityFn:
    """``_blended_velocity`` of a one-frame field sampled ``plain``, in one bilinear pass over
    (u, v, known) instead of three ``FlowField.sample`` calls: the same weights and order of
    operations (``bilinear_rows``), so the same numbers (a forecast's field has one frame)."""
    g = field.grid
    flat = np.empty((g.nx * g.ny, 3), dtype=np.float32)
    flat[:, 0] = frame_of(field.u, 0).ravel()
    flat[:, 1] = frame_of(field.v, 0).ravel()
    flat[:, 2] = frame_of(field.known, 0).ravel()
    geom = (float(g.x0), float(g.y0), float(g.resolution), int(g.nx), int(g.ny))

    def velocity(q: np.ndarray, t: float, idx: np.ndarray) -> np.ndarray:
        a = bilinear_rows(flat.__getitem__, geom, q[:, 0], q[:, 1])
        out = np.ascontiguousarray(a[:, :2])
        blend = is_blend[idx]
        if not blend.any():
            return out
        own_weight = math.exp(-(t - t0) / blend_tau_s)
        known = np.clip(a[blend, 2], 0.0, 1.0)[:, None]
        own = own_velocity[idx[blend]]
        out[blend] = own_weight * own + (1.0 - own_weight) * (known * out[blend] + (1.0 - known) * own)
        return out

    return velocity


def _predictor_errors(
    tracks: Tracks,
    rows_of: _Rows,
    times: NDArray[np.float64],
    builder: FieldBuilder,
    cfg: ValidateConfig,
    cases: _OriginCases,
    forecaster: Forecaster | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Distance to the tracked position of every predictor, per case and window stamp (m, L)."""
    near = observed_until(rows_of.window(cases.t0, cases.t0, history_s=cfg.forecast_history_s), cases.t0)
    field = forecast_field(builder, near, times, cases.t0, cfg.forecast_history_s)
    n_cases = cases.tracks.size
    own = np.concatenate([cases.velocity, cases.velocity])
    is_blend = np.r_[np.zeros(n_cases, bool), np.ones(n_cases, bool)]
    if len(field.times) == 1 and cfg.sampling == "plain":
        velocity = _one_frame_velocity(field, own, is_blend, cases.t0, cfg.blend_tau_s)
    else:
        velocity = _blended_velocity(field_velocity(field, "linear", cfg.sampling), known_sampler(field), own,
                                     is_blend, cases.t0, cfg.blend_tau_s)
    # the first n_cases particles follow the flow, the next n_cases the blend
    moved = integrate_paths(
        velocity,
        np.concatenate([cases.start, cases.start]),
        cases.window_times,
        np.zeros(2 * n_cases, dtype=np.int64),
        np.concatenate([cases.last_offset, cases.last_offset]),
        cfg.integrator,
        cfg.max_step_s,
    )
    window = np.arange(len(cases.window_times))
    cvm = cases.start[:, None, :] + cases.velocity[:, None, :] * cases.lead[None, :, None]
    cvm = np.where((window[None, :] <= cases.last_offset[:, None])[..., None], cvm, np.nan)
    truth = cases.truth
    if forecaster is not None:
        dyn = forecaster(observed_until(tracks, cases.t0), cases.t0, cases.start, cases.velocity, cases.lead)
        dyn = np.where((window[None, :] <= cases.last_offset[:, None])[..., None], dyn, np.nan)
    else:
        dyn = np.full(truth.shape, np.nan)
    return {
        "dynamics": np.linalg.norm(dyn - truth, axis=-1),
        "flow": np.linalg.norm(moved[:n_cases] - truth, axis=-1),
        "blend": np.linalg.norm(moved[n_cases:] - truth, axis=-1),
        "static": np.linalg.norm(cases.start[:, None, :] - truth, axis=-1),
        "cvm": np.linalg.norm(cvm - truth, axis=-1),
    }


def _final_stamp(
    dense: RaggedTracks,
    cases: _OriginCases,
    horizon_s: float,
    half_period: float,
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """The FDE stamp of every case (offset from the origin): the tracked stamp nearest
    ``t0 + horizon_s``, and whether it is valid (after the origin, forecast, at most half a
    period away)."""
    window_times = cases.window_times
    n_window = len(window_times)
    target = cases.t0 + horizon_s
    origin = cases.origin
    at_target = int(np.searchsorted(window_times, target + _EPS, side="right")) - 1
    before = dense.last_at_or_before(cases.tracks, origin + at_target) - origin
    after = (
        np.minimum(
            dense.first_at_or_after(cases.tracks, min(origin + at_target + 1, len(dense.times) - 1)),
            origin + n_window - 1,
        )
        - origin
    )
    gap_before = np.abs(window_times[np.maximum(before, 0)] - target)
    gap_after = np.abs(window_times[np.clip(after, 0, n_window - 1)] - target)
    use_after = (
        (after > at_target)
        & (after <= cases.last_offset)
        & (gap_after < gap_before)
        & (dense.row_at(cases.tracks, origin + np.clip(after, 0, n_window - 1)) >= 0)
    )
    final = np.where(use_after, after, before)
    gap = np.where(use_after, gap_after, gap_before)
    valid = (final > 0) & (final <= cases.last_offset) & (gap <= half_period)
    return final, valid


def _horizon_rows(
    dense: RaggedTracks,
    cases: _OriginCases,
    errors: Mapping[str, NDArray[np.float64]],
    horizon_s: float,
    half_period: float,
) -> pd.DataFrame | None:
    """One ``forecast`` row per case with a valid FDE stamp at ``horizon_s``: ADE over the
    stamps after the origin up to it, FDE at it (None when no case has one)."""
    final, valid = _final_stamp(dense, cases, horizon_s, half_period)
    if not valid.any():
        return None
    kept = np.flatnonzero(valid)
    window = np.arange(len(cases.window_times))[None, :]
    up_to_final = (window > 0) & (window <= final[kept, None])
    cols: dict[str, Any] = {
        "id": dense.ids[cases.tracks[kept]],
        "t0_s": np.full(kept.size, cases.t0),
        "horizon_s": np.full(kept.size, horizon_s),
    }
    for predictor in PREDICTORS:
        error = errors[predictor][kept]
        counted = up_to_final & np.isfinite(error)
        n_points = counted.sum(axis=1)
        cols[f"{predictor}_ade_m"] = np.where(counted, error, 0.0).sum(axis=1) / np.maximum(n_points, 1)
        cols[f"{predictor}_fde_m"] = error[np.arange(kept.size), final[kept]]
        if predictor == "flow":
            cols["n_points"] = n_points
            cols["flow_max_m"] = np.where(counted, error, -np.inf).max(axis=1)
    return _rows("forecast", **cols)


def _horizon_summaries(rows: pd.DataFrame, horizons: list[float]) -> dict[float, HorizonSummary]:
    """Mean errors of every predictor at each horizon, over that horizon's rows."""
    summaries: dict[float, HorizonSummary] = {}
    for h in horizons:
        at_h = rows[np.isclose(rows["horizon_s"].to_numpy(dtype=float), h)]

        def mean_of(column: str, at_h: pd.DataFrame = at_h) -> float | None:
            value = float(at_h[column].mean()) if len(at_h) else math.nan
            return value if math.isfinite(value) else None

        summaries[h] = HorizonSummary(
            h,
            int(len(at_h)),
            mean_of("flow_ade_m"),
            mean_of("cvm_ade_m"),
            mean_of("blend_ade_m"),
            mean_of("flow_fde_m"),
            mean_of("cvm_fde_m"),
            mean_of("blend_fde_m"),
            mean_of("static_ade_m"),
            mean_of("static_fde_m"),
            mean_of("dynamics_ade_m"),
            mean_of("dynamics_fde_m"),
        )
    return summaries


# ---------------------------------------------------------------------------- entry point
def select_tracks(dense: RaggedTracks | DenseTracks, cfg: ValidateConfig) -> np.ndarray:
    """Indices of the tracks validated: at least two rows and ``min_duration_s`` long."""
    ok = (dense.last > dense.first) & (dense.duration >= cfg.min_duration_s - _EPS)
    return np.flatnonzero(ok)


def spread(sel: np.ndarray, at_most: int) -> np.ndarray:
    """At most ``at_most`` of ``sel`` evenly spread (all when ``at_most`` is 0)."""
    if at_most <= 0 or len(sel) <= at_most:
        return sel
    result: np.ndarray = sel[np.unique(np.linspace(0, len(sel) - 1, at_most).round().astype(np.int64))]
    return result


def run_validation(
    tracks: Tracks,
    field: FlowField,
    cfg: ValidateConfig,
    builder: FieldBuilder | None = None,
    protocols: Collection[str] = PROTOCOLS,
    progress: Progress | None = None,
    effective_config: Mapping[str, Any] | None = None,
    source: str | None = None,
    forecaster: Forecaster | None = None,
    extract: ExtractConfig | None = None,
    view: ViewMask | None = None,
    tasks: TaskMap | None = None,
) -> ValidationResult:
    """Run the chosen protocols (reconstruction always: it is the pass/fail check).

    ``field`` is the in-sample field of all tracks; ``builder`` makes the fields of
    leave-one-out and forecast (required for those). ``source`` names the session in errors.
    ``extract`` (default: what the field records) and ``view`` serve ``time_sampling: tracks``;
    ``extract`` also says which rows a leave-one-out or forecast field can depend on (the builder
    must build with it), so each is built from those rows only. ``tasks`` (a cluster) runs the
    leave-one-out tracks and the forecast origins when it is parallel (else ``cfg.workers``).
    """
    unknown = set(protocols) - set(PROTOCOLS)
    if unknown:
        raise UsageError(f"unknown protocol(s) {', '.join(sorted(unknown))}; known: {', '.join(PROTOCOLS)}")
    chosen = tuple(p for p in PROTOCOLS if p == "reconstruction" or p in protocols)
    if builder is None and ("loo" in chosen or "forecast" in chosen):
        raise UsageError("leave-one-out and forecast need a field builder (the extract stage)")
    if len(field.times) == 0:
        raise BadInputError("flow field has no frames", source)
    if len(tracks) == 0:
        raise BadInputError("no tracks to validate", source)
    dense = RaggedTracks.of(tracks)
    sel = select_tracks(dense, cfg)
    if sel.size == 0:
        raise BadInputError(
            f"no track lasts at least min_duration_s = {cfg.min_duration_s:g} s "
            f"(longest {float(dense.duration.max()):.2f} s)",
            source,
        )
    loo_sel = spread(sel, cfg.loo_max_tracks) if "loo" in chosen else np.zeros(0, dtype=np.int64)
    origins = forecast_origins(dense, cfg) if "forecast" in chosen else np.zeros(0, dtype=np.int64)
    total = 1 + len(loo_sel) + len(origins)
    between = between_for(field, extract, view, cfg, source)
    reach = extract if extract is not None else between.extract  # how far back a field's rows reach
    rows_r, rec, paths = reconstruct(field, dense, sel, cfg, tracks, between)
    worst = worst_tracks(paths, dense, sel, cfg)
    if progress is not None:
        progress(1, total)
    parts = [rows_r]
    loo = None
    if "loo" in chosen:
        assert builder is not None
        rows_l, loo = leave_one_out(tracks, dense, loo_sel, builder, cfg, progress, 1, total, between,
                                    field.grid.nx * field.grid.ny, reach, tasks)
        parts.append(rows_l)
    fc: dict[float, HorizonSummary] = {}
    curve = pd.DataFrame({"lead_s": [], "cases": [], **{f"{p}_m": [] for p in PREDICTORS}})
    if "forecast" in chosen:
        assert builder is not None
        rows_f, fc, curve = forecast(tracks, dense, builder, cfg, origins, progress, 1 + len(loo_sel), total,
                                     forecaster, reach, tasks)
        parts.append(rows_f)
    rows = pd.concat([p for p in parts if len(p)], ignore_index=True) if any(len(p) for p in parts) else _empty_rows()
    return ValidationResult(
        rows=rows,
        reconstruction=rec,
        loo=loo,
        forecast=fc,
        lead_curve=curve,
        threshold_m=cfg.threshold_m,
        protocols=chosen,
        paths=paths,
        model=field.model,
        config=dict(effective_config) if effective_config is not None else {"validate": dataclasses.asdict(cfg)},
        forecast_origins=int(len(origins)),
        worst=worst,
        forecast_positions=forecast_positions_used(tracks, cfg) if "forecast" in chosen else "",
    )
