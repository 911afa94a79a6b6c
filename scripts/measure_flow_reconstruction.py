"""Calibrate the flow models: move pedestrians through the extracted field, compare with their tracks.

The paper's check (section "Flow-field Extraction Verification"): from each pedestrian's
first tracked position, integrate through the field (RK4, step <= 0.1 s) and report the
mean distance between the predicted and the tracked positions at the tracked stamps.
``--loo N`` also runs the honest leave-one-out variant for N pedestrians (the field is
extracted without the pedestrian it predicts).

Usage:
  .venv/bin/python scripts/measure_flow_reconstruction.py [--sets zara01,hotel] [--model langevin]
      [--set force_gain_s=0.2 ...] [--horizon 4.8] [--loo 0]
  (a set may also be ``session:PATH``, a session folder, used with its visibility map)
Prints one JSON object per set and a last summary line.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fipp_cli.config.extract import ExtractConfig
from fipp_cli.flow.extract import compute_field, grid_for
from fipp_cli.flow.field import FlowField
from fipp_cli.recordings.tables import read_table
from fipp_cli.session import Session
from fipp_cli.tracks import Tracks

DATA = Path("/work/shared/data")
SETS = {
    "hotel": (DATA / "eth_ucy/biwi_hotel.txt", "eth-ucy", 0.4),
    "zara01": (DATA / "eth_ucy/crowds_zara01.txt", "eth-ucy", 0.4),
    "students003": (DATA / "eth_ucy/students003.txt", "eth-ucy", 0.4),
    "hermes_uo": (DATA / "hermes/uo-180-180-120.txt", "hermes", None),
    "hermes_bo": (DATA / "hermes/bo-360-090-090.txt", "hermes", None),
    "thor1": (DATA / "thor/exp-1-run-2.csv", "thor", None),
}


def integrate(field: FlowField, starts: np.ndarray, t0: np.ndarray, duration: np.ndarray, step: float) -> np.ndarray:
    """RK4 paths of all pedestrians at once: (n, K+1, 2) positions at t0 + k*step."""
    K = int(np.ceil(duration.max() / step)) if len(duration) else 0
    out = np.zeros((len(starts), K + 1, 2))
    p = starts.astype(float).copy()
    out[:, 0] = p

    def f(q: np.ndarray, t: np.ndarray) -> np.ndarray:
        u, v = field.sample(q[:, 0], q[:, 1], t)
        return np.stack([u, v], axis=1)

    for k in range(K):
        t = t0 + k * step
        k1 = f(p, t)
        k2 = f(p + 0.5 * step * k1, t + 0.5 * step)
        k3 = f(p + 0.5 * step * k2, t + 0.5 * step)
        k4 = f(p + step * k3, t + step)
        p = p + step / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[:, k + 1] = p
    return out


def reconstruction_errors(
    tracks: Tracks, field: FlowField, horizon: float | None, min_duration: float = 2.0, ids: np.ndarray | None = None
) -> np.ndarray:
    """Mean distance (m) per pedestrian between its integrated and its tracked path."""
    tab = tracks.table.sort_values(["id", "t"])
    groups = [g for pid, g in tab.groupby("id") if (ids is None or pid in ids)]
    groups = [g for g in groups if g["t"].iloc[-1] - g["t"].iloc[0] >= min_duration]
    if not groups:
        return np.zeros(0)
    starts = np.array([[g["x"].iloc[0], g["y"].iloc[0]] for g in groups])
    t0 = np.array([g["t"].iloc[0] for g in groups])
    dur = np.array([g["t"].iloc[-1] - g["t"].iloc[0] for g in groups])
    if horizon is not None:
        dur = np.minimum(dur, horizon)
    dts = np.diff(tracks.times)
    step = float(min(0.1, np.median(dts))) if len(dts) else 0.1
    paths = integrate(field, starts, t0, dur, step)
    errs = np.zeros(len(groups))
    for i, g in enumerate(groups):
        rel = g["t"].to_numpy() - t0[i]
        keep = rel <= dur[i] + 1e-9
        rel = rel[keep]
        kk = rel / step
        k0 = np.clip(np.floor(kk).astype(int), 0, paths.shape[1] - 1)
        k1 = np.clip(k0 + 1, 0, paths.shape[1] - 1)
        w = (kk - k0)[:, None]
        pred = (1 - w) * paths[i, k0] + w * paths[i, k1]
        true = g[["x", "y"]].to_numpy()[keep]
        errs[i] = np.hypot(*(pred - true).T).mean()
    return errs


def parse_value(text: str):
    return yaml.safe_load(text)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--model", default=None)
    ap.add_argument("--set", action="append", default=[], help="extract setting key=value")
    ap.add_argument("--horizon", type=float, default=4.8, help="s; 0 = the whole track")
    ap.add_argument("--loo", type=int, default=0, help="leave-one-out for this many pedestrians per set")
    args = ap.parse_args()
    changes = {}
    for kv in args.set:
        k, v = kv.split("=", 1)
        changes[k] = parse_value(v)
    if args.model:
        changes["model"] = args.model
    cfg = dataclasses.replace(ExtractConfig(), **changes)
    cfg.validate()
    horizon = args.horizon or None
    summary = {}
    for name in args.sets.split(","):
        vis = None
        if name.startswith("session:"):  # a session folder, with its visibility map
            sess = Session(name.split(":", 1)[1]).require()
            tracks, vis = sess.read_tracks(), sess.read_visibility()
        else:
            path, fmt, dt = SETS[name]
            tracks = read_table(path, fmt, dt)
        grid = grid_for(tracks, cfg, vis)
        t = time.perf_counter()
        field = compute_field(tracks, grid, cfg, vis)
        secs = time.perf_counter() - t
        errs = reconstruction_errors(tracks, field, horizon)
        row = {"set": name, "model": cfg.model, "changes": changes, "horizon_s": horizon,
               "pedestrians": len(errs), "mean_m": round(float(errs.mean()), 4),
               "median_m": round(float(np.median(errs)), 4), "extract_s": round(secs, 2)}
        if args.loo:
            rng = np.random.default_rng(0)
            ids = tracks.ids
            pick = rng.choice(ids, size=min(args.loo, len(ids)), replace=False)
            le = []
            for pid in pick:
                rest = Tracks(tracks.table[tracks.table["id"] != pid].reset_index(drop=True),
                              tracks.frame_id, tracks.velocity_source)
                sub = tracks.table[tracks.table["id"] == pid]
                tt = np.unique(np.r_[sub["t"].to_numpy(), sub["t"].to_numpy() + 0.0])
                f2 = compute_field(rest, grid, cfg, vis, times=np.arange(tt.min(), tt.max() + 0.2, 0.1))
                e = reconstruction_errors(tracks, f2, horizon, ids=np.array([pid]))
                le.extend(e.tolist())
            row["loo_pedestrians"] = len(le)
            row["loo_mean_m"] = round(float(np.mean(le)), 4) if le else None
        print(json.dumps(row), flush=True)
        summary[name] = row["mean_m"]
    print(json.dumps({"model": cfg.model, "changes": changes, "horizon_s": horizon, "mean_m": summary}))


if __name__ == "__main__":
    main()
