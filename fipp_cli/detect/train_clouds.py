"""Training the 3D cluster classifier from users' labelled recordings (``fipp train-detector --kind clouds``).

A recording's PointCloud2 topic is read as ingest reads it for detection (``recording._SensorTopic``:
each cloud decoded, checked at the door, placed in the fixed frame through the recording's tf; the
fixed frame is ingest's, ``ingest.fixed_frame`` or the root of the sensor's tf tree), and every
reported cluster becomes a row of ``cloud_features.FEATURES`` (``clouds.cloud_samples``): a person
when within ``PERSON_MATCH_M`` of a true person at its scan's stamp, clutter when farther than
``CLUTTER_MIN_M`` from all of them. The truth is the recording's ground-truth track topic (as
``fipp simulate`` writes ``/fipp/ground_truth``) or a CSV ``t,id,x,y`` in the fixed frame. In a
negative recording (nobody in it) every cluster of every scan is clutter.

Each recording is sampled twice, as the packaged model was (``scripts/train_cloud_detector.py``):
after the static background (what detection sees) and without it (clutter's own shape, as a moving
robot meets it before the background knows it); a cluster the background does not touch gives the
same row in both, kept once. The topic is streamed (two passes per sampling, four in all): memory
stays flat in the recording's length.

The decision threshold keeps ``CLOUD_RECALL_TARGET`` of the out-of-fold person rows, as the packaged
model's does (a person missed in a scan costs the tracker more than a clutter cluster, which the
tracker's confirmation and the background mostly remove).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..config import FippConfig
from ..config.ingest import IngestConfig
from ..errors import BadInputError, TransformError
from ..ingest.frames import TfBuffer
from ..ingest.ingest import _first_frame, _sensor_fixed_frame
from ..ingest.topics import choose_cloud
from ..recordings.base import RecordingReader
from ..recordings.messages import ODOMETRY_TYPES, TF_TYPES, is_track_type
from ..recordings.registry import open_recording
from . import train
from .cloud_features import FEATURE_SET
from .clouds import CLUTTER_MIN_M, PERSON_MATCH_M, cloud_samples, truth_stamp_index
from .model import DetectorModel
from .recording import _SensorTopic
from .truth import truth_from_csv, truth_from_recording
from .types import CloudScan

#: the share of out-of-fold person rows at or above the decision threshold (the packaged model's,
#: scripts/train_cloud_detector.py TARGET_RECALL)
CLOUD_RECALL_TARGET = 0.985


def _tf_buffer(reader: RecordingReader, path: Path, icfg: IngestConfig) -> TfBuffer:
    """The recording's tf (odometry when it has no tf) as ingest buffers it."""
    topics = reader.topics()
    tf_topics = [t.name for t in topics if t.msgtype in TF_TYPES]
    odom = [] if tf_topics else [t.name for t in topics if t.msgtype in ODOMETRY_TYPES]
    buf = TfBuffer(icfg.tf_tolerance_s, icfg.max_link_speed_mps)
    if tf_topics or odom:
        for message in reader.messages([*tf_topics, *odom]):
            try:
                if message.msgtype in TF_TYPES:
                    buf.add_tf_message(message.msg, static="static" in message.topic)
                else:
                    buf.add_odometry(message.msg)
            except TransformError as exc:
                raise TransformError(f"{message.topic}: {exc.message}", path) from None
    buf.finalize()
    return buf


class _Timed:
    """A scan source (``_SensorTopic``) that remembers the stamps of its latest pass."""

    def __init__(self, source: Callable[[], Iterator[CloudScan]]) -> None:
        self.source = source
        self.times: list[float] = []

    def __call__(self) -> Iterator[CloudScan]:
        self.times = []
        for scan in self.source():
            self.times.append(scan.t)
            yield scan


def _truth(path: Path, truth: str | None, truth_topic: str | None, fixed: str,
           icfg: IngestConfig) -> tuple[pd.DataFrame, str, str | None]:
    """(truth t, id, x, y in ``fixed``, the file read, the topic read or None for a CSV)."""
    if truth is not None:
        return truth_from_csv(truth), str(truth), None
    if truth_topic is not None:
        with open_recording(path) as reader:
            types = {t.name: t.msgtype for t in reader.topics()}
        if not is_track_type(types.get(truth_topic, "")):
            tracks = sorted(n for n, m in types.items() if is_track_type(m))
            raise BadInputError(f"--truth-topic {truth_topic} is {types.get(truth_topic, 'absent')}, not a "
                                f"people-track topic (track topics: {', '.join(tracks) or 'none'})", path)
    table, topic = truth_from_recording(path, fixed, truth_topic, icfg.tf_tolerance_s)
    return table, str(path), topic


