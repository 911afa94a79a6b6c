"""``fipp ingest``: a recording or trajectory table -> a session folder.

Two streaming passes over a recording: the first reads the small messages (tracks, tf,
odometry) and places the tracks in the fixed frame; the second streams the point clouds
one at a time into the visibility accumulator. Clouds are never stored.
"""

from __future__ import annotations

import datetime as _dt
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import __version__, notices
from ..config import FippConfig
from ..config.ingest import IngestConfig
from ..errors import BadInputError, TransformError, UsageError
from ..flow.grid import Grid
from ..layout import DETECTION_FRAME as DETECTION_FRAME_FILE
from ..layout import DETECTIONS as DETECTIONS_FILE
from ..layout import POSES as POSES_FILE
from ..layout import TRACKS as TRACKS_FILE
from ..layout import VISIBILITY as VISIBILITY_FILE
from ..recordings import door
from ..recordings.base import Message, RecordingReader, TopicInfo
from ..recordings.messages import ODOMETRY_TYPES, TF_TYPES, TrackBatch, decode_tracks, people_kind, stamp_ns
from ..recordings.pointcloud import CloudLayoutError, cloud_points
from ..recordings.registry import detect_format
from ..recordings.salvage import salvage_reader, salvage_reports
from ..recordings.tables import read_table
from ..schema import SCHEMA_VERSION, SessionInfo
from ..session import (
    Session,
    file_hash,
    staged_dir,
    write_npz_atomic,
    write_npz_streamed,
    write_parquet_atomic,
    write_tracks_atomic,
)
from ..tracks import Tracks, make_table
from .frames import TfBuffer
from .smooth import smooth_tracks
from .topics import TopicChoice, choose_cloud, choose_tracker, people_topics, refused_why
from .visibility import VisibilitySpool

Progress = Callable[[int, int], None]
MAX_GRID_CELLS = 16_000_000


@dataclass(frozen=True)
class IngestResult:
    """What ingest wrote: the session and its metadata."""

    session: Session
    info: SessionInfo
    salvage: tuple[dict[str, Any], ...] = ()  # per salvaged file: what was recovered, where it ends


def _noop(done: int, total: int) -> None:
    return None


def ingest(path: str | Path, out: str | Path, cfg: FippConfig, fmt: str | None = None,
           progress: Progress | None = None) -> IngestResult:
    """Ingest a recording or table at ``path`` into the session folder ``out``."""
    path, out = Path(path), Path(out)
    progress = progress or _noop
    form = detect_format(path, fmt or None)
    if form.kind == "table":
        tracks = read_table(path, form.name, cfg.ingest.dt_s, cfg.ingest)
        if cfg.ingest.fixed_frame:
            tracks = replace(tracks, frame_id=cfg.ingest.fixed_frame)
        tracks, smoothing = _clean_recorded(tracks, cfg.ingest)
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
        if smoothing is not None:
            info["smoothing"] = smoothing
        checked = SessionInfo.from_json(info)
        with staged_dir(out) as tmp:
            write_tracks_atomic(tmp / TRACKS_FILE, tracks.table)
            Session(tmp).write_info(checked)
        for stale in (POSES_FILE, VISIBILITY_FILE, DETECTIONS_FILE, DETECTION_FRAME_FILE):
            (out / stale).unlink(missing_ok=True)
        return IngestResult(Session(out), checked)
    assert form.opener is not None
    salvaging = salvage_reader(form.name, path) if cfg.ingest.salvage else None
    if cfg.ingest.salvage and salvaging is None:
        raise UsageError(f"--salvage reads ROS1 bags, MCAP files and ROS2 bags with mcap storage, not {form.name}",
                         path)
    with salvaging or form.opener(path) as reader:
        reports = salvage_reports(reader)
        for report in reports:
            if report.damaged:
                notices.warn(report.line(), report.file)
        result = _ingest_recording(reader, path, out, cfg, progress)
    return replace(result, salvage=tuple(r.to_json() for r in reports))


