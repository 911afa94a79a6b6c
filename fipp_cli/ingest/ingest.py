"""``fipp ingest``: a recording or trajectory table -> a session folder.

Two streaming passes over a recording: the first reads the small messages (tracks, tf,
odometry) and places the tracks in the fixed frame; the second streams the point clouds
one at a time into the visibility accumulator. Clouds are never stored.
"""

from __future__ import annotations

import datetime as _dt
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pandas as pd

from .. import __version__
from ..config import FippConfig
from ..errors import BadInputError, TransformError
from ..flow.grid import Grid
from ..recordings.base import RecordingReader, TopicInfo
from ..recordings.messages import ODOMETRY_TYPES, TF_TYPES, decode_tracks, stamp_ns
from ..recordings.pointcloud import cloud_xyz
from ..recordings.registry import detect_format
from ..recordings.tables import read_table
from ..session import (
    POSES_FILE,
    TRACKS_FILE,
    VISIBILITY_FILE,
    Session,
    file_hash,
    staged_dir,
    write_tracks_atomic,
    write_npz_atomic,
    write_parquet_atomic,
)
from ..tracks import Tracks, make_table
from .frames import TfBuffer, yaw_of
from .topics import TopicChoice, choose_cloud, choose_tracks
from .visibility import VisibilityAccumulator

Progress = Callable[[int, int], None]
MAX_GRID_CELLS = 16_000_000


@dataclass(frozen=True)
class IngestResult:
    """What ingest wrote: the session and its metadata."""

    session: Session
    info: dict[str, Any]


def _noop(done: int, total: int) -> None:
    return None


def ingest(path: str | Path, out: str | Path, cfg: FippConfig, fmt: str | None = None,
           progress: Progress | None = None) -> IngestResult:
    """Ingest a recording or table at ``path`` into the session folder ``out``."""
    path, out = Path(path), Path(out)
    progress = progress or _noop
    form = detect_format(path, fmt or None)
    if form.kind == "table":
        tracks = read_table(path, form.name, cfg.ingest.dt_s)
        if cfg.ingest.fixed_frame:
            tracks = replace(tracks, frame_id=cfg.ingest.fixed_frame)
        tracks = _drop_short(tracks, cfg.ingest.min_track_points, path)
        info = _base_info(path, form.name, "table", "text", cfg)
        info.update(
            fixed_frame=tracks.frame_id,
            time=_time_info(tracks.table["t"].min(), tracks.table["t"].max(), "table"),
            tracks=_tracks_info(tracks, None, None, tracks.frame_id, transformed=False),
            cloud=None,
            tf_source="none",
        )
        info["stages"] = {"ingest": {"inputs_hash": info["source"]["sha256_16"], "config_hash": cfg.section_hash("ingest")}}
        with staged_dir(out) as tmp:
            write_tracks_atomic(tmp / TRACKS_FILE, tracks.table)
            Session(tmp).write_info(info)
        for stale in (POSES_FILE, VISIBILITY_FILE):
            (out / stale).unlink(missing_ok=True)
        return IngestResult(Session(out), info)
    assert form.opener is not None
    with form.opener(path) as reader:
        return _ingest_recording(reader, path, out, cfg, progress)


