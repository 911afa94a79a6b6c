"""Reconstruction (the paper's check) on every shared real set with the recorded tracks raw and cleaned
(``fipp_cli/ingest/smooth.py``), and on a held-out-like set with a tracker's jumps injected.

Usage:
  .venv/bin/python scripts/measure_track_smoothing.py OUT.jsonl [--sets hotel,...] [--parts first,whole]
      [--variants raw,smoothed] [--param meas_sigma_m=0.05 ...] [--inject] [--seed 21] [--tag NAME]
      [--protocols reconstruction] [--loo-tracks 40]
  .venv/bin/python scripts/measure_track_smoothing.py --table OUT.jsonl [MORE.jsonl ...]   # markdown

Each set is read as ``fipp ingest`` reads it (``recordings.tables.read_table``: the door's checks),
cut to a part in time (``first``/``second`` half or ``whole``; ``--every N`` keeps every N-th frame;
velocities re-derived after the cut when they came from finite differences), optionally given a
tracker's jumps (``--inject``, seeded: below),
then validated raw and cleaned with the given smoothing settings (``--param`` sets a field of
``TrackSmoothingConfig``), the field extracted with the default settings from the tracks validated.
One JSON object per (set, part, variant) is appended to OUT.jsonl.

``--inject`` (what another tracker's output looks like): in a share of the tracks (``--jump-share``,
a third), ``--jumps-per-track`` times (once) one or two consecutive rows displaced in a random
direction by a step of 7-10 m/s (a one- or two-frame jump, below the door's 12 m/s); and a share
of the tracks (``--swap-share``, a tenth) swap ids with a neighbour at a frame where the two are
7-10 m/s * frame period apart (an identity handed over: the track goes on on the other's path).
With injection the summary also gives the distance of the validated positions to the positions
before injection (``truth_*``; for a swap, the truth of a row is the person it belongs to).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from measure_generalisation import part  # the halves in time, as every measurement cuts them
from measure_validation import SETS  # the shared real sets


def inject(table: pd.DataFrame, seed: int, jump_share: float = 1 / 3, jumps_per_track: int = 1,
           swap_share: float = 0.1) -> tuple[pd.DataFrame, dict[str, int]]:
    """The table with a tracker's jumps (module docstring); ``truth_x, truth_y`` hold the positions
    before injection of the person each row now stands for."""
    rng = np.random.default_rng(seed)
    df = table.sort_values(["id", "t"], kind="stable").reset_index(drop=True).copy()
    df["truth_x"], df["truth_y"] = df["x"], df["y"]
    ids = np.unique(df["id"].to_numpy())
    # id swaps first (they move whole tails), between two people at a suitable distance at one frame
    swaps = 0
    want = max(1, int(swap_share * len(ids)))
    frames = df.groupby("t")
    stamps = np.unique(df["t"].to_numpy())
    used: set[int] = set()
    for t in rng.permutation(stamps):
        if swaps >= want:
            break
        g = frames.get_group(t)
        if len(g) < 2:
            continue
        i_next = np.searchsorted(stamps, t) + 1
        if i_next >= len(stamps):
            continue
        period = stamps[i_next] - t
        p = g[["x", "y"]].to_numpy()
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        ok = (d >= 7 * period) & (d <= 10 * period)
        a_ids = g["id"].to_numpy()
        cand = [(a, b) for a, b in zip(*np.nonzero(np.triu(ok, 1)), strict=True)
                if a_ids[a] not in used and a_ids[b] not in used]
        if not cand:
            continue
        a, b = cand[rng.integers(len(cand))]
        ia, ib = int(a_ids[a]), int(a_ids[b])
        tail_a = (df["id"] == ia) & (df["t"] > t)
        tail_b = (df["id"] == ib) & (df["t"] > t)
        if tail_a.sum() < 3 or tail_b.sum() < 3:
            continue
        df.loc[tail_a, "id"] = ib
        df.loc[tail_b, "id"] = ia
        used.update((ia, ib))
        swaps += 1
    df = df.sort_values(["id", "t"], kind="stable").reset_index(drop=True)
    # one- or two-row jumps in a third of the tracks
    spikes = 0
    for tid in rng.permutation(ids)[: int(jump_share * len(ids))]:
        rows = np.flatnonzero(df["id"].to_numpy() == tid)
        if len(rows) < 6 * jumps_per_track:
            continue
        for piece in np.array_split(rows, jumps_per_track):  # one jump in each stretch of the track
            width = int(rng.integers(1, 3))
            k = int(rng.integers(2, len(piece) - width - 1))
            r = piece[k:k + width]
            period = float(df["t"].iloc[r[0]] - df["t"].iloc[r[0] - 1])
            ang = rng.uniform(0, 2 * np.pi)
            step = rng.uniform(7.0, 10.0) * period
            df.loc[r, "x"] += step * np.cos(ang)
            df.loc[r, "y"] += step * np.sin(ang)
            spikes += 1
    df = df.sort_values(["t", "id"], kind="stable").reset_index(drop=True)
    return df, {"swaps": swaps, "spikes": spikes}


def smoothing_config(params: list[str]) -> Any:
    from fipp_cli.ingest.smooth import TrackSmoothingConfig

    cfg = TrackSmoothingConfig()
    kinds = {f.name: f.type for f in fields(cfg)}
    for spec in params:
        key, val = spec.split("=", 1)
        if key not in kinds:
            raise SystemExit(f"unknown smoothing setting {key}; known: {', '.join(kinds)}")
        cfg = replace(cfg, **{key: json.loads(val)})
    return cfg


def measure(args: argparse.Namespace) -> None:
    from fipp_cli.config import FippConfig, replace_path
    from fipp_cli.flow.extract import compute_field, grid_for
    from fipp_cli.ingest.smooth import smooth_tracks
    from fipp_cli.recordings.tables import read_table
    from fipp_cli.tracks import Tracks, finite_difference_velocities
    from fipp_cli.validate.protocols import run_validation

    cfg = replace_path(FippConfig(), "validate.loo_max_tracks", args.loo_tracks)
    scfg = smoothing_config(args.param)
    out = Path(args.out)
    for name in [s for s in args.sets.split(",") if s]:
        path, fmt, dt = SETS[name]
        base = read_table(path, fmt, dt)
        for prt in args.parts.split(","):
            tab = part(base.table, prt).sort_values(["t", "id"], kind="stable").reset_index(drop=True)
            if args.every > 1:  # every n-th frame: a slower tracker's rate
                tab = tab[tab["t"].isin(np.unique(tab["t"].to_numpy())[:: args.every])].reset_index(drop=True)
            injected: dict[str, int] = {}
            if args.inject:
                tab, injected = inject(tab, args.seed, args.jump_share, args.jumps_per_track, args.swap_share)
            if base.velocity_source == "finite_difference" or args.inject:
                v = finite_difference_velocities(tab)
                tab = tab.assign(vx=v[:, 0], vy=v[:, 1])
            src = "finite_difference" if args.inject else base.velocity_source
            tab["frame"] = np.unique(tab["t"].to_numpy(), return_inverse=True)[1].astype(np.int64)
            raw = Tracks(tab, base.frame_id, src)
            for var in args.variants.split(","):
                t0 = time.perf_counter()
                smooth_summary: dict[str, Any] = {}
                tracks = raw
                if var == "smoothed":
                    tracks, smooth_summary = smooth_tracks(raw, scfg)
                    smooth_summary.pop("settings", None)
                t1 = time.perf_counter()
                grid = grid_for(tracks, cfg.extract)
                field = compute_field(tracks, grid, cfg.extract)

                def build(sub: Tracks, times: np.ndarray, grid: Any = grid) -> Any:
                    return compute_field(sub, grid, cfg.extract, None, times)

                res = run_validation(tracks, field, cfg.validate, build, args.protocols.split(","),
                                     extract=cfg.extract)
                t2 = time.perf_counter()
                summary = res.summary()
                summary.pop("config", None)
                summary.pop("forecast", None)
                if args.inject:
                    injected.update(jump_share=args.jump_share, jumps_per_track=args.jumps_per_track,
                                    swap_share=args.swap_share, seed=args.seed)
                summary.update(set=name, part=prt, variant=var, tag=args.tag, params=args.param, injected=injected,
                               every=args.every,
                               smoothing=smooth_summary, smooth_s=round(t1 - t0, 3), validate_s=round(t2 - t1, 2))
                if args.inject:
                    summary.update(_truth_distance(tracks.table, tab))
                with out.open("a") as fh:
                    fh.write(json.dumps(summary) + "\n")
                w = (summary.get("worst_tracks") or [{}])[0]
                print(f"{args.tag} {name} {prt} {var}: mean {summary['mean_error_m']:.3f} median "
                      f"{summary['median_error_m']:.3f} p90 {summary['p90_error_m']:.3f} worst {w.get('id')} "
                      f"{w.get('error_m', 0):.2f} {w.get('cause')} ({t2 - t0:.0f} s)", flush=True)


def _truth_distance(validated: pd.DataFrame, injected: pd.DataFrame) -> dict[str, float]:
    """Distance of the validated positions to the positions before injection, per row (the rows of
    the validated table are those of the injected one: same stamps, ids perhaps split)."""
    a = validated.drop(columns=["truth_x", "truth_y"], errors="ignore")
    key = ["t", "id_raw"] if "id_raw" in a.columns else ["t", "id"]
    b = injected.rename(columns={"id": key[1]})[[*key, "truth_x", "truth_y"]]
    m = a.merge(b, on=key, how="inner")
    d = np.hypot(m["x"] - m["truth_x"], m["y"] - m["truth_y"])
    return {"truth_rows": int(len(m)), "truth_mean_m": float(d.mean()), "truth_p99_m": float(np.percentile(d, 99)),
            "truth_max_m": float(d.max())}


def f3(v: Any) -> str:
    return "-" if v is None else f"{v:.3f}"


def tables(files: list[str]) -> None:
    rows = [json.loads(line) for f in files for line in Path(f).read_text().splitlines() if line.strip()]
    print("| tag | set | part | variant | tracks | mean | median | p90 | pass 0.20 m | worst track (id: m, cause) "
          "| rejected rows | splits | LOO mean |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        w = (r.get("worst_tracks") or [None])[0]
        ws = f"{w['id']}: {w['error_m']:.2f}, {w.get('cause')}" if w else "-"
        s = r.get("smoothing") or {}
        print(f"| {r['tag']} | {r['set']} | {r['part']} | {r['variant']} | {r['tracks']} | {f3(r['mean_error_m'])} | "
              f"{f3(r['median_error_m'])} | {f3(r['p90_error_m'])} | {'yes' if r['passed'] else '**no**'} | {ws} | "
              f"{s.get('rejected_rows', '-')} | {s.get('splits', '-')} | {f3(r.get('loo_mean_error_m'))} |")
    inj = [r for r in rows if r.get("injected")]
    if inj:
        print()
        print("| tag | set | part | variant | injected | rows vs truth | truth mean | truth p99 | truth max |")
        print("|---|---|---|---|---|---|---|---|---|")
        for r in inj:
            print(f"| {r['tag']} | {r['set']} | {r['part']} | {r['variant']} | {r['injected']['spikes']} jumps, "
                  f"{r['injected']['swaps']} swaps | {r['truth_rows']} | {f3(r['truth_mean_m'])} | "
                  f"{f3(r['truth_p99_m'])} | {f3(r['truth_max_m'])} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", nargs="*")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--parts", default="whole")
    ap.add_argument("--variants", default="raw,smoothed")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a TrackSmoothingConfig field, e.g. meas_sigma_m=0.05 (repeatable)")
    ap.add_argument("--inject", action="store_true", help="inject a tracker's jumps first (module docstring)")
    ap.add_argument("--seed", type=int, default=21)
    ap.add_argument("--every", type=int, default=1, help="keep every n-th frame (HERMES 6: 0.375 s, a tracker's rate)")
    ap.add_argument("--jump-share", type=float, default=1 / 3, help="share of tracks given jumps (--inject)")
    ap.add_argument("--jumps-per-track", type=int, default=1, help="jumps in each such track (--inject)")
    ap.add_argument("--swap-share", type=float, default=0.1, help="share of tracks swapping ids (--inject)")
    ap.add_argument("--protocols", default="reconstruction")
    ap.add_argument("--loo-tracks", type=int, default=40)
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    if args.table:
        tables(args.out)
        return
    args.out = args.out[0]
    measure(args)


if __name__ == "__main__":
    main()
