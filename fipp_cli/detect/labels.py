"""Leg labels of recorded scans, as leg_tracker records them, and the people they make.

A label topic is a ``geometry_msgs/PoseArray`` with one pose per labelled leg of one scan (the
laser's frame). Its header stamps are used when they are set; leg_tracker leaves them zero and
writes the labels in the order of its ``LaserScan`` copies, so then the k-th label message takes
the stamp of the k-th scan. A CSV ``t,x,y`` (one row per leg) is the same without a topic.
:func:`people_from_legs` pairs the legs of each scan into people (midpoints) and links them
across labelled scans into ids, so that the labels can be scored as truth of people.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from ..errors import BadInputError
from ..recordings.messages import LASERSCAN_TYPES, stamp_ns
from ..recordings.registry import open_recording

POSE_ARRAY_TYPES: tuple[str, ...] = ("geometry_msgs/msg/PoseArray",)
LEG_COLUMNS = ("t", "x", "y")

#: m: the two legs of one person are usually closer than this (leg_tracker's data)
PAIR_MAX_M = 0.75
#: m: a person moves less than this between consecutive labelled scans
LINK_GATE_M = 1.0
#: s: a longer gap between labelled scans starts new ids
LINK_MAX_GAP_S = 1.0

#: m: a coordinate beyond this is no place in any fixed frame (UTM northings stay below 1e7 m)
MAX_ABS_COORD_M = 1e8
#: s: a stamp beyond this is no clock fipp reads (nanoseconds since 1970 stay below 1e10 s)
MAX_ABS_TIME_S = 1e11


@dataclass(frozen=True)
class LegLabels:
    """Labelled legs: every labelled scan's stamp (also scans labelled with nobody) and the legs."""

    source: str  # path read
    topic: str  # label topic ("" for CSV)
    frame_id: str  # frame of the positions ("" for CSV: the session's fixed frame)
    stamps: np.ndarray  # (n,) float64 s, every labelled scan, sorted, unique
    legs: pd.DataFrame  # t, x, y (float64): one row per labelled leg (or person for a person CSV)


def is_pose_array(msgtype: str) -> bool:
    """True for ``geometry_msgs/msg/PoseArray`` (ROS1 and ROS2 spellings)."""
    return msgtype.replace("/msg/", "/") == "geometry_msgs/PoseArray"


def label_topic_of(types: dict[str, str], topic: str | None, path: str | Path) -> str:
    """The label topic of a recording (topic -> type): ``topic`` when it is a PoseArray, else the
    only PoseArray topic; BadInputError naming the file, the topic and its type otherwise."""
    if topic is not None:
        if topic not in types:
            raise BadInputError(f"no label topic {topic} (PoseArray topics: "
                                f"{', '.join(sorted(n for n, m in types.items() if is_pose_array(m))) or 'none'})",
                                path)
        if not is_pose_array(types[topic]):
            raise BadInputError(f"label topic {topic} is a {types[topic]}, not a geometry_msgs/msg/PoseArray "
                                "of leg positions", path)
        return topic
    found = sorted(n for n, m in types.items() if is_pose_array(m))
    if len(found) != 1:
        what = "no" if not found else f"{len(found)} ({', '.join(found)}); name one, not"
        raise BadInputError(f"{what} geometry_msgs/msg/PoseArray label topic of leg positions", path)
    return found[0]