def _ingest_recording(reader: RecordingReader, path: Path, out: Path, cfg: FippConfig, progress: Progress) -> IngestResult:
    icfg = cfg.ingest
    topics = reader.topics()
    tchoice = choose_tracks(topics, icfg.tracks_topic)
    cchoice = choose_cloud(topics, icfg.cloud_topic)
    if tchoice.topic is None:
        raise BadInputError(
            "no people-track topic (hdl_people_tracking/TrackArray, spencer_tracking_msgs/TrackedPersons "
            f"or people_msgs/People); topics: {', '.join(f'{t.name} [{t.msgtype}]' for t in topics) or 'none'}",
            path,
        )
    tf_topics = [t.name for t in topics if t.msgtype in TF_TYPES]
    odom_topics = [t.name for t in topics if t.msgtype in ODOMETRY_TYPES]
    counts = {t.name: t.count for t in topics}
    total = counts.get(tchoice.topic, 0) + (counts.get(cchoice.topic, 0) if cchoice.topic else 0)
    done = 0

    # pass 1: tracks and transforms
    buf = TfBuffer(icfg.tf_tolerance_s)
    batches = []
    use_log = icfg.time_source == "log"
    for m in reader.messages([tchoice.topic, *tf_topics, *odom_topics]):
        if m.topic == tchoice.topic:
            b = decode_tracks(m.msgtype, m.msg)
            if use_log:
                b = replace(b, stamp_ns=m.log_ns)
            batches.append(b)
            done += 1
            if done % 50 == 0:
                progress(done, total)
        elif m.msgtype in TF_TYPES:
            buf.add_tf_message(m.msg, static="static" in m.topic)
        elif not tf_topics:
            buf.add_odometry(m.msg)
    buf.finalize()
    if not batches:
        raise BadInputError(f"track topic {tchoice.topic} holds no messages", path)
    track_frames = sorted({b.frame_id.lstrip("/") for b in batches})
    fixed = icfg.fixed_frame or _default_fixed_frame(buf, track_frames)
    tracks = _place_tracks(batches, buf, fixed, path)
    tracks = _drop_short(tracks, icfg.min_track_points, path)
    progress(done, total)

    info = _base_info(path, reader.format, reader.storage, reader.encoding, cfg)
    info.update(
        fixed_frame=fixed,
        time=_time_info(reader.start_ns / 1e9, reader.end_ns / 1e9, icfg.time_source),
        tracks=_tracks_info(tracks, tchoice, len(batches), ",".join(track_frames), transformed=track_frames != [fixed]),
        tf_source=buf.source,
        topics=[_topic_dict(t) for t in topics],
    )

    vis_arrays = None
    poses = None
    if cchoice.topic is not None and counts.get(cchoice.topic, 0) > 0:
        vis_arrays, poses, cloud_frame, n_clouds = _clouds(reader, cchoice, buf, fixed, tracks, cfg, path,
                                                           counts[cchoice.topic], lambda k: progress(done + k, total))
        info["cloud"] = {"topic": cchoice.topic, "frames": n_clouds, "frame_id": cloud_frame,
                         "grid_shape": [int(v) for v in vis_arrays["grid_shape"]],
                         "resolution_m": icfg.visibility.resolution_m,
                         "static_obstacle_cells": int(vis_arrays["obstacles"].sum())}
    else:
        info["cloud"] = None
    progress(total, total)

    info["stages"] = {"ingest": {"inputs_hash": info["source"]["sha256_16"], "config_hash": cfg.section_hash("ingest")}}
    with staged_dir(out) as tmp:
        write_tracks_atomic(tmp / TRACKS_FILE, tracks.table)
        if vis_arrays is not None and poses is not None:
            write_parquet_atomic(tmp / POSES_FILE, poses)
            write_npz_atomic(tmp / VISIBILITY_FILE, **vis_arrays)
        Session(tmp).write_info(info)
    if vis_arrays is None:
        for stale in (POSES_FILE, VISIBILITY_FILE):
            (out / stale).unlink(missing_ok=True)
    return IngestResult(Session(out), info)


def _default_fixed_frame(buf: TfBuffer, track_frames: list[str]) -> str:
    """Root of the tf tree holding the tracks' frame; the tracks' own frame without tf."""
    roots = {buf.root_of(f) for f in track_frames}
    roots.discard(None)
    if len(roots) == 1:
        return roots.pop()  # type: ignore[return-value]
    if len(roots) > 1:
        raise TransformError(
            f"track frames {', '.join(track_frames)} belong to separate tf trees ({', '.join(sorted(roots))}); "
            "name one with --fixed-frame"
        )
    if len(track_frames) == 1:
        return track_frames[0]
    raise TransformError(f"tracks come in several frames ({', '.join(track_frames)}) and no tf joins them")


