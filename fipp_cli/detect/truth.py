"""Ground truth to score tracks against: a recording's ground-truth track topic (as ``fipp
simulate`` writes ``/fipp/ground_truth``) placed in the session's fixed frame, or a CSV
``t,id,x,y`` (seconds on the recording's clock, metres in the fixed frame); or leg labels
(a recording's ``PoseArray`` label topic, a CSV ``t,x,y``: ``labels.py``), which :func:`read_truth`
tells apart."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np
import pandas as pd

from ..errors import BadInputError, FippError, TransformError
from ..ingest.frames import TfBuffer
from ..ingest.topics import is_ground_truth
from ..recordings.messages import ODOMETRY_TYPES, TF_TYPES, decode_tracks, is_track_type
from ..recordings.registry import detect_format, open_recording
from ..schema import VisibilityMap
from .labels import LegLabels, is_pose_array, label_topic_of, labels_from_csv, read_label_topic, read_table

TRUTH_COLUMNS = ("t", "id", "x", "y")


def truth_topic(topics: list[tuple[str, str]]) -> str | None:
    """The recording's ground-truth track topic (name, type pairs), if it has one."""
    found = sorted(name for name, msgtype in topics if is_track_type(msgtype) and is_ground_truth(name))
    return found[0] if found else None


def truth_from_recording(path: str | Path, fixed_frame: str, topic: str | None = None,
                         tf_tolerance_s: float = 0.5) -> tuple[pd.DataFrame, str]:
    """(truth ``t, id, x, y`` in ``fixed_frame``, the topic read); BadInputError without one."""
    path = Path(path)
    with open_recording(path) as reader:
        topics = reader.topics()
        names = {t.name: t.msgtype for t in topics}
        topic = topic or truth_topic([(t.name, t.msgtype) for t in topics])
        if topic is None or topic not in names:
            raise BadInputError("no ground-truth track topic (a track topic named *ground_truth*) to score "
                                "against; give --truth FILE.csv", path)
        tf_topics = [t.name for t in topics if t.msgtype in TF_TYPES]
        odom = [t.name for t in topics if t.msgtype in ODOMETRY_TYPES and not tf_topics]
        buf = TfBuffer(tf_tolerance_s)
        batches = []
        for message in reader.messages([topic, *tf_topics, *odom]):
            if message.topic == topic:
                batches.append(decode_tracks(message.msgtype, message.msg))
            elif message.msgtype in TF_TYPES:
                buf.add_tf_message(message.msg, static="static" in message.topic)
            else:
                buf.add_odometry(message.msg)
        buf.finalize()
    rows = []
    for b in batches:
        if not len(b.ids):
            continue
        xy = b.pos[:, :2]
        frame = b.frame_id.lstrip("/")
        if frame != fixed_frame:
            try:
                R, t = buf.lookup(fixed_frame, frame, np.array([b.stamp_ns], dtype=np.int64))
            except TransformError as exc:
                raise TransformError(f"ground truth {topic}: {exc.message}", path) from None
            xy = (b.pos @ R[0].T + t[0])[:, :2]
        rows.append(pd.DataFrame({"t": b.stamp_ns / 1e9, "id": b.ids, "x": xy[:, 0], "y": xy[:, 1]}))
    if not rows:
        raise BadInputError(f"ground-truth topic {topic} holds no positions", path)
    truth = pd.concat(rows, ignore_index=True)
    check_unique_per_stamp(truth, f"ground-truth topic {topic}", path)
    return truth, topic


def truth_from_csv(path: str | Path) -> pd.DataFrame:
    """A truth table ``t,id,x,y`` from CSV, checked: the columns, rows, finite and plausible numbers,
    integer ids (strings are mapped to integers), one row per (stamp, id)."""
    path = Path(path)
    df, txy = read_table(path, TRUTH_COLUMNS, ("t", "x", "y"), "truth table")
    out = pd.DataFrame({"t": txy[:, 0], "id": _truth_ids(df["id"], path), "x": txy[:, 1], "y": txy[:, 2]})
    check_unique_per_stamp(out, "truth table", path)
    return out