def read_label_topic(path: str | Path, topic: str | None = None, scan_topic: str | None = None) -> LegLabels:
    """The leg labels of a recording's PoseArray topic (``topic``, else the only one), streamed.

    Zero header stamps (leg_tracker) take the stamps of the LaserScan topic (``scan_topic``, else
    the only one) in order: the k-th label belongs to the k-th scan; counts that differ are refused."""
    path = Path(path)
    with open_recording(path) as reader:
        types = {t.name: t.msgtype for t in reader.topics()}
        label = label_topic_of(types, topic, path)
        scans = sorted(n for n, m in types.items() if m in LASERSCAN_TYPES)
        if scan_topic is not None and types.get(scan_topic) not in LASERSCAN_TYPES:
            raise BadInputError(f"scan topic {scan_topic} is {types.get(scan_topic, 'absent')}, not a "
                                "sensor_msgs/msg/LaserScan", path)
        scan = scan_topic or (scans[0] if len(scans) == 1 else None)
        label_ns: list[int] = []
        counts: list[int] = []
        parts: list[np.ndarray] = []
        frames: set[str] = set()
        scan_ns: list[int] = []
        scan_frames: set[str] = set()
        for m in reader.messages([label] if scan is None else [label, scan]):
            if m.topic == label:
                poses = m.msg.poses
                label_ns.append(stamp_ns(m.msg.header))
                counts.append(len(poses))
                parts.append(np.array([(p.position.x, p.position.y) for p in poses],
                                      dtype=np.float64).reshape(-1, 2))
                frames.add(str(m.msg.header.frame_id).lstrip("/"))
            else:
                scan_ns.append(stamp_ns(m.msg.header))
                scan_frames.add(str(m.msg.header.frame_id).lstrip("/"))
    if not label_ns:
        raise BadInputError(f"label topic {label} holds no message", path)
    ns = np.asarray(label_ns, dtype=np.int64)
    zero = ns == 0
    frame = _one_frame(frames, f"label topic {label}", path)
    if zero.any():
        if not zero.all():
            raise BadInputError(f"{int(zero.sum())} of {len(ns)} messages of label topic {label} have a zero stamp "
                                "(either all are stamped, or none, and then they follow the scans in order)", path)
        if scan is None:
            raise BadInputError(f"the stamps of label topic {label} are zero, so its labels belong to the scans of a "
                                f"LaserScan topic in order, and the recording has {len(scans) or 'no'} LaserScan "
                                f"topic{'s' if len(scans) != 1 else ''}{': ' + ', '.join(scans) if scans else ''}",
                                path)
        if len(scan_ns) != len(ns):
            raise BadInputError(f"the stamps of label topic {label} are zero, so its {len(ns)} labels belong to the "
                                f"scans of {scan} in order, but {scan} has {len(scan_ns)} scans", path)
        ns = np.asarray(scan_ns, dtype=np.int64)
        frame = frame or _one_frame(scan_frames, f"scan topic {scan}", path)
    xy = np.concatenate(parts).reshape(-1, 2) if parts else np.zeros((0, 2))
    t = np.repeat(ns / 1e9, np.asarray(counts, dtype=np.int64))
    return _labels(str(path), label, frame, ns / 1e9, t, xy, path)


def labels_from_csv(path: str | Path) -> LegLabels:
    """Leg labels from a CSV ``t,x,y`` (one row per leg, s on the recording's clock, m in the
    session's fixed frame); the labelled scans are the distinct ``t`` (a CSV cannot say a scan
    was labelled with nobody)."""
    path = Path(path)
    _, out = read_table(path, LEG_COLUMNS, LEG_COLUMNS, "label table")
    return _labels(str(path), "", "", out[:, 0], out[:, 0], out[:, 1:], path)


def read_table(path: Path, columns: tuple[str, ...], numeric: tuple[str, ...],
               what: str) -> tuple[pd.DataFrame, np.ndarray]:
    """A CSV with ``columns`` and its ``numeric`` columns as float64 (n, len(numeric)), refused naming
    the file and the first bad line: unreadable, a column missing, no rows, a missing or non-numeric
    value, ``x``/``y`` beyond ``MAX_ABS_COORD_M`` or ``t`` beyond ``MAX_ABS_TIME_S``. One reader for
    the truth table and the label table."""
    try:
        df = pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise BadInputError(f"cannot read the {what}: {exc}"[:300], path) from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise BadInputError(f"{what} lacks column(s) {', '.join(missing)} (wants {','.join(columns)})", path)
    if not len(df):
        raise BadInputError(f"{what} holds no rows (only its header)", path)
    out = df[list(numeric)].apply(pd.to_numeric, errors="coerce").to_numpy(np.float64)
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():
        raise BadInputError(f"{what} has {int(bad.sum())} row(s) with a missing or non-numeric value "
                            f"(first: line {int(np.flatnonzero(bad)[0]) + 2})", path)
    limits = {"x": (MAX_ABS_COORD_M, "m"), "y": (MAX_ABS_COORD_M, "m"), "t": (MAX_ABS_TIME_S, "s")}
    for j, col in enumerate(numeric):
        if col not in limits:
            continue
        limit, unit = limits[col]
        far = np.abs(out[:, j]) > limit
        if far.any():
            i = int(np.flatnonzero(far)[0])
            raise BadInputError(f"{what} has {int(far.sum())} row(s) with |{col}| beyond {limit:g} {unit} "
                                f"(first: line {i + 2}, {col} = {out[i, j]:g})", path)
    return df, out