def _place_tracks(batches: list, buf: TfBuffer, fixed: str, path: Path) -> Tracks:
    """Concatenate track batches and transform them into ``fixed`` (positions and velocities)."""
    sizes = np.array([len(b.ids) for b in batches])
    stamps = np.repeat(np.array([b.stamp_ns for b in batches], dtype=np.int64), sizes)
    frames = np.repeat(np.array([b.frame_id.lstrip("/") for b in batches], dtype=object), sizes)
    ids = np.concatenate([b.ids for b in batches]) if len(stamps) else np.zeros(0, np.int64)
    pos = np.concatenate([b.pos for b in batches]) if len(stamps) else np.zeros((0, 3))
    has_vel = all(b.vel is not None for b in batches)
    vel = np.concatenate([b.vel for b in batches]) if has_vel and len(stamps) else None
    for frame in np.unique(frames) if len(frames) else []:
        sel = frames == frame
        if frame == fixed:
            continue
        try:
            R, p = buf.lookup(fixed, frame, stamps[sel])
            pos_f = np.einsum("nij,nj->ni", R, pos[sel]) + p
            if vel is not None:
                v = np.einsum("nij,nj->ni", R, vel[sel])
                if not buf.is_static_path(fixed, frame):
                    # add the velocity of the moving frame at the point (central, one-sided at the ends)
                    lo, hi = buf.coverage(fixed, frame)
                    h = 50_000_000
                    ta = np.clip(stamps[sel] - h, lo, hi)
                    tb = np.clip(stamps[sel] + h, lo, hi)
                    Rm, pm = buf.lookup(fixed, frame, ta)
                    Rp, pp = buf.lookup(fixed, frame, tb)
                    a = np.einsum("nij,nj->ni", Rm, pos[sel]) + pm
                    b = np.einsum("nij,nj->ni", Rp, pos[sel]) + pp
                    span = (tb - ta) * 1e-9
                    with np.errstate(invalid="ignore", divide="ignore"):
                        v = v + np.where(span[:, None] > 0, (b - a) / span[:, None], 0.0)
                vel[sel] = v
        except TransformError as exc:
            raise TransformError(f"cannot place tracks in '{fixed}': {exc.message}", path) from None
        pos[sel] = pos_f
    t = stamps / 1e9
    if vel is None:
        table, src = make_table(t, ids, pos[:, 0], pos[:, 1])
    else:
        table, src = make_table(t, ids, pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1], given="message")
    return Tracks(table, fixed, src)


def _drop_short(tracks: Tracks, min_points: int, path: Path) -> Tracks:
    df = tracks.table
    n = df.groupby("id")["t"].transform("size")
    kept = df[n >= min_points]
    if kept.empty:
        raise BadInputError(f"no track has at least {min_points} positions", path)
    kept = kept.reset_index(drop=True).copy()
    kept["frame"] = np.unique(kept["t"].to_numpy(), return_inverse=True)[1].astype(np.int64)
    return replace(tracks, table=kept)


