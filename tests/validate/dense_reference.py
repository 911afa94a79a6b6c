"""Today's (issue 21) dense validation, kept verbatim as the reference the ragged one is compared with.

Copied from ``fipp_cli/validate/protocols.py`` and ``integrate.py::integrate_paths`` before issue 22
(tracks x stamps arrays); only the imports changed. Not a test module: ``test_ragged.py`` imports it.
"""


from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from fipp_cli.config.extract import ExtractConfig
from fipp_cli.config.validate import ValidateConfig
from fipp_cli.errors import BadInputError, FippError, UsageError
from fipp_cli.flow.between import ViewMask
from fipp_cli.flow.field import FlowField
from fipp_cli.tracks import Tracks, finite_difference_velocities
from fipp_cli.validate.integrate import MAX_SUBSTEPS, VelocityFn, field_velocity, known_sampler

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


@dataclass(frozen=True)
class PathSet:
    """Tracked and reconstructed paths of some tracks, for figures: (n, K, 2) NaN-padded."""

    ids: np.ndarray
    times: np.ndarray
    tracked: np.ndarray
    predicted: np.ndarray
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


def _stamp_period(dense: DenseTracks) -> float:
    """Median spacing between consecutive rows of the same track (s)."""
    tr = dense.tracked
    kk = np.where(tr, np.arange(len(dense.times))[None, :], -1)
    diffs = []
    for row in kk:  # per track, cheap (n rows of K ints)
        r = row[row >= 0]
        if r.size > 1:
            diffs.append(np.diff(dense.times[r]))
    if not diffs:
        return float(np.median(np.diff(dense.times))) if len(dense.times) > 1 else 1.0
    return float(np.median(np.concatenate(diffs)))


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


def _track_rows(protocol: str, dense: DenseTracks, sel: np.ndarray, ade: np.ndarray, fde: np.ndarray,
                mx: np.ndarray, cnt: np.ndarray) -> pd.DataFrame:
    """One row per track of ``sel`` (reconstruction, leave-one-out): the whole track is the horizon."""
    return _rows(protocol, id=dense.ids[sel], t0_s=dense.times[dense.first[sel]], horizon_s=dense.duration[sel],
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
            from fipp_cli.config import FippConfig, config_from_dict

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
    field: FlowField, dense: DenseTracks, sel: np.ndarray, cfg: ValidateConfig,
    tracks: Tracks | None = None, between: Between | None = None,
) -> tuple[pd.DataFrame, ErrorSummary, PathSet]:
    """The paper's protocol on tracks ``sel`` (indices into ``dense``), all integrated at once
    (``tracks``, the rows the field was built from, and ``between``: for ``time_sampling: tracks``)."""
    pred = integrate_paths(
        (between or Between()).velocity(field, tracks, cfg),
        dense.pos[sel, dense.first[sel]],
        dense.times,
        dense.first[sel],
        dense.last[sel],
        cfg.integrator,
        cfg.max_step_s,
    )
    ade, fde, mx, cnt = _errors(pred, dense.pos[sel], dense.first[sel])
    rows = _track_rows("reconstruction", dense, sel, ade, fde, mx, cnt)
    paths = PathSet(dense.ids[sel], dense.times, dense.pos[sel], pred, ade)
    return rows, ErrorSummary.of(ade, fde), paths