def _one_frame(frames: set[str], what: str, path: Path) -> str:
    if len(frames) > 1:
        raise BadInputError(f"{what} is in {len(frames)} frames ({', '.join(sorted(frames))}); labels must share one",
                            path)
    return next(iter(frames), "")


def _labels(source: str, topic: str, frame: str, stamps: np.ndarray, t: np.ndarray, xy: np.ndarray,
            path: Path) -> LegLabels:
    """Checked, sorted labels: finite, plausible coordinates and stamps."""
    if not np.isfinite(xy).all():
        bad = ~np.isfinite(xy).all(axis=1)
        raise BadInputError(f"{int(bad.sum())} labelled leg(s) with a non-finite position (first at "
                            f"t = {t[int(np.flatnonzero(bad)[0])]:.6f} s)", path)
    if len(xy) and np.abs(xy).max() > MAX_ABS_COORD_M:
        raise BadInputError(f"labelled leg(s) beyond {MAX_ABS_COORD_M:g} m", path)
    if np.abs(stamps).max() > MAX_ABS_TIME_S:
        raise BadInputError(f"label stamp(s) beyond {MAX_ABS_TIME_S:g} s", path)
    order = np.argsort(t, kind="stable")
    legs = pd.DataFrame({"t": t[order], "x": xy[order, 0], "y": xy[order, 1]})
    return LegLabels(source, topic, frame, np.unique(stamps), legs)


def label_scan_indices(label_stamps: np.ndarray, scan_stamps: np.ndarray, tol_s: float = 1e-4,
                       source: str | Path | None = None) -> np.ndarray:
    """For each label stamp the index (into ``scan_stamps``, any order) of its scan: the nearest,
    within ``tol_s``; BadInputError (naming ``source``) when a label has none."""
    lab = np.asarray(label_stamps, dtype=np.float64).reshape(-1)
    scans = np.asarray(scan_stamps, dtype=np.float64).reshape(-1)
    if not len(lab):
        return np.zeros(0, dtype=np.int64)
    if not len(scans):
        raise BadInputError(f"{len(lab)} labelled scan(s) but no scan to match them to", source)
    order = np.argsort(scans, kind="stable")
    s = scans[order]
    k = np.clip(np.searchsorted(s, lab), 1, len(s) - 1) if len(s) > 1 else np.zeros(len(lab), dtype=np.int64)
    if len(s) > 1:
        k = np.where(np.abs(s[k - 1] - lab) <= np.abs(s[k] - lab), k - 1, k)
    gap = np.abs(s[k] - lab)
    bad = ~(gap <= tol_s)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise BadInputError(f"{int(bad.sum())} of {len(lab)} labelled scans match no scan within {tol_s * 1e3:g} ms "
                            f"(first: t = {lab[i]:.6f} s, the nearest scan {gap[i]:.3f} s away; the scans span "
                            f"{s[0]:.3f}-{s[-1]:.3f} s): the labels are of another recording or clock", source)
    return np.asarray(order[k], dtype=np.int64)


