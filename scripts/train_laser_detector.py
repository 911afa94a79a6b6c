"""Train fipp's packaged 2D leg classifier on leg_tracker's labelled real scans, and measure it across sessions.

Data (``../shared/data/laser``, see its README): positive bags 2, 4 (session A, 2014-02-28, ``right_laser``)
and 6, 7 (session B, 2014-03-07, ``rear_laser``), each with a ``_extracted`` bag of hand-labelled legs,
and ``negative_2.bag`` (nobody there; ``/left_scan`` goes with session A, ``/rear_scan`` with B).

Cross-session measurement (the numbers docs/detection.md reports; ``bench_detect.py --real`` prints them):
a model is trained on one session (its labelled scans and its negative scanner) and the whole ingest
detector (segments, classifier, occupancy, pairing, tracking) runs on the other session's raw positive bags,
scored against their leg labels paired into people at the labelled scans only (MOTA, recall, precision at
a 0.5 m gate), and on the other negative scanner (invented people per minute: tracks lasting 1 s or more).
Then the packaged model is trained on both sessions and written to ``fipp_cli/detect/models/laser_legs.npz``
with its provenance (and a readable copy, ``laser_legs.json``).

Usage: python scripts/train_laser_detector.py [--data ../shared/data/laser] [--no-write] [--kind random_forest]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fipp_cli.config.detect import DetectConfig  # noqa: E402
from fipp_cli.detect import detect_scans, score_tracks  # noqa: E402
from fipp_cli.detect.labels import people_from_legs, read_label_topic  # noqa: E402
from fipp_cli.detect.laser_features import FEATURE_SET, FEATURES  # noqa: E402
from fipp_cli.detect.legs import track_scans  # noqa: E402
from fipp_cli.detect.model import packaged_model_path  # noqa: E402
from fipp_cli.detect.train import AUGMENT_M, Samples, fit, laser_settings, read_scans, recording_samples  # noqa: E402

#: session -> (positive bag numbers, raw scan topic of each, the negative bag's scanner of that session)
SESSIONS: dict[str, tuple[tuple[int, ...], dict[int, str], str]] = {
    "A": ((2, 4), {2: "right_scan", 4: "right_scan"}, "/left_scan"),
    "B": ((6, 7), {6: "/rear_scan", 7: "/rear_scan"}, "/rear_scan"),
}
#: s: a track lasting this long in the recording with nobody in it is an invented person
INVENTED_MIN_S = 1.0
GATE_M = 0.5


#: simulated leg worlds added to training with --with-sim (seeds apart from every test's)
SIM_SEEDS = (1001, 1002, 1003, 1004)


def sim_samples(s: Samples, cfg: DetectConfig) -> None:
    """Segments of simulated leg worlds (tests/detect/world.py, 0.25 deg, 360 deg, 15 m): within
    0.3 m of a person a leg, farther than 0.8 m not."""
    from fipp_cli.detect import laser as L
    from tests.detect.world import LegSpec, leg_world

    for seed in SIM_SEEDS:
        scans, truth = leg_world(LegSpec(people=12, seconds=6.0, motion="moving" if seed % 2 else "static",
                                         seed=seed))
        X, y, t = [], [], []
        stats = L.DetectStats()
        for scan in scans[::2]:
            b = L._beams(scan, cfg.laser, stats)
            if b is None or not len(b.idx):
                continue
            _, feats, cx, cy = L.segment_scan(b, cfg.laser)
            T = truth[np.abs(truth["t"].to_numpy() - scan.t) < 1e-6]
            d = np.hypot(cx[:, None] - T["x"].to_numpy()[None], cy[:, None] - T["y"].to_numpy()[None]).min(axis=1) \
                if len(T) else np.full(len(cx), 9.0)
            lab = np.where(d <= 0.3, 1.0, np.where(d >= 0.8, 0.0, np.nan))
            ok = np.isfinite(lab)
            X.append(feats[ok])
            y.append(lab[ok])
            t.append(np.full(int(ok.sum()), scan.t))
        s.add(np.concatenate(X), np.concatenate(y), np.concatenate(t),
              {"path": f"tests/detect/world.py leg_world seed {seed}", "sha256": None, "topic": "",
               "kind": "simulated"})


def samples_of(data: Path, sessions: list[str], cfg: DetectConfig, augment: tuple[float, ...],
               with_sim: bool = False) -> Samples:
    """Training samples of the labelled scans and the negative scanner of ``sessions``."""
    s = Samples.empty(FEATURE_SET, FEATURES)
    if with_sim:
        sim_samples(s, cfg)
    for name in sessions:
        bags, _, negative = SESSIONS[name]
        for n in bags:
            extracted = data / f"positive_{n}_extracted.bag"
            labels = read_label_topic(extracted, "/leg_cluster_positions", "/training_scan")
            recording_samples(s, extracted, labels=labels, scan_topic="/training_scan", cfg=cfg.laser,
                              augment=augment)
        recording_samples(s, data / "negative_2.bag", scan_topic=negative, cfg=cfg.laser)
    return s


def score_bag(data: Path, n: int, topic: str, cfg: DetectConfig) -> dict[str, Any]:
    """The ingest detector on raw positive bag ``n``, scored at its labelled scans."""
    bag = data / f"positive_{n}.bag"
    t0 = time.perf_counter()
    table = detect_scans(lambda: read_scans(bag, topic), cfg)
    tracks = track_scans(table, cfg)
    seconds = time.perf_counter() - t0
    labels = read_label_topic(data / f"positive_{n}_extracted.bag", "/leg_cluster_positions", "/training_scan")
    truth = people_from_legs(labels)
    at_labels = tracks[np.isin(np.round(tracks["t"].to_numpy() * 1e6), np.round(labels.stamps * 1e6))]
    sc = score_tracks(at_labels, truth, GATE_M, frames=labels.stamps)
    span = float(table.scan_times.max() - table.scan_times.min())
    return {"mota": round(sc.mota, 3), "recall": round(sc.recall, 3), "precision": round(sc.precision, 3),
            "idf1": round(sc.idf1, 3), "false_positives": sc.false_positives, "misses": sc.misses,
            "id_switches": sc.id_switches, "labelled_people": sc.truth_objects,
            "tracks": int(tracks["id"].nunique()) if len(tracks) else 0, "x_real_time": round(span / seconds, 1)}


def invented(data: Path, topic: str, cfg: DetectConfig) -> dict[str, Any]:
    """Tracks lasting ``INVENTED_MIN_S`` or more per minute in the recording with nobody in it."""
    bag = data / "negative_2.bag"
    t0 = time.perf_counter()
    table = detect_scans(lambda: read_scans(bag, topic), cfg)
    tracks = track_scans(table, cfg)
    seconds = time.perf_counter() - t0
    minutes = float(table.scan_times.max() - table.scan_times.min()) / 60
    life = tracks.groupby("id")["t"].agg(lambda t: t.max() - t.min()) if len(tracks) else np.zeros(0)
    n = int((np.asarray(life) >= INVENTED_MIN_S).sum())
    return {"invented_per_minute": round(n / minutes, 2), "invented": n, "minutes": round(minutes, 2),
            "x_real_time": round(minutes * 60 / seconds, 1)}


def cross_session(data: Path, kind: str = "random_forest", cfg: DetectConfig | None = None,
                  augment: tuple[float, ...] = AUGMENT_M, log: Any = print, with_sim: bool = False) -> dict[str, Any]:
    """Train on each session, test on the other; per bag and the worst."""
    cfg = cfg or DetectConfig()
    out: dict[str, Any] = {"bags": {}, "cv": {}}
    with tempfile.TemporaryDirectory(prefix="fipp-laser-") as tmp:
        for train, test in (("A", "B"), ("B", "A")):
            model, cv = fit(samples_of(data, [train], cfg, augment, with_sim), kind, settings=laser_settings(cfg))
            path = Path(tmp) / f"model_{train}.npz"
            model.save(path)
            use = dataclasses.replace(cfg, model_path=str(path))
            out["cv"][train] = cv.to_dict()
            bags, topics, negative = SESSIONS[test]
            for n in bags:
                r = score_bag(data, n, topics[n], use)
                out["bags"][f"positive_{n}"] = {"trained_on": train, **r}
                log(f"session {train} -> positive_{n}: MOTA {r['mota']:.3f} recall {r['recall']:.3f} "
                    f"precision {r['precision']:.3f} IDF1 {r['idf1']:.3f} FP {r['false_positives']} "
                    f"miss {r['misses']}/{r['labelled_people']} ({r['x_real_time']:.0f}x real time)")
            r = invented(data, negative, use)
            out["bags"][f"negative_2{negative}"] = {"trained_on": train, **r}
            log(f"session {train} -> negative_2 {negative}: {r['invented_per_minute']:.2f} invented people per "
                f"minute ({r['invented']} in {r['minutes']:.1f} min, {r['x_real_time']:.0f}x real time)")
    pos = [v for k, v in out["bags"].items() if k.startswith("positive")]
    neg = [v for k, v in out["bags"].items() if k.startswith("negative")]
    out["worst"] = {"mota": min(v["mota"] for v in pos), "recall": min(v["recall"] for v in pos),
                    "precision": min(v["precision"] for v in pos),
                    "invented_per_minute": max(v["invented_per_minute"] for v in neg),
                    "x_real_time": min(v["x_real_time"] for v in pos + neg)}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "laser")
    ap.add_argument("--kind", default="random_forest", choices=("random_forest", "gradient_boosting"))
    ap.add_argument("--no-write", action="store_true", help="measure only; do not replace the packaged model")
    ap.add_argument("--with-sim", action="store_true", help="add simulated leg worlds to the training samples")
    args = ap.parse_args()
    cfg = DetectConfig()
    scores = cross_session(args.data, args.kind, cfg, with_sim=args.with_sim)
    print("worst bag across sessions:", json.dumps(scores["worst"]))
    if args.no_write:
        return
    model, cv = fit(samples_of(args.data, ["A", "B"], cfg, AUGMENT_M, args.with_sim), args.kind,
                    settings=laser_settings(cfg))
    prov = {**model.provenance, "cross_session": scores,
            "data": "angusleigh/leg_tracker@e6cbb2b rosbags/training_scans_res=0.33 (BSD-3-Clause): positive_2, "
                    "positive_4, positive_6, positive_7 (labelled), negative_2 (/left_scan, /rear_scan)",
            "script": "scripts/train_laser_detector.py"}
    model = dataclasses.replace(model, provenance=prov)
    path = packaged_model_path(FEATURE_SET)
    path.parent.mkdir(parents=True, exist_ok=True)
    model.save(path)
    path.with_suffix(".json").write_text(json.dumps({**model.describe(), "provenance": prov}, indent=1) + "\n")
    print(f"wrote {path} ({model.name}, {len(model.roots)} trees, threshold {model.threshold:.3f}; "
          f"cross-validated precision {cv.precision:.3f} recall {cv.recall:.3f})")


if __name__ == "__main__":
    main()
