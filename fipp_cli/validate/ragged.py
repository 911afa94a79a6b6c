"""Tracks stored per track (ragged), not as tracks x stamps: memory in the rows, not in the product.

``RaggedTracks`` holds the track table's rows sorted by track and time (one slice
``offsets[i]:offsets[i + 1]`` per track) with each row's index on the shared stamp axis, and
answers what the protocols ask of it (the last row at or before a stamp, the rows at a stamp,
a window of a few tracks as a small dense block) with binary searches, vectorised over tracks.
``window_rows`` cuts the table to the rows a field over a time window can depend on, so a
leave-one-out or forecast field is built from those rows only (the same field, bit for bit).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import pandas as pd

from ..tracks import Tracks

#: rows kept beyond a window on each side of every track in it: its velocity (central
#: differences) and the segment spanning the window edge need the neighbours of the edge rows
MARGIN_ROWS = 2


@dataclass(frozen=True)
class RaggedTracks:
    """Tracks on one stamp axis, stored per track: ``pos[offsets[i]:offsets[i+1]]`` are the
    rows of track ``i`` at stamps ``k[...]`` (ascending, one row per stamp)."""

    times: np.ndarray  # (K,) every distinct stamp
    ids: np.ndarray  # (n,) ascending
    offsets: np.ndarray  # (n + 1,) row offsets per track
    k: np.ndarray  # (R,) stamp index of each row
    pos: np.ndarray  # (R, 2)

    @classmethod
    def of(cls, tracks: Tracks) -> RaggedTracks:
        """From a track table; of several rows of one track at one stamp the last is kept
        (what writing them into a tracks x stamps array did)."""
        df = tracks.table
        t = df["t"].to_numpy()
        times = np.unique(t)
        ids = np.unique(df["id"].to_numpy())
        k = np.searchsorted(times, t)
        i = np.searchsorted(ids, df["id"].to_numpy())
        order = np.lexsort((k, i))  # by track, then stamp, then table order (stable)
        i, k = i[order], k[order]
        keep = np.r_[(i[1:] != i[:-1]) | (k[1:] != k[:-1]), True]  # the last of equal (track, stamp)
        rows = order[keep]
        pos = np.column_stack([df["x"].to_numpy(dtype=np.float64)[rows], df["y"].to_numpy(dtype=np.float64)[rows]])
        offsets = np.searchsorted(i[keep], np.arange(len(ids) + 1))
        return cls(times, ids, offsets.astype(np.int64), k[keep].astype(np.int64), pos)

    # -- per track ------------------------------------------------------------------------
    @property
    def n(self) -> int:
        return len(self.ids)

    @cached_property
    def first(self) -> np.ndarray:
        """(n,) stamp index of each track's first row."""
        result: np.ndarray = self.k[self.offsets[:-1]]
        return result

    @cached_property
    def last(self) -> np.ndarray:
        """(n,) stamp index of each track's last row."""
        result: np.ndarray = self.k[self.offsets[1:] - 1]
        return result

    @property
    def duration(self) -> np.ndarray:
        result: np.ndarray = self.times[self.last] - self.times[self.first]
        return result

    @property
    def counts(self) -> np.ndarray:
        result: np.ndarray = np.diff(self.offsets)
        return result

    @cached_property
    def row_track(self) -> np.ndarray:
        """(R,) track index of each row."""
        result: np.ndarray = np.repeat(np.arange(self.n), self.counts)
        return result

    @cached_property
    def _key(self) -> np.ndarray:
        """(R,) ``track * (K + 1) + stamp``: ascending, so one search finds a (track, stamp)."""
        result: np.ndarray = self.row_track * (len(self.times) + 1) + self.k
        return result

    def _search(self, tracks: np.ndarray, k: np.ndarray | int, side: str) -> np.ndarray:
        q = np.asarray(tracks, dtype=np.int64) * (len(self.times) + 1) + np.asarray(k, dtype=np.int64)
        result: np.ndarray = np.searchsorted(self._key, q, side=side)  # type: ignore[call-overload]
        return result

    def row_at(self, tracks: np.ndarray, k: np.ndarray | int) -> np.ndarray:
        """Row index of each track at stamp ``k`` (-1 where it has none)."""
        tracks = np.asarray(tracks, dtype=np.int64)
        j = self._search(tracks, k, "left")
        jc = np.minimum(j, max(len(self.k) - 1, 0))
        hit = (j < self.offsets[tracks + 1]) & (self.k[jc] == np.asarray(k))
        result: np.ndarray = np.where(hit, j, -1)
        return result

    def last_at_or_before(self, tracks: np.ndarray, k: np.ndarray | int) -> np.ndarray:
        """Stamp index of each track's last row at or before ``k`` (-1 when none)."""
        tracks = np.asarray(tracks, dtype=np.int64)
        j = self._search(tracks, k, "right") - 1
        ok = j >= self.offsets[tracks]
        result: np.ndarray = np.where(ok, self.k[np.maximum(j, 0)], -1)
        return result

    def first_at_or_after(self, tracks: np.ndarray, k: np.ndarray | int) -> np.ndarray:
        """Stamp index of each track's first row at or after ``k`` (``K`` when none)."""
        tracks = np.asarray(tracks, dtype=np.int64)
        j = self._search(tracks, k, "left")
        ok = j < self.offsets[tracks + 1]
        result: np.ndarray = np.where(ok, self.k[np.minimum(j, max(len(self.k) - 1, 0))], len(self.times))
        return result

    # -- per stamp ------------------------------------------------------------------------
    @cached_property
    def _by_stamp(self) -> tuple[np.ndarray, np.ndarray]:
        """Rows ordered by stamp (tracks ascending within a stamp) and the offsets per stamp."""
        order = np.argsort(self.k, kind="stable")
        return order, np.searchsorted(self.k[order], np.arange(len(self.times) + 1))

    def rows_at_stamp(self, k: int) -> np.ndarray:
        """Row indices of the tracks with a row at stamp ``k``, tracks ascending."""
        order, bounds = self._by_stamp
        result: np.ndarray = order[bounds[k] : bounds[k + 1]]
        return result

    def window(self, tracks: np.ndarray, k0: int, length: int) -> np.ndarray:
        """(m, length, 2) positions of ``tracks`` at stamps ``k0 .. k0 + length - 1``, NaN where a
        track has no row: the small dense block one forecast origin works on."""
        tracks = np.asarray(tracks, dtype=np.int64)
        out = np.full((len(tracks), length, 2), np.nan)
        a = self._search(tracks, k0, "left")
        b = self._search(tracks, k0 + length, "left")
        n_rows = b - a
        if n_rows.sum() == 0:
            return out
        which = np.repeat(np.arange(len(tracks)), n_rows)
        rows = np.arange(int(n_rows.sum())) - np.repeat(np.cumsum(n_rows) - n_rows, n_rows) + np.repeat(a, n_rows)
        out[which, self.k[rows] - k0] = self.pos[rows]
        return out

    def stamp_period(self) -> float:
        """Median spacing between consecutive rows of the same track (s)."""
        same = self.row_track[1:] == self.row_track[:-1]
        if not same.any():
            return float(np.median(np.diff(self.times))) if len(self.times) > 1 else 1.0
        return float(np.median(np.diff(self.times[self.k])[same]))