class _CloudStream:
    """Point clouds waiting for their transform, reduced in batches as tf arrives.

    Before a batch is reduced, the door's stamp checks (``door.check_stamps``, as for track
    topics) are applied as the stream allows: a cloud whose header stamp is off its log time by
    more than ``ingest.max_stamp_jitter_s`` beyond the median offset (of the clouds queued and the
    last 256 admitted: at least the first 32) is dropped; stamps running backwards are sorted
    within the queue (``backward_stamps: sort``; one that comes after later clouds were reduced
    is dropped, counted) or refused. ``report`` gives one warning per kind with the counts (none
    for a topic people are detected in: the detector reports it, ``detect/recording.py``)."""

    BATCH = 32
    MAX_PENDING = 256  # beyond this, scans are placed with what tf there is (or fail clearly)

    def __init__(self, cfg: FippConfig, buf: TfBuffer, n_clouds: int, path: Path, topic: str = "",
                 quiet: bool = False) -> None:
        self.cfg = cfg
        self.buf = buf
        self.path = path
        self.topic = topic
        self.quiet = quiet
        self.spool = VisibilitySpool(cfg.ingest.visibility, n_clouds)
        self.pending: list[tuple[int, str, np.ndarray, int]] = []  # stamp, frame, points, stamp - log time
        self.fixed: str | None = None
        self.frame_id: str | None = None
        self.seen = 0  # cloud messages read
        self.drops: dict[str, int] = {}  # clouds dropped for damage, by reason
        self._checked = 0  # pending[:_checked] passed the stamp checks
        self._offsets: deque[int] = deque(maxlen=256)
        self._prev: int | None = None  # the last admitted stamp, in arrival order
        self._last = -(2**63)  # the latest stamp reduced
        self.off_n, self.off_worst_s = 0, 0.0  # clouds off their log time, the worst offset
        self.back_n, self.back_worst_s = 0, 0.0  # steps back, the largest
        self.late = 0  # clouds stamped before clouds already reduced (dropped)

    def push(self, ns: int, frame: str, arr: np.ndarray, log_ns: int | None = None) -> None:
        if self.frame_id is None:
            self.frame_id = frame
        self.pending.append((ns, frame, arr, 0 if log_ns is None else ns - log_ns))

    def _admit(self) -> None:
        """The stamp checks on the clouds queued since the last flush (see the class)."""
        fresh = self.pending[self._checked:]
        if not fresh:
            return
        icfg = self.cfg.ingest
        off = np.array([p[3] for p in fresh], dtype=np.int64)
        ref = float(np.median(np.r_[off, np.array(self._offsets, dtype=np.int64)]))
        dev = np.abs(off - ref) * 1e-9
        ok = dev <= icfg.max_stamp_jitter_s
        if not ok.all():
            self.off_n += int((~ok).sum())
            self.off_worst_s = max(self.off_worst_s, float(dev.max()))
            fresh = [p for p, k in zip(fresh, ok, strict=True) if k]
        self._offsets.extend(p[3] for p in fresh)
        stamps = np.array([p[0] for p in fresh], dtype=np.int64)
        steps = np.diff(stamps, prepend=stamps[0] if self._prev is None else self._prev) if len(stamps) else stamps
        if (steps < 0).any():
            self.back_n += int((steps < 0).sum())
            self.back_worst_s = max(self.back_worst_s, float(-steps.min()) * 1e-9)
            if icfg.backward_stamps == "refuse":
                raise BadInputError(f"{door.running_backwards(self.topic, self.back_n, self.back_worst_s)}; refused "
                                    "(ingest.backward_stamps: refuse)", self.path)
            late = [p for p in fresh if p[0] < self._last]
            self.late += len(late)
            fresh = [p for p in fresh if p[0] >= self._last]
        if len(stamps):
            self._prev = int(stamps[-1])
        self.pending = sorted(self.pending[: self._checked] + fresh, key=lambda p: p[0])
        self._checked = len(self.pending)

    def flush(self, final: bool) -> None:
        """Reduce the pending scans whose transform is known (all of them when ``final``), in
        stamp order, once they passed the stamp checks."""
        force = final or len(self.pending) > self.MAX_PENDING
        if not self.pending or (self.fixed is None and not force):
            return
        self._admit()
        if not self.pending:
            return
        self.buf.finalize()
        if self.fixed is None:  # no tracks yet: the top of the clouds' tf tree, checked at the end
            self.fixed = self.buf.root_of(self.pending[0][1]) or self.pending[0][1]
        frames = {p[1] for p in self.pending}
        ready_until: dict[str, int] = {}
        for f in frames:
            if force or f == self.fixed:
                ready_until[f] = 2**62
                continue
            try:
                static = self.buf.is_static_path(self.fixed, f)
                ready_until[f] = 2**62 if static else self.buf.coverage(self.fixed, f)[1]
            except TransformError:
                ready_until[f] = -(2**62)  # not connected (yet): wait, or fail when final
        take = [p for p in self.pending if p[0] <= ready_until[p[1]]]
        if not take:
            return
        self.pending = [p for p in self.pending if p[0] > ready_until[p[1]]]
        self._checked = len(self.pending)
        poses: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        for f in {p[1] for p in take}:
            sel = [k for k, p in enumerate(take) if p[1] == f]
            stamps = np.array([take[k][0] for k in sel], dtype=np.int64)
            try:
                R, t = self.buf.lookup(self.fixed, f, stamps)
            except TransformError as exc:
                raise TransformError(f"cannot place point clouds in '{self.fixed}': {exc.message}", self.path) from None
            poses.update((k, (Rk, tk)) for k, Rk, tk in zip(sel, R, t, strict=True))
        for k, (ns, _, arr, _) in enumerate(take):  # in stamp order: visibility frames are looked up by stamp
            Rk, tk = poses[k]
            self.spool.add(ns / 1e9, np.ascontiguousarray(Rk), np.ascontiguousarray(tk), arr["x"], arr["y"], arr["z"])
        self._last = max(self._last, take[-1][0])

    def report(self) -> None:
        """The warnings of the clouds' checks, with their counts; refused past
        ``ingest.max_dropped_share`` of the clouds read."""
        icfg = self.cfg.ingest
        lines = []
        if self.off_n:
            lines.append(f"{door.off_log_time(self.topic, self.off_n, self.seen, self.off_worst_s, icfg)}: dropped")
        if self.back_n:
            late = f"; {self.late} that came after later clouds were placed dropped" if self.late else ""
            lines.append(f"{door.running_backwards(self.topic, self.back_n, self.back_worst_s)}: sorted by stamp "
                         f"(ingest.backward_stamps: sort){late}")
        damaged = door.dropped_by_reason(self.topic, self.drops, self.seen, "clouds")
        if damaged is not None:
            lines.append(damaged)
        unused = sum(self.drops.values()) + self.off_n + self.late
        door.refuse_past_share("; ".join(lines), unused, self.seen, self.path, icfg)
        if not self.quiet:
            for line in lines:
                notices.warn(line, self.path)