def _clouds(reader: RecordingReader, choice: TopicChoice, buf: TfBuffer, fixed: str, tracks: Tracks,
            cfg: FippConfig, path: Path, n_msgs: int, progress: Callable[[int], None]):
    """Pass 2: stream clouds into the visibility accumulator; returns arrays, poses, frame, count."""
    vcfg = cfg.ingest.visibility
    use_log = cfg.ingest.time_source == "log"
    tt = tracks.table
    times = tracks.times
    # the grid: sensor range around where the sensor was, plus the tracks, plus a margin
    first_frame = None
    for m in reader.messages([choice.topic]):
        first_frame = m.msg.header.frame_id.lstrip("/")
        break
    assert first_frame is not None
    probe = times[:: max(1, len(times) // 500)]
    try:
        _, sp = buf.lookup(fixed, first_frame, (probe * 1e9).astype(np.int64))
    except TransformError as exc:
        raise TransformError(f"cannot place point clouds in '{fixed}': {exc.message}", path) from None
    reach = vcfg.max_range_m + vcfg.margin_m
    xmin = min(sp[:, 0].min() - reach, tt["x"].min() - vcfg.margin_m)
    xmax = max(sp[:, 0].max() + reach, tt["x"].max() + vcfg.margin_m)
    ymin = min(sp[:, 1].min() - reach, tt["y"].min() - vcfg.margin_m)
    ymax = max(sp[:, 1].max() + reach, tt["y"].max() + vcfg.margin_m)
    grid = Grid.covering(xmin, xmax, ymin, ymax, vcfg.resolution_m)
    if grid.nx * grid.ny > MAX_GRID_CELLS:
        raise BadInputError(
            f"the visibility grid would have {grid.nx}x{grid.ny} cells; raise "
            "ingest.visibility.resolution_m or lower max_range_m", path)
    xy = tt[["x", "y"]].to_numpy()
    row_start = np.searchsorted(tt["t"].to_numpy(), times, side="left")
    row_end = np.searchsorted(tt["t"].to_numpy(), times, side="right")
    acc = VisibilityAccumulator(grid, vcfg, n_msgs, Path(tempfile.gettempdir()))
    pose_rows = []
    try:
        for k, m in enumerate(reader.messages([choice.topic])):
            frame = m.msg.header.frame_id.lstrip("/")
            ns = m.log_ns if use_log else stamp_ns(m.msg.header)
            pts, _ = cloud_xyz(m.msg, str(path))
            try:
                R, p = buf.lookup(fixed, frame, np.array([ns]))
            except TransformError as exc:
                raise TransformError(f"cannot place point cloud {k} in '{fixed}': {exc.message}", path) from None
            world = pts @ R[0].T + p[0]
            people = np.zeros((0, 2))
            if len(times):
                j = int(np.clip(np.searchsorted(times, ns / 1e9), 0, len(times) - 1))
                if j > 0 and abs(times[j - 1] - ns / 1e9) < abs(times[j] - ns / 1e9):
                    j -= 1
                if abs(times[j] - ns / 1e9) <= 0.25:
                    people = xy[row_start[j]:row_end[j]]
            acc.add(ns / 1e9, p[0], world, people)
            pose_rows.append((ns / 1e9, p[0, 0], p[0, 1], p[0, 2], float(yaw_of(R)[0])))
            if k % 10 == 0:
                progress(k)
        arrays = acc.arrays()
        arrays = {k: np.array(v) for k, v in arrays.items()}
    finally:
        acc.close()
    poses = pd.DataFrame(pose_rows, columns=["t", "x", "y", "z", "yaw"])
    return arrays, poses, first_frame, len(pose_rows)


def _base_info(path: Path, fmt: str, storage: str, encoding: str, cfg: FippConfig) -> dict[str, Any]:
    return {
        "fipp_version": __version__,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "source": {"path": str(path.resolve()), "format": fmt, "storage": storage, "encoding": encoding,
                   "size_bytes": _size(path), "sha256_16": file_hash(path)},
        "config": cfg.to_dict(),
    }


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def _time_info(start_s: float, end_s: float, source: str) -> dict[str, Any]:
    return {"start_s": float(start_s), "end_s": float(end_s), "duration_s": float(end_s - start_s), "source": source}


def _tracks_info(tracks: Tracks, choice: TopicChoice | None, messages: int | None, frame: str, transformed: bool) -> dict[str, Any]:
    df = tracks.table
    return {
        "topic": choice.topic if choice else None,
        "type": choice.msgtype if choice else None,
        "why": choice.why if choice else "trajectory table",
        "messages": messages,
        "rows": int(len(df)),
        "people": int(df["id"].nunique()),
        "frames": int(df["frame"].max() + 1) if len(df) else 0,
        "source_frame": frame,
        "transformed": bool(transformed),
        "velocity_source": tracks.velocity_source,
    }


def _topic_dict(t: TopicInfo) -> dict[str, Any]:
    return {"name": t.name, "type": t.msgtype, "count": t.count}
