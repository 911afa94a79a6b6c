"""The people-track table every stage after ingest works on.

One row per (frame, person): ``t`` (s, float64, the recording's clock), ``frame``
(int64, index of the distinct stamp), ``id`` (int64 track id), ``x``, ``y`` (m, fixed
frame), ``vx``, ``vy`` (m/s, fixed frame). Rows are sorted by ``t`` then ``id``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from .errors import BadInputError

TRACK_COLUMNS: tuple[str, ...] = ("t", "frame", "id", "x", "y", "vx", "vy")
#: cleaned recorded tracks' causal positions: the forward Kalman filter alone, each row from the rows up
#: to it (the smoother's ``x, y`` use later rows too); what a forecast from a time may have seen
FILTERED_COLUMNS: tuple[str, ...] = ("x_filtered", "y_filtered")
#: the values ingest read before cleaning recorded tracks (``ingest/smooth.py``), kept beside them in tracks.parquet
RAW_COLUMNS: tuple[str, ...] = ("x_raw", "y_raw", "id_raw", "rejected")
#: message: the tracker's own (causal); table: the table's columns; finite_difference: from positions;
#: detector: fipp's smoothed tracker (forward-backward, so not causal: forecasts re-derive them)
VelocitySource = Literal["message", "table", "finite_difference", "detector"]

_DTYPES = {
    "t": "float64",
    "frame": "int64",
    "id": "int64",
    "x": "float64",
    "y": "float64",
    "vx": "float64",
    "vy": "float64",
}


@dataclass(frozen=True)
class Tracks:
    """People tracks in one fixed frame, with where their velocities came from."""

    table: pd.DataFrame
    frame_id: str
    velocity_source: VelocitySource

    @property
    def times(self) -> np.ndarray:
        """Distinct frame stamps (s), ascending."""
        return np.unique(self.table["t"].to_numpy())

    @property
    def ids(self) -> np.ndarray:
        """Distinct track ids."""
        return np.unique(self.table["id"].to_numpy())

    def __len__(self) -> int:
        return len(self.table)


def make_table(
    t: ArrayLike, ids: ArrayLike, x: ArrayLike, y: ArrayLike, vx: ArrayLike | None = None,
    vy: ArrayLike | None = None, given: VelocitySource = "message",
) -> tuple[pd.DataFrame, VelocitySource]:
    """Build a clean, sorted track table; velocities by finite differences when not given.

    Rows with non-finite positions or times are dropped; duplicate (t, id) rows keep the
    first. ``frame`` is assigned from the distinct stamps.
    """
    df = pd.DataFrame(
        {
            "t": np.asarray(t, dtype=np.float64),
            "id": np.asarray(ids, dtype=np.int64),
            "x": np.asarray(x, dtype=np.float64),
            "y": np.asarray(y, dtype=np.float64),
        }
    )
    have_vel = vx is not None and vy is not None
    if have_vel:
        df["vx"] = np.asarray(vx, dtype=np.float64)
        df["vy"] = np.asarray(vy, dtype=np.float64)
    finite = np.isfinite(df[["t", "x", "y"]].to_numpy()).all(axis=1)
    df = df[finite]
    df = df.sort_values(["t", "id"], kind="stable").drop_duplicates(["t", "id"], keep="first")
    df = df.reset_index(drop=True)
    if have_vel:
        bad = ~np.isfinite(df[["vx", "vy"]].to_numpy()).all(axis=1)
        if bad.any():
            fd = finite_difference_velocities(df)
            df.loc[bad, "vx"] = fd[bad, 0]
            df.loc[bad, "vy"] = fd[bad, 1]
        source: VelocitySource = given
    else:
        fd = finite_difference_velocities(df)
        df["vx"] = fd[:, 0]
        df["vy"] = fd[:, 1]
        source = "finite_difference"
    df["frame"] = np.unique(df["t"].to_numpy(), return_inverse=True)[1].astype(np.int64)
    return df[list(TRACK_COLUMNS)].astype(_DTYPES), source


def finite_difference_velocities(df: pd.DataFrame) -> np.ndarray:
    """Per-track central differences (one-sided at the ends, 0 for a lone sample), m/s.

    ``df`` must be sorted by t within each id. Vectorised over all rows.
    """
    n = len(df)
    out = np.zeros((n, 2))
    if n == 0:
        return out
    order = np.lexsort((df["t"].to_numpy(), df["id"].to_numpy()))
    ids = df["id"].to_numpy()[order]
    t = df["t"].to_numpy()[order]
    p = df[["x", "y"]].to_numpy()[order]
    same_prev = np.r_[False, ids[1:] == ids[:-1]]
    same_next = np.r_[ids[:-1] == ids[1:], False]
    prev_idx = np.where(same_prev, np.arange(n) - 1, np.arange(n))
    next_idx = np.where(same_next, np.arange(n) + 1, np.arange(n))
    dt = t[next_idx] - t[prev_idx]
    with np.errstate(invalid="ignore", divide="ignore"):
        v = (p[next_idx] - p[prev_idx]) / dt[:, None]
    v[~(dt > 0)] = 0.0
    out[order] = v
    return out


def validate_table(df: pd.DataFrame, where: str) -> None:
    """Raise BadInputError when a stored track table lacks columns or holds NaN."""
    missing = [c for c in TRACK_COLUMNS if c not in df.columns]
    if missing:
        raise BadInputError(f"track table lacks column(s) {', '.join(missing)}", where)
    wrong = [c for c in TRACK_COLUMNS if df[c].dtype.kind not in ("iu" if c in ("frame", "id") else "fiu")]
    if wrong:
        raise BadInputError(f"track table column {wrong[0]} holds {df[wrong[0]].dtype}, not numbers", where)
    if not len(df):
        raise BadInputError("track table holds no rows", where)
    if not np.isfinite(df[["t", "x", "y", "vx", "vy"]].to_numpy(dtype=float)).all():
        raise BadInputError("track table holds NaN or inf", where)
    t = df["t"].to_numpy(dtype=float)
    frame = df["frame"].to_numpy()
    if (np.diff(t) < 0).any() or not np.array_equal(frame, np.unique(t, return_inverse=True)[1]):
        raise BadInputError("track table rows are not in time order with frame numbering its stamps", where)