@dataclass(frozen=True)
class _TopicPlan:
    """Which topics one pass reads and what they hold."""

    tracks: TopicChoice  # its topic is never None when source is "topic"
    cloud: TopicChoice
    tf_topics: list[str]
    odometry_topics: list[str]
    n_clouds: int  # messages on the cloud topic (0 without one)
    total: int  # track and cloud messages: what the progress bar counts
    source: str = "topic"  # where people come from: "topic", or detected in "clouds" or "scan"
    sensor: TopicChoice | None = None  # the topic people are detected in (source "clouds" or "scan")
    why: str = ""  # why that source

    @property
    def tracks_topic(self) -> str:
        """The topic people come from: the track topic, or the sensor topic they are detected in."""
        topic = self.tracks.topic if self.source == "topic" else (self.sensor.topic if self.sensor else None)
        assert topic is not None
        return topic

    def wanted(self, with_clouds: bool) -> list[str]:
        """The topics to stream: tracks, tf, odometry and (when reduced) the clouds."""
        clouds = [self.cloud.topic] if with_clouds and self.cloud.topic is not None else []
        tracks = [self.tracks_topic] if self.source == "topic" else []
        return [*tracks, *self.tf_topics, *self.odometry_topics, *clouds]


@dataclass(frozen=True)
class _Visibility:
    """The reduced point clouds: the arrays of visibility.npz (small ones, and large ones as raw files)."""

    arrays: dict[str, np.ndarray]
    streamed: dict[str, tuple[Path, np.dtype[Any], tuple[int, ...]]]


def _ingest_recording(
    reader: RecordingReader, path: Path, out: Path, cfg: FippConfig, progress: Progress
) -> IngestResult:
    """One streaming pass over an open recording, then the session folder written at once."""
    icfg = cfg.ingest
    topics = reader.topics()
    plan = _plan_topics(topics, icfg, path)
    hasher = _BackgroundHash(path)
    buf = TfBuffer(icfg.tf_tolerance_s, icfg.max_link_speed_mps)
    clouds = _CloudStream(cfg, buf, plan.n_clouds, path, plan.cloud.topic or "",
                          quiet=plan.source == "clouds" and plan.tracks_topic == plan.cloud.topic) \
        if plan.n_clouds else None
    if clouds is not None:
        clouds.fixed = icfg.fixed_frame
    try:
        batches = _stream_messages(reader, plan, buf, clouds, icfg.time_source == "log", path, progress)
        detected = None
        people: _PeopleSource | None = None
        smoothing: dict[str, Any] | None = None
        if plan.source == "topic":
            batches = _admit_batches(batches, plan.tracks_topic, path, icfg, icfg.time_source == "log")
            entries = sum(len(b.ids) for b in batches)
            batches, labels_seen = person_entries(batches, icfg.person_classes, plan.tracks_topic, path)
            track_frames = sorted({b.frame_id.lstrip("/") for b in batches})
            fixed = icfg.fixed_frame or _final_fixed_frame(buf, track_frames, batches, plan.tracks_topic, path)
            if clouds is not None:
                _place_remaining_clouds(clouds, fixed, path)
            identified = all(b.identified for b in batches if len(b.ids))  # an empty message identifies no one
            tracks = _place_tracks(batches, buf, fixed, path, icfg.track_velocity == "frame", cfg=icfg,
                                   where=plan.tracks_topic, identified=identified)
            people = _PeopleSource(plan.tracks_topic, plan.tracks.msgtype, identified, labels_seen, entries,
                                   int(len(tracks.table)), icfg.person_classes)
            if identified:
                tracks, smoothing = _clean_recorded(tracks, icfg)
            else:
                tracks = track_detections(tracks, cfg, plan.tracks_topic, path)
            messages = len(batches)
        else:
            from ..detect.recording import detect_people

            sensor_frame = _first_frame(reader, plan.tracks_topic, path)
            fixed = icfg.fixed_frame or _sensor_fixed_frame(buf, sensor_frame, plan.tracks_topic, path)
            if clouds is not None:
                _place_remaining_clouds(clouds, fixed, path)
            detected = detect_people(reader, plan.source, plan.tracks_topic, buf, fixed, cfg,
                                     icfg.time_source == "log", path)
            tracks = Tracks(detected.tracks, fixed, "detector")
            track_frames, messages = [sensor_frame], len(detected.detections.scan_times)
        tracks = _drop_short(tracks, icfg.min_track_points, path)
        info = _recording_info(
            reader, path, cfg, hasher.result(), fixed, tracks, plan, messages, track_frames, buf.source, topics,
            people,
        )
        if smoothing is not None:
            info["smoothing"] = smoothing
        if detected is not None:
            info["detection"] = detected.summary()
        elif people is not None and not people.identified:
            info["detection"] = people.summary(messages, tracks)
        visibility = _finish_visibility(clouds, tracks, cfg, path)
        info["cloud"] = _cloud_info(clouds, visibility, plan.cloud, cfg)
        progress(plan.total, plan.total)
        _write_recording_session(out, tracks, info, clouds, visibility,
                                 detected.detections.table if detected is not None else None,
                                 detected.snapshot if detected is not None else None)
    except TransformError as exc:
        if exc.path is None:  # raised by the tf buffer, which does not know the file
            raise TransformError(exc.message, path) from None
        raise
    finally:
        if clouds is not None:
            clouds.spool.close()
        hasher.cancel()
    return IngestResult(Session(out), SessionInfo.from_json(info))