def pair_legs(group: np.ndarray, xy: np.ndarray, pair_max_m: float = PAIR_MAX_M) -> tuple[np.ndarray, np.ndarray]:
    """People of legs (``group``: a scan index per leg, ``xy`` (n, 2)): in each scan the nearest legs
    within ``pair_max_m`` are paired greedily (rounds of mutual nearest neighbours, which is greedy
    nearest-first), a person at their midpoint; an unpaired leg is a person at the leg.
    Returns (scan index, xy) per person, sorted by scan."""
    group = np.asarray(group, dtype=np.int64)
    if not len(group):
        return group, np.zeros((0, 2))
    _, g, counts = np.unique(group, return_inverse=True, return_counts=True)
    G, M = len(counts), int(counts.max())
    order = np.argsort(g, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    rank = np.empty(len(g), dtype=np.int64)
    rank[order] = np.arange(len(g)) - starts[g[order]]
    P = np.full((G, M, 2), np.nan)
    P[g, rank] = xy
    D = np.hypot(P[:, :, None, 0] - P[:, None, :, 0], P[:, :, None, 1] - P[:, None, :, 1])
    D[~(D <= pair_max_m)] = np.inf
    D[:, np.arange(M), np.arange(M)] = np.inf
    mate = np.full((G, M), -1, dtype=np.int64)
    while True:  # at most M / 2 rounds
        nn = np.argmin(D, axis=2)
        ok = np.isfinite(np.take_along_axis(D, nn[..., None], axis=2)[..., 0])
        mutual = ok & (np.take_along_axis(nn, nn, axis=1) == np.arange(M)[None, :])
        if not mutual.any():
            break
        mate = np.where(mutual, nn, mate)
        D[np.broadcast_to(mutual[:, :, None], D.shape)] = np.inf
        D[np.broadcast_to(mutual[:, None, :], D.shape)] = np.inf
    present = ~np.isnan(P[..., 0])
    keep = present & ((mate < 0) | (np.arange(M)[None, :] < mate))  # each pair once, at its lower index
    gi, ri = np.nonzero(keep)
    other = np.where(mate[gi, ri] >= 0, mate[gi, ri], ri)
    mid = 0.5 * (P[gi, ri] + P[gi, other])
    return np.unique(group)[gi], mid


def link_people(t: np.ndarray, xy: np.ndarray, link_gate_m: float = LINK_GATE_M,
                link_max_gap_s: float = LINK_MAX_GAP_S, labelled: np.ndarray | None = None) -> np.ndarray:
    """Ids of people (``t`` sorted, ``xy``) linked across consecutive stamps by a Hungarian assignment on
    distance (pairs farther than ``link_gate_m`` do not link); after a gap longer than ``link_max_gap_s``,
    or a stamp of ``labelled`` (every labelled stamp, sorted) without people, everyone gets a new id.
    A loop over stamps, not over points."""
    t = np.asarray(t, dtype=np.float64)
    ids = np.full(len(t), -1, dtype=np.int64)
    if not len(t):
        return ids
    stamps, starts = np.unique(t, return_index=True)
    ends = np.append(starts[1:], len(t))
    # the rank of each stamp among the labelled ones: consecutive labelled stamps differ by one
    rank = (np.arange(len(stamps)) if labelled is None
            else np.searchsorted(np.asarray(labelled, dtype=np.float64), stamps))
    next_id = 0
    prev = slice(0, 0)
    prev_t, prev_rank = -np.inf, -2
    for s, a, b, k in zip(stamps, starts, ends, rank, strict=True):
        cur = slice(int(a), int(b))
        if prev.stop > prev.start and s - prev_t <= link_max_gap_s and k - prev_rank <= 1:
            d = np.hypot(xy[prev, None, 0] - xy[None, cur, 0], xy[prev, None, 1] - xy[None, cur, 1])
            r, c = linear_sum_assignment(d)
            good = d[r, c] <= link_gate_m
            ids[a + c[good]] = ids[prev][r[good]]
        fresh = ids[cur] < 0
        ids[a + np.flatnonzero(fresh)] = next_id + np.arange(int(fresh.sum()))
        next_id += int(fresh.sum())
        prev, prev_t, prev_rank = cur, s, k
    return ids


def people_from_legs(labels: LegLabels, pair_max_m: float = PAIR_MAX_M, link_gate_m: float = LINK_GATE_M,
                     link_max_gap_s: float = LINK_MAX_GAP_S) -> pd.DataFrame:
    """Truth of people ``t, id, x, y`` from leg labels: legs of one scan paired into people
    (:func:`pair_legs`), people linked across labelled scans into ids (:func:`link_people`)."""
    legs = labels.legs
    t = legs["t"].to_numpy(np.float64)
    stamps, group = np.unique(t, return_inverse=True)
    g, xy = pair_legs(group, legs[["x", "y"]].to_numpy(np.float64), pair_max_m)
    pt = stamps[g]
    ids = link_people(pt, xy, link_gate_m, link_max_gap_s, np.union1d(labels.stamps, stamps))
    return pd.DataFrame({"t": pt, "id": ids, "x": xy[:, 0], "y": xy[:, 1]})
