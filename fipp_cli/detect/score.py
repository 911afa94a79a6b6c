"""Tracks against ground truth with CLEAR-MOT and identity metrics (``motmetrics``).

Frames are matched by stamp (rounded to 1 microsecond); in each frame, truth and track
positions are paired by ``motmetrics``' Hungarian matching on Euclidean distance, pairs
farther than ``gate_m`` never match. MOTP here is the mean distance (m) of matched pairs
(motmetrics' ``motp`` on plain, not squared, distances).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import motmetrics as mm
import numpy as np
import pandas as pd

from ..errors import BadInputError


@dataclass(frozen=True)
class TrackScores:
    """CLEAR-MOT and identity scores of one set of tracks against truth."""

    mota: float
    motp_m: float
    idf1: float
    id_switches: int
    false_positives: int
    misses: int
    truth_objects: int  # truth rows (person-frames)
    frames: int
    precision: float
    recall: float

    def to_dict(self) -> dict[str, float | int | None]:
        """The scores for JSON: an undefined one (NaN, e.g. MOTP when no pair matched) is null."""
        return {k: None if isinstance(v, float) and not np.isfinite(v) else v for k, v in asdict(self).items()}


def _check(df: pd.DataFrame, name: str) -> None:
    missing = [c for c in ("t", "id", "x", "y") if c not in df.columns]
    if missing:
        raise BadInputError(f"{name} lacks column(s) {', '.join(missing)}")


def score_tracks(tracks: pd.DataFrame, truth: pd.DataFrame, gate_m: float = 0.5,
                 frames: np.ndarray | None = None) -> TrackScores:
    """MOTA, MOTP (m), IDF1, ID switches, false positives and misses of ``tracks``
    (``t, id, x, y``, e.g. the track table) against ``truth`` (``t, id, x, y``). ``frames``
    (stamps, s): frames counted even when neither side has a row there (labelled empty scans)."""
    _check(tracks, "tracks")
    _check(truth, "truth")
    if gate_m <= 0:
        raise BadInputError("gate_m must be > 0")
    acc = mm.MOTAccumulator(auto_id=True)
    key_h = np.round(tracks["t"].to_numpy(np.float64) * 1e6).astype(np.int64)
    key_o = np.round(truth["t"].to_numpy(np.float64) * 1e6).astype(np.int64)
    extra = (np.zeros(0, np.int64) if frames is None
             else np.round(np.asarray(frames, dtype=np.float64) * 1e6).astype(np.int64))
    frames = np.union1d(np.union1d(key_h, key_o), extra)
    oh = np.argsort(key_h, kind="stable")
    oo = np.argsort(key_o, kind="stable")
    hk, ok_ = key_h[oh], key_o[oo]
    hxy = tracks[["x", "y"]].to_numpy(np.float64)[oh]
    oxy = truth[["x", "y"]].to_numpy(np.float64)[oo]
    hid = tracks["id"].to_numpy()[oh]
    oid = truth["id"].to_numpy()[oo]
    hs, he = np.searchsorted(hk, frames), np.searchsorted(hk, frames, side="right")
    os_, oe = np.searchsorted(ok_, frames), np.searchsorted(ok_, frames, side="right")
    for f in range(len(frames)):
        a = oxy[os_[f]:oe[f]]
        b = hxy[hs[f]:he[f]]
        d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1]) if len(a) and len(b) \
            else np.zeros((len(a), len(b)))
        d = np.where(d <= gate_m, d, np.nan)
        acc.update(oid[os_[f]:oe[f]].tolist(), hid[hs[f]:he[f]].tolist(), d)
    mh = mm.metrics.create()
    names = ["mota", "motp", "idf1", "num_switches", "num_false_positives", "num_misses", "num_objects",
             "precision", "recall"]
    s = mh.compute(acc, metrics=names, name="all").iloc[0]

    def fl(v: object) -> float:
        x = float(v)  # type: ignore[arg-type]
        return x if np.isfinite(x) else float("nan")

    return TrackScores(mota=fl(s["mota"]), motp_m=fl(s["motp"]), idf1=fl(s["idf1"]),
                       id_switches=int(s["num_switches"]), false_positives=int(s["num_false_positives"]),
                       misses=int(s["num_misses"]), truth_objects=int(s["num_objects"]), frames=len(frames),
                       precision=fl(s["precision"]), recall=fl(s["recall"]))
