"""Training a detector from labelled recordings (``fipp train-detector``): samples, cross-validation, fit.

2D laser scans (feature set ``laser-segment/2``): every scan of a positive recording that has labels
(leg positions in the laser's frame: a ``geometry_msgs/PoseArray`` label topic as leg_tracker
records them, or a CSV ``t,x,y``) is split into segments as the detector splits it; the segment
nearest each label, within ``pos_m``, is a leg; segments farther than ``neg_m`` from every label are
not (the ones in between are left out: a leg split in two, or an unlabelled neighbour). Every
segment of a negative recording (nobody in it) is not a leg.

The classifier is a scikit-learn random forest (or gradient boosting), cross-validated on blocks of
``block_s`` seconds of each recording (stratified, grouped: no block is split between training and
test, since neighbouring scans are nearly copies); the decision threshold is the out-of-fold score
at which ``RECALL_TARGET`` of the (recorded, not augmented) positives score at least it, unless given:
the tracker needs both legs often (a track of single legs is dropped as clutter), and a threshold of
the best F1 (0.82 on session A) lost the person for clutter pairs (docs/detection.md). The model
is then fitted on all samples and stored as arrays (``detect/model.py``), with its provenance: the
recordings (and their sha256), the counts, the settings and the cross-validated scores.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config.detect import DEFAULT_CONFIG, DetectConfig, LaserDetectConfig
from ..errors import BadInputError
from ..recordings.messages import LASERSCAN_TYPES, stamp_ns
from ..recordings.registry import open_recording
from .laser import _beams, scan_fault, segment_scan
from .laser_features import FEATURE_SET, FEATURES, segment_features
from .model import DetectorModel, from_sklearn
from .types import DetectStats, LaserScan2D

KINDS = ("random_forest", "gradient_boosting")
#: m: the segment nearest a label within this is that leg (leg_tracker's labels are segment centroids)
POS_M = 0.15
#: m: segments of a labelled scan farther than this from every label are not legs
NEG_M = 0.5
#: s: cross-validation keeps blocks of this length together
BLOCK_S = 5.0
#: m: each labelled leg is also trained on as seen this much farther away (``farther_leg``): the labelled
#: legs of one session lie within 3-6 m, and a model of them missed every farther leg of the other
#: session (docs/detection.md, "2D: how the classifier was chosen")
AUGMENT_M: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)
#: the share of out-of-fold positives at or above the decision threshold (chosen on session A -> B,
#: docs/detection.md)
RECALL_TARGET = 0.8


@dataclass
class Samples:
    """Feature rows ``X`` with labels ``y`` (1 leg / person, 0 not), each row's recording
    (``group``, an index into ``sources``) and stamp ``t``; ``made`` marks rows made by augmentation
    (trained on, never scored)."""

    feature_set: str
    features: tuple[str, ...]
    X: np.ndarray
    y: np.ndarray
    group: np.ndarray
    t: np.ndarray
    made: np.ndarray
    sources: list[dict[str, Any]] = field(default_factory=list)

    @classmethod
    def empty(cls, feature_set: str, features: Sequence[str]) -> Samples:
        return cls(feature_set, tuple(features), np.zeros((0, len(features))), np.zeros(0, np.int64),
                   np.zeros(0, np.int64), np.zeros(0), np.zeros(0, bool))

    def add(self, X: np.ndarray, y: np.ndarray, t: np.ndarray, source: dict[str, Any],
            made: np.ndarray | None = None) -> None:
        """Append one recording's rows."""
        made = np.zeros(len(y), bool) if made is None else made
        self.X = np.r_[self.X, X]
        self.y = np.r_[self.y, y.astype(np.int64)]
        self.group = np.r_[self.group, np.full(len(y), len(self.sources), np.int64)]
        self.t = np.r_[self.t, t]
        self.made = np.r_[self.made, made]
        self.sources.append({**source, "positives": int(y[~made].sum()), "negatives": int((y[~made] == 0).sum()),
                             "made_positives": int(y[made].sum())})