def cloud_recording_samples(samples: train.Samples, path: str | Path, *, truth: str | None = None,
                            truth_topic: str | None = None, cloud_topic: str | None = None, negative: bool = False,
                            cfg: FippConfig) -> None:
    """Add the clusters of one recording's PointCloud2 topic (``cloud_topic``, else ingest's choice)
    to ``samples``, with a provenance entry. Positive (``negative`` False): labelled by ``truth`` (a
    CSV ``t,id,x,y`` in the fixed frame) or, when None, by the recording's ground-truth track topic
    (``truth_topic``, else the one named ``*ground_truth*``). Negative: every cluster is clutter.
    BadInputError (naming the file) when there is no cloud topic, no truth, truth at no cloud's stamp,
    or nothing to learn from."""
    from ..session import file_hash

    path = Path(path)
    icfg = cfg.ingest
    with open_recording(path) as reader:
        topics = reader.topics()
        chosen = choose_cloud(topics, cloud_topic or icfg.cloud_topic, path)
        if chosen.topic is None:
            listing = ", ".join(f"{t.name} [{t.msgtype}]" for t in topics) or "none"
            raise BadInputError("no point-cloud topic (PointCloud2, PointCloud, Livox CustomMsg) to train --kind "
                                f"clouds on; topics: {listing}", path)
        topic = chosen.topic
        buf = _tf_buffer(reader, path, icfg)
        fixed = icfg.fixed_frame or _sensor_fixed_frame(buf, _first_frame(reader, topic, path), topic, path)
        people: pd.DataFrame | None = None
        truth_file: str | None = None
        truth_read: str | None = None
        if not negative:
            people, truth_file, truth_read = _truth(path, truth, truth_topic, fixed, icfg)
        sensor = _SensorTopic("clouds", reader, topic, buf, fixed, icfg, icfg.time_source == "log", path)
        source = _Timed(sensor)
        X, y, t = cloud_samples(source, people, cfg.detect, background=True, nobody=negative, settle=sensor.settle)
        scans = np.asarray(source.times, np.float64)
        if not len(scans):
            raise BadInputError(f"{topic}: no usable point cloud ({sum(sensor.drops.values())} damaged messages)", path)
        labelled = len(scans)
        if people is not None:
            stamps = np.unique(people["t"].to_numpy(np.float64))
            labelled = int((truth_stamp_index(scans, stamps) >= 0).sum())
            if labelled == 0:
                raise BadInputError(
                    f"the {len(stamps)} truth stamps ({stamps[0]:.3f}-{stamps[-1]:.3f} s) match none of the "
                    f"{len(scans)} cloud stamps of {topic} ({scans.min():.3f}-{scans.max():.3f} s, within half "
                    "the scan spacing): truth on another clock?", truth_file)
        X2, y2, t2 = cloud_samples(source, people, cfg.detect, background=False, nobody=negative)
    rows = np.unique(np.c_[np.r_[t, t2], np.r_[y, y2], np.r_[X, X2]], axis=0)  # a row of both passes once
    t_all, y_all, X_all = rows[:, 0], rows[:, 1].astype(np.int64), rows[:, 2:]
    if negative and not len(y_all):
        raise BadInputError(f"{topic}: a negative recording whose {len(scans)} clouds hold no cluster to learn from",
                            path)
    if not negative and not (y_all == 1).any():
        raise BadInputError(
            f"none of the reported clusters of {topic} lies within {PERSON_MATCH_M:g} m of a true person in its "
            f"{labelled} labelled scans (truth in another frame than '{fixed}'?)", truth_file or path)
    source_entry: dict[str, Any] = {
        "path": str(path), "sha256": file_hash(path) if path.is_file() else None, "topic": topic,
        "kind": "negative" if negative else "positive", "fixed_frame": fixed, "scans": len(scans),
        "labelled_scans": labelled, "after_background": len(y), "without_background_only": len(y_all) - len(y),
    }
    if not negative:
        source_entry.update({"truth": truth_file, "truth_topic": truth_read})
    samples.add(X_all, y_all, t_all, source_entry)


def cloud_settings(cfg: FippConfig) -> dict[str, Any]:
    """The settings a 3D model's samples depend on (recorded in its provenance)."""
    return {"feature_set": FEATURE_SET, "cloud": dataclasses.asdict(cfg.detect.cloud),
            "person_match_m": PERSON_MATCH_M, "clutter_min_m": CLUTTER_MIN_M,
            "passes": "after the static background and without it", "recall_target": CLOUD_RECALL_TARGET}


def fit_clouds(samples: train.Samples, kind: str = "random_forest", threshold: float | None = None, folds: int = 5,
               seed: int = 0, settings: dict[str, Any] | None = None,
               progress: Callable[[int], None] | None = None) -> tuple[DetectorModel, train.CrossValidation]:
    """``train.fit`` with the 3D threshold rule: the out-of-fold score that keeps
    ``CLOUD_RECALL_TARGET`` of the persons, unless given."""
    model, cv = train.fit(samples, kind, threshold, folds, seed, settings, progress, CLOUD_RECALL_TARGET)
    prov = {**model.provenance, "trained_with": "fipp train-detector --kind clouds"}
    return dataclasses.replace(model, provenance=prov), cv
