"""Recorded tracks cleaned like fipp's own: a tracker's jumps rejected or split, tracks RTS-smoothed.

Real trackers jump: a position displaced for a frame or two, an identity handed to a neighbour
(issue #21 item 5). The door (``recordings/door.py``) drops a position reached from both sides
faster than a person walks (12 m/s); jumps of 7-10 m/s pass it. Here, per track in time order:

1. **Jumps.** A step between consecutive rows implying more than ``max_step_mps`` is a jump. The
   jumps cut a track into runs; a run of at most ``max_outlier_rows`` rows (when the track also
   has a longer one) is the tracker's outlier: its rows are *rejected* (kept as rows, their
   position filled from the rest of the track, below).
2. **Splits.** A jump that remains between the kept rows (the track goes on elsewhere: an id swap,
   a re-acquisition across a gap) starts a new track (``split_jumps``): the first part keeps the
   id, later parts get new ids above the largest one. The id read stays in ``id_raw``.
3. **Smoothing** (``smooth``): each part's kept rows go through a constant-velocity Kalman filter
   (white acceleration ``accel_sigma_mps2``, position noise ``meas_sigma_m``) and the
   Rauch-Tung-Striebel smoother, the model of ``fipp_cli/detect/track.py``, vectorised over all
   parts at once (a Python loop over the step index only). Rejected rows get the cubic Hermite
   curve between the smoothed states around them (the smoother's mean for this model), or the
   constant-velocity extrapolation at a part's end.

The table keeps the raw values beside the cleaned ones: ``x_raw, y_raw, id_raw`` and ``rejected``;
and the causal positions ``x_filtered, y_filtered``: the forward filter of step 3 alone on kept rows
(each from the rows up to it), constant velocity from the part's last kept row on rejected ones (the
raw position where the part has none before). The smoother's positions use later rows, so a forecast
from a time reads these (``fipp_cli/validate/protocols.py``); what stays non-causal in them is the
outlier test of step 1, which looks at most ``max_outlier_rows`` + 1 rows ahead.
Velocities: from finite differences (``finite_difference``) they are re-derived from the cleaned
positions; given by the message or table they are kept on every kept row (the tracker's own, causal
where it was) and taken from the smoothed curve on rejected rows. ``detector`` tracks (fipp's own,
already smoothed) pass unchanged.
"""

from __future__ import annotations

from dataclasses import asdict, replace
from typing import Any

import numpy as np
import pandas as pd

from ..config.ingest import TrackSmoothingConfig
from ..tracks import FILTERED_COLUMNS, RAW_COLUMNS, TRACK_COLUMNS, Tracks, finite_difference_velocities

DEFAULT_SMOOTHING = TrackSmoothingConfig()