def worst_tracks(
    paths: PathSet, dense: DenseTracks, sel: np.ndarray, cfg: ValidateConfig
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
    out: list[dict[str, Any]] = []
    times = dense.times
    for j in order:
        i = int(sel[j])
        k = np.flatnonzero(np.isfinite(dense.pos[i, :, 0]))
        d = np.linalg.norm(paths.predicted[j, k] - dense.pos[i, k], axis=1)
        far = ~(d <= cfg.departure_m)  # NaN counts as far
        stays = np.flatnonzero(far & np.flip(np.logical_and.accumulate(np.flip(far))))
        left = int(k[stays[0]]) if stays.size else None
        dt = np.diff(times[k])
        steps = np.linalg.norm(np.diff(dense.pos[i, k], axis=0), axis=1) / np.where(dt > 0, dt, np.inf)
        upto = len(k) - 1 if left is None else max(int(stays[0]), 1)
        before = int(k[max(int(stays[0]) - 1, 0)]) if stays.size else int(k[-1])
        others = np.linalg.norm(dense.pos[:, before] - dense.pos[i, before], axis=1)
        others[i] = np.nan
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
        out.append({
            "id": int(dense.ids[i]),
            "error_m": float(paths.error_m[j]),
            "final_error_m": float(d[-1]) if np.isfinite(d[-1]) else None,
            "start_s": float(times[k[0]]),
            "end_s": float(times[k[-1]]),
            "left_at_s": None if left is None else float(times[left]),
            "left_x_m": None if left is None else float(dense.pos[i, left, 0]),
            "left_y_m": None if left is None else float(dense.pos[i, left, 1]),
            "largest_gap_s": float(dt.max()) if dt.size else 0.0,
            "fastest_step_mps": float(steps.max()) if steps.size else 0.0,
            "nearest_other_m": nearest,
            "cause": cause,
        })
    return tuple(out)


def leave_one_out(
    tracks: Tracks,
    dense: DenseTracks,
    sel: np.ndarray,
    builder: FieldBuilder,
    cfg: ValidateConfig,
    progress: Progress | None = None,
    done0: int = 0,
    total: int = 0,
    between: Between | None = None,
) -> tuple[pd.DataFrame, ErrorSummary]:
    """Each track of ``sel`` through a field built without it, on its lifespan's frames only."""
    table = tracks.table
    id_col = table["id"].to_numpy()
    ade = np.full(len(sel), np.nan)
    fde = np.full(len(sel), np.nan)
    mx = np.full(len(sel), np.nan)
    cnt = np.zeros(len(sel), dtype=np.int64)
    for j, i in enumerate(sel):
        a, b = int(dense.first[i]), int(dense.last[i])
        others = Tracks(table[id_col != dense.ids[i]].reset_index(drop=True), tracks.frame_id, tracks.velocity_source)
        times = dense.times[a : b + 1]
        f = builder(others, times)
        pred = integrate_paths(
            (between or Between()).velocity(f, others, cfg),
            dense.pos[i : i + 1, a],
            times,
            np.array([0]),
            np.array([b - a]),
            cfg.integrator,
            cfg.max_step_s,
        )
        e = _errors(pred, dense.pos[i : i + 1, a : b + 1], np.array([0]))
        ade[j], fde[j], mx[j], cnt[j] = e[0][0], e[1][0], e[2][0], e[3][0]
        if progress is not None:
            progress(done0 + j + 1, total)
    return _track_rows("loo", dense, sel, ade, fde, mx, cnt), ErrorSummary.of(ade, fde)


def forecast_origins(dense: DenseTracks, cfg: ValidateConfig) -> np.ndarray:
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


def observed_until(tracks: Tracks, t0: float) -> Tracks:
    """Rows with ``t <= t0``; velocities re-derived backward from those rows unless the
    tracker supplied them (``velocity_source == "message"``, causal by construction)."""
    df = tracks.table
    sub = df[df["t"].to_numpy() <= t0 + _EPS].reset_index(drop=True)
    if tracks.velocity_source != "message" and len(sub):
        v = finite_difference_velocities(sub)
        sub = sub.assign(vx=v[:, 0], vy=v[:, 1])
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
class _SeenIndex:
    """For every track and stamp index ``k``: its nearest tracked stamps around ``k``.

    ``last_at_or_before[i, k]`` is the last tracked index <= k (-1 when none yet);
    ``first_at_or_after[i, k]`` the first tracked index >= k (``K`` when none).
    """

    last_at_or_before: NDArray[np.int64]  # (n, K)
    first_at_or_after: NDArray[np.int64]  # (n, K)

    @classmethod
    def of(cls, dense: DenseTracks) -> _SeenIndex:
        n_stamps = len(dense.times)
        stamp = np.arange(n_stamps)[None, :]
        tracked = dense.tracked
        last = np.maximum.accumulate(np.where(tracked, stamp, -1), axis=1)
        first = np.minimum.accumulate(np.where(tracked, stamp, n_stamps)[:, ::-1], axis=1)[:, ::-1]
        return cls(last, first)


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
    dense: DenseTracks,
    builder: FieldBuilder,
    cfg: ValidateConfig,
    origins: NDArray[np.int64],
    progress: Progress | None = None,
    done0: int = 0,
    total: int = 0,
    forecaster: Forecaster | None = None,
) -> tuple[pd.DataFrame, dict[float, HorizonSummary], pd.DataFrame]:
    """Flow, CVM and blended forecasts from each origin, all pedestrians of an origin at once."""
    period = _stamp_period(dense)
    horizons = sorted({float(h) for h in cfg.horizons_s})
    half_period = 0.5 * period + _EPS  # how far an FDE stamp may lie from t0 + horizon
    seen = _SeenIndex.of(dense)
    curve = _LeadCurve.empty(period, horizons[-1])
    frames: list[pd.DataFrame] = []
    for n_done, origin in enumerate(origins, start=1):
        window_stamp = _velocity_window_stamp(dense, int(origin), cfg)
        if window_stamp < 0:
            continue  # no stamp a velocity window back (and, as ever, no progress tick)
        cases = _origin_cases(dense, seen, int(origin), window_stamp, horizons, half_period)
        if cases is not None:
            errors = _predictor_errors(tracks, dense, builder, cfg, cases, forecaster)
            curve.add(cases.lead, errors)
            for horizon_s in horizons:
                rows = _horizon_rows(dense, seen, cases, errors, horizon_s, half_period)
                if rows is not None:
                    frames.append(rows)
        if progress is not None:
            progress(done0 + n_done, total)
    rows = pd.concat(frames, ignore_index=True) if frames else _empty_rows()
    return rows, _horizon_summaries(rows, horizons), curve.frame()


