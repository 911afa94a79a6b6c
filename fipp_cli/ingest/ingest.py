"""``fipp ingest``: a recording or trajectory table -> a session folder.

Two streaming passes over a recording: the first reads the small messages (tracks, tf,
odometry) and places the tracks in the fixed frame; the second streams the point clouds
one at a time into the visibility accumulator. Clouds are never stored.
"""

from __future__ import annotations

import datetime as _dt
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
from ..recordings.pointcloud import cloud_to_array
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
    write_npz_streamed,
    write_parquet_atomic,
)
from ..tracks import Tracks, make_table
from .frames import TfBuffer
from .topics import TopicChoice, choose_cloud, choose_tracks
from .visibility import VisibilitySpool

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
        info = _base_info(path, form.name, "table", "text", file_hash(path))
        info["config"] = cfg.to_dict()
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


class _CloudStream:
    """Point clouds waiting for their transform, reduced in batches as tf arrives."""

    BATCH = 32
    MAX_PENDING = 256  # beyond this, scans are placed with what tf there is (or fail clearly)

    def __init__(self, cfg: FippConfig, buf: TfBuffer, n_clouds: int, path: Path) -> None:
        self.cfg = cfg
        self.buf = buf
        self.path = path
        self.spool = VisibilitySpool(cfg.ingest.visibility, n_clouds)
        self.pending: list[tuple[int, str, np.ndarray]] = []
        self.fixed: str | None = None
        self.frame_id: str | None = None

    def push(self, ns: int, frame: str, arr: np.ndarray) -> None:
        if self.frame_id is None:
            self.frame_id = frame
        self.pending.append((ns, frame, arr))

    def flush(self, final: bool) -> None:
        """Reduce the pending scans whose transform is known (all of them when ``final``)."""
        force = final or len(self.pending) > self.MAX_PENDING
        if not self.pending or (self.fixed is None and not force):
            return
        self.buf.finalize()
        if self.fixed is None:  # no tracks yet: the top of the clouds' tf tree, checked at the end
            self.fixed = self.buf.root_of(self.pending[0][1]) or self.pending[0][1]
        frames = {f for _, f, _ in self.pending}
        ready_until: dict[str, int] = {}
        for f in frames:
            if force or f == self.fixed:
                ready_until[f] = 2**62
                continue
            try:
                ready_until[f] = 2**62 if self.buf.is_static_path(self.fixed, f) else self.buf.coverage(self.fixed, f)[1]
            except TransformError:
                ready_until[f] = -(2**62)  # not connected (yet): wait, or fail when final
        take = [p for p in self.pending if p[0] <= ready_until[p[1]]]
        if not take:
            return
        self.pending = [p for p in self.pending if p[0] > ready_until[p[1]]]
        for f in {p[1] for p in take}:
            sel = [p for p in take if p[1] == f]
            stamps = np.array([p[0] for p in sel], dtype=np.int64)
            try:
                R, t = self.buf.lookup(self.fixed, f, stamps)
            except TransformError as exc:
                raise TransformError(f"cannot place point clouds in '{self.fixed}': {exc.message}", self.path) from None
            for (ns, _, arr), Rk, tk in zip(sel, R, t):
                self.spool.add(ns / 1e9, np.ascontiguousarray(Rk), np.ascontiguousarray(tk), arr["x"], arr["y"], arr["z"])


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
    n_clouds = counts.get(cchoice.topic, 0) if cchoice.topic else 0
    total = counts.get(tchoice.topic, 0) + n_clouds
    hasher = _BackgroundHash(path)

    # one pass: tracks and transforms are collected, clouds reduced as their tf arrives
    buf = TfBuffer(icfg.tf_tolerance_s)
    batches = []
    use_log = icfg.time_source == "log"
    clouds = _CloudStream(cfg, buf, n_clouds, path) if n_clouds else None
    if clouds is not None:
        clouds.fixed = icfg.fixed_frame
    done = 0
    wanted = [tchoice.topic, *tf_topics, *odom_topics] + ([cchoice.topic] if clouds is not None else [])
    try:
        for m in reader.messages(wanted):
            if m.topic == tchoice.topic:
                b = decode_tracks(m.msgtype, m.msg)
                batches.append(replace(b, stamp_ns=m.log_ns) if use_log else b)
                done += 1
            elif clouds is not None and m.topic == cchoice.topic:
                try:
                    arr = cloud_to_array(m.msg)
                except ValueError as exc:
                    raise BadInputError(f"point cloud {len(clouds.spool) + len(clouds.pending)}: {exc}", path) from None
                if arr.dtype.names is None or not {"x", "y", "z"} <= set(arr.dtype.names):
                    raise BadInputError("point cloud lacks x/y/z fields", path)
                clouds.push(m.log_ns if use_log else stamp_ns(m.msg.header), m.msg.header.frame_id.lstrip("/"), arr)
                done += 1
                if len(clouds.pending) >= _CloudStream.BATCH:
                    if clouds.fixed is None and batches:
                        buf.finalize()
                        clouds.fixed = _default_fixed_frame(buf, sorted({x.frame_id.lstrip("/") for x in batches}))
                    clouds.flush(final=False)  # bounded: see _CloudStream.MAX_PENDING
            elif m.msgtype in TF_TYPES:
                buf.add_tf_message(m.msg, static="static" in m.topic)
            elif not tf_topics:
                buf.add_odometry(m.msg)
            if done % 50 == 0:
                progress(done, total)
        buf.finalize()
        if not batches:
            raise BadInputError(f"track topic {tchoice.topic} holds no messages", path)
        track_frames = sorted({b.frame_id.lstrip("/") for b in batches})
        fixed = icfg.fixed_frame or _default_fixed_frame(buf, track_frames)
        if clouds is not None:
            if clouds.fixed is not None and clouds.fixed != fixed:
                raise TransformError(
                    f"the fixed frame changed from '{clouds.fixed}' to '{fixed}' as tf arrived; name one with --fixed-frame",
                    path)
            clouds.fixed = fixed
            clouds.flush(final=True)
        tracks = _place_tracks(batches, buf, fixed, path, cfg.ingest.track_velocity == "frame")
        tracks = _drop_short(tracks, icfg.min_track_points, path)

        info = _base_info(path, reader.format, reader.storage, reader.encoding, hasher.result())
        info["config"] = cfg.to_dict()
        info.update(
            fixed_frame=fixed,
            time=_time_info(reader.start_ns / 1e9, reader.end_ns / 1e9, icfg.time_source),
            tracks=_tracks_info(tracks, tchoice, len(batches), ",".join(track_frames), transformed=track_frames != [fixed]),
            tf_source=buf.source,
            topics=[_topic_dict(t) for t in topics],
        )
        info["stages"] = {"ingest": {"inputs_hash": info["source"]["sha256_16"], "config_hash": cfg.section_hash("ingest")}}
        vis_arrays = None
        vis_streamed: dict[str, tuple] = {}
        if clouds is not None and len(clouds.spool):
            vis_arrays, vis_streamed = clouds.spool.finish(_lay_grid(clouds.spool, tracks, cfg, path), _people_lookup(tracks))
            info["cloud"] = {"topic": cchoice.topic, "frames": len(clouds.spool), "frame_id": clouds.frame_id,
                             "grid_shape": [int(v) for v in vis_arrays["grid_shape"]],
                             "resolution_m": icfg.visibility.resolution_m,
                             "static_obstacle_cells": int(vis_arrays["obstacles"].sum())}
        else:
            info["cloud"] = None
        progress(total, total)

        with staged_dir(out) as tmp:
            write_tracks_atomic(tmp / TRACKS_FILE, tracks.table)
            if vis_arrays is not None and clouds is not None:
                poses = pd.DataFrame(clouds.spool.poses, columns=["t", "x", "y", "z", "yaw"])
                write_parquet_atomic(tmp / POSES_FILE, poses)
                write_npz_streamed(tmp / VISIBILITY_FILE, vis_arrays, vis_streamed)
            Session(tmp).write_info(info)
        if vis_arrays is None:
            for stale in (POSES_FILE, VISIBILITY_FILE):
                (out / stale).unlink(missing_ok=True)
    finally:
        if clouds is not None:
            clouds.spool.close()
        hasher.cancel()
    return IngestResult(Session(out), info)