def smooth_tracks(tracks: Tracks, cfg: TrackSmoothingConfig = DEFAULT_SMOOTHING) -> tuple[Tracks, dict[str, Any]]:
    """The cleaned tracks (module docstring) and a JSON-able summary for ``session.json``."""
    cfg.validate()
    settings = asdict(cfg)
    df = tracks.table
    if tracks.velocity_source == "detector" or not len(df):
        why = "fipp's own tracks are smoothed by its tracker" if len(df) else "no rows"
        return tracks, {"applied": False, "why": why, "settings": settings}
    ids0 = df["id"].to_numpy(np.int64)
    order = np.lexsort((df["t"].to_numpy(), ids0))
    t = df["t"].to_numpy(np.float64)[order]
    ids = ids0[order]
    xy = df[["x", "y"]].to_numpy(np.float64)[order]
    vel = df[["vx", "vy"]].to_numpy(np.float64)[order]
    n = len(t)

    first = np.r_[True, ids[1:] != ids[:-1]]
    track_of = np.cumsum(first) - 1
    rejected = _outlier_rows(t, xy, first, track_of, cfg)
    kept = ~rejected
    # jumps left between consecutive kept rows of a track: split there
    k_idx = np.flatnonzero(kept)
    k_first = first[k_idx] | np.r_[True, track_of[k_idx[1:]] != track_of[k_idx[:-1]]]
    k_jump = ~k_first & _fast_steps(t[k_idx], xy[k_idx], cfg.max_step_mps)
    starts = k_first | (k_jump if cfg.split_jumps else False)
    seg_kept = np.cumsum(starts) - 1
    seg = _segment_of_every_row(kept, seg_kept, track_of)

    smoothed, filtered = rts_smooth(t[k_idx], xy[k_idx], seg_kept, cfg.meas_sigma_m, cfg.accel_sigma_mps2,
                                    cfg.init_speed_sigma_mps)
    states = smoothed if cfg.smooth else np.c_[xy[k_idx], _segment_differences(t[k_idx], xy[k_idx], seg_kept)]
    out_xy = np.empty((n, 2))
    out_v = np.empty((n, 2))
    out_xy[k_idx] = states[:, :2]
    out_v[k_idx] = states[:, 2:]
    causal = np.empty((n, 2))
    causal[k_idx] = filtered[:, :2]
    if rejected.any():
        p, v = _fill(t, kept, seg, k_idx, states)
        out_xy[rejected], out_v[rejected] = p, v
        causal[rejected] = _hold(t, kept, seg, k_idx, filtered, xy)

    # ids: a track's first part keeps its id, later parts count up from above the largest id
    seg_first_row = np.r_[True, seg[1:] != seg[:-1]]
    new_ids = _part_ids(ids, first, seg_first_row)

    table = pd.DataFrame({"t": t, "id": new_ids, "x": out_xy[:, 0], "y": out_xy[:, 1],
                          FILTERED_COLUMNS[0]: causal[:, 0], FILTERED_COLUMNS[1]: causal[:, 1]})
    if tracks.velocity_source == "finite_difference":
        fd = finite_difference_velocities(table)  # per (new) id, in time order whatever the row order
        table["vx"], table["vy"] = fd[:, 0], fd[:, 1]
        velocities = "finite differences of the cleaned positions"
    else:
        table["vx"] = np.where(kept, vel[:, 0], out_v[:, 0])
        table["vy"] = np.where(kept, vel[:, 1], out_v[:, 1])
        velocities = f"the {tracks.velocity_source}'s on kept rows, the smoothed curve's on rejected rows"
    table["x_raw"], table["y_raw"], table["id_raw"], table["rejected"] = xy[:, 0], xy[:, 1], ids, rejected
    table = table.sort_values(["t", "id"], kind="stable").reset_index(drop=True)
    table["frame"] = np.unique(table["t"].to_numpy(), return_inverse=True)[1].astype(np.int64)
    table = table[[*TRACK_COLUMNS, *FILTERED_COLUMNS, *RAW_COLUMNS]]

    summary = _summary(xy, out_xy, track_of, kept, k_idx, k_jump, new_ids, cfg)
    summary.update(velocities=velocities, raw_columns=list(RAW_COLUMNS), filtered_columns=list(FILTERED_COLUMNS),
                   settings=settings)
    return replace(tracks, table=table), summary


def _summary(xy: np.ndarray, out_xy: np.ndarray, track_of: np.ndarray, kept: np.ndarray, k_idx: np.ndarray,
             k_jump: np.ndarray, new_ids: np.ndarray, cfg: TrackSmoothingConfig) -> dict[str, Any]:
    """The counts and shifts of a cleaning, for ``session.json``."""
    rejected = ~kept
    shift = np.hypot(out_xy[:, 0] - xy[:, 0], out_xy[:, 1] - xy[:, 1])
    touched = np.zeros(int(track_of[-1]) + 1, bool)
    touched[track_of[rejected]] = True
    touched[track_of[k_idx[k_jump]]] = True
    return {
        "applied": True,
        "rows": len(xy),
        "tracks_in": int(track_of[-1]) + 1,
        "tracks_out": int(len(np.unique(new_ids))),
        "rejected_rows": int(rejected.sum()),
        "jumps_left": int(k_jump.sum()),
        "splits": int(k_jump.sum()) if cfg.split_jumps else 0,
        "tracks_touched": int(touched.sum()),
        "kept_shift_mean_m": float(shift[kept].mean()),
        "kept_shift_max_m": float(shift[kept].max()),
        "rejected_shift_max_m": float(shift[rejected].max()) if rejected.any() else 0.0,
    }


def _fast_steps(t: np.ndarray, xy: np.ndarray, max_mps: float) -> np.ndarray:
    """Per row: the step from the row before implies more than ``max_mps`` (row 0: False)."""
    dt = np.diff(t)
    d = np.diff(xy, axis=0)
    fast: np.ndarray = np.hypot(d[:, 0], d[:, 1]) > max_mps * np.maximum(dt, 1e-9)
    return np.concatenate(([False], fast))