def _velocity_window_stamp(dense: DenseTracks, origin: int, cfg: ValidateConfig) -> int:
    """Index of the last stamp at least ``velocity_window_s`` before the origin (-1 when none)."""
    t0 = dense.times[origin]
    return int(np.searchsorted(dense.times, t0 - cfg.velocity_window_s + _EPS, side="right")) - 1


def _origin_cases(
    dense: DenseTracks,
    seen: _SeenIndex,
    origin: int,
    window_stamp: int,
    horizons: list[float],
    half_period: float,
) -> _OriginCases | None:
    """The pedestrians tracked at the origin, seen a velocity window before it and tracked
    until at least the shortest horizon; None when there is none."""
    times = dense.times
    t0 = times[origin]
    previous = seen.last_at_or_before[:, window_stamp]
    track_end_t = times[dense.last]
    chosen = np.flatnonzero(
        dense.tracked[:, origin] & (previous >= 0) & (track_end_t >= t0 + horizons[0] - half_period)
    )
    if not chosen.size:
        return None
    velocity = (dense.pos[chosen, origin] - dense.pos[chosen, previous[chosen]]) / (t0 - times[previous[chosen]])[
        :, None
    ]
    window_end = int(np.searchsorted(times, t0 + horizons[-1] + half_period, side="right")) - 1
    last_offset = np.minimum(dense.last[chosen], window_end) - origin
    return _OriginCases(
        origin=origin,
        t0=t0,
        tracks=chosen,
        start=dense.pos[chosen, origin],
        velocity=velocity,
        window_times=times[origin : window_end + 1],
        last_offset=last_offset,
    )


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


def _predictor_errors(
    tracks: Tracks,
    dense: DenseTracks,
    builder: FieldBuilder,
    cfg: ValidateConfig,
    cases: _OriginCases,
    forecaster: Forecaster | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Distance to the tracked position of every predictor, per case and window stamp (m, L)."""
    observed = observed_until(tracks, cases.t0)
    field = forecast_field(builder, observed, dense.times, cases.t0, cfg.forecast_history_s)
    n_cases = cases.tracks.size
    velocity = _blended_velocity(
        field_velocity(field, "linear", cfg.sampling),
        known_sampler(field),
        np.concatenate([cases.velocity, cases.velocity]),
        np.r_[np.zeros(n_cases, bool), np.ones(n_cases, bool)],
        cases.t0,
        cfg.blend_tau_s,
    )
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
    truth = dense.pos[cases.tracks, cases.origin : cases.origin + len(cases.window_times)]
    if forecaster is not None:
        dyn = forecaster(observed, cases.t0, cases.start, cases.velocity, cases.lead)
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
    dense: DenseTracks,
    seen: _SeenIndex,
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
    before = seen.last_at_or_before[cases.tracks, origin + at_target] - origin
    after = (
        np.minimum(
            seen.first_at_or_after[cases.tracks, min(origin + at_target + 1, len(dense.times) - 1)],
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
        & dense.tracked[cases.tracks, origin + np.clip(after, 0, n_window - 1)]
    )
    final = np.where(use_after, after, before)
    gap = np.where(use_after, gap_after, gap_before)
    valid = (final > 0) & (final <= cases.last_offset) & (gap <= half_period)
    return final, valid


def _horizon_rows(
    dense: DenseTracks,
    seen: _SeenIndex,
    cases: _OriginCases,
    errors: Mapping[str, NDArray[np.float64]],
    horizon_s: float,
    half_period: float,
) -> pd.DataFrame | None:
    """One ``forecast`` row per case with a valid FDE stamp at ``horizon_s``: ADE over the
    stamps after the origin up to it, FDE at it (None when no case has one)."""
    final, valid = _final_stamp(dense, seen, cases, horizon_s, half_period)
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
def select_tracks(dense: DenseTracks, cfg: ValidateConfig) -> np.ndarray:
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
) -> ValidationResult:
    """Run the chosen protocols (reconstruction always: it is the pass/fail check).

    ``field`` is the in-sample field of all tracks; ``builder`` makes the fields of
    leave-one-out and forecast (required for those). ``source`` names the session in errors.
    ``extract`` (default: what the field records) and ``view`` serve ``time_sampling: tracks``.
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
    dense = DenseTracks.of(tracks)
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
    rows_r, rec, paths = reconstruct(field, dense, sel, cfg, tracks, between)
    worst = worst_tracks(paths, dense, sel, cfg)
    if progress is not None:
        progress(1, total)
    parts = [rows_r]
    loo = None
    if "loo" in chosen:
        assert builder is not None
        rows_l, loo = leave_one_out(tracks, dense, loo_sel, builder, cfg, progress, 1, total, between)
        parts.append(rows_l)
    fc: dict[float, HorizonSummary] = {}
    curve = pd.DataFrame({"lead_s": [], "cases": [], **{f"{p}_m": [] for p in PREDICTORS}})
    if "forecast" in chosen:
        assert builder is not None
        rows_f, fc, curve = forecast(tracks, dense, builder, cfg, origins, progress, 1 + len(loo_sel), total,
                                     forecaster)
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
    )


