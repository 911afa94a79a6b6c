"""Train the packaged 3D person classifier (``fipp_cli/detect/models/cloud_people.npz``).

Data: recordings of fipp's own simulator with static clutter (poles, bins, tables, bushes,
parked bicycles; ``fipp_cli/sim/clutter.py``) in several worlds: the four generated
scenarios, static and moving robot, LiDAR mounted at 0.6-1.8 m, 15-50 people of one body
size per world (1.55-1.95 m tall, 0.2-0.3 m radius), areas of 30 x 20 to 44 x 34 m (people
seen up to the detector's 25 m range), 15-30 objects, one seed each. Never the cylinder
world of ``tests/detect/world.py`` (the benchmark's), and never the held-out clutter world
of ``benchmarks/bench_detect.py``.

Samples (``clouds.cloud_samples``): every reported cluster of every scan, once after the
static background (what detection sees) and once without it (so that the classifier learns
clutter's shape on its own, as a moving robot meets it before the background knows it); a
cluster within 0.4 m of a true person is a person, one farther than 1 m from all clutter.

Comparison: leave-one-world-out cross-validation (never a random split: scans of one world
are near copies of each other). Today's rules give one operating point (recall, precision);
each model is read at the same recall (its out-of-fold scores pooled over the worlds) and the
one with the higher precision there is kept. Its threshold is the out-of-fold score at which
its recall equals ``max(rules' recall, TARGET_RECALL)`` (misses cost the tracker more than the
few false detections that the tracker's confirmation and the background remove). The kept kind
is fitted again on all worlds and written with its provenance (data, features, settings,
scores).

Usage: python scripts/train_cloud_detector.py [--out PATH] [--seconds 10]
Seeds are fixed: the same fipp gives the same model. A few minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fipp_cli.config import config_from_dict  # noqa: E402
from fipp_cli.config.detect import DetectConfig  # noqa: E402
from fipp_cli.detect.cloud_features import FEATURE_SET, FEATURES  # noqa: E402
from fipp_cli.detect.clouds import CLUTTER_MIN_M, PERSON_MATCH_M, cloud_samples  # noqa: E402
from fipp_cli.detect.model import from_sklearn, packaged_model_path  # noqa: E402
from fipp_cli.detect.types import CloudScan  # noqa: E402
from fipp_cli.sim.simulate import sensed_frames  # noqa: E402

#: the training worlds (one group each in the cross-validation)
#: (the simulator has one body size per world: the worlds' sizes span 1.55-1.95 m and 0.2-0.3 m)
WORLDS: list[dict[str, Any]] = [
    {"scenario": "chaotic", "motion": "static", "mount_z": 1.0, "pedestrians": 25, "clutter": 20, "seed": 11,
     "body": (1.55, 0.22), "area": (30.0, 20.0)},
    {"scenario": "single-flow", "motion": "moving", "mount_z": 0.8, "pedestrians": 30, "clutter": 25, "seed": 12,
     "body": (1.65, 0.28), "area": (40.0, 30.0)},
    {"scenario": "double-flow", "motion": "static", "mount_z": 1.4, "pedestrians": 40, "clutter": 20, "seed": 13,
     "body": (1.75, 0.25), "area": (36.0, 36.0)},
    {"scenario": "intersection", "motion": "moving", "mount_z": 1.2, "pedestrians": 20, "clutter": 30, "seed": 14,
     "body": (1.85, 0.2), "area": (44.0, 24.0)},
    {"scenario": "chaotic", "motion": "moving", "mount_z": 0.6, "pedestrians": 15, "clutter": 25, "seed": 15,
     "body": (1.95, 0.3), "area": (30.0, 30.0)},
    {"scenario": "single-flow", "motion": "static", "mount_z": 1.8, "pedestrians": 50, "clutter": 15, "seed": 16,
     "body": (1.6, 0.3), "area": (40.0, 30.0)},
    {"scenario": "double-flow", "motion": "moving", "mount_z": 0.9, "pedestrians": 35, "clutter": 20, "seed": 17,
     "body": (1.8, 0.23), "area": (36.0, 36.0)},
    {"scenario": "intersection", "motion": "static", "mount_z": 0.7, "pedestrians": 45, "clutter": 25, "seed": 18,
     "body": (1.9, 0.26), "area": (44.0, 34.0)},
]
TARGET_RECALL = 0.985
STRIDE = 3
SEED = 0
RF_SETTINGS = {"n_estimators": 60, "max_depth": 12, "min_samples_leaf": 5, "max_features": "sqrt"}
GB_SETTINGS = {"n_estimators": 100, "max_depth": 3, "learning_rate": 0.1, "subsample": 0.7}


def world_config(w: dict[str, Any], seconds: float) -> Any:
    """The simulate settings of one world."""
    return config_from_dict({"simulate": {
        "scenario": w["scenario"], "duration_s": seconds, "seed": w["seed"],
        "crowd": {"pedestrians": w["pedestrians"], "body_height_m": w["body"][0], "body_radius_m": w["body"][1],
                  "area_length_m": w["area"][0], "area_width_m": w["area"][1]},
        "robot": {"motion": w["motion"],
                                                               "mount_xyz_m": [0.05, 0.0, w["mount_z"]]},
        "clutter": {"count": w["clutter"]}}}).simulate


def world_data(w: dict[str, Any], seconds: float) -> tuple[list[CloudScan], pd.DataFrame]:
    """The scans (fixed frame) and the ground truth (t, id, x, y) of one simulated world."""
    frames, _ = sensed_frames(world_config(w, seconds))
    scans = [CloudScan(f.t, f.points, f.sensor_pose) for f in frames]
    truth = pd.DataFrame({
        "t": np.concatenate([np.full(len(f.ids), f.t) for f in frames]),
        "id": np.concatenate([f.ids for f in frames]),
        "x": np.concatenate([f.xy[:, 0] for f in frames]),
        "y": np.concatenate([f.xy[:, 1] for f in frames]),
    })
    return scans, truth


def rules_of(X: np.ndarray, cfg: DetectConfig) -> np.ndarray:
    """Today's person test (``classifier: rules``) on the feature rows (the columns it uses)."""
    c = cfg.cloud
    col = {name: X[:, i] for i, name in enumerate(FEATURES)}
    return np.asarray(
        (col["n_points"] >= c.person_min_points)
        & (col["top_m"] >= c.person_min_height_m) & (col["top_m"] <= c.person_max_height_m)
        & (col["length_m"] >= c.person_min_size_m) & (col["length_m"] <= c.person_max_size_m)
        & (col["width_m"] <= c.person_max_width_m) & (col["vertical_m"] >= c.person_min_vertical_m))


