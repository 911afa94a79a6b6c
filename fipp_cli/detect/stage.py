"""The score stage: a session's tracks against ground truth (MOTA, MOTP, IDF1, ID switches, false
positives, misses at a gate), written to ``track_scores.json``.

The truth is the recording's ground-truth track topic (``fipp simulate``'s ``/fipp/ground_truth``)
or a CSV ``t,id,x,y``; only people within the detector's range of the sensor count (nobody is
expected to track a person 60 m away). Leg labels (a recording's PoseArray label topic, as
leg_tracker records them, or a CSV ``t,x,y``) are paired into people and counted only at the
labelled scans (``_score_labels``). With a visibility map, only truth in cells the sensor observed in the
nearest cloud frame counts (people out of range or hidden behind others are not expected to be tracked);
without one, truth within ``detect.cloud.max_range_m`` of the sensor. Without any truth, the file says so
and nothing is scored.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import layout
from ..errors import BadInputError, FippError
from ..session import file_hash, write_json_atomic
from ..stages import StageContext, StageOutput
from .labels import LegLabels


@dataclass(frozen=True)
class ScoreRequest:
    """What ``fipp score`` asks: a truth file (a CSV or a recording, and its hash) or a topic;
    neither = the recording's ground-truth topic when it has one. ``required``: no truth is an
    error (``fipp score``) rather than a note (``fipp run``)."""

    truth: str | None = None
    truth_hash: str | None = None
    topic: str | None = None
    required: bool = False

    @classmethod
    def make(cls, truth: str | Path | None = None, topic: str | None = None,
             required: bool = False) -> ScoreRequest:
        path = None if truth is None else str(truth)
        return cls(path, None if path is None else _content_hash(Path(path)), topic, required)


def _content_hash(path: Path) -> str | None:
    """The hash of a file, or of a folder's files (a ROS2 bag); None when it is neither."""
    if path.is_file():
        return file_hash(path)
    if path.is_dir():
        parts = [f"{f.relative_to(path)}:{file_hash(f)}" for f in sorted(path.rglob("*")) if f.is_file()]
        return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]
    return None


def compute(ctx: StageContext) -> StageOutput:
    """Score the session's tracks; write track_scores.json (scores, or why there are none)."""
    from . import score_tracks
    from .truth import check_unique_per_stamp, observed_truth, read_truth, within_range

    request = ctx.params if isinstance(ctx.params, ScoreRequest) else ScoreRequest()
    session, cfg = ctx.session, ctx.cfg
    info = session.info
    max_range = cfg.detect.cloud.max_range_m
    doc: dict[str, Any] = {"gate_m": cfg.detect.score_gate_m, "max_range_m": max_range}
    tracks = session.read_tracks().table
    check_unique_per_stamp(tracks, layout.TRACKS, session.file(layout.TRACKS))
    t0, t1 = float(tracks["t"].min()), float(tracks["t"].max())
    try:
        found = read_truth(request.truth, info.source.path, info.fixed_frame, request.topic,
                           cfg.ingest.tf_tolerance_s)
        if found.labels is not None:
            return _score_labels(ctx, found.labels, tracks, doc)
        assert found.people is not None
        source = request.truth if request.truth is not None else found.topic or found.source
        truth = _overlapping(found.people, t0, t1, source)
        visibility = session.read_visibility()
        if visibility is not None:
            truth, counted = observed_truth(truth, visibility), "in cells the sensor observed"
        else:
            truth, counted = (within_range(truth, session.read_poses(), max_range),
                              f"within {max_range:g} m of the sensor")
        if not len(truth):
            raise BadInputError(f"no truth position {counted} during the tracks: nothing to score against", source)
    except FippError as exc:
        if request.required:  # fipp score asked for scores; fipp run only notes there are none
            raise
        doc.update(scored=False, why=exc.message)
        write_json_atomic(session.file(layout.TRACK_SCORES), doc)
        return StageOutput((layout.TRACK_SCORES,), {"scored": False, "why": exc.message})
    scores = score_tracks(tracks, truth, cfg.detect.score_gate_m)
    doc.update(scored=True, truth_kind="tracks", truth=source, counted=counted,
               truth_people=int(np.unique(truth["id"]).size), tracks=int(tracks["id"].nunique()), **scores.to_dict())
    write_json_atomic(session.file(layout.TRACK_SCORES), doc)
    return StageOutput((layout.TRACK_SCORES,), doc, scores)