def _lay_grid(spool: VisibilitySpool, tracks: Tracks, cfg: FippConfig, path: Path) -> Grid:
    """The visibility grid: every scan's reach and every track, plus a margin."""
    vcfg = cfg.ingest.visibility
    tt = tracks.table
    xmin, xmax, ymin, ymax = spool.extent()
    m = vcfg.margin_m
    grid = Grid.covering(min(xmin, tt["x"].min() - m), max(xmax, tt["x"].max() + m),
                         min(ymin, tt["y"].min() - m), max(ymax, tt["y"].max() + m), vcfg.resolution_m)
    if grid.nx * grid.ny > MAX_GRID_CELLS:
        raise BadInputError(
            f"the visibility grid would have {grid.nx}x{grid.ny} cells; raise "
            "ingest.visibility.resolution_m or lower max_range_m", path)
    return grid


def _people_lookup(tracks: Tracks) -> Callable[[float], np.ndarray]:
    """t -> (m, 2) tracked positions at the nearest track stamp within 0.25 s."""
    tt = tracks.table
    times = tracks.times
    tcol = tt["t"].to_numpy()
    xy = tt[["x", "y"]].to_numpy()
    start = np.searchsorted(tcol, times, side="left")
    end = np.searchsorted(tcol, times, side="right")

    def at(t: float) -> np.ndarray:
        if not len(times):
            return np.zeros((0, 2))
        j = int(np.clip(np.searchsorted(times, t), 0, len(times) - 1))
        if j > 0 and abs(times[j - 1] - t) < abs(times[j] - t):
            j -= 1
        if abs(times[j] - t) > 0.25:
            return np.zeros((0, 2))
        return xy[start[j]:end[j]]

    return at


class _BackgroundHash:
    """SHA-256 of the input computed on another thread while the recording streams."""

    def __init__(self, path: Path) -> None:
        import threading

        self._result: str | None = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(path,), daemon=True)
        self._thread.start()

    def _run(self, path: Path) -> None:
        try:
            self._result = file_hash(path)
        except BaseException as exc:  # reported when the result is asked for
            self._error = exc

    def result(self) -> str:
        self._thread.join()
        if self._error is not None:
            raise self._error
        assert self._result is not None
        return self._result

    def cancel(self) -> None:
        self._thread.join()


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


def _place_tracks(batches: list, buf: TfBuffer, fixed: str, path: Path, relative: bool) -> Tracks:
    """Concatenate track batches and transform them into ``fixed`` (positions and velocities).

    Velocities are rotated into the fixed frame; when ``relative`` (``track_velocity:
    frame``) they were measured relative to a moving frame, whose own velocity at the
    point is added.
    """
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
                if relative and not buf.is_static_path(fixed, frame):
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


def _base_info(path: Path, fmt: str, storage: str, encoding: str, digest: str) -> dict[str, Any]:
    return {
        "fipp_version": __version__,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "source": {"path": str(path.resolve()), "format": fmt, "storage": storage, "encoding": encoding,
                   "size_bytes": _size(path), "sha256_16": digest},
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
