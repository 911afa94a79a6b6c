"""Ground truth to score tracks against: a recording's ground-truth track topic (as ``fipp
simulate`` writes ``/fipp/ground_truth``) placed in the session's fixed frame, or a CSV
``t,id,x,y`` (seconds on the recording's clock, metres in the fixed frame)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import BadInputError, TransformError
from ..ingest.frames import TfBuffer
from ..ingest.topics import is_ground_truth
from ..recordings.messages import ODOMETRY_TYPES, TF_TYPES, decode_tracks, is_track_type
from ..recordings.registry import open_recording
from ..schema import VisibilityMap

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
    return pd.concat(rows, ignore_index=True), topic


def truth_from_csv(path: str | Path) -> pd.DataFrame:
    """A truth table ``t,id,x,y`` from CSV (checked: the columns, finite numbers)."""
    path = Path(path)
    try:
        df = pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise BadInputError(f"cannot read the truth table: {exc}"[:300], path) from None
    missing = [c for c in TRUTH_COLUMNS if c not in df.columns]
    if missing:
        raise BadInputError(f"truth table lacks column(s) {', '.join(missing)} (wants t,id,x,y)", path)
    out = df[list(TRUTH_COLUMNS)].apply(pd.to_numeric, errors="coerce")
    bad = ~np.isfinite(out.to_numpy(np.float64)).all(axis=1)
    if bad.any():
        raise BadInputError(f"truth table has {int(bad.sum())} row(s) with a missing or non-numeric value "
                            f"(first: row {int(np.flatnonzero(bad)[0]) + 2})", path)
    return out.astype({"id": np.int64})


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
