"""Values checked at the door: what ingest drops, sorts or refuses before a table is built.

Every check counts what it removes; :func:`admit` gives one warning per source (topic or
table) with the counts and refuses the source when more than ``max_dropped_share`` of its
positions went. Stamps stay integer nanoseconds until the table is built, so stamps 1 ns
apart are never merged by float rounding without a word. See ``docs/ingest.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .. import notices
from ..config.ingest import IngestConfig
from ..errors import BadInputError

I64_MAX = float(2**63 - 1024)  # the largest float that converts to int64


@dataclass
class Rows:
    """Track rows of one source: stamps (int64 ns), ids (float or int), positions and velocities (m, m/s)."""

    t_ns: NDArray[np.int64]
    ids: NDArray[np.float64] | NDArray[np.int64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    vx: NDArray[np.float64] | None = None
    vy: NDArray[np.float64] | None = None
    counts: dict[str, int] = field(default_factory=dict)
    fixed: dict[str, int] = field(default_factory=dict)  # values corrected, not dropped
    given: int = 0

    def __post_init__(self) -> None:
        self.given = self.given or len(self.t_ns)

    def keep(self, mask: NDArray[np.bool_], reason: str) -> None:
        """Keep the rows where ``mask``; count the others under ``reason``."""
        n = int((~mask).sum())
        if not n:
            return
        self.counts[reason] = self.counts.get(reason, 0) + n
        self.t_ns, self.ids, self.x, self.y = self.t_ns[mask], self.ids[mask], self.x[mask], self.y[mask]
        if self.vx is not None and self.vy is not None:
            self.vx, self.vy = self.vx[mask], self.vy[mask]

    @property
    def dropped(self) -> int:
        return sum(self.counts.values())


def seconds_to_ns(t: NDArray[np.float64], where: str, path: object) -> NDArray[np.int64]:
    """Table times (s) as int64 ns; non-finite or out-of-range times are marked by the mask returned
    with them (here: refused, since a table's time column is its frame order)."""
    t = np.asarray(t, dtype=np.float64)
    ok = np.isfinite(t) & (np.abs(t) < 9.2e9)
    if not ok.all():
        bad = int((~ok).sum())
        raise BadInputError(f"{where}: {bad} row(s) have a non-finite time or one beyond +-9.2e9 s", str(path))
    return np.round(t * 1e9).astype(np.int64)


def finite_ids(rows: Rows) -> None:
    """Drop rows whose id is not a finite integer that int64 holds."""
    ids = np.asarray(rows.ids)
    if ids.dtype.kind == "f":
        ok = np.isfinite(ids) & (np.abs(ids) <= I64_MAX) & (ids == np.round(ids))
        rows.keep(ok, "an id that is not an integer")
        rows.ids = np.asarray(rows.ids, dtype=np.float64).astype(np.int64)
    else:
        rows.ids = ids.astype(np.int64)


def finite_positions(rows: Rows) -> None:
    rows.keep(np.isfinite(rows.x) & np.isfinite(rows.y), "a non-finite position")


def within_range(rows: Rows, origin_distance: NDArray[np.float64] | None, cfg: IngestConfig) -> None:
    """Drop positions farther than ``max_track_range_m`` from the sensor (distance given per row)."""
    if origin_distance is None:
        return
    rows.keep(origin_distance <= cfg.max_track_range_m, f"beyond {cfg.max_track_range_m:g} m from the sensor "
              "(ingest.max_track_range_m)")


def within_extent(rows: Rows, cfg: IngestConfig) -> None:
    """Drop positions farther than ``max_track_extent_m`` from the median position."""
    if not len(rows.x):
        return
    mx, my = float(np.median(rows.x)), float(np.median(rows.y))
    with np.errstate(over="ignore", invalid="ignore"):
        d = np.hypot(rows.x - mx, rows.y - my)
    rows.keep(d <= cfg.max_track_extent_m,
              f"beyond {cfg.max_track_extent_m:g} m from the median position (ingest.max_track_extent_m)")


def unique_rows(rows: Rows) -> None:
    """Keep the first of rows repeating an earlier (stamp, id), in the order given."""
    if not len(rows.t_ns):
        return
    order = np.lexsort((np.arange(len(rows.t_ns)), rows.ids, rows.t_ns))
    t, i = rows.t_ns[order], rows.ids[order]
    dup_sorted = np.r_[False, (t[1:] == t[:-1]) & (i[1:] == i[:-1])]
    dup = np.zeros(len(order), bool)
    dup[order] = dup_sorted
    rows.keep(~dup, "a repeated (stamp, id): the first kept")


def plausible_speeds(rows: Rows, cfg: IngestConfig) -> None:
    """Drop a position reached from its track's neighbours (both, or the one there is) faster than
    a person walks; velocities faster than that are recomputed from the positions."""
    n = len(rows.t_ns)
    if n >= 2:
        order = np.lexsort((rows.t_ns, rows.ids))
        ids = rows.ids[order]
        t = rows.t_ns[order].astype(np.float64) * 1e-9
        x, y = rows.x[order], rows.y[order]
        same = ids[1:] == ids[:-1]
        dt = np.diff(t)
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            step = np.hypot(np.diff(x), np.diff(y))
            fast = same & (step > cfg.max_person_speed_mps * np.maximum(dt, 1e-9))
        fast_in = np.r_[False, fast]  # row k reached from k-1 too fast
        fast_out = np.r_[fast, False]  # row k leaves to k+1 too fast
        has_in = np.r_[False, same]
        has_out = np.r_[same, False]
        spike = (fast_in | ~has_in) & (fast_out | ~has_out) & (has_in | has_out)
        bad = np.zeros(n, bool)
        bad[order] = spike
        rows.keep(~bad, f"reached faster than {cfg.max_person_speed_mps:g} m/s (ingest.max_person_speed_mps)")
    if rows.vx is not None and rows.vy is not None:
        with np.errstate(over="ignore", invalid="ignore"):
            wrong = ~(np.hypot(rows.vx, rows.vy) <= cfg.max_person_speed_mps)
        if wrong.any():
            rows.fixed["velocities non-finite or faster than a person walks, recomputed from positions"] = int(
                wrong.sum())
            rows.vx = np.where(wrong, np.nan, rows.vx)
            rows.vy = np.where(wrong, np.nan, rows.vy)


def admit(rows: Rows, where: str, path: object, cfg: IngestConfig,
          origin_distance: NDArray[np.float64] | None = None) -> Rows:
    """Every check in order; one warning with the counts; refuse past ``max_dropped_share``."""
    finite_ids(rows)
    finite_positions(rows)
    if origin_distance is not None:
        within_range(rows, origin_distance[: len(rows.t_ns)] if len(origin_distance) == len(rows.t_ns) else None, cfg)
    within_extent(rows, cfg)
    unique_rows(rows)
    plausible_speeds(rows, cfg)
    report(rows, where, path, cfg)
    return rows


def report(rows: Rows, where: str, path: object, cfg: IngestConfig) -> None:
    """The one warning (or refusal) of a source's checks."""
    if rows.counts:
        parts = ", ".join(f"{n} {reason}" for reason, n in rows.counts.items())
        share = rows.dropped / max(rows.given, 1)
        if share > cfg.max_dropped_share:
            raise BadInputError(
                f"{where}: {rows.dropped} of {rows.given} positions ({share:.0%}) cannot be used ({parts}); more "
                f"than ingest.max_dropped_share = {cfg.max_dropped_share:g}: the input looks damaged", str(path))
        notices.warn(f"{where}: dropped {rows.dropped} of {rows.given} positions: {parts}", str(path))
    for reason, n in rows.fixed.items():
        notices.warn(f"{where}: {n} {reason}", str(path))


def check_stamps(stamps_ns: NDArray[np.int64], log_ns: NDArray[np.int64] | None, where: str, path: object,
                 cfg: IngestConfig) -> NDArray[np.bool_]:
    """Messages to keep: header stamps off their log time beyond the jitter are dropped (warned);
    stamps running backwards are sorted later (warned) or refused (``backward_stamps: refuse``)."""
    keep = np.ones(len(stamps_ns), bool)
    if log_ns is not None and len(stamps_ns):
        off = (stamps_ns - log_ns).astype(np.float64) * 1e-9
        med = float(np.median(off))
        keep = np.abs(off - med) <= cfg.max_stamp_jitter_s
        n = int((~keep).sum())
        if n:
            worst = float(np.max(np.abs(off - med)))
            share = n / len(stamps_ns)
            msg = off_log_time(where, n, len(stamps_ns), worst, cfg)
            if share > cfg.max_dropped_share:
                raise BadInputError(f"{msg}; more than ingest.max_dropped_share = {cfg.max_dropped_share:g}",
                                    str(path))
            notices.warn(f"{msg}: dropped", str(path))
    kept = stamps_ns[keep]
    back = np.diff(kept) < 0
    if back.any():
        worst_back = float(-np.min(np.diff(kept))) * 1e-9
        msg = running_backwards(where, int(back.sum()), worst_back)
        if cfg.backward_stamps == "refuse":
            raise BadInputError(f"{msg}; refused (ingest.backward_stamps: refuse)", str(path))
        notices.warn(f"{msg}: sorted by stamp (ingest.backward_stamps: sort)", str(path))
    return keep


def off_log_time(where: str, n: int, total: int, worst_s: float, cfg: IngestConfig) -> str:
    """The words of the stamp check for messages off their log time (tracks, scans, clouds alike)."""
    return (f"{where}: {n} of {total} messages have a header stamp off their log time by more than "
            f"{cfg.max_stamp_jitter_s:g} s beyond the usual offset (worst {worst_s:.3g} s; ingest.max_stamp_jitter_s)")


def running_backwards(where: str, n: int, worst_back_s: float) -> str:
    """The words of the stamp check for stamps running backwards."""
    return f"{where}: header stamps run backwards {n} time(s) (largest step back {worst_back_s:.3g} s)"


def dropped_by_reason(where: str, drops: Mapping[str, int], total: int, noun: str) -> str | None:
    """``/scan: 3 of 45 scans dropped: <reason>`` (the counts of each reason), or None when none was."""
    dropped = sum(drops.values())
    if not dropped:
        return None
    parts = next(iter(drops)) if len(drops) == 1 else ", ".join(f"{k} {reason}" for reason, k in drops.items())
    return f"{where}: {dropped} of {total} {noun} dropped: {parts}"


def refuse_past_share(text: str, unused: int, total: int, path: object, cfg: IngestConfig, hint: str = "") -> None:
    """Refuse a sensor topic of which more than ``ingest.max_dropped_share`` of the messages went unused."""
    share = unused / max(total, 1)
    if share > cfg.max_dropped_share:
        raise BadInputError(f"{text} ({share:.0%} of its messages unused); more than ingest.max_dropped_share = "
                            f"{cfg.max_dropped_share:g}: the input looks damaged{hint}", str(path))


def guard_tracks(t_ns: NDArray[np.int64], ids: NDArray[np.int64], where: str, path: object,
                 cfg: IngestConfig) -> None:
    """The guards on the size of a track table, before it is built."""
    if not len(t_ns):
        return
    span = float(t_ns.max() - t_ns.min()) * 1e-9
    if span > cfg.max_duration_s:
        raise BadInputError(f"{where}: the tracks span {span:.4g} s, more than ingest.max_duration_s = "
                            f"{cfg.max_duration_s:g}; raise it if this is right", str(path))
    stamps, per = np.unique(t_ns, return_counts=True)
    if len(stamps) > cfg.max_frames:
        raise BadInputError(f"{where}: {len(stamps)} distinct stamps, more than ingest.max_frames = "
                            f"{cfg.max_frames}; raise it if this is right", str(path))
    if per.max() > cfg.max_people_per_frame:
        raise BadInputError(f"{where}: {int(per.max())} people in one frame, more than "
                            f"ingest.max_people_per_frame = {cfg.max_people_per_frame}; raise it if this is right",
                            str(path))


def float_seconds_collisions(t_ns: NDArray[np.int64], where: str, path: object) -> None:
    """Warn when distinct nanosecond stamps become one float64 second value."""
    u = np.unique(t_ns)
    if len(u) < 2:
        return
    s = np.unique(u.astype(np.float64) * 1e-9)
    if len(s) < len(u):
        notices.warn(f"{where}: {len(u) - len(s)} stamp(s) closer than float64 seconds resolve at this clock were "
                     "merged with their neighbour (their rows are then repeated (stamp, id): the first kept)",
                     str(path))