def _outlier_rows(t: np.ndarray, xy: np.ndarray, first: np.ndarray, track_of: np.ndarray,
                  cfg: TrackSmoothingConfig) -> np.ndarray:
    """Rows of the short runs between jumps, in tracks that also have a longer run."""
    jump = ~first & _fast_steps(t, xy, cfg.max_step_mps)
    run = np.cumsum(first | jump) - 1
    length = np.bincount(run)
    short = length[run] <= cfg.max_outlier_rows
    has_long = np.bincount(track_of, weights=~short, minlength=int(track_of[-1]) + 1) > 0
    out: np.ndarray = short & has_long[track_of]
    return out


def _segment_of_every_row(kept: np.ndarray, seg_kept: np.ndarray, track_of: np.ndarray) -> np.ndarray:
    """The part of every row: a kept row's own; a rejected one that of the kept row before it in
    its track, or after it when there is none before."""
    n = len(kept)
    seg_all = np.full(n, -1, np.int64)
    seg_all[kept] = seg_kept
    pos = np.arange(n)
    prev = np.maximum.accumulate(np.where(kept, pos, -1))
    nxt = np.minimum.accumulate(np.where(kept, pos, n)[::-1])[::-1]
    ok_prev = (prev >= 0) & (track_of[np.maximum(prev, 0)] == track_of)
    pick = np.where(ok_prev, prev, nxt)
    return np.asarray(seg_all[pick], dtype=np.int64)


