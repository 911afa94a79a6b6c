"""``fipp info``: what a recording holds and what fipp would use from it."""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import Any

from ..config import FippConfig
from ..recordings.registry import detect_format
from ..recordings.tables import read_table
from .topics import choose_cloud, choose_tracker, people_topics, refused_why


def _iso(s: float) -> str:
    return _dt.datetime.fromtimestamp(s, _dt.timezone.utc).isoformat(timespec="milliseconds")


def recording_info(path: str | Path, cfg: FippConfig, fmt: str | None = None) -> dict[str, Any]:
    """A JSON-able summary: format, storage, times, topics (type, count, rate, frame_id), choices."""
    path = Path(path)
    form = detect_format(path, fmt)
    if form.kind == "table":
        tr = read_table(path, form.name, cfg.ingest.dt_s, cfg.ingest)
        t = tr.table["t"]
        return {
            "path": str(path),
            "format": form.name,
            "storage": "table",
            "encoding": "text",
            "start_s": float(t.min()),
            "end_s": float(t.max()),
            "duration_s": float(t.max() - t.min()),
            "topics": [],
            "rows": int(len(tr.table)),
            "people": int(tr.table["id"].nunique()),
            "frames": int(tr.table["frame"].max() + 1),
            "velocity_source": tr.velocity_source,
            "tracks_topic": None,
            "cloud_topic": None,
            "tracks_why": "trajectory table: every row is a tracked position",
            "cloud_why": "tables hold no point clouds",
            "tracker": "table",
            "tracker_why": "a trajectory table holds tracked positions",
            "people_topic": None,
            "people_topics": [],
        }
    assert form.opener is not None
    with form.opener(path) as r:
        topics = r.topics()
        start, end = r.start_ns / 1e9, r.end_ns / 1e9
        dur = max(end - start, 0.0)
        rows = []
        for t in topics:
            frame_id = None
            for m in r.messages([t.name]):
                frame_id = _frame_of(m.msg)
                break
            rate = (t.count - 1) / dur if dur > 0 and t.count > 1 else None
            rows.append({"name": t.name, "type": t.msgtype, "count": t.count, "rate_hz": rate, "frame_id": frame_id})
        ic = cfg.ingest
        choice = choose_tracker(topics, ic.tracker, ic.tracks_topic, ic.cloud_topic, ic.scan_topic)
        tc = choice.tracks
        cc = choose_cloud(topics, ic.cloud_topic)
        people = tc if choice.source == "topic" else choice.sensor
        listed = [_people_row(p.to_json(), p.name == tc.topic and choice.source == "topic")
                  for p in people_topics(topics)]
        return {
            "path": str(path),
            "format": r.format,
            "storage": r.storage,
            "encoding": r.encoding,
            "start_s": start,
            "end_s": end,
            "start_utc": _iso(start),
            "end_utc": _iso(end),
            "duration_s": dur,
            "topics": rows,
            "tracks_topic": tc.topic,
            "tracks_why": tc.why,
            "cloud_topic": cc.topic,
            "cloud_why": cc.why,
            "tracker": choice.source,
            "tracker_why": choice.why,
            "people_topic": people.topic if people is not None else None,
            "people_topics": listed,
        }


def _people_row(row: dict[str, Any], used: bool) -> dict[str, Any]:
    """One people topic of ``fipp info``: name, type, kind, count, whether it would be used, and what
    fipp does with its kind."""
    does = {"tracks": "read as tracks (ids kept)", "detections": "tracked by fipp (detect.tracking)",
            "refused": f"not read: {refused_why(row['type'])}"}[row["kind"]]
    if row["ground_truth"] and row["kind"] != "refused":
        does += "; a simulator's ground truth: used when named (--tracks-topic) or when nothing else holds people"
    return {**row, "used": used, "note": does}


def _frame_of(msg: Any) -> str | None:
    """frame_id of a message's header, or of the first transform of a TFMessage."""
    h = getattr(msg, "header", None)
    if h is not None and hasattr(h, "frame_id"):
        return str(h.frame_id)
    trs = getattr(msg, "transforms", None)
    if trs:
        return str(trs[0].header.frame_id)
    return None