def _plan_topics(topics: list[TopicInfo], icfg: IngestConfig, path: Path) -> _TopicPlan:
    """Where people come from (``--tracker``), the cloud topic (as configured, else the best
    candidate), tf and odometry."""
    choice = choose_tracker(topics, icfg.tracker, icfg.tracks_topic, icfg.cloud_topic, icfg.scan_topic)
    cloud = choose_cloud(topics, icfg.cloud_topic)
    listing = ", ".join(f"{t.name} [{t.msgtype}]" for t in topics) or "none"
    if choice.source == "topic" and choice.tracks.topic is None:
        refused = [p for p in people_topics(topics) if p.kind == "refused"]
        unused = f" ({', '.join(p.name for p in refused)}: {refused_why(refused[0].msgtype)})" if refused else ""
        raise BadInputError(
            "no people-track topic (tracks or 3D detections of a type fipp reads: docs/ingest.md), point cloud or "
            f"laser scan to detect people in{unused}; topics: {listing}", path)
    if choice.source != "topic" and (choice.sensor is None or choice.sensor.topic is None):
        kind = ("point cloud (PointCloud2, PointCloud, Livox CustomMsg)" if choice.source == "clouds"
                else "sensor_msgs/LaserScan")
        raise BadInputError(f"--tracker {choice.source} needs a {kind} topic; topics: {listing}", path)
    counts = {t.name: t.count for t in topics}
    n_clouds = counts.get(cloud.topic, 0) if cloud.topic else 0
    people_topic = choice.tracks.topic if choice.source == "topic" else choice.sensor.topic if choice.sensor else None
    people_messages = counts.get(people_topic, 0) if people_topic and people_topic != cloud.topic else 0
    return _TopicPlan(
        tracks=choice.tracks,
        cloud=cloud,
        tf_topics=[t.name for t in topics if t.msgtype in TF_TYPES],
        odometry_topics=[t.name for t in topics if t.msgtype in ODOMETRY_TYPES],
        n_clouds=n_clouds,
        total=people_messages + n_clouds,
        source=choice.source,
        sensor=choice.sensor,
        why=choice.why,
    )


def _people_choice(plan: _TopicPlan) -> TopicChoice:
    """The topic people came from, with why (the tracker choice, then the topic choice)."""
    chosen = plan.tracks if plan.source == "topic" else plan.sensor
    assert chosen is not None
    return TopicChoice(chosen.topic, chosen.msgtype, f"{plan.why}; {chosen.why}")


def _first_frame(reader: RecordingReader, topic: str, path: Path) -> str:
    """The frame_id of the first message on ``topic``."""
    for message in reader.messages([topic]):
        return str(message.msg.header.frame_id).lstrip("/")
    raise BadInputError(f"{topic} holds no messages", path)


def _sensor_fixed_frame(buf: TfBuffer, sensor_frame: str, topic: str, path: Path) -> str:
    """The fixed frame for detected people: the root of the sensor's tf tree; the sensor's own frame
    (with a warning) only when the recording has no tf at all."""
    if not buf.has_tf:
        notices.warn(f"the recording has no tf or odometry: people detected in {topic} stay in the sensor's "
                     f"frame '{sensor_frame}' (if the sensor moved, so do they)", path)
        return sensor_frame
    root = buf.root_of(sensor_frame)
    if root is None:
        raise TransformError(f"{topic} is in frame '{sensor_frame}', which no transform links to the tf tree "
                             f"(frames with tf: {', '.join(sorted(buf.frames))})", path)
    return root


