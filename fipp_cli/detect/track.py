"""Detections -> people tracks, offline: filter forward, smooth backward, re-link.

Forward pass, frame by frame (one frame = one distinct detection stamp), vectorised over
the live tracks:

- State ``(x, y, vx, vy)``, constant-velocity model with white acceleration noise
  ``accel_sigma_mps2``; measurements are positions with ``meas_sigma_m``.
- Global nearest neighbour: ``scipy.optimize.linear_sum_assignment`` on the cost
  ``d^2 + ln det S`` (``d`` the Mahalanobis distance of the detection from the track's
  predicted position, ``S`` the innovation covariance), pairs outside the gate
  (``d^2 > gate_chi2`` or farther than ``gate_max_m``) forbidden.
- Birth: every person detection left unassigned starts a *tentative* track at its
  position with zero velocity and ``init_speed_sigma_mps`` velocity uncertainty.
- Confirmation: a tentative track with ``confirm_hits`` detections becomes a track (its
  tentative detections are kept: the tool is offline). A tentative track unseen for more
  than ``tentative_max_gap_s`` is discarded, never reported.
- Death: a confirmed track unseen for more than ``max_coast_s`` ends; while unseen it
  coasts on its prediction (no rows are reported for those frames).

Backward pass: a Rauch-Tung-Striebel smoother over each track's steps (up to its last
detection), vectorised over tracks; reported positions and velocities are the smoothed
means. The filter and smoother are a few numpy lines (batched over tracks with einsum),
not filterpy, whose ``KalmanFilter`` is one object per track and loops in Python.

Re-linking: a track that ends and one that starts at most ``relink_max_gap_s`` later are
one person when the first's constant-velocity prediction to the second's start (and the
second's backward prediction to the first's end) lie within ``relink_gate_m +
relink_gate_growth_mps * gap`` and the implied speed across the gap is at most
``relink_max_speed_mps``; pairs are chosen by one global assignment on that error.
Finally linked tracks whose positions never spread beyond ``min_travel_m`` (bounding box
diagonal) are dropped as static clutter, and so are those whose detections' mean score is below
``min_track_score`` (a learned classifier's clutter that it half believes in).

Output: the track table of ``fipp_cli.tracks`` (``t, frame, id, x, y, vx, vy``), one row
per track and frame in which the track was detected; ids count from 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from ..config.detect import DEFAULT_CONFIG, DetectConfig, TrackingConfig
from ..errors import BadInputError
from ..tracks import TRACK_COLUMNS, make_table
from .types import DetectionTable

_BIG = 1e9


def _transition(dt: float) -> np.ndarray:
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt
    return F


def _process_noise(dt: float, q: float) -> np.ndarray:
    a, b, c = dt**4 / 4, dt**3 / 2, dt**2
    Q = np.array([[a, 0, b, 0], [0, a, 0, b], [b, 0, c, 0], [0, b, 0, c]])
    return Q * q * q


def _person_rows(detections: DetectionTable | pd.DataFrame, cfg: TrackingConfig) -> pd.DataFrame:
    df = detections.table if isinstance(detections, DetectionTable) else detections
    missing = [c for c in ("t", "x", "y") if c not in df.columns]
    if missing:
        raise BadInputError(f"detections lack column(s) {', '.join(missing)}")
    keep = np.isfinite(df[["t", "x", "y"]].to_numpy(np.float64)).all(axis=1)
    if "is_person" in df.columns:
        keep &= df["is_person"].to_numpy(bool)
    if "score" in df.columns:
        keep &= df["score"].to_numpy(np.float64) >= cfg.min_score
    out = df.loc[keep, ["t", "x", "y"]].copy()
    out["score"] = df.loc[keep, "score"].to_numpy(np.float64) if "score" in df.columns else 1.0
    return out.sort_values("t", kind="stable").reset_index(drop=True)


class _History:
    """Per-step records of every track (appended per frame as arrays)."""

    def __init__(self) -> None:
        self.parts: dict[str, list[np.ndarray]] = {k: [] for k in ("uid", "step", "t", "xp", "Pp", "xf", "Pf", "det")}

    def add(self, **arrays: np.ndarray) -> None:
        for k, v in arrays.items():
            self.parts[k].append(v)

    def arrays(self) -> dict[str, np.ndarray]:
        shapes = {"uid": (0,), "step": (0,), "t": (0,), "xp": (0, 4), "Pp": (0, 4, 4), "xf": (0, 4), "Pf": (0, 4, 4),
                  "det": (0,)}
        return {k: (np.concatenate(v) if v else np.zeros(shapes[k])) for k, v in self.parts.items()}


@dataclass
class _Live:
    """The live tracks of the forward pass, one row each: state, covariance and bookkeeping."""

    X: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    P: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)))
    uid: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    hits: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    last: np.ndarray = field(default_factory=lambda: np.zeros(0))  # time of the last detection
    confirmed: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    step: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))

    def keep(self, alive: np.ndarray) -> None:
        """Drop the tracks not ``alive``."""
        self.X, self.P, self.uid, self.hits, self.last = (
            self.X[alive], self.P[alive], self.uid[alive], self.hits[alive], self.last[alive])
        self.confirmed, self.step = self.confirmed[alive], self.step[alive]

    def predict(self, dt: float, accel_sigma: float) -> None:
        """Constant-velocity prediction over ``dt`` seconds."""
        F = _transition(dt)
        self.X = self.X @ F.T
        self.P = F @ self.P @ F.T + _process_noise(dt, accel_sigma)

    def born(self, Xb: np.ndarray, Pb: np.ndarray, ub: np.ndarray, t: float) -> None:
        """Append tentative tracks born at time ``t``."""
        nb = len(Xb)
        self.X = np.r_[self.X, Xb]
        self.P = np.r_[self.P, Pb]
        self.uid = np.r_[self.uid, ub]
        self.hits = np.r_[self.hits, np.ones(nb, np.int64)]
        self.last = np.r_[self.last, np.full(nb, t)]
        self.confirmed = np.r_[self.confirmed, np.zeros(nb, bool)]
        self.step = np.r_[self.step, np.zeros(nb, np.int64)]


def _associate(live: _Live, z: np.ndarray, rows: np.ndarray, t: float, R: np.ndarray,
               cfg: TrackingConfig) -> tuple[np.ndarray, np.ndarray]:
    """Global nearest neighbour of one frame's detections ``z`` to the predicted tracks, and the
    Kalman update of the assigned ones (in place). Returns each track's detection row (-1 none)
    and which detections were used."""
    X, P = live.X, live.P
    det_of = np.full(len(X), -1, np.int64)
    used = np.zeros(len(z), bool)
    if not (len(X) and len(z)):
        return det_of, used
    S = P[:, :2, :2] + R
    Sinv = np.linalg.inv(S)
    d = z[None, :, :] - X[:, None, :2]  # (m, n, 2)
    m2 = np.einsum("mni,mij,mnj->mn", d, Sinv, d)
    eu = np.hypot(d[..., 0], d[..., 1])
    ok = (m2 <= cfg.gate_chi2) & (eu <= cfg.gate_max_m)
    cost = np.where(ok, m2 + np.log(np.linalg.det(S))[:, None], _BIG)
    ti, dj = linear_sum_assignment(cost)
    good = ok[ti, dj]
    ti, dj = ti[good], dj[good]
    if len(ti):
        K = P[ti, :, :2] @ Sinv[ti]  # (a, 4, 2)
        X[ti] = X[ti] + np.einsum("aij,aj->ai", K, d[ti, dj])
        P[ti] = P[ti] - K @ P[ti, :2, :]
        det_of[ti] = rows[dj]
        used[dj] = True
        live.hits[ti] += 1
        live.last[ti] = t
    return det_of, used


def _forward(det: pd.DataFrame, cfg: TrackingConfig) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Kalman filter + GNN over all frames. Returns the step history and the uids of
    confirmed tracks."""
    t_all = det["t"].to_numpy()
    z_all = det[["x", "y"]].to_numpy(np.float64)
    frames, starts = np.unique(t_all, return_index=True)
    ends = np.r_[starts[1:], len(t_all)]
    R = np.eye(2) * cfg.meas_sigma_m**2
    P0 = np.diag([cfg.meas_sigma_m**2] * 2 + [cfg.init_speed_sigma_mps**2] * 2)
    live = _Live()
    confirmed: list[np.ndarray] = []
    next_uid = 0
    hist = _History()
    t_prev = None
    for f, t in enumerate(frames):
        z = z_all[starts[f]:ends[f]]
        rows = np.arange(starts[f], ends[f])
        # death before association: unseen for too long at this frame's time
        gap = t - live.last
        alive = np.where(live.confirmed, gap <= cfg.max_coast_s, gap <= cfg.tentative_max_gap_s)
        if not alive.all():
            live.keep(alive)
        if len(live.X):
            live.predict(float(t - t_prev), cfg.accel_sigma_mps2)
        Xp, Pp = live.X.copy(), live.P.copy()
        det_of, used = _associate(live, z, rows, t, R, cfg)
        if len(live.X):
            hist.add(uid=live.uid.copy(), step=live.step.copy(), t=np.full(len(live.X), t), xp=Xp, Pp=Pp,
                     xf=live.X.copy(), Pf=live.P.copy(), det=det_of)
        # births (recorded as their first step)
        nb = int((~used).sum())
        if nb:
            Xb = np.c_[z[~used], np.zeros((nb, 2))]
            Pb = np.repeat(P0[None], nb, axis=0)
            ub = np.arange(next_uid, next_uid + nb)
            next_uid += nb
            hist.add(uid=ub, step=np.zeros(nb, np.int64), t=np.full(nb, t), xp=Xb, Pp=Pb, xf=Xb, Pf=Pb,
                     det=rows[~used])
            live.born(Xb, Pb, ub, t)
        live.step = live.step + 1
        newly = ~live.confirmed & (live.hits >= cfg.confirm_hits)
        if newly.any():
            confirmed.append(live.uid[newly])
            live.confirmed |= newly
        t_prev = t
    conf = np.concatenate(confirmed) if confirmed else np.zeros(0, np.int64)
    return hist.arrays(), conf