def farther_leg(pts: np.ndarray, dr: float, increment: float, feats: np.ndarray,
                max_range_m: float) -> np.ndarray | None:
    """The features of a leg's segment (points ``pts`` relative to the sensor, in beam order) as the
    scanner would see it ``dr`` metres farther away: the points moved out along the centroid's
    bearing, then sampled again at the scanner's beam spacing (fewer beams). The jumps to the
    neighbours stay the recorded ones. None when it would lie beyond ``max_range_m`` or get fewer
    than 3 beams."""
    c = pts.mean(axis=0)
    r = float(np.hypot(*c))
    if r <= 0 or r + dr > max_range_m:
        return None
    moved = pts + dr * c / r
    ang = np.unwrap(np.arctan2(moved[:, 1], moved[:, 0]))
    rng = np.hypot(moved[:, 0], moved[:, 1])
    order = np.argsort(ang)
    ang, rng = ang[order], rng[order]
    beams = np.arange(np.ceil(ang[0] / increment), np.floor(ang[-1] / increment) + 1)
    if len(beams) < 3:
        return None
    a = beams * increment
    rr = np.interp(a, ang, rng)
    xy = np.c_[rr * np.cos(a), rr * np.sin(a)]
    out: np.ndarray = segment_features(xy, rr, np.zeros(len(rr), np.int64), 1, beams.astype(np.int64))[0]
    jumps = [FEATURES.index("jump_prev"), FEATURES.index("jump_next")]
    out[jumps] = feats[jumps]
    return out