def _stream_messages(
    reader: RecordingReader,
    plan: _TopicPlan,
    buf: TfBuffer,
    clouds: _CloudStream | None,
    use_log: bool,
    path: Path,
    progress: Progress,
) -> list[TrackBatch]:
    """The pass: track batches collected, tf (or odometry without tf) buffered, clouds reduced
    in batches as their transform arrives. Returns the track batches (at least one)."""
    batches: list[TrackBatch] = []
    done = 0
    for message in reader.messages(plan.wanted(clouds is not None)):
        if plan.source == "topic" and message.topic == plan.tracks_topic:
            batch = replace(decode_tracks(message.msgtype, message.msg, topic=message.topic, source=path),
                            log_ns=message.log_ns)
            batches.append(replace(batch, stamp_ns=message.log_ns) if use_log else batch)
            done += 1
        elif clouds is not None and message.topic == plan.cloud.topic:
            _push_cloud(clouds, message, use_log, path)
            done += 1
            if len(clouds.pending) >= _CloudStream.BATCH:
                _reduce_cloud_batch(clouds, buf, batches)
        elif message.msgtype in TF_TYPES:
            try:
                buf.add_tf_message(message.msg, static="static" in message.topic)
            except TransformError as exc:
                raise TransformError(f"{message.topic}: {exc.message}", path) from None
        elif not plan.tf_topics:
            try:
                buf.add_odometry(message.msg)
            except TransformError as exc:
                raise TransformError(f"{message.topic}: {exc.message}", path) from None
        if done % 50 == 0:
            progress(done, plan.total)
    buf.finalize()
    if not batches and plan.source == "topic":
        raise BadInputError(f"track topic {plan.tracks_topic} holds no messages", path)
    return batches


def _push_cloud(clouds: _CloudStream, message: Message, use_log: bool, path: Path) -> None:
    """Decode one point cloud message and queue it for its transform; a cloud whose layout does
    not describe its data is dropped and counted by reason (``pointcloud.CloudLayoutError``)."""
    clouds.seen += 1
    try:
        cloud = cloud_points(message.msg)
    except CloudLayoutError as exc:
        clouds.drops[exc.reason] = clouds.drops.get(exc.reason, 0) + 1
        return
    stamp = message.log_ns if use_log else stamp_ns(message.msg.header)
    clouds.push(stamp, message.msg.header.frame_id.lstrip("/"), cloud, message.log_ns)


def _reduce_cloud_batch(clouds: _CloudStream, buf: TfBuffer, batches: list[TrackBatch]) -> None:
    """Reduce the queued clouds whose transform is known; the first time tracks are there,
    the fixed frame is taken from them (checked against the final one at the end)."""
    if clouds.fixed is None and batches:
        buf.finalize()
        clouds.fixed = _default_fixed_frame(buf, sorted({x.frame_id.lstrip("/") for x in batches}))
    clouds.flush(final=False)  # bounded: see _CloudStream.MAX_PENDING


def _place_remaining_clouds(clouds: _CloudStream, fixed: str, path: Path) -> None:
    """Reduce every cloud still queued in the final fixed frame (the same one as the batches before)."""
    if clouds.fixed is not None and clouds.fixed != fixed:
        raise TransformError(
            f"the fixed frame changed from '{clouds.fixed}' to '{fixed}' as tf arrived; name one with --fixed-frame",
            path,
        )
    clouds.fixed = fixed
    clouds.flush(final=True)
    clouds.report()


def _recording_info(
    reader: RecordingReader,
    path: Path,
    cfg: FippConfig,
    digest: str,
    fixed: str,
    tracks: Tracks,
    plan: _TopicPlan,
    messages: int,
    track_frames: list[str],
    tf_source: str,
    topics: list[TopicInfo],
    people: _PeopleSource | None = None,
) -> dict[str, Any]:
    """session.json of a recording (without ``cloud``): source, configuration, frame, time,
    tracks, tf, topics and the ingest stage's hashes."""
    info = _base_info(path, reader.format, reader.storage, reader.encoding, digest)
    info["config"] = cfg.to_dict()
    choice = _people_choice(plan)
    if people is not None:
        choice = replace(choice, why=f"{choice.why}{people.why()}")
    info.update(
        fixed_frame=fixed,
        time=_time_info(reader.start_ns / 1e9, reader.end_ns / 1e9, cfg.ingest.time_source),
        tracks=_tracks_info(tracks, choice, messages, ",".join(track_frames),
                            transformed=track_frames != [fixed]),
        tf_source=tf_source,
        topics=[_topic_dict(t) for t in topics],
    )
    return info


