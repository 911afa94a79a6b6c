"""The score stage: a session's tracks against ground truth (MOTA, MOTP, IDF1, ID switches, false
positives, misses at a gate), written to ``track_scores.json``.

The truth is the recording's ground-truth track topic (``fipp simulate``'s ``/fipp/ground_truth``)
or a CSV ``t,id,x,y``; only people within the detector's range of the sensor count (nobody is
expected to track a person 60 m away). With a visibility map, only truth in cells the sensor observed in the
nearest cloud frame counts (people out of range or hidden behind others are not expected to be tracked);
without one, truth within ``detect.cloud.max_range_m`` of the sensor. Without any truth, the file says so
and nothing is scored.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import layout
from ..errors import BadInputError, FippError
from ..session import file_hash, write_json_atomic
from ..stages import StageContext, StageOutput


@dataclass(frozen=True)
class ScoreRequest:
    """What ``fipp score`` asks: a truth CSV (and its hash) or a topic; neither = the recording's
    ground-truth topic when it has one. ``required``: no truth is an error (``fipp score``) rather
    than a note (``fipp run``)."""

    truth_csv: str | None = None
    truth_hash: str | None = None
    topic: str | None = None
    required: bool = False

    @classmethod
    def make(cls, truth_csv: str | Path | None = None, topic: str | None = None,
             required: bool = False) -> ScoreRequest:
        csv = None if truth_csv is None else str(truth_csv)
        digest = file_hash(csv) if csv is not None and Path(csv).is_file() else None
        return cls(csv, digest, topic, required)


def compute(ctx: StageContext) -> StageOutput:
    """Score the session's tracks; write track_scores.json (scores, or why there are none)."""
    from . import score_tracks
    from .truth import check_unique_per_stamp, observed_truth, truth_from_csv, truth_from_recording, within_range

    request = ctx.params if isinstance(ctx.params, ScoreRequest) else ScoreRequest()
    session, cfg = ctx.session, ctx.cfg
    info = session.info
    max_range = cfg.detect.cloud.max_range_m
    doc: dict[str, Any] = {"gate_m": cfg.detect.score_gate_m, "max_range_m": max_range}
    tracks = session.read_tracks().table
    check_unique_per_stamp(tracks, layout.TRACKS, session.file(layout.TRACKS))
    t0, t1 = float(tracks["t"].min()), float(tracks["t"].max())
    try:
        if request.truth_csv is not None:
            truth, source = truth_from_csv(request.truth_csv), request.truth_csv
        else:
            truth, source = truth_from_recording(info.source.path, info.fixed_frame, request.topic,
                                                 cfg.ingest.tf_tolerance_s)
        truth = _overlapping(truth, t0, t1, source)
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
    doc.update(scored=True, truth=source, counted=counted, truth_people=int(np.unique(truth["id"]).size),
               tracks=int(tracks["id"].nunique()), **scores.to_dict())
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