def _segment_differences(t: np.ndarray, xy: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Central differences within each part (one-sided at its ends, 0 for a lone row)."""
    df = pd.DataFrame({"t": t, "id": seg, "x": xy[:, 0], "y": xy[:, 1]})
    return finite_difference_velocities(df)


def _fill(t: np.ndarray, kept: np.ndarray, seg: np.ndarray, k_idx: np.ndarray,
          states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities of the rejected rows from the kept states of their part: the cubic
    Hermite curve between the states around them, constant velocity beyond a part's end."""
    n = len(t)
    pos = np.arange(n)
    full = np.zeros((n, 4))
    full[k_idx] = states
    rej = np.flatnonzero(~kept)
    prev = np.maximum.accumulate(np.where(kept, pos, -1))[rej]
    nxt = np.minimum.accumulate(np.where(kept, pos, n)[::-1])[::-1][rej]
    has_prev = (prev >= 0) & (seg[np.maximum(prev, 0)] == seg[rej])
    has_next = (nxt < n) & (seg[np.minimum(nxt, n - 1)] == seg[rej])
    prev, nxt = np.maximum(prev, 0), np.minimum(nxt, n - 1)
    p0, v0, p1, v1 = full[prev, :2], full[prev, 2:], full[nxt, :2], full[nxt, 2:]
    tr = t[rej]
    both = has_prev & has_next
    h = np.where(both, t[nxt] - t[prev], 1.0)
    s = np.where(both, (tr - t[prev]) / h, 0.0)[:, None]
    hh = h[:, None]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    p_mid = h00 * p0 + h10 * hh * v0 + h01 * p1 + h11 * hh * v1
    v_mid = ((6 * s**2 - 6 * s) * p0 + (3 * s**2 - 4 * s + 1) * hh * v0 + (-6 * s**2 + 6 * s) * p1
             + (3 * s**2 - 2 * s) * hh * v1) / hh
    p_fwd = p0 + v0 * (tr - t[prev])[:, None]
    p_bwd = p1 + v1 * (tr - t[nxt])[:, None]
    p = np.where(both[:, None], p_mid, np.where(has_prev[:, None], p_fwd, p_bwd))
    v = np.where(both[:, None], v_mid, np.where(has_prev[:, None], v0, v1))
    return p, v


def _hold(t: np.ndarray, kept: np.ndarray, seg: np.ndarray, k_idx: np.ndarray, filtered: np.ndarray,
          raw: np.ndarray) -> np.ndarray:
    """Causal positions of the rejected rows: the filtered state of the last kept row before them in
    their part moved at its velocity; their raw position where the part has no kept row before."""
    n = len(t)
    full = np.zeros((n, 4))
    full[k_idx] = filtered
    rej = np.flatnonzero(~kept)
    prev = np.maximum.accumulate(np.where(kept, np.arange(n), -1))[rej]
    has_prev = (prev >= 0) & (seg[np.maximum(prev, 0)] == seg[rej])
    prev = np.maximum(prev, 0)
    ahead = full[prev, :2] + full[prev, 2:] * (t[rej] - t[prev])[:, None]
    out: np.ndarray = np.where(has_prev[:, None], ahead, raw[rej])
    return out


def _part_ids(ids: np.ndarray, first: np.ndarray, part_start: np.ndarray) -> np.ndarray:
    """Ids of the parts (rows sorted by id, then t): a track's first part keeps its id, every later
    part gets the next id above the largest one, in order."""
    later = part_start & ~first
    number = np.cumsum(later)  # how many later parts started up to this row
    in_later = number > np.maximum.accumulate(np.where(first, number, 0))
    return np.where(in_later, int(ids.max()) + number, ids)


def rts_smooth(t: np.ndarray, z: np.ndarray, seg: np.ndarray, meas_sigma_m: float, accel_sigma_mps2: float,
               init_speed_sigma_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """Smoothed and filtered states ``(x, y, vx, vy)`` per row of a constant-velocity Kalman filter +
    RTS smoother run over each part (``seg``, rows grouped by part and in time order within it), all
    parts at once: a Python loop over the step index, numpy over the parts. A part starts at its first
    position with zero velocity (``init_speed_sigma_mps``). A filtered state depends on its part's rows
    up to it only."""
    n = len(t)
    xs = np.zeros((n, 4))
    if n == 0:
        return xs, xs.copy()
    start = np.r_[True, seg[1:] != seg[:-1]]
    first_row = np.flatnonzero(start)
    length = np.diff(np.r_[first_row, n])
    r2 = meas_sigma_m**2
    xf = np.zeros((n, 4))
    pf = np.zeros((n, 4, 4))
    xp = np.zeros((n, 4))
    pp = np.zeros((n, 4, 4))
    xf[first_row, :2] = z[first_row]
    pf[first_row] = np.diag([r2, r2, init_speed_sigma_mps**2, init_speed_sigma_mps**2])
    xp[first_row], pp[first_row] = xf[first_row], pf[first_row]
    by_len = np.argsort(-length, kind="stable")  # parts longer than k are a prefix of this order
    sorted_len = length[by_len]
    q2 = accel_sigma_mps2**2
    for k in range(1, int(length.max())):
        live = by_len[: np.searchsorted(-sorted_len, -k, side="left")]  # parts with more than k rows
        r = first_row[live] + k
        dt = t[r] - t[r - 1]
        f = _transitions(dt)
        xp[r] = np.einsum("aij,aj->ai", f, xf[r - 1])
        pp[r] = f @ pf[r - 1] @ np.transpose(f, (0, 2, 1)) + _noises(dt, q2)
        s = pp[r, :2, :2] + r2 * np.eye(2)
        gain = pp[r, :, :2] @ np.linalg.inv(s)
        xf[r] = xp[r] + np.einsum("aij,aj->ai", gain, z[r] - xp[r, :2])
        pf[r] = pp[r] - gain @ pp[r, :2, :]
    xs[:] = xf
    for k in range(int(length.max()) - 2, -1, -1):
        live = by_len[: np.searchsorted(-sorted_len, -(k + 1), side="left")]  # parts with more than k + 1 rows
        r = first_row[live] + k
        f = _transitions(t[r + 1] - t[r])
        c = pf[r] @ np.transpose(f, (0, 2, 1)) @ np.linalg.inv(pp[r + 1])
        xs[r] = xf[r] + np.einsum("aij,aj->ai", c, xs[r + 1] - xp[r + 1])
    return xs, xf


def _transitions(dt: np.ndarray) -> np.ndarray:
    f = np.repeat(np.eye(4)[None], len(dt), axis=0)
    f[:, 0, 2] = f[:, 1, 3] = dt
    return f


def _noises(dt: np.ndarray, q2: float) -> np.ndarray:
    a, b, c = dt**4 / 4 * q2, dt**3 / 2 * q2, dt**2 * q2
    out = np.zeros((len(dt), 4, 4))
    out[:, 0, 0] = out[:, 1, 1] = a
    out[:, 0, 2] = out[:, 2, 0] = out[:, 1, 3] = out[:, 3, 1] = b
    out[:, 2, 2] = out[:, 3, 3] = c
    return out