def _truth_ids(ids: pd.Series, path: Path) -> np.ndarray:
    """The ids as int64: integers (exactly, within int64), or any strings mapped to integers in order
    of first appearance (an id only has to tell people apart)."""
    numeric = pd.to_numeric(ids, errors="coerce")
    if numeric.isna().any():
        if ids.isna().any():
            first = int(np.flatnonzero(ids.isna().to_numpy())[0])
            raise BadInputError(f"truth table has {int(ids.isna().sum())} row(s) without an id "
                                f"(first: line {first + 2})", path)
        codes, _ = pd.factorize(ids.astype(str))
        return np.asarray(codes, dtype=np.int64)
    if pd.api.types.is_integer_dtype(numeric.dtype):
        ints: np.ndarray = numeric.to_numpy(np.int64)
        return ints
    v: np.ndarray = numeric.to_numpy(np.float64)
    bad = ~np.isfinite(v) | (v != np.round(v)) | (np.abs(v) > 2.0**53)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise BadInputError(f"truth table has {int(bad.sum())} id(s) that are not integers within +-2**53 "
                            f"(first: line {i + 2}, id = {v[i]:g}); use integer or string ids", path)
    return v.astype(np.int64)


def check_unique_per_stamp(table: pd.DataFrame, what: str, path: str | Path | None) -> None:
    """Refuse a table where one id appears twice at one stamp (to 1 us, as scores match frames): each
    person is one position per frame, and a doubled truth would count people twice (IDF1 above 1)."""
    key = np.round(table["t"].to_numpy(np.float64) * 1e6)
    ids = table["id"].to_numpy(np.int64)
    order = np.lexsort((ids, key))
    same = (np.diff(key[order]) == 0) & (np.diff(ids[order]) == 0)
    if not same.any():
        return
    dup = np.zeros(len(table), dtype=bool)
    dup[order[1:][same]] = True  # the later row of each equal pair (lexsort is stable: rows in file order)
    i = int(np.flatnonzero(dup)[0])
    where = f"line {i + 2}, " if what == "truth table" else f"row {i}, " if what.endswith(".parquet") else ""
    raise BadInputError(f"{what} has {int(dup.sum())} row(s) repeating an id at a stamp (first: {where}"
                        f"t = {table['t'].iloc[i]:.6f} s, id {int(ids[i])}); one position per person and stamp",
                        path)


def within_range(truth: pd.DataFrame, poses: pd.DataFrame | None, max_range_m: float) -> pd.DataFrame:
    """Truth rows within ``max_range_m`` of the sensor (its pose at the nearest cloud stamp);
    all rows without poses."""
    if poses is None or not len(poses) or not len(truth):
        return truth
    pt = poses["t"].to_numpy(np.float64)
    t = truth["t"].to_numpy(np.float64)
    k = np.clip(np.searchsorted(pt, t), 1, len(pt) - 1) if len(pt) > 1 else np.zeros(len(t), np.int64)
    if len(pt) > 1:
        k = np.where(np.abs(pt[k - 1] - t) <= np.abs(pt[k] - t), k - 1, k)
    d = np.hypot(truth["x"].to_numpy() - poses["x"].to_numpy()[k], truth["y"].to_numpy() - poses["y"].to_numpy()[k])
    return truth[d <= max_range_m].reset_index(drop=True)


def observed_truth(truth: pd.DataFrame, visibility: VisibilityMap) -> pd.DataFrame:
    """Truth rows in a cell the sensor observed in the cloud frame nearest their stamp: people out
    of range, or hidden behind others or walls (the cells beyond a sector's farthest return),
    are not expected to be tracked."""
    stamps = visibility.stamps
    if not len(stamps) or not len(truth):
        return truth.iloc[:0] if not len(stamps) else truth
    t = truth["t"].to_numpy(np.float64)
    k = np.clip(np.searchsorted(stamps, t), 0, len(stamps) - 1)
    prev = np.clip(k - 1, 0, len(stamps) - 1)
    k = np.where(np.abs(stamps[prev] - t) <= np.abs(stamps[k] - t), prev, k)
    iy, ix, inside = visibility.grid.index(truth["x"].to_numpy(), truth["y"].to_numpy())
    seen = np.zeros(len(truth), dtype=bool)
    for frame in np.unique(k[inside]):  # a loop over cloud frames, not points
        rows = np.flatnonzero(inside & (k == frame))
        seen[rows] = visibility.observed_at(int(frame))[iy[rows], ix[rows]]
    return truth[seen].reset_index(drop=True)


@dataclass(frozen=True)
class Truth:
    """What a truth source holds: people tracks (``people`` ``t, id, x, y`` in the fixed frame) or
    leg labels (``labels``, in their own frame until :func:`place_labels`)."""

    kind: Literal["tracks", "labels"]
    source: str  # the file read
    topic: str | None  # the topic read (None for a CSV)
    people: pd.DataFrame | None = None
    labels: LegLabels | None = None


def is_recording(path: str | Path) -> bool:
    """True when ``path`` is a recording with topics (ROS1 bag, ROS2 bag folder, MCAP), not a table."""
    p = Path(path)
    try:
        return detect_format(p).kind == "recording"
    except FippError:
        return p.is_dir()