def scan_samples(scans: Iterable[LaserScan2D], legs: Sequence[np.ndarray] | None, cfg: LaserDetectConfig,
                 pos_m: float = POS_M, neg_m: float = NEG_M,
                 augment: Sequence[float] = ()) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Feature rows, labels and stamps of the segments of ``scans``. ``legs``: per scan the labelled
    legs (k, 2) in the scan's frame, or None for a recording with nobody in it. ``augment``: each
    labelled leg is also added as seen that many metres farther (``farther_leg``); the last array
    marks those rows."""
    Xs, ys, ts, ms = [], [], [], []
    stats = DetectStats()
    for i, scan in enumerate(scans):
        b = _beams(scan, cfg, stats)
        if b is None or len(b.idx) == 0:
            continue
        seg, feats, cx, cy = segment_scan(b, cfg)
        k = len(feats)
        if legs is None:
            y = np.zeros(k)
        else:
            L = np.asarray(legs[i], dtype=np.float64).reshape(-1, 2)
            y = np.zeros(k)
            if len(L):
                d = np.hypot(cx[:, None] - L[None, :, 0], cy[:, None] - L[None, :, 1])  # (k, labels)
                near = d.min(axis=1)
                y = np.where(near >= neg_m, 0.0, np.nan)
                best = d.argmin(axis=0)  # each label's nearest segment
                hit = d[best, np.arange(len(L))] <= pos_m
                y[best[hit]] = 1.0
        keep = np.isfinite(y)
        Xs.append(feats[keep])
        ys.append(y[keep])
        ts.append(np.full(int(keep.sum()), b.t))
        ms.append(np.zeros(int(keep.sum()), bool))
        if augment and legs is not None:
            rel = b.xy - np.asarray(b.sxy)
            for j in np.flatnonzero(y == 1):  # a loop over labelled legs (training only)
                pts = rel[seg == j]
                for dr in augment:
                    f = farther_leg(pts, dr, scan.angle_increment, feats[j], cfg.max_range_m)
                    if f is not None:
                        Xs.append(f[None])
                        ys.append(np.ones(1))
                        ts.append(np.full(1, b.t))
                        ms.append(np.ones(1, bool))
    if not Xs:
        return np.zeros((0, len(FEATURES))), np.zeros(0), np.zeros(0), np.zeros(0, bool)
    return np.concatenate(Xs), np.concatenate(ys), np.concatenate(ts), np.concatenate(ms)


def _scan_topic(types: dict[str, str], topic: str | None, path: Path) -> list[str]:
    """The LaserScan topics to read: ``topic`` (checked), else every LaserScan topic."""
    scans = sorted(n for n, m in types.items() if m in LASERSCAN_TYPES)
    if topic is not None:
        if types.get(topic) not in LASERSCAN_TYPES:
            raise BadInputError(f"scan topic {topic} is {types.get(topic, 'absent')}, not a sensor_msgs/msg/LaserScan",
                                path)
        return [topic]
    if not scans:
        raise BadInputError("no sensor_msgs/msg/LaserScan topic to train on", path)
    return scans


def read_scans(path: str | Path, topic: str) -> Iterable[LaserScan2D]:
    """The scans of ``topic`` in the laser's own frame (sensor at the origin), streamed; scans whose
    geometry disagrees with itself (``laser.scan_fault``) are skipped."""
    with open_recording(Path(path)) as reader:
        for m in reader.messages([topic]):
            s = m.msg
            ranges = np.asarray(s.ranges, dtype=np.float64)
            if scan_fault(float(s.angle_min), float(s.angle_max), float(s.angle_increment), int(ranges.size),
                          float(s.range_min), float(s.range_max)) is not None:
                continue
            yield LaserScan2D(stamp_ns(s.header) / 1e9, float(s.angle_min), float(s.angle_increment), ranges,
                              float(s.range_min), float(s.range_max), (0.0, 0.0, 0.0))


def recording_samples(samples: Samples, path: str | Path, *, labels: Any = None, scan_topic: str | None = None,
                      cfg: LaserDetectConfig = DEFAULT_CONFIG.laser, pos_m: float = POS_M,
                      neg_m: float = NEG_M, augment: Sequence[float] = AUGMENT_M) -> None:
    """Add the segments of one recording: positive when ``labels`` (a ``labels.LegLabels``) are
    given (only its labelled scans), negative otherwise (every scan of every LaserScan topic)."""
    from ..session import file_hash
    from .labels import label_scan_indices

    path = Path(path)
    with open_recording(path) as reader:
        types = {t.name: t.msgtype for t in reader.topics()}
    digest = file_hash(path) if path.is_file() else None
    if labels is None:
        for topic in _scan_topic(types, scan_topic, path):
            X, y, t, _ = scan_samples(read_scans(path, topic), None, cfg, pos_m, neg_m)
            samples.add(X, y, t, {"path": str(path), "sha256": digest, "topic": topic, "kind": "negative"})
        return
    topics = _scan_topic(types, scan_topic, path)
    if len(topics) != 1:
        raise BadInputError(f"{len(topics)} LaserScan topics ({', '.join(topics)}): say which one the labels are of "
                            "with --scan-topic", path)
    topic = topics[0]
    stamps = np.asarray([s.t for s in read_scans(path, topic)])
    which = label_scan_indices(labels.stamps, stamps, source=labels.source)
    per_scan: dict[int, np.ndarray] = {int(i): np.zeros((0, 2)) for i in which}
    lt = labels.legs["t"].to_numpy(np.float64)
    lxy = labels.legs[["x", "y"]].to_numpy(np.float64)
    leg_scan = which[np.searchsorted(labels.stamps, lt).clip(0, len(labels.stamps) - 1)]
    for i in per_scan:  # a loop over labelled scans (hundreds), not points
        per_scan[i] = lxy[leg_scan == i]
    labelled = (s for j, s in enumerate(read_scans(path, topic)) if j in per_scan)
    legs = [per_scan[j] for j in sorted(per_scan)]
    X, y, t, made = scan_samples(labelled, legs, cfg, pos_m, neg_m, augment)
    samples.add(X, y, t, {"path": str(path), "sha256": digest, "topic": topic, "kind": "positive",
                          "labels": labels.source, "label_topic": labels.topic, "labelled_scans": len(per_scan)},
                made)


@dataclass(frozen=True)
class CrossValidation:
    """Out-of-fold scores of the samples (``folds`` folds over blocks) at the chosen threshold."""

    folds: int
    threshold: float
    precision: float
    recall: float
    f1: float
    average_precision: float
    positives: int
    negatives: int

    def to_dict(self) -> dict[str, Any]:
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in asdict(self).items()}


def estimator(kind: str, seed: int = 0) -> Any:
    """The scikit-learn classifier of ``kind`` with fipp's settings (see docs/detection.md)."""
    from sklearn.ensemble import GradientBoostingClassifier, RandomForestClassifier

    if kind == "random_forest":
        return RandomForestClassifier(n_estimators=100, min_samples_leaf=3, max_depth=16,
                                      class_weight="balanced_subsample", n_jobs=-1, random_state=seed)
    if kind == "gradient_boosting":
        return GradientBoostingClassifier(n_estimators=150, max_depth=3, learning_rate=0.1, subsample=0.8,
                                          random_state=seed)
    raise ValueError(f"kind must be one of {', '.join(KINDS)}")


def _blocks(samples: Samples, block_s: float) -> np.ndarray:
    """A group id per row: its recording and its block of ``block_s`` seconds."""
    ids = np.zeros(len(samples.y), np.int64)
    for g in np.unique(samples.group):  # a loop over recordings
        m = samples.group == g
        t = samples.t[m]
        ids[m] = g * 1_000_000 + np.floor((t - t.min()) / block_s).astype(np.int64)
    return ids