@dataclass(frozen=True)
class RowIndex:
    """The track table's rows by time and by track, to cut windows out of it quickly."""

    table: pd.DataFrame
    t_order: np.ndarray  # rows by time (stable)
    t_sorted: np.ndarray
    by_track: np.ndarray  # rows by track, then time (stable)
    rank: np.ndarray  # position of each row in ``by_track``
    track_of: np.ndarray  # (R,) dense track number of each row

    @classmethod
    def of(cls, table: pd.DataFrame) -> RowIndex:
        t = table["t"].to_numpy(dtype=np.float64)
        t_order = np.argsort(t, kind="stable")
        ids = table["id"].to_numpy()
        track_of = np.unique(ids, return_inverse=True)[1].astype(np.int64)
        by_track = np.lexsort((t, track_of))
        rank = np.empty(len(t), dtype=np.int64)
        rank[by_track] = np.arange(len(t))
        return cls(table, t_order, t[t_order], by_track, rank, track_of)

    def window_rows(self, lo: float, hi: float, drop_id: object = None) -> np.ndarray:
        """Table row indices (ascending) with ``lo <= t <= hi``, plus ``MARGIN_ROWS`` rows of each
        of those tracks on either side; ``drop_id``'s rows left out."""
        a = int(np.searchsorted(self.t_sorted, lo, side="left"))
        b = int(np.searchsorted(self.t_sorted, hi, side="right"))
        inside = self.t_order[a:b]
        if len(inside) == 0:
            return inside
        ranks = self.rank[inside]
        tr = self.track_of[inside]
        n_tracks = int(self.track_of.max()) + 1
        lo_rank = np.full(n_tracks, len(self.rank), dtype=np.int64)
        hi_rank = np.full(n_tracks, -1, dtype=np.int64)
        np.minimum.at(lo_rank, tr, ranks)
        np.maximum.at(hi_rank, tr, ranks)
        present = np.flatnonzero(hi_rank >= 0)
        extra = [inside]
        for m in range(1, MARGIN_ROWS + 1):
            for r in (lo_rank[present] - m, hi_rank[present] + m):
                ok = (r >= 0) & (r < len(self.rank))
                rows = self.by_track[r[ok]]
                extra.append(rows[self.track_of[rows] == present[ok]])
        rows = np.unique(np.concatenate(extra))
        if drop_id is not None:
            rows = rows[self.table["id"].to_numpy()[rows] != drop_id]
        return rows

    def tracks(self, rows: np.ndarray, like: Tracks) -> Tracks:
        """The rows as a ``Tracks`` with ``like``'s frame and velocity source."""
        return Tracks(self.table.iloc[rows].reset_index(drop=True), like.frame_id, like.velocity_source)