def read_truth(path: str | Path | None, session_recording: str | Path, fixed_frame: str,
               topic: str | None = None, tf_tolerance_s: float = 0.5) -> Truth:
    """The truth of ``path`` (a CSV or a recording; None: the session's recording).

    A CSV with an ``id`` column is people (``t,id,x,y``), one without is legs (``t,x,y``). In a
    recording, ``topic`` names a track topic (people, placed in ``fixed_frame``) or a PoseArray
    label topic; unnamed, the ground-truth track topic, else (only in a recording given as truth,
    where nothing else is expected) its only PoseArray topic."""
    if path is not None and not is_recording(path):
        header = _csv_header(path)
        if "id" in header:
            return Truth("tracks", str(path), None, people=truth_from_csv(path))
        missing = [c for c in ("t", "x", "y") if c not in header]
        if missing:
            raise BadInputError(f"truth table lacks column(s) {', '.join(missing)} (wants t,id,x,y of people or "
                                "t,x,y of legs)", path)
        return Truth("labels", str(path), None, labels=labels_from_csv(path))
    rec = Path(session_recording if path is None else path)
    with open_recording(rec) as reader:
        types = {t.name: t.msgtype for t in reader.topics()}
    if topic is not None and topic in types and not is_track_type(types[topic]):
        label_topic_of(types, topic, rec)  # not a PoseArray: says the topic and its type
        return Truth("labels", str(rec), topic, labels=read_label_topic(rec, topic))
    if topic is None and path is not None and truth_topic(list(types.items())) is None:
        if not any(is_pose_array(m) for m in types.values()):
            raise BadInputError("neither a ground-truth track topic (*ground_truth*) nor a "
                                "geometry_msgs/msg/PoseArray label topic to score against", rec)
        labels = read_label_topic(rec)
        return Truth("labels", str(rec), labels.topic, labels=labels)
    people, read = truth_from_recording(rec, fixed_frame, topic, tf_tolerance_s)
    return Truth("tracks", str(rec), read, people=people)


def _csv_header(path: str | Path) -> list[str]:
    try:
        return [str(c).strip() for c in pd.read_csv(path, nrows=0).columns]
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise BadInputError(f"cannot read the truth table: {exc}"[:300], path) from None


def recording_tf(path: str | Path, tf_tolerance_s: float = 0.5) -> TfBuffer | None:
    """The tf (or odometry) of a recording as a buffer; None when it has neither."""
    with open_recording(path) as reader:
        topics = reader.topics()
        tf_topics = [t.name for t in topics if t.msgtype in TF_TYPES]
        odom = [t.name for t in topics if t.msgtype in ODOMETRY_TYPES and not tf_topics]
        if not tf_topics and not odom:
            return None
        buf = TfBuffer(tf_tolerance_s)
        for message in reader.messages([*tf_topics, *odom]):
            if message.msgtype in TF_TYPES:
                buf.add_tf_message(message.msg, static="static" in message.topic)
            else:
                buf.add_odometry(message.msg)
    buf.finalize()
    return buf


def place_labels(labels: LegLabels, fixed_frame: str, recordings: list[str | Path],
                 tf_tolerance_s: float = 0.5) -> LegLabels:
    """The labels in ``fixed_frame``: as they are when in it (or in no named frame, as a CSV), else
    through the tf of the first of ``recordings`` that has tf (the labels' own, then the session's),
    at each label's stamp; TransformError when none places them."""
    frame = labels.frame_id.lstrip("/")
    if not frame or frame == fixed_frame.lstrip("/"):
        return labels
    what = f"labels of {labels.topic or labels.source} are in frame '{frame}', the session's fixed frame is " \
           f"'{fixed_frame}'"
    for rec in dict.fromkeys(str(r) for r in recordings):
        buf = recording_tf(rec, tf_tolerance_s)
        if buf is None:
            continue
        legs = labels.legs
        ns = np.round(legs["t"].to_numpy(np.float64) * 1e9).astype(np.int64)
        try:
            R, t = buf.lookup(fixed_frame, frame, ns)
        except TransformError as exc:
            raise TransformError(f"{what}: {exc.message}", rec) from None
        xyz = np.stack([legs["x"].to_numpy(np.float64), legs["y"].to_numpy(np.float64), np.zeros(len(legs))], axis=1)
        out = np.einsum("nij,nj->ni", R, xyz) + t
        return replace(labels, frame_id=fixed_frame, legs=legs.assign(x=out[:, 0], y=out[:, 1]))
    raise TransformError(f"{what}, and no recording read has tf to place them (score in the labels' frame: "
                         f"ingest with --fixed-frame {frame}, or give tf)", labels.source)
