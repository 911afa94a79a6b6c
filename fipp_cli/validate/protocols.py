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
from dataclasses import dataclass, field
from typing import Any, Callable, Collection, Mapping

import numpy as np
import pandas as pd

from ..config.validate import ValidateConfig
from ..errors import BadInputError, UsageError
from ..flow.field import FlowField
from ..tracks import Tracks, finite_difference_velocities
from .integrate import field_velocity, integrate_paths, known_sampler

PROTOCOLS: tuple[str, ...] = ("reconstruction", "loo", "forecast")
PREDICTORS: tuple[str, ...] = ("flow", "cvm", "blend", "static")

#: ``builder(tracks, times) -> FlowField``: a field from a subset of the tracks, on ``times`` only.
FieldBuilder = Callable[[Tracks, np.ndarray], FlowField]
Progress = Callable[[int, int], None]

ROW_COLUMNS: tuple[str, ...] = (
    "protocol", "id", "t0_s", "horizon_s", "n_points",
    "flow_ade_m", "flow_fde_m", "flow_max_m",
    "cvm_ade_m", "cvm_fde_m", "blend_ade_m", "blend_fde_m", "static_ade_m", "static_fde_m",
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
    def of(cls, ade: np.ndarray, fde: np.ndarray) -> "ErrorSummary":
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
        return np.isfinite(self.pos[..., 0])

    @property
    def duration(self) -> np.ndarray:
        return self.times[self.last] - self.times[self.first]

    @classmethod
    def of(cls, tracks: Tracks) -> "DenseTracks":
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


def _errors(pred: np.ndarray, truth: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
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
    return pd.DataFrame({c: pd.Series(dtype="string" if c == "protocol" else ("int64" if c in ("id", "n_points") else "float64")) for c in ROW_COLUMNS})


def _rows(protocol: str, **cols: np.ndarray) -> pd.DataFrame:
    n = len(cols["id"])
    data: dict[str, Any] = {"protocol": pd.array([protocol] * n, dtype="string")}
    for c in ROW_COLUMNS[1:]:
        if c in cols:
            data[c] = np.asarray(cols[c], dtype=np.int64 if c in ("id", "n_points") else np.float64)
        else:
            data[c] = np.full(n, np.nan)
    return pd.DataFrame(data)


# ---------------------------------------------------------------------------- protocols
def reconstruct(
    field: FlowField, dense: DenseTracks, sel: np.ndarray, cfg: ValidateConfig
) -> tuple[pd.DataFrame, ErrorSummary, PathSet]:
    """The paper's protocol on tracks ``sel`` (indices into ``dense``), all integrated at once."""
    pred = integrate_paths(
        field_velocity(field, cfg.time_sampling, cfg.sampling), dense.pos[sel, dense.first[sel]], dense.times,
        dense.first[sel], dense.last[sel], cfg.integrator, cfg.max_step_s,
    )
    ade, fde, mx, cnt = _errors(pred, dense.pos[sel], dense.first[sel])
    rows = _rows(
        "reconstruction", id=dense.ids[sel], t0_s=dense.times[dense.first[sel]],
        horizon_s=dense.duration[sel], n_points=cnt, flow_ade_m=ade, flow_fde_m=fde, flow_max_m=mx,
    )
    paths = PathSet(dense.ids[sel], dense.times, dense.pos[sel], pred, ade)
    return rows, ErrorSummary.of(ade, fde), paths


def leave_one_out(
    tracks: Tracks, dense: DenseTracks, sel: np.ndarray, builder: FieldBuilder, cfg: ValidateConfig,
    progress: Progress | None = None, done0: int = 0, total: int = 0,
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
            field_velocity(f, cfg.time_sampling, cfg.sampling), dense.pos[i : i + 1, a], times, np.array([0]), np.array([b - a]),
            cfg.integrator, cfg.max_step_s,
        )
        e = _errors(pred, dense.pos[i : i + 1, a : b + 1], np.array([0]))
        ade[j], fde[j], mx[j], cnt[j] = e[0][0], e[1][0], e[2][0], e[3][0]
        if progress is not None:
            progress(done0 + j + 1, total)
    rows = _rows(
        "loo", id=dense.ids[sel], t0_s=dense.times[dense.first[sel]], horizon_s=dense.duration[sel],
        n_points=cnt, flow_ade_m=ade, flow_fde_m=fde, flow_max_m=mx,
    )
    return rows, ErrorSummary.of(ade, fde)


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


def forecast_field(builder: FieldBuilder, observed: Tracks, times: np.ndarray, t0: float, history_s: float) -> FlowField:
    """The field a forecast from ``t0`` moves through: the frame at ``t0`` (``history_s`` 0)
    or the per-cell mean of the frames in ``[t0 - history_s, t0]``; one frame at ``t0``."""
    if history_s <= 0:
        return builder(observed, np.array([t0]))
    win = times[(times >= t0 - history_s - _EPS) & (times <= t0 + _EPS)]
    f = builder(observed, win if len(win) else np.array([t0]))
    u, v, known = f.mean()
    return FlowField(f.grid, np.array([t0]), u[None], v[None], known[None], f.model, f.meta)


def forecast(
    tracks: Tracks, dense: DenseTracks, builder: FieldBuilder, cfg: ValidateConfig,
    origins: np.ndarray, progress: Progress | None = None, done0: int = 0, total: int = 0,
) -> tuple[pd.DataFrame, dict[float, HorizonSummary], pd.DataFrame]:
    """Flow, CVM and blended forecasts from each origin, all pedestrians of an origin at once."""
    times = dense.times
    K = len(times)
    tracked = dense.tracked
    period = _stamp_period(dense)
    horizons = sorted(set(float(h) for h in cfg.horizons_s))
    hmax, hmin = horizons[-1], horizons[0]
    # last tracked index <= k, for every track and k (-1 when none yet)
    last_seen = np.maximum.accumulate(np.where(tracked, np.arange(K)[None, :], -1), axis=1)
    # first tracked index >= k (K when none)
    next_seen = np.minimum.accumulate(np.where(tracked, np.arange(K)[None, :], K)[:, ::-1], axis=1)[:, ::-1]
    half = 0.5 * period + _EPS
    nb = int(math.ceil(hmax / period)) + 2
    lead_sum = {p: np.zeros(nb) for p in PREDICTORS}
    lead_cnt = np.zeros(nb, dtype=np.int64)
    frames: list[pd.DataFrame] = []
    for j, k0 in enumerate(origins):
        t0 = times[k0]
        kw = int(np.searchsorted(times, t0 - cfg.velocity_window_s + _EPS, side="right")) - 1
        if kw < 0:
            continue
        kp = last_seen[:, kw]
        end_t = times[dense.last]
        cand = np.flatnonzero(tracked[:, k0] & (kp >= 0) & (end_t >= t0 + hmin - half))
        if cand.size:
            v0 = (dense.pos[cand, k0] - dense.pos[cand, kp[cand]]) / (t0 - times[kp[cand]])[:, None]
            k_end = int(np.searchsorted(times, t0 + hmax + half, side="right")) - 1
            ends = np.minimum(dense.last[cand], k_end) - k0
            sub_times = times[k0 : k_end + 1]
            f = forecast_field(builder, observed_until(tracks, t0), times, t0, cfg.forecast_history_s)
            fvel = field_velocity(f, "linear", cfg.sampling)
            conf = known_sampler(f)
            m = cand.size
            v0_all = np.concatenate([v0, v0])
            is_blend = np.r_[np.zeros(m, bool), np.ones(m, bool)]

            def vel(q: np.ndarray, t: float, idx: np.ndarray) -> np.ndarray:
                fv = fvel(q, t, idx)
                b = is_blend[idx]
                if not b.any():
                    return fv
                w = math.exp(-(t - t0) / cfg.blend_tau_s)
                c = conf(q[b], t)[:, None]
                own = v0_all[idx[b]]
                fv[b] = w * own + (1.0 - w) * (c * fv[b] + (1.0 - c) * own)
                return fv

            start = np.concatenate([dense.pos[cand, k0], dense.pos[cand, k0]])
            pred = integrate_paths(
                vel, start, sub_times, np.zeros(2 * m, dtype=np.int64), np.concatenate([ends, ends]),
                cfg.integrator, cfg.max_step_s,
            )
            lead = sub_times - t0
            cvm = dense.pos[cand, k0][:, None, :] + v0[:, None, :] * lead[None, :, None]
            cvm = np.where((np.arange(len(sub_times))[None, :] <= ends[:, None])[..., None], cvm, np.nan)
            truth = dense.pos[cand, k0 : k_end + 1]
            d = {
                "flow": np.linalg.norm(pred[:m] - truth, axis=-1),
                "blend": np.linalg.norm(pred[m:] - truth, axis=-1),
                "static": np.linalg.norm(dense.pos[cand, k0][:, None, :] - truth, axis=-1),
                "cvm": np.linalg.norm(cvm - truth, axis=-1),
            }
            # error against lead time
            ok = np.isfinite(d["flow"])
            ok[:, 0] = False
            b = np.clip(np.rint(lead / period).astype(np.int64), 0, nb - 1)
            bins = np.broadcast_to(b[None, :], ok.shape)[ok]
            np.add.at(lead_cnt, bins, 1)
            for p in PREDICTORS:
                np.add.at(lead_sum[p], bins, d[p][ok])
            for h in horizons:
                # FDE stamp: the tracked stamp nearest t0 + h, at most half a period away
                kh = int(np.searchsorted(sub_times, t0 + h + _EPS, side="right")) - 1
                ka = last_seen[cand, k0 + kh] - k0
                kb = np.minimum(next_seen[cand, min(k0 + kh + 1, K - 1)], k0 + len(sub_times) - 1) - k0
                da = np.abs(sub_times[np.maximum(ka, 0)] - (t0 + h))
                db = np.abs(sub_times[np.clip(kb, 0, len(sub_times) - 1)] - (t0 + h))
                use_b = (kb > kh) & (kb <= ends) & (db < da) & tracked[cand, k0 + np.clip(kb, 0, len(sub_times) - 1)]
                kf = np.where(use_b, kb, ka)
                dist = np.where(use_b, db, da)
                valid = (kf > 0) & (kf <= ends) & (dist <= half)
                if not valid.any():
                    continue
                rows_i = np.flatnonzero(valid)
                win = (np.arange(len(sub_times))[None, :] > 0) & (np.arange(len(sub_times))[None, :] <= kf[rows_i, None])
                cols: dict[str, Any] = {
                    "id": dense.ids[cand[rows_i]], "t0_s": np.full(rows_i.size, t0),
                    "horizon_s": np.full(rows_i.size, h),
                }
                for p in PREDICTORS:
                    e = d[p][rows_i]
                    okp = win & np.isfinite(e)
                    n_pts = okp.sum(axis=1)
                    cols[f"{p}_ade_m"] = np.where(okp, e, 0.0).sum(axis=1) / np.maximum(n_pts, 1)
                    cols[f"{p}_fde_m"] = e[np.arange(rows_i.size), kf[rows_i]]
                    if p == "flow":
                        cols["n_points"] = n_pts
                        cols["flow_max_m"] = np.where(okp, e, -np.inf).max(axis=1)
                frames.append(_rows("forecast", **cols))
        if progress is not None:
            progress(done0 + j + 1, total)
    rows = pd.concat(frames, ignore_index=True) if frames else _empty_rows()
    summaries: dict[float, HorizonSummary] = {}
    for h in horizons:
        r = rows[np.isclose(rows["horizon_s"].to_numpy(dtype=float), h)]
        def m_(c: str) -> float | None:
            return float(r[c].mean()) if len(r) else None
        summaries[h] = HorizonSummary(
            h, int(len(r)), m_("flow_ade_m"), m_("cvm_ade_m"), m_("blend_ade_m"),
            m_("flow_fde_m"), m_("cvm_fde_m"), m_("blend_fde_m"), m_("static_ade_m"), m_("static_fde_m"),
        )
    keep = lead_cnt > 0
    with np.errstate(invalid="ignore"):
        curve = pd.DataFrame({
            "lead_s": (np.arange(nb) * period)[keep], "cases": lead_cnt[keep],
            **{f"{p}_m": (lead_sum[p] / np.maximum(lead_cnt, 1))[keep] for p in PREDICTORS},
        })
    return rows, summaries, curve


# ---------------------------------------------------------------------------- entry point
def select_tracks(dense: DenseTracks, cfg: ValidateConfig) -> np.ndarray:
    """Indices of the tracks validated: at least two rows and ``min_duration_s`` long."""
    ok = (dense.last > dense.first) & (dense.duration >= cfg.min_duration_s - _EPS)
    return np.flatnonzero(ok)


def spread(sel: np.ndarray, at_most: int) -> np.ndarray:
    """At most ``at_most`` of ``sel`` evenly spread (all when ``at_most`` is 0)."""
    if at_most <= 0 or len(sel) <= at_most:
        return sel
    return sel[np.unique(np.linspace(0, len(sel) - 1, at_most).round().astype(np.int64))]


def run_validation(
    tracks: Tracks,
    field: FlowField,
    cfg: ValidateConfig,
    builder: FieldBuilder | None = None,
    protocols: Collection[str] = PROTOCOLS,
    progress: Progress | None = None,
    effective_config: Mapping[str, Any] | None = None,
    source: str | None = None,
) -> ValidationResult:
    """Run the chosen protocols (reconstruction always: it is the pass/fail check).

    ``field`` is the in-sample field of all tracks; ``builder`` makes the fields of
    leave-one-out and forecast (required for those). ``source`` names the session in errors.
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
            f"(longest {float(dense.duration.max()):.2f} s)", source,
        )
    loo_sel = spread(sel, cfg.loo_max_tracks) if "loo" in chosen else np.zeros(0, dtype=np.int64)
    origins = forecast_origins(dense, cfg) if "forecast" in chosen else np.zeros(0, dtype=np.int64)
    total = 1 + len(loo_sel) + len(origins)
    rows_r, rec, paths = reconstruct(field, dense, sel, cfg)
    if progress is not None:
        progress(1, total)
    parts = [rows_r]
    loo = None
    if "loo" in chosen:
        assert builder is not None
        rows_l, loo = leave_one_out(tracks, dense, loo_sel, builder, cfg, progress, 1, total)
        parts.append(rows_l)
    fc: dict[float, HorizonSummary] = {}
    curve = pd.DataFrame({"lead_s": [], "cases": [], **{f"{p}_m": [] for p in PREDICTORS}})
    if "forecast" in chosen:
        assert builder is not None
        rows_f, fc, curve = forecast(tracks, dense, builder, cfg, origins, progress, 1 + len(loo_sel), total)
        parts.append(rows_f)
    rows = pd.concat([p for p in parts if len(p)], ignore_index=True) if any(len(p) for p in parts) else _empty_rows()
    return ValidationResult(
        rows=rows, reconstruction=rec, loo=loo, forecast=fc, lead_curve=curve,
        threshold_m=cfg.threshold_m, protocols=chosen, paths=paths, model=field.model,
        config=dict(effective_config) if effective_config is not None else {"validate": dataclasses.asdict(cfg)},
        forecast_origins=int(len(origins)),
    )