def integrate_paths(
    velocity: VelocityFn,
    starts: np.ndarray,
    t_axis: np.ndarray,
    start_idx: np.ndarray,
    end_idx: np.ndarray,
    method: Literal["rk4", "rk2"] = "rk4",
    max_step_s: float = 0.1,
) -> np.ndarray:
    """Integrate particles through ``velocity``; positions (n, K, 2) at every axis stamp.

    Particle ``i`` starts at ``starts[i]`` at ``t_axis[start_idx[i]]`` and is moved until
    ``t_axis[end_idx[i]]``; entries outside ``[start_idx[i], end_idx[i]]`` are NaN. Gaps
    between stamps longer than ``max_step_s`` are split into equal substeps.
    """
    starts = np.asarray(starts, dtype=np.float64).reshape(-1, 2)
    t_axis = np.asarray(t_axis, dtype=np.float64)
    start_idx = np.asarray(start_idx, dtype=np.int64)
    end_idx = np.asarray(end_idx, dtype=np.int64)
    n, K = len(starts), len(t_axis)
    out = np.full((n, K, 2), np.nan)
    if n == 0 or K == 0:
        return out
    if method not in ("rk4", "rk2"):
        raise ValueError(f"unknown integrator {method!r}")
    p = starts.copy()
    out[np.arange(n), start_idx] = starts
    k_first, k_last = int(start_idx.min()), int(end_idx.max())
    spans = np.diff(np.asarray(t_axis, dtype=np.float64)[k_first:k_last + 1])
    with np.errstate(over="ignore", invalid="ignore"):
        steps = float(np.sum(np.maximum(1.0, np.ceil(spans / max_step_s - 1e-9))))
    if not steps <= MAX_SUBSTEPS:
        raise BadInputError(
            f"integrating these tracks would take {steps:.3g} steps of at most validate.max_step_s = {max_step_s:g} s "
            f"over {float(spans.sum()):.4g} s, more than the guard of {MAX_SUBSTEPS:g}; the stamps are too far apart "
            "(raise validate.max_step_s, or check the table's --dt)")
    for k in range(k_first, k_last):
        act = np.flatnonzero((start_idx <= k) & (end_idx > k))
        if act.size == 0:
            continue
        span = t_axis[k + 1] - t_axis[k]
        nsub = max(1, int(np.ceil(span / max_step_s - 1e-9)))
        h = span / nsub
        q = p[act]
        for s in range(nsub):
            t = t_axis[k] + s * h
            if method == "rk4":
                k1 = velocity(q, t, act)
                k2 = velocity(q + 0.5 * h * k1, t + 0.5 * h, act)
                k3 = velocity(q + 0.5 * h * k2, t + 0.5 * h, act)
                # the end stage is sampled just inside the step, so a field held constant
                # between frames is integrated with the frame that rules this step
                k4 = velocity(q + h * k3, t + h * (1.0 - 1e-9), act)
                q = q + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
            else:
                k1 = velocity(q, t, act)
                k2 = velocity(q + 0.5 * h * k1, t + 0.5 * h, act)
                q = q + h * k2
        p[act] = q
        out[act, k + 1] = q
    return out
