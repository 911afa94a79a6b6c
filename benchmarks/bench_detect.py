"""People detection + tracking from simulated VLP-16 clouds: quality and speed.

The world is the independent cylinder world of ``tests/detect/world.py`` (not fipp's
simulator): a 10 Hz VLP-16 (16 rings, 0.2 deg azimuth, ~28k points per scan after
dropouts and sky), 15-50 people, pillars and a bin, static and moving sensor, varied
sensor height and an unknown mount tilt, flat or sloped ground. Seeds 101.. are not the
seeds the thresholds were chosen on (1, 2, 3).

For each setting the scans are cast first (not timed), then ``detect_clouds`` (both
passes) + ``track`` are timed and scored with ``score_tracks``. ``x_real_time`` is
recording seconds per wall-clock second of detection + tracking.

Also measured (``--clustering``, on by default): the grid connected-components
clustering (``scipy.ndimage.label``) against open3d's DBSCAN on the same points, time
per scan and the resulting tracking scores.

Last line: one JSON object with the worst case over the settings:
``{"mota", "idf1", "motp_m", "x_real_time", "x_real_time_detect"}``: ``x_real_time`` is the
whole ingest stage (``--ingest``, on by default: fipp-simulated raw recordings read, decoded,
placed through tf, visibility, detection and tracking, written), ``x_real_time_detect`` detection
and tracking alone on the cylinder world.
Also (``--clutter``, on by default): a fipp-simulated world with static clutter (poles, bins,
tables, bushes, parked bicycles) that is not one of the classifier's training worlds, static and
moving robot: MOTA and false tracks per minute (tracks of 1 s or more that stay farther than
0.5 m from every true person in most of their rows) with ``classifier: rules`` and ``model``,
and the per-scan cost of the features + model against the clustering.

``--real``: instead of the simulated worlds, the 2D detector on real scans (leg_tracker's labelled
Hokuyo recordings in ``../shared/data/laser``, or ``--data DIR``), across sessions: trained on one
session, run on the other's raw bags (``scripts/train_laser_detector.cross_session``); per bag MOTA,
recall, precision at a 0.5 m gate at the labelled scans, invented people per minute in the recording
with nobody in it; last line the worst bag: ``{"mota", "recall", "precision", "invented_per_minute",
"x_real_time"}``.

Usage: python benchmarks/bench_detect.py [--seconds 30] [--no-clustering] [--no-ingest] [--no-clutter]
       python benchmarks/bench_detect.py --real [--data ../shared/data/laser]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fipp_cli.config.detect import DetectConfig  # noqa: E402
from fipp_cli.detect import clouds as clouds_mod  # noqa: E402
from fipp_cli.detect import detect_clouds, score_tracks, track  # noqa: E402
from tests.detect.world import WorldSpec, clouds, make_world  # noqa: E402

SETTINGS = [
    {"name": "static-15", "motion": "static", "people": 15, "sensor_height": 0.9, "tilt_deg": (0.0, 0.0),
     "slope": (0.0, 0.0), "seed": 101},
    {"name": "static-50", "motion": "static", "people": 50, "sensor_height": 1.2, "tilt_deg": (2.0, -1.5),
     "slope": (0.02, 0.0), "seed": 102},
    {"name": "moving-15", "motion": "moving", "people": 15, "sensor_height": 0.6, "tilt_deg": (-1.0, 3.0),
     "slope": (0.0, 0.02), "seed": 103},
    {"name": "moving-50", "motion": "moving", "people": 50, "sensor_height": 0.9, "tilt_deg": (2.5, 2.0),
     "slope": (-0.02, 0.01), "seed": 104},
]


def dbscan_cluster(xy: np.ndarray, cell_m: float) -> tuple[np.ndarray, int]:
    """open3d DBSCAN on the same 2D points (z = 0); eps = 1.5 raster cells, like the
    reach of 8-connected cells."""
    import open3d as o3d

    if len(xy) == 0:
        return np.zeros(0, np.int64), 0
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.c_[xy, np.zeros(len(xy))]))
    lab = np.asarray(pc.cluster_dbscan(eps=1.5 * cell_m, min_points=1))
    return lab.astype(np.int64), int(lab.max() + 1) if len(lab) else 0


def run(scans, truth, seconds: float, cfg: DetectConfig) -> dict:
    t0 = time.perf_counter()
    det = detect_clouds(lambda: iter(scans), cfg)
    t1 = time.perf_counter()
    tracks = track(det, cfg)
    t2 = time.perf_counter()
    s = score_tracks(tracks, truth)
    return {"mota": s.mota, "idf1": s.idf1, "motp_m": s.motp_m, "id_switches": s.id_switches,
            "false_positives": s.false_positives, "misses": s.misses, "truth_objects": s.truth_objects,
            "detect_ms_per_scan": 1e3 * (t1 - t0) / len(scans),
            "track_ms_per_scan": 1e3 * (t2 - t1) / len(scans),
            "x_real_time": seconds / (t2 - t0)}


def ingest_run(motion: str, people: int, seconds: float, seed: int, tmp: Path) -> dict[str, float]:
    """The whole ingest stage on a raw recording from fipp's own simulator (VLP-16, 0.2 deg, every scan
    at 10 Hz, no tracker output): reading, decoding, tf, visibility, both detection passes, tracking,
    writing. Scored by the score stage (truth in observed cells)."""
    from fipp_cli.config import config_from_dict
    from fipp_cli.detect.stage import ScoreRequest
    from fipp_cli.pipeline import run_stages
    from fipp_cli.sim.simulate import simulate

    rec = tmp / f"raw-{motion}-{people}.mcap"
    sim = config_from_dict({"simulate": {"format": "mcap", "duration_s": seconds, "seed": seed,
                                         "crowd": {"pedestrians": people}, "robot": {"motion": motion},
                                         "tracker": {"output": False}}})
    res = simulate(sim.simulate, rec)
    cfg = config_from_dict({})
    t0 = time.perf_counter()
    out = run_stages(rec, cfg, until="ingest", out=tmp / f"s-{motion}-{people}")
    t1 = time.perf_counter()
    run_stages(out.session, cfg, until="score", params={"score": ScoreRequest.make(required=True)})
    s = out.session.info.summary("score")
    return {"mota": s["mota"], "idf1": s["idf1"], "motp_m": s["motp_m"], "x_real_time": seconds / (t1 - t0),
            "points_per_scan": res.mean_points_per_cloud, "mb": rec.stat().st_size / 1e6}


def false_tracks_per_min(tracks, truth, seconds: float, gate_m: float = 0.5, min_s: float = 1.0) -> float:
    """Tracks lasting ``min_s`` or more whose rows are mostly farther than ``gate_m`` from every true person
    at their stamp, per minute of recording."""
    import pandas as pd

    if len(tracks) == 0:
        return 0.0
    tt = np.round(truth["t"].to_numpy(), 6)
    rows = pd.DataFrame({"t": np.round(tracks["t"].to_numpy(), 6), "id": tracks["id"].to_numpy(),
                         "x": tracks["x"].to_numpy(), "y": tracks["y"].to_numpy()})
    far = np.ones(len(rows), bool)
    for t, idx in rows.groupby("t").indices.items():  # one step per stamp, vectorised over its rows
        p = truth[tt == t][["x", "y"]].to_numpy()
        if len(p):
            x, y = rows["x"].to_numpy()[idx, None], rows["y"].to_numpy()[idx, None]
            d = np.hypot(x - p[None, :, 0], y - p[None, :, 1])
            far[idx] = d.min(1) > gate_m
    rows["far"] = far
    g = rows.groupby("id").agg(t0=("t", "min"), t1=("t", "max"), far=("far", "mean"))
    false = ((g["t1"] - g["t0"]) >= min_s) & (g["far"] > 0.5)
    return float(false.sum()) / (seconds / 60.0)


def clutter_run(motion: str, seconds: float, seed: int) -> dict[str, float]:
    """Rules vs model on a held-out fipp-simulated world with clutter (not a training world of
    scripts/train_cloud_detector.py), and the per-scan cost of features + model vs clustering."""
    import pandas as pd

    from fipp_cli.config import config_from_dict
    from fipp_cli.config.detect import CloudDetectConfig
    from fipp_cli.detect import CloudScan
    from fipp_cli.detect.cloud_features import cluster_features
    from fipp_cli.detect.clouds import cloud_model
    from fipp_cli.sim.simulate import sensed_frames

    sim = config_from_dict({"simulate": {"scenario": "double-flow", "duration_s": seconds, "seed": seed,
                                         "crowd": {"pedestrians": 30, "area_length_m": 36.0, "area_width_m": 26.0},
                                         "robot": {"motion": motion, "mount_xyz_m": [0.05, 0.0, 1.1]},
                                         "clutter": {"count": 30}}}).simulate
    frames, _ = sensed_frames(sim)
    scans = [CloudScan(f.t, f.points, f.sensor_pose) for f in frames]
    truth = pd.DataFrame({"t": np.concatenate([np.full(len(f.ids), f.t) for f in frames]),
                          "id": np.concatenate([f.ids for f in frames]),
                          "x": np.concatenate([f.xy[:, 0] for f in frames]),
                          "y": np.concatenate([f.xy[:, 1] for f in frames])})
    out: dict[str, float] = {}
    for name in ("rules", "model"):
        cfg = DetectConfig(cloud=CloudDetectConfig(classifier=name))
        det = detect_clouds(lambda: iter(scans), cfg)
        tracks = track(det, cfg)
        out[f"{name}_mota"] = score_tracks(tracks, truth).mota
        out[f"{name}_false_per_min"] = false_tracks_per_min(tracks, truth, seconds)
        # without the background (a robot meeting objects for the first time): the person test alone
        cfg_nb = DetectConfig(cloud=CloudDetectConfig(classifier=name, background_min_observed=10**6))
        tracks_nb = track(detect_clouds(lambda: iter(scans), cfg_nb), cfg_nb)
        out[f"{name}_false_per_min_no_background"] = false_tracks_per_min(tracks_nb, truth, seconds)
    # per-scan cost: clustering alone vs features + model (the obstacle points of every scan, no background)
    c = CloudDetectConfig()
    model = cloud_model(DetectConfig(cloud=c))
    assert model is not None
    grid = clouds_mod._background(c)
    stats = clouds_mod.DetectStats()
    obs = [o for o in (clouds_mod.obstacles_of(s, c, grid, stats) for s in scans) if o is not None]
    t0 = time.perf_counter()
    labelled = [clouds_mod.cluster(o.xy, c.cluster_cell_m) for o in obs]
    t1 = time.perf_counter()
    feats = [cluster_features(o.xy, o.h, lab, k, o.sensor_xy) for o, (lab, k) in zip(obs, labelled, strict=True)]
    t2 = time.perf_counter()
    for X in feats:
        model.predict(X)
    t3 = time.perf_counter()
    out["cluster_ms_per_scan"] = 1e3 * (t1 - t0) / len(obs)
    out["features_ms_per_scan"] = 1e3 * (t2 - t1) / len(obs)
    out["model_ms_per_scan"] = 1e3 * (t3 - t2) / len(obs)
    out["clusters_per_scan"] = float(np.mean([k for _, k in labelled]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="recording length per setting (s)")
    ap.add_argument("--no-clustering", action="store_true", help="skip the ndimage.label vs DBSCAN measurement")
    ap.add_argument("--no-ingest", action="store_true", help="skip the whole ingest stage on fipp-simulated recordings")
    ap.add_argument("--no-clutter", action="store_true",
                    help="skip rules vs model on a fipp-simulated world with clutter")
    ap.add_argument("--real", action="store_true",
                    help="the 2D detector on real labelled scans across sessions (scripts/train_laser_detector.py)")
    ap.add_argument("--data", type=Path, default=ROOT.parent / "shared" / "data" / "laser",
                    help="leg_tracker's labelled bags (with --real)")
    args = ap.parse_args()
    if args.real:
        sys.path.insert(0, str(ROOT / "scripts"))
        from train_laser_detector import cross_session

        scores = cross_session(args.data, log=lambda line: print(line, flush=True))
        print("worst bag across sessions (trained on the other session):")
        print(json.dumps(scores["worst"]))
        return
    cfg = DetectConfig()
    results = {}
    for st in SETTINGS:
        spec = WorldSpec(people=st["people"], seconds=args.seconds, motion=st["motion"],
                         sensor_height=st["sensor_height"], tilt_deg=st["tilt_deg"], slope=st["slope"], seed=st["seed"])
        scans, truth = clouds(make_world(spec))
        pts = np.mean([len(s.points) for s in scans])
        r = run(scans, truth, args.seconds, cfg)
        r["points_per_scan"] = float(pts)
        results[st["name"]] = r
        print(f"{st['name']:>10}: {pts:7.0f} pts/scan  MOTA {r['mota']:.3f}  IDF1 {r['idf1']:.3f}  "
              f"MOTP {r['motp_m']:.3f} m  "
              f"IDsw {r['id_switches']}  FP {r['false_positives']}  miss {r['misses']}/{r['truth_objects']}  "
              f"detect {r['detect_ms_per_scan']:.1f} ms/scan  track {r['track_ms_per_scan']:.2f} ms/scan  "
              f"{r['x_real_time']:.1f}x real time", flush=True)
        if not args.no_clustering and st["name"] == "moving-50":
            grid_cluster = clouds_mod.cluster
            try:
                clouds_mod.cluster = dbscan_cluster  # type: ignore[assignment]
                d = run(scans, truth, args.seconds, cfg)
            finally:
                clouds_mod.cluster = grid_cluster  # type: ignore[assignment]
            print(f"clustering on {st['name']}: ndimage.label detect {r['detect_ms_per_scan']:.1f} ms/scan "
                  f"(MOTA {r['mota']:.3f}, IDF1 {r['idf1']:.3f}); open3d DBSCAN detect {d['detect_ms_per_scan']:.1f} "
                  f"ms/scan (MOTA {d['mota']:.3f}, IDF1 {d['idf1']:.3f})", flush=True)
    if not args.no_clutter:
        for motion, seed in (("static", 301), ("moving", 302)):
            r = clutter_run(motion, min(args.seconds, 20.0), seed)
            print(f"clutter {motion:>6}: rules MOTA {r['rules_mota']:.3f}, "
                  f"{r['rules_false_per_min']:.1f} false tracks/min "
                  f"({r['rules_false_per_min_no_background']:.1f} without the background); model MOTA "
                  f"{r['model_mota']:.3f}, {r['model_false_per_min']:.1f} false tracks/min "
                  f"({r['model_false_per_min_no_background']:.1f} without the background); per scan: clustering "
                  f"{r['cluster_ms_per_scan']:.2f} ms, features {r['features_ms_per_scan']:.2f} ms, model "
                  f"{r['model_ms_per_scan']:.2f} ms ({r['clusters_per_scan']:.0f} clusters)", flush=True)
    ingest: dict[str, dict[str, float]] = {}
    if not args.no_ingest:
        import tempfile

        with tempfile.TemporaryDirectory(prefix="fipp-bench-detect-") as tmp:
            for motion, people, seed in (("static", 30, 201), ("moving", 30, 202)):
                r = ingest_run(motion, people, min(args.seconds, 20.0), seed, Path(tmp))
                ingest[f"ingest-{motion}-{people}"] = r
                print(f"ingest {motion:>6} {people}: {r['points_per_scan']:7.0f} pts/scan, {r['mb']:.0f} MB  "
                      f"MOTA {r['mota']:.3f}  IDF1 {r['idf1']:.3f}  MOTP {r['motp_m']:.3f} m  "
                      f"{r['x_real_time']:.1f}x real time (the whole ingest stage)", flush=True)
    worst = {
        "mota": min(r["mota"] for r in results.values()),
        "idf1": min(r["idf1"] for r in results.values()),
        "motp_m": max(r["motp_m"] for r in results.values()),
        # recording seconds per wall-clock second of the whole ingest stage (reading included), when measured
        "x_real_time": min(r["x_real_time"] for r in (ingest or results).values()),
        "x_real_time_detect": min(r["x_real_time"] for r in results.values()),  # detection + tracking alone
    }
    print("worst case over " + ", ".join(results) + ":")
    print(json.dumps({k: round(v, 4) for k, v in worst.items()}))


if __name__ == "__main__":
    main()