def cross_validate(samples: Samples, kind: str = "random_forest", folds: int = 5, block_s: float = BLOCK_S,
                   threshold: float | None = None, seed: int = 0,
                   progress: Callable[[int], None] | None = None,
                   recall_target: float = RECALL_TARGET) -> tuple[CrossValidation, np.ndarray]:
    """Out-of-fold scores over blocks, and the scores at ``threshold`` (None: at ``recall_target``)."""
    from sklearn.metrics import average_precision_score
    from sklearn.model_selection import StratifiedGroupKFold

    y = samples.y
    check_samples(samples)
    groups = _blocks(samples, block_s)
    n_pos_groups, n_neg_groups = len(np.unique(groups[y == 1])), len(np.unique(groups[y == 0]))
    if min(n_pos_groups, n_neg_groups) < 2:
        raise BadInputError(f"the positive samples lie in {n_pos_groups} and the negative ones in {n_neg_groups} "
                            f"block(s) of {block_s:g} s: cross-validation needs at least 2 of each (give recordings "
                            f"longer than {block_s:g} s, or more of them)")
    k = max(2, min(folds, n_pos_groups, n_neg_groups))
    oof = np.zeros(len(y))
    for i, (tr, te) in enumerate(StratifiedGroupKFold(k, shuffle=True, random_state=seed).split(samples.X, y, groups)):
        est = estimator(kind, seed).fit(samples.X[tr], y[tr])
        oof[te] = est.predict_proba(samples.X[te])[:, 1]
        if progress is not None:
            progress(i + 1)
    real = ~samples.made  # made rows are trained on, never scored
    thr = recall_threshold(y[real], oof[real], recall_target) if threshold is None else threshold
    cv = _scores_at(y[real], oof[real], thr, k, float(average_precision_score(y[real], oof[real])))
    return cv, oof


def _scores_at(y: np.ndarray, p: np.ndarray, thr: float, folds: int, ap: float) -> CrossValidation:
    pred = p >= thr
    tp = int((pred & (y == 1)).sum())
    precision = tp / max(int(pred.sum()), 1)
    recall = tp / max(int((y == 1).sum()), 1)
    f1 = 2 * precision * recall / max(precision + recall, 1e-12)
    return CrossValidation(folds, float(thr), precision, recall, f1, ap, int((y == 1).sum()), int((y == 0).sum()))


def recall_threshold(y: np.ndarray, p: np.ndarray, recall: float) -> float:
    """The highest score threshold that keeps at least ``recall`` of the positives, in [0.05, 0.95]."""
    pos = np.sort(p[y == 1])[::-1]
    if not len(pos):
        return 0.5
    k = min(len(pos) - 1, max(0, int(np.ceil(recall * len(pos))) - 1))
    return float(np.clip(pos[k], 0.05, 0.95))


def check_samples(samples: Samples) -> None:
    """Refuse training without both kinds of samples, naming what is missing."""
    pos, neg = int((samples.y == 1).sum()), int((samples.y == 0).sum())
    if pos < 10 or neg < 10:
        raise BadInputError(f"{pos} positive and {neg} negative samples: training needs at least 10 of each (give "
                            "labelled recordings with people and recordings with nobody)")


def fit(samples: Samples, kind: str = "random_forest", threshold: float | None = None, folds: int = 5,
        seed: int = 0, settings: dict[str, Any] | None = None,
        progress: Callable[[int], None] | None = None,
        recall_target: float = RECALL_TARGET) -> tuple[DetectorModel, CrossValidation]:
    """Cross-validate, then fit on every sample; the model carries its provenance."""
    cv, _ = cross_validate(samples, kind, folds, threshold=threshold, seed=seed, progress=progress,
                           recall_target=recall_target)
    est = estimator(kind, seed).fit(samples.X, samples.y)
    provenance = {
        "trained_with": "fipp train-detector",
        "recordings": samples.sources,
        "samples": {"positives": cv.positives, "negatives": cv.negatives},
        "estimator": {"kind": kind, **{k: v for k, v in est.get_params().items()
                                      if isinstance(v, (int, float, str, bool)) or v is None}},
        "cross_validation": {**cv.to_dict(), "block_s": BLOCK_S},
        "threshold": {"value": cv.threshold, "chosen": "given" if threshold is not None else
                      f"out-of-fold recall {recall_target}"},
        "settings": settings or {},
    }
    return from_sklearn(est, samples.feature_set, samples.features, cv.threshold, provenance), cv


def laser_settings(cfg: DetectConfig) -> dict[str, Any]:
    """The settings a 2D model's samples depend on (recorded in its provenance)."""
    c = cfg.laser
    return {"segment_dist_m": c.segment_dist_m, "max_range_m": c.max_range_m, "pos_m": POS_M, "neg_m": NEG_M,
            "feature_set": FEATURE_SET, "augment_m": list(AUGMENT_M), "recall_target": RECALL_TARGET}