def threshold_at_recall(score: np.ndarray, y: np.ndarray, recall: float) -> float:
    """The highest threshold whose recall (score >= threshold among positives) is at least ``recall``."""
    pos = np.sort(score[y == 1])[::-1]
    k = int(np.ceil(recall * len(pos))) - 1
    return float(pos[min(max(k, 0), len(pos) - 1)])


def operating_point(pred: np.ndarray, y: np.ndarray) -> dict[str, float]:
    tp = int((pred & (y == 1)).sum())
    fp = int((pred & (y == 0)).sum())
    return {"recall": tp / max(int((y == 1).sum()), 1), "precision": tp / max(tp + fp, 1), "false_positives": fp}


def make(kind: str) -> Any:
    from sklearn.ensemble import GradientBoostingClassifier, RandomForestClassifier

    if kind == "random_forest":
        return RandomForestClassifier(**RF_SETTINGS, n_jobs=2, random_state=SEED)  # type: ignore[arg-type]
    return GradientBoostingClassifier(**GB_SETTINGS, random_state=SEED)  # type: ignore[arg-type]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=str(packaged_model_path(FEATURE_SET)), help="model file to write")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per world")
    args = ap.parse_args()
    t0 = time.perf_counter()
    cfg = DetectConfig()
    Xs, ys, gs, bs = [], [], [], []
    for g, w in enumerate(WORLDS):
        scans, truth = world_data(w, args.seconds)
        for background in (True, False):
            X, y, t = cloud_samples(scans, truth, cfg, background=background)
            # every STRIDE-th scan: consecutive scans are near copies; a longer world gives more variety
            use = np.isin(t, np.unique(t)[::STRIDE])
            X, y = X[use], y[use]
            Xs.append(X)
            ys.append(y)
            gs.append(np.full(len(y), g))
            bs.append(np.full(len(y), background))
        print(f"world {g} {w['scenario']:>12} {w['motion']:>6} sensor {w['mount_z']:.1f} m, {w['pedestrians']} people, "
              f"{w['clutter']} objects: {int(sum((yy == 1).sum() for yy in ys[-2:]))} person / "
              f"{int(sum((yy == 0).sum() for yy in ys[-2:]))} clutter samples", flush=True)
    X, y, groups, after_bg = np.concatenate(Xs), np.concatenate(ys), np.concatenate(gs), np.concatenate(bs)
    t_data = time.perf_counter() - t0
    rules = rules_of(X, cfg)
    rp = operating_point(rules, y)
    rp_bg = operating_point(rules[after_bg], y[after_bg])
    print(f"\n{len(y)} samples ({int(y.sum())} person) in {t_data:.0f} s; "
          f"leave-one-world-out over {len(WORLDS)} worlds")
    print(f"rules:             recall {rp['recall']:.3f}  precision {rp['precision']:.3f}  FP {rp['false_positives']}"
          f"   | after the background: recall {rp_bg['recall']:.3f}  precision {rp_bg['precision']:.3f}  "
          f"FP {rp_bg['false_positives']}")
    oof: dict[str, np.ndarray] = {}
    scores: dict[str, Any] = {"rules": rp, "rules_after_background": rp_bg}
    for kind in ("random_forest", "gradient_boosting"):
        s = np.zeros(len(y))
        t1 = time.perf_counter()
        for g in range(len(WORLDS)):
            test = groups == g
            est = make(kind).fit(X[~test], y[~test])
            s[test] = est.predict_proba(X[test])[:, 1]
        oof[kind] = s
        at = threshold_at_recall(s, y, rp["recall"])
        op = operating_point(s >= at, y)
        worst = min(operating_point(s[groups == g] >= at, y[groups == g])["precision"] for g in range(len(WORLDS)))
        at_bg = threshold_at_recall(s[after_bg], y[after_bg], rp_bg["recall"])
        op_bg = operating_point(s[after_bg] >= at_bg, y[after_bg])
        scores[kind] = {"at_rules_recall": {**op, "threshold": at, "worst_world_precision": worst},
                        "after_background_at_rules_recall": {**op_bg, "threshold": at_bg},
                        "cv_seconds": time.perf_counter() - t1}
        print(f"{kind:<18} at equal recall {op['recall']:.3f}: precision {op['precision']:.3f} "
              f"(worst world {worst:.3f})  FP {op['false_positives']}  threshold {at:.3f}   | after the background "
              f"at recall {op_bg['recall']:.3f}: precision {op_bg['precision']:.3f}  FP {op_bg['false_positives']}  "
              f"({scores[kind]['cv_seconds']:.0f} s)", flush=True)
    best = max(("random_forest", "gradient_boosting"), key=lambda k: scores[k]["at_rules_recall"]["precision"])
    recall = max(rp["recall"], TARGET_RECALL)
    threshold = threshold_at_recall(oof[best], y, recall)
    chosen = operating_point(oof[best] >= threshold, y)
    scores["chosen"] = {"kind": best, "threshold": threshold, **chosen}
    print(f"kept {best}; threshold {threshold:.3f} for out-of-fold recall {chosen['recall']:.3f} "
          f"(precision {chosen['precision']:.3f}, FP {chosen['false_positives']}; rules FP {rp['false_positives']})")
    est = make(best).fit(X, y)
    provenance = {
        "data": {"source": "fipp simulate with clutter (scripts/train_cloud_detector.py)", "worlds": WORLDS,
                 "seconds_per_world": args.seconds, "scan_stride": STRIDE, "samples": int(len(y)),
                 "person_samples": int(y.sum()),
                 "labels": f"person within {PERSON_MATCH_M} m of a true person, clutter beyond {CLUTTER_MIN_M} m",
                 "passes": "after the static background and without it"},
        "features": list(FEATURES),
        "settings": {"kind": best, "estimator": RF_SETTINGS if best == "random_forest" else GB_SETTINGS,
                     "seed": SEED, "target_recall": TARGET_RECALL, "cloud": cfg.cloud.__dict__},
        "scores": {"cross_validation": "leave one world out", **scores},
    }
    model = from_sklearn(est, FEATURE_SET, FEATURES, threshold, provenance)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(out)
    print(f"wrote {out} ({model.name}, {len(model.roots)} trees, {out.stat().st_size / 1e3:.0f} kB) "
          f"in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