def _overlapping(truth: pd.DataFrame, t0: float, t1: float, source: str) -> pd.DataFrame:
    """The truth rows within the tracks' time span; refused when none is, saying both spans (a truth
    timed from 0 against a recording's clock is the usual cause)."""
    t = truth["t"].to_numpy(np.float64)
    inside = (t >= t0 - 1e-6) & (t <= t1 + 1e-6)
    if inside.any():
        return truth[inside].reset_index(drop=True)
    a, b = float(t.min()), float(t.max())
    hint = (f"; the truth looks relative to the start: its times must be on the recording's clock (add {t0:.3f} s)"
            if a >= -1e-6 and b <= t1 - t0 + 1e-6 and t0 > 1.0 else "; its times must be on the recording's clock")
    raise BadInputError(f"no truth row within the tracks' time span {t0:.3f}-{t1:.3f} s (the truth spans "
                        f"{a:.3f}-{b:.3f} s){hint}", source)


def _session_scan_stamps(ctx: StageContext, tracks: pd.DataFrame) -> tuple[np.ndarray, str]:
    """The stamps (s) of every scan (or track message) the session's people came from: read from the
    recording's sensor topic (the session does not keep them), else the tracks' own stamps."""
    from ..recordings.messages import stamp_ns
    from ..recordings.registry import open_recording

    info = ctx.session.info
    topic = (info.detection or {}).get("topic") or info.tracks.topic
    use_log = ctx.cfg.ingest.time_source == "log"
    if isinstance(topic, str) and topic:
        try:
            with open_recording(info.source.path) as reader:
                if topic in {t.name for t in reader.topics()}:
                    ns = [m.log_ns if use_log else stamp_ns(m.msg.header) for m in reader.messages([topic])]
                    if ns:
                        return np.unique(np.asarray(ns, dtype=np.int64)) / 1e9, f"{topic} of {info.source.path}"
        except FippError:
            pass  # the recording moved or is a table: the tracks' stamps are what is left
    return np.unique(tracks["t"].to_numpy(np.float64)), "the tracks' stamps (the recording's scans not readable)"


def _score_labels(ctx: StageContext, labels: LegLabels, tracks: pd.DataFrame, doc: dict[str, Any]) -> StageOutput:
    """Tracks against leg labels, counted only at the labelled scans: each label is matched to a scan of
    the session (none: BadInputError), placed in the fixed frame, paired into people; track rows at
    unlabelled scans are left out, and a scan labelled with nobody counts its tracks as false positives."""
    from . import score_tracks
    from .labels import LINK_GATE_M, LINK_MAX_GAP_S, PAIR_MAX_M, label_scan_indices, people_from_legs
    from .truth import place_labels

    session, cfg, info = ctx.session, ctx.cfg, ctx.session.info
    scans, scans_from = _session_scan_stamps(ctx, tracks)
    what = f"{labels.topic} of {labels.source}" if labels.topic else labels.source
    idx = label_scan_indices(labels.stamps, scans, source=what)
    legs = labels.legs
    leg_idx = label_scan_indices(legs["t"].to_numpy(np.float64), scans, source=what)
    labels = replace(labels, stamps=np.unique(scans[idx]), legs=legs.assign(t=scans[leg_idx]))
    labels = place_labels(labels, info.fixed_frame, [labels.source, info.source.path], cfg.ingest.tf_tolerance_s)
    truth = people_from_legs(labels, PAIR_MAX_M, LINK_GATE_M, LINK_MAX_GAP_S)
    key = np.round(tracks["t"].to_numpy(np.float64) * 1e6).astype(np.int64)
    at = np.isin(key, np.round(labels.stamps * 1e6).astype(np.int64))
    counted_tracks = tracks[at].reset_index(drop=True)
    scores = score_tracks(counted_tracks, truth, cfg.detect.score_gate_m, frames=labels.stamps)
    empty = int(len(labels.stamps) - np.unique(labels.legs["t"].to_numpy()).size)
    doc.update(scored=True, truth_kind="labels", truth=what, label_topic=labels.topic or None,
               counted=f"at {len(labels.stamps)} labelled scans", labelled_scans=int(len(labels.stamps)),
               labelled_scans_empty=empty, labelled_legs=int(len(labels.legs)), scans=int(len(scans)),
               scan_stamps=scans_from, track_rows_left_out=int((~at).sum()),
               pairing={"pair_max_m": PAIR_MAX_M, "link_gate_m": LINK_GATE_M, "link_max_gap_s": LINK_MAX_GAP_S},
               truth_people=int(np.unique(truth["id"]).size), tracks=int(counted_tracks["id"].nunique()),
               **scores.to_dict())
    write_json_atomic(session.file(layout.TRACK_SCORES), doc)
    return StageOutput((layout.TRACK_SCORES,), doc, scores)