def _smooth(h: dict[str, np.ndarray], smooth: bool) -> dict[str, np.ndarray]:
    """RTS means over each track's steps up to its last detection (vectorised over tracks)."""
    order = np.lexsort((h["step"], h["uid"]))
    h = {k: v[order] for k, v in h.items()}
    uid = h["uid"]
    n = len(uid)
    if n == 0:
        h["xs"] = np.zeros((0, 4))
        return h
    # drop trailing coasting steps: keep steps up to each track's last detection
    detected = h["det"] >= 0
    grp_start = np.r_[True, uid[1:] != uid[:-1]]
    gid = np.cumsum(grp_start) - 1
    last_det_step = np.full(gid[-1] + 1, -1)
    np.maximum.at(last_det_step, gid[detected], h["step"][detected])
    keep = h["step"] <= last_det_step[gid]
    h = {k: v[keep] for k, v in h.items()}
    uid = h["uid"]
    n = len(uid)
    xs = h["xf"].copy()
    if smooth and n > 1:
        same_next = np.r_[uid[1:] == uid[:-1], False]
        i = np.flatnonzero(same_next)
        dt = h["t"][i + 1] - h["t"][i]
        F = np.repeat(np.eye(4)[None], len(i), axis=0)
        F[:, 0, 2] = F[:, 1, 3] = dt
        C = h["Pf"][i] @ np.transpose(F, (0, 2, 1)) @ np.linalg.inv(h["Pp"][i + 1])
        Cfull = np.zeros((n, 4, 4))
        Cfull[i] = C
        # rank from the end of each track; process all tracks' k-th-from-last steps together
        grp_end = np.r_[uid[1:] != uid[:-1], True]
        end_idx = np.flatnonzero(grp_end)
        gid = np.cumsum(np.r_[True, uid[1:] != uid[:-1]]) - 1
        rank = end_idx[gid] - np.arange(n)
        by_rank = np.argsort(rank, kind="stable")
        bounds = np.searchsorted(rank[by_rank], np.arange(rank.max() + 2))
        for r in range(1, rank.max() + 1):
            j = by_rank[bounds[r]:bounds[r + 1]]
            xs[j] = h["xf"][j] + np.einsum("aij,aj->ai", Cfull[j], xs[j + 1] - h["xp"][j + 1])
    h["xs"] = xs
    return h