def _finish_visibility(clouds: _CloudStream | None, tracks: Tracks, cfg: FippConfig, path: Path) -> _Visibility | None:
    """The observed cells and static obstacles of every reduced cloud (None without clouds)."""
    if clouds is None or not len(clouds.spool):
        return None
    arrays, streamed = clouds.spool.finish(_lay_grid(clouds.spool, tracks, cfg, path), _people_lookup(tracks))
    return _Visibility(arrays, streamed)


def _cloud_info(
    clouds: _CloudStream | None, visibility: _Visibility | None, choice: TopicChoice, cfg: FippConfig
) -> dict[str, Any] | None:
    """session.json's ``cloud``: topic, frames, grid and static obstacles (None without clouds)."""
    if clouds is None or visibility is None:
        return None
    return {
        "topic": choice.topic,
        "frames": len(clouds.spool),
        "frame_id": clouds.frame_id,
        "grid_shape": [int(v) for v in visibility.arrays["grid_shape"]],
        "resolution_m": cfg.ingest.visibility.resolution_m,
        "static_obstacle_cells": int(visibility.arrays["obstacles"].sum()),
    }


def _write_recording_session(
    out: Path, tracks: Tracks, info: dict[str, Any], clouds: _CloudStream | None, visibility: _Visibility | None,
    detections: pd.DataFrame | None = None, snapshot: dict[str, np.ndarray] | None = None,
) -> None:
    """Tracks (and the detections they came from), robot poses and visibility (when there are
    clouds) and session.json, all at once; files left from an earlier ingest are removed."""
    with staged_dir(out) as tmp:
        write_tracks_atomic(tmp / TRACKS_FILE, tracks.table)
        if detections is not None:
            write_parquet_atomic(tmp / DETECTIONS_FILE, detections)
        if snapshot is not None:
            write_npz_atomic(tmp / DETECTION_FRAME_FILE, **snapshot)
        if visibility is not None and clouds is not None:
            poses = pd.DataFrame(clouds.spool.poses, columns=["t", "x", "y", "z", "yaw"])
            write_parquet_atomic(tmp / POSES_FILE, poses)
            write_npz_streamed(tmp / VISIBILITY_FILE, visibility.arrays, visibility.streamed)
        Session(tmp).write_info(SessionInfo.from_json(info))
    if visibility is None:
        for stale in (POSES_FILE, VISIBILITY_FILE):
            (out / stale).unlink(missing_ok=True)
    if detections is None:
        (out / DETECTIONS_FILE).unlink(missing_ok=True)
    if snapshot is None:
        (out / DETECTION_FRAME_FILE).unlink(missing_ok=True)


def _lay_grid(spool: VisibilitySpool, tracks: Tracks, cfg: FippConfig, path: Path) -> Grid:
    """The visibility grid: every scan's reach and every track, plus a margin."""
    vcfg = cfg.ingest.visibility
    tt = tracks.table
    xmin, xmax, ymin, ymax = spool.extent()
    m = vcfg.margin_m
    grid = Grid.covering(
        min(xmin, tt["x"].min() - m),
        max(xmax, tt["x"].max() + m),
        min(ymin, tt["y"].min() - m),
        max(ymax, tt["y"].max() + m),
        vcfg.resolution_m,
    )
    if grid.nx * grid.ny > MAX_GRID_CELLS:
        raise BadInputError(
            f"the visibility grid would have {grid.nx}x{grid.ny} cells; raise "
            "ingest.visibility.resolution_m or lower max_range_m",
            path,
        )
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
        result: np.ndarray = xy[start[j] : end[j]]
        return result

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
    roots = {root for root in (buf.root_of(f) for f in track_frames) if root is not None}
    if len(roots) == 1:
        return roots.pop()
    if len(roots) > 1:
        raise TransformError(
            f"track frames {', '.join(track_frames)} belong to separate tf trees ({', '.join(sorted(roots))}); "
            "name one with --fixed-frame"
        )
    if len(track_frames) == 1:
        return track_frames[0]
    raise TransformError(f"tracks come in several frames ({', '.join(track_frames)}) and no tf joins them")


def _admit_batches(batches: list[TrackBatch], topic: str, path: Path, icfg: IngestConfig,
                   use_log: bool) -> list[TrackBatch]:
    """Track messages whose header stamp fits their log time (``door.check_stamps``)."""
    stamps = np.array([b.stamp_ns for b in batches], dtype=np.int64)
    logs = None if use_log else np.array([b.log_ns for b in batches], dtype=np.int64)
    keep = door.check_stamps(stamps, logs, topic, path, icfg)
    return [b for b, k in zip(batches, keep, strict=True) if k]