def _relink(starts: pd.DataFrame, ends: pd.DataFrame, cfg: TrackingConfig) -> dict[int, int]:
    """Map from a track's uid to the uid of the track it continues."""
    if len(starts) < 2 or cfg.relink_max_gap_s <= 0:
        return {}
    te = ends["t"].to_numpy()[:, None]
    ts = starts["t"].to_numpy()[None, :]
    gap = ts - te
    pe = ends[["x", "y"]].to_numpy()
    ve = ends[["vx", "vy"]].to_numpy()
    ps = starts[["x", "y"]].to_numpy()
    vs = starts[["vx", "vy"]].to_numpy()
    fwd = pe[:, None, :] + ve[:, None, :] * gap[..., None] - ps[None, :, :]
    bwd = ps[None, :, :] - vs[None, :, :] * gap[..., None] - pe[:, None, :]
    err = 0.5 * (np.hypot(fwd[..., 0], fwd[..., 1]) + np.hypot(bwd[..., 0], bwd[..., 1]))
    jump = ps[None, :, :] - pe[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.hypot(jump[..., 0], jump[..., 1]) / gap
    ok = (gap > 0) & (gap <= cfg.relink_max_gap_s) & (err <= cfg.relink_gate_m + cfg.relink_gate_growth_mps * gap) \
        & (speed <= cfg.relink_max_speed_mps)
    if not ok.any():
        return {}
    cost = np.where(ok, err, _BIG)
    a, b = linear_sum_assignment(cost)
    good = ok[a, b]
    e_uid = ends["uid"].to_numpy()
    s_uid = starts["uid"].to_numpy()
    return {int(s_uid[j]): int(e_uid[i]) for i, j in zip(a[good], b[good], strict=True)}


def track(detections: DetectionTable | pd.DataFrame, cfg: DetectConfig = DEFAULT_CONFIG,
          min_track_score: float | None = None) -> pd.DataFrame:
    """People tracks from person detections (rows with ``is_person``, ``score >=
    min_score``), as the track table ``t, frame, id, x, y, vx, vy`` (see module docstring).
    Linked tracks whose detections' mean score is below ``min_track_score`` (default
    ``tracking.min_track_score``) are dropped: clutter a classifier half believes in."""
    c = cfg.tracking
    floor = c.min_track_score if min_track_score is None else min_track_score
    det = _person_rows(detections, c)
    empty = pd.DataFrame({k: pd.Series([], dtype="int64" if k in ("frame", "id") else "float64")
                          for k in TRACK_COLUMNS})
    if len(det) == 0:
        return empty
    hist, conf = _forward(det, c)
    keep = np.isin(hist["uid"], conf)
    hist = _smooth({k: v[keep] for k, v in hist.items()}, c.smooth)
    detected = hist["det"] >= 0
    rows = pd.DataFrame({"uid": hist["uid"][detected], "t": hist["t"][detected], "x": hist["xs"][detected, 0],
                         "y": hist["xs"][detected, 1], "vx": hist["xs"][detected, 2], "vy": hist["xs"][detected, 3],
                         "score": det["score"].to_numpy()[hist["det"][detected].astype(np.int64)]})
    if len(rows) == 0:
        return empty
    rows = rows.sort_values(["uid", "t"], kind="stable")
    first = rows.groupby("uid", sort=False).head(1)
    lastr = rows.groupby("uid", sort=False).tail(1)
    link = _relink(first, lastr, c)
    uids = rows["uid"].to_numpy()
    root = {}
    for u in np.unique(uids):  # follow chains (few tracks)
        r = int(u)
        while r in link:
            r = link[r]
        root[int(u)] = r
    rows["chain"] = np.vectorize(root.__getitem__, otypes=[np.int64])(uids)
    g = rows.groupby("chain")
    spread = np.hypot(g["x"].max() - g["x"].min(), g["y"].max() - g["y"].min())
    believed = g["score"].mean().to_numpy() >= floor
    moving = spread.index[(spread.to_numpy() >= c.min_travel_m) & believed]
    rows = rows[rows["chain"].isin(moving)]
    if len(rows) == 0:
        return empty
    first_t = rows.groupby("chain")["t"].min().sort_values(kind="stable")
    new_id = pd.Series(np.arange(1, len(first_t) + 1), index=first_t.index)
    ids = new_id.loc[rows["chain"].to_numpy()].to_numpy()
    table, _ = make_table(rows["t"].to_numpy(), ids, rows["x"].to_numpy(), rows["y"].to_numpy(),
                          rows["vx"].to_numpy(), rows["vy"].to_numpy(), given="table")
    return table


def fill_gaps(tracks: pd.DataFrame, scan_times: np.ndarray, max_gap_s: float) -> pd.DataFrame:
    """Rows for the scans in which a track went unseen between two of its detections at most
    ``max_gap_s`` apart: positions and velocities interpolated linearly (the tool is offline; a leg
    hidden for a scan or two is no person gone). Scans outside a track's life get no row."""
    if not len(tracks) or not len(scan_times) or max_gap_s <= 0:
        return tracks
    scans = np.unique(np.asarray(scan_times, dtype=np.float64))
    parts = [tracks[list(TRACK_COLUMNS)]]
    for tid, g in tracks.groupby("id", sort=False):  # a loop over tracks, each vectorised over its scans
        t = g["t"].to_numpy(np.float64)
        lo, hi = np.searchsorted(scans, [t[0] - 1e-9, t[-1] + 1e-9])
        inside = scans[lo:hi]
        k = np.searchsorted(t, inside)
        k = np.clip(k, 1, len(t) - 1) if len(t) > 1 else np.zeros(len(inside), np.int64)
        missing = np.abs(t[k] - inside) > 1e-6
        if len(t) > 1:
            missing &= np.abs(t[k - 1] - inside) > 1e-6
            missing &= (t[k] - t[k - 1]) <= max_gap_s
        else:
            missing[:] = False
        new_t = inside[missing]
        if not len(new_t):
            continue
        cols = {c: np.interp(new_t, t, g[c].to_numpy(np.float64)) for c in ("x", "y", "vx", "vy")}
        parts.append(pd.DataFrame({"t": new_t, "frame": 0, "id": tid, **cols}))
    if len(parts) == 1:
        return tracks
    rows = pd.concat(parts, ignore_index=True)
    table, _ = make_table(rows["t"].to_numpy(), rows["id"].to_numpy(), rows["x"].to_numpy(), rows["y"].to_numpy(),
                          rows["vx"].to_numpy(), rows["vy"].to_numpy(), given="table")
    return table