def _final_fixed_frame(buf: TfBuffer, track_frames: list[str], batches: list[TrackBatch], topic: str,
                       path: Path) -> str:
    """The fixed frame when none is configured: the root of the recording's one tf tree, which
    the tracks' frame must be part of; the tracks' own frame (with a warning) only without any tf."""
    first = min(b.stamp_ns for b in batches) / 1e9
    if not buf.has_tf:
        if len(track_frames) == 1:
            notices.warn(f"the recording has no tf or odometry: the tracks of {topic} stay in their own frame "
                         f"'{track_frames[0]}' (the sensor's; if the sensor moved, so do they)", path)
            return track_frames[0]
        raise TransformError(f"tracks of {topic} come in several frames ({', '.join(track_frames)}) and the "
                             "recording has no tf to join them", path)
    roots = buf.roots()
    known = ", ".join(sorted(buf.frames))
    for f in track_frames:
        if f not in buf.frames:
            raise TransformError(
                f"tracks of {topic} are in frame '{f}', which no transform links to the tf tree "
                f"(rooted at {', '.join(roots)}; frames with tf: {known}): missing link '{f}' -> one of those "
                f"frames, needed from {first:.3f} s", path)
    tree_roots = sorted({r for r in (buf.root_of(f) for f in track_frames) if r is not None})
    if len(tree_roots) > 1 or len(roots) > 1:
        raise TransformError(
            f"the recording's tf holds {len(roots)} separate trees (rooted at {', '.join(roots)}); the tracks of "
            f"{topic} (frame {', '.join(track_frames)}) are in the tree of {', '.join(tree_roots)}: a link between "
            f"the trees is missing from {first:.3f} s, or name the fixed frame with --fixed-frame", path)
    return tree_roots[0]


def _place_tracks(batches: list[TrackBatch], buf: TfBuffer, fixed: str, path: Path, relative: bool,
                  cfg: IngestConfig | None = None, where: str = "tracks", identified: bool = True) -> Tracks:
    """Concatenate track batches and transform them into ``fixed`` (positions and velocities).

    Velocities are rotated into the fixed frame; when ``relative`` (``track_velocity:
    frame``) they were measured relative to a moving frame, whose own velocity at the
    point is added. Detections (not ``identified``) get one id per entry, so that the door's
    speed check never joins two people under one placeholder id; :func:`track_detections` links them.
    """
    sizes = np.array([len(b.ids) for b in batches])
    stamps = np.repeat(np.array([b.stamp_ns for b in batches], dtype=np.int64), sizes)
    frames = np.repeat(np.array([b.frame_id.lstrip("/") for b in batches], dtype=object), sizes)
    ids: np.ndarray = np.arange(len(stamps), dtype=np.int64) if not identified else (
        np.concatenate([b.ids for b in batches]) if len(stamps) else np.zeros(0, np.int64))
    pos = np.concatenate([b.pos for b in batches]) if len(stamps) else np.zeros((0, 3))
    has_vel = all(b.vel is not None for b in batches)
    vel = np.concatenate([b.vel for b in batches]) if has_vel and len(stamps) else None
    sensor_distance = np.where((frames != fixed) | (not buf.has_tf), np.hypot(pos[:, 0], pos[:, 1]), 0.0)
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
    if cfg is not None:
        rows = door.Rows(stamps, ids, pos[:, 0], pos[:, 1], None if vel is None else vel[:, 0],
                         None if vel is None else vel[:, 1])
        rows = door.admit(rows, where, path, cfg, sensor_distance)
        if not len(rows.t_ns):
            raise BadInputError(f"{where}: no usable position", path)
        door.guard_tracks(rows.t_ns, rows.ids.astype(np.int64), where, path, cfg)
        door.float_seconds_collisions(rows.t_ns, where, path)
        stamps, ids = rows.t_ns, rows.ids
        pos = np.c_[rows.x, rows.y]
        vel = None if rows.vx is None or rows.vy is None else np.c_[rows.vx, rows.vy]
    t = stamps / 1e9
    if vel is None:
        table, src = make_table(t, ids, pos[:, 0], pos[:, 1])
    else:
        table, src = make_table(t, ids, pos[:, 0], pos[:, 1], vel[:, 0], vel[:, 1], given="message")
    return Tracks(table, fixed, src)


def person_entries(batches: list[TrackBatch], classes: tuple[str, ...], topic: str,
                   path: Path) -> tuple[list[TrackBatch], dict[str, int]]:
    """The batches with only the entries whose class label is a person class (case-insensitive); batches
    without labels (every entry a person by definition) unchanged. Returns them and the count of every
    label seen (empty without labels). No person among the labelled entries of the whole topic: a
    BadInputError naming the topic, the labels seen (with counts) and the setting."""
    labelled = [b.labels for b in batches if b.labels is not None]
    if not labelled:
        return batches, {}
    every = np.concatenate(labelled).astype(str)
    seen, counts = np.unique(every, return_counts=True)
    wanted = {c.strip().lower() for c in classes}
    person_label = np.array([s.strip().lower() in wanted for s in seen], dtype=bool)  # once per distinct label
    seen_counts = {str(k): int(n) for k, n in zip(seen, counts, strict=True)}
    if len(every) and not person_label.any():
        listing = ", ".join(f"{k or repr(k)} ({n})" for k, n in sorted(seen_counts.items(), key=lambda kv: -kv[1]))
        raise BadInputError(f"{topic}: no entry is a person: labels seen {listing}; person classes are "
                            f"{', '.join(classes)} (ingest.person_classes, --person-class)", path)
    out = []
    for b in batches:  # one vectorised lookup per message
        if b.labels is None:
            out.append(b)
            continue
        keep = person_label[np.searchsorted(seen, b.labels.astype(str))] if len(b.labels) else np.zeros(0, bool)
        if keep.all():
            out.append(b)
            continue
        out.append(replace(b, ids=b.ids[keep], pos=b.pos[keep], vel=None if b.vel is None else b.vel[keep],
                           labels=b.labels[keep]))
    return out, seen_counts


def track_detections(detections: Tracks, cfg: FippConfig, topic: str, path: Path) -> Tracks:
    """Placed detections (one row per entry, ids meaningless) linked into tracks by fipp's own tracker
    (``detect.track.track``: Kalman filter, global assignment, RTS smoothing, re-linking; the
    ``detect.tracking`` settings). Velocities come from the smoothed filter."""
    from ..detect.track import track

    table = track(detections.table[["t", "x", "y"]], cfg.detect)
    if table.empty:
        tc = cfg.detect.tracking
        raise BadInputError(
            f"{topic}: fipp's tracker made no track of {len(detections.table)} detections in "
            f"{len(detections.times)} messages (a track needs detect.tracking.confirm_hits = {tc.confirm_hits} "
            f"detections at most tentative_max_gap_s = {tc.tentative_max_gap_s:g} s apart and to travel "
            f"min_travel_m = {tc.min_travel_m:g} m)", path)
    return Tracks(table, detections.frame_id, "detector")


@dataclass(frozen=True)
class _PeopleSource:
    """What the people topic held: tracks or detections (tracked by fipp), the class labels seen."""

    topic: str
    msgtype: str | None
    identified: bool
    labels: dict[str, int]  # label -> entries (empty when the type has no labels)
    entries: int  # entries of the messages read (before the class filter)
    placed: int  # positions placed in the fixed frame (after the class filter and the door)
    classes: tuple[str, ...]

    def why(self) -> str:
        """What the tracks' ``why`` adds: the class filter and who tracked them."""
        out = ""
        if self.labels:
            wanted = {c.strip().lower() for c in self.classes}
            kept = {k: n for k, n in self.labels.items() if k.strip().lower() in wanted}
            others = {k: n for k, n in self.labels.items() if k not in kept}
            out += (f"; {sum(kept.values())} of {sum(self.labels.values())} entries of a person class "
                    f"({', '.join(sorted(kept))}; ingest.person_classes)")
            if others:
                out += " dropped: " + ", ".join(f"{k or repr(k)} ({n})" for k, n in sorted(
                    others.items(), key=lambda kv: -kv[1]))
        if not self.identified:
            out += "; detections tracked by fipp (detect.tracking: Kalman filter, RTS smoother, re-linking)"
        elif self.msgtype is not None and people_kind(self.msgtype) == "detections":
            out += "; every detection carries a tracking id: read as tracks (ids kept)"
        return out

    def summary(self, messages: int, tracks: Tracks) -> dict[str, Any]:
        """session.json's ``detection`` for recorded detections that fipp tracked."""
        return {
            "kind": "detections",
            "source": "detections tracked by fipp",
            "topic": self.topic,
            "type": self.msgtype,
            "scans": messages,
            "detections": self.entries,
            "person_detections": self.placed,
            "tracks": int(tracks.table["id"].nunique()),
            "labels": dict(self.labels),
            "tracker": "detect.tracking (Kalman filter, RTS smoother, re-linking)",
        }


def _clean_recorded(tracks: Tracks, icfg: IngestConfig) -> tuple[Tracks, dict[str, Any] | None]:
    """Recorded tracks cleaned of a tracker's jumps and smoothed (``ingest.recorded_tracks``), or as read."""
    if icfg.recorded_tracks == "raw":
        return tracks, None
    return smooth_tracks(tracks, icfg.smoothing)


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
        "schema_version": SCHEMA_VERSION,
        "fipp_version": __version__,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "source": {
            "path": str(path.resolve()),
            "format": fmt,
            "storage": storage,
            "encoding": encoding,
            "size_bytes": _size(path),
            "sha256_16": digest,
        },
    }


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def _time_info(start_s: float, end_s: float, source: str) -> dict[str, Any]:
    return {"start_s": float(start_s), "end_s": float(end_s), "duration_s": float(end_s - start_s), "source": source}


def _tracks_info(
    tracks: Tracks, choice: TopicChoice | None, messages: int | None, frame: str, transformed: bool
) -> dict[str, Any]:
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
