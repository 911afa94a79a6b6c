"""Every validation protocol on every shared real set, by time half and under resampling.

Defaults are chosen on the first half (in time) of each set and reported on the second
half and on the whole (issue #13); each is also stressed by resampling: ``sub2`` keeps
every second frame (twice the per-frame displacement, as in a faster or sparser scene;
THOR, whose people have their own clocks, keeps every second row of each track),
``thin50`` keeps half of the people (ids chosen by a seeded generator), ``dense2`` merges
the set with a copy of itself shifted by half the recording in time (twice the people at
once; the copy's ids are offset).

Usage:
  .venv/bin/python scripts/measure_generalisation.py OUT.jsonl [--sets hotel,...] [--parts first,second,whole]
      [--variants base,sub2,thin50,dense2] [--protocols reconstruction,loo,forecast] [--loo-tracks 40]
      [--tag NAME] [--extra extract.kernel_sigma_m=0.05 ...] [--other NAME=FILE ...]
  .venv/bin/python scripts/measure_generalisation.py --table OUT.jsonl [OTHER.jsonl ...]   # markdown tables

Appends one JSON object per (set, part, variant) to OUT.jsonl: the ``fipp validate``
summary (reconstruction, leave-one-out, forecast per predictor and horizon, the worst
tracks) plus timings. Nothing is tuned here: it only measures the configuration given.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from measure_validation import SETS  # the shared real sets: one table for every script


def with_others(others: list[str], chosen: str) -> tuple[dict[str, tuple[Path, str, float | None]], list[str]]:
    """The sets (the shared ones plus ``--other NAME=FILE`` tables: a THOR ``.csv`` as CLiFF-LHMP
    ships it, else the ETH/UCY layout at 0.4 s per 10 frames) and the names to measure, in order."""
    sets = dict(SETS)
    for spec in others:
        key, val = spec.split("=", 1)
        sets[key] = (Path(val), "thor", None) if val.endswith(".csv") else (Path(val), "eth-ucy", 0.4)
    return sets, [n for n in chosen.split(",") if n] + [spec.split("=", 1)[0] for spec in others]


def variant(table: pd.DataFrame, name: str, asynchronous: bool) -> pd.DataFrame:
    """The resampled table of a variant (see the module docstring)."""
    if name == "base":
        return table
    if name == "sub2":
        if asynchronous:
            table = table.sort_values(["id", "t"], kind="stable")
            keep = table.groupby("id").cumcount().to_numpy() % 2 == 0
            return table[keep].reset_index(drop=True)
        stamps = np.unique(table["t"].to_numpy())
        return table[table["t"].isin(stamps[::2])].reset_index(drop=True)
    if name == "thin50":
        ids = np.unique(table["id"].to_numpy())
        keep = np.random.default_rng(13).permutation(ids)[: len(ids) // 2]
        return table[table["id"].isin(keep)].reset_index(drop=True)
    if name == "dense2":
        t = table["t"].to_numpy()
        half = 0.5 * (t.max() - t.min())
        stamps = np.unique(t)
        shift = float(stamps[np.searchsorted(stamps, t.min() + half)] - t.min())  # a whole number of frames
        copy = table.assign(t=t - shift, id=table["id"].to_numpy() + int(table["id"].max()) + 1)
        copy = copy[copy["t"] >= t.min()]
        out = pd.concat([table, copy], ignore_index=True).sort_values(["t", "id"], kind="stable")
        return out.reset_index(drop=True)
    raise SystemExit(f"unknown variant {name}")


def part(table: pd.DataFrame, name: str) -> pd.DataFrame:
    """Rows of the first or second half in time (cut at the middle of the span), or all."""
    if name == "whole":
        return table
    t = table["t"].to_numpy()
    mid = 0.5 * (t.min() + t.max())
    keep = t < mid if name == "first" else t >= mid
    return table[keep].reset_index(drop=True)


def measure(args: argparse.Namespace) -> None:
    from fipp_cli.config import FippConfig, replace_path
    from fipp_cli.flow.dynamics import dynamics_forecaster
    from fipp_cli.flow.extract import compute_field, grid_for
    from fipp_cli.recordings.tables import read_table
    from fipp_cli.tracks import Tracks, finite_difference_velocities
    from fipp_cli.validate.protocols import run_validation

    cfg = FippConfig()
    cfg = replace_path(cfg, "validate.loo_max_tracks", args.loo_tracks)
    for spec in args.extra:
        key, val = spec.split("=", 1)
        try:
            value: Any = json.loads(val)
        except json.JSONDecodeError:
            value = val
        cfg = replace_path(cfg, key, value)
    out = Path(args.out)
    sets, names = with_others(args.other, args.sets)  # other real crowds are not shipped
    for name in names:
        path, fmt, dt = sets[name]
        base = read_table(path, fmt, dt)
        for var in args.variants.split(","):
            for prt in args.parts.split(","):
                tab = part(variant(base.table, var, fmt == "thor"), prt)
                tab = tab.sort_values(["t", "id"], kind="stable").reset_index(drop=True)
                v = finite_difference_velocities(tab)
                tab = tab.assign(vx=v[:, 0], vy=v[:, 1])
                tracks = Tracks(tab, base.frame_id, base.velocity_source)
                t0 = time.perf_counter()
                grid = grid_for(tracks, cfg.extract)
                field = compute_field(tracks, grid, cfg.extract)
                t1 = time.perf_counter()

                def build(sub: Tracks, times: np.ndarray, grid: Any = grid) -> Any:
                    return compute_field(sub, grid, cfg.extract, None, times)

                res = run_validation(tracks, field, cfg.validate, build, args.protocols.split(","),
                                     forecaster=dynamics_forecaster(grid, cfg.extract), extract=cfg.extract)
                t2 = time.perf_counter()
                summary = res.summary()
                summary.pop("config", None)
                summary.update(set=name, part=prt, variant=var, tag=args.tag, extra=args.extra,
                               extract_s=round(t1 - t0, 2), validate_s=round(t2 - t1, 2))
                with out.open("a") as fh:
                    fh.write(json.dumps(summary) + "\n")
                print(f"{args.tag} {name} {var} {prt}: rec {summary['mean_error_m']:.3f} "
                      f"loo {summary['loo_mean_error_m']} ({t2 - t0:.0f} s)", flush=True)


def f3(v: Any) -> str:
    return "-" if v is None else f"{v:.3f}"


def tables(files: list[str]) -> None:
    rows = [json.loads(line) for f in files for line in Path(f).read_text().splitlines() if line.strip()]
    print("| tag | set | variant | part | tracks | rec mean | median | p90 | worst track (id: m) "
          "| LOO mean | LOO p90 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        worst = r.get("worst_tracks") or []
        w = f"{worst[0]['id']}: {worst[0]['error_m']:.2f}" if worst else "-"
        print(f"| {r['tag']} | {r['set']} | {r['variant']} | {r['part']} | {r['tracks']} | {f3(r['mean_error_m'])} | "
              f"{f3(r['median_error_m'])} | {f3(r['p90_error_m'])} | {w} | {f3(r['loo_mean_error_m'])} | "
              f"{f3(r['loo_p90_error_m'])} |")
    print()
    preds = ("flow", "cvm", "blend", "static", "dynamics", "dynamics_blend")
    print("| tag | set | variant | part | H | cases | " + " | ".join(f"ADE {p}" for p in preds) + " |")
    print("|---|---|---|---|---|---|" + "---|" * len(preds))
    for r in rows:
        for h, s in r.get("forecast", {}).items():
            print(f"| {r['tag']} | {r['set']} | {r['variant']} | {r['part']} | {h} | {s['cases']} | "
                  + " | ".join(f3(s.get(f"{p}_ade_m")) for p in preds) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", nargs="*")
    ap.add_argument("--table", action="store_true")
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--parts", default="first,second,whole")
    ap.add_argument("--variants", default="base")
    ap.add_argument("--protocols", default="reconstruction,loo,forecast")
    ap.add_argument("--loo-tracks", type=int, default=40)
    ap.add_argument("--tag", default="")
    ap.add_argument("--extra", action="append", default=[], metavar="PATH=VALUE")
    ap.add_argument("--other", action="append", default=[], metavar="NAME=FILE",
                    help="also measure this table: ETH/UCY layout (frame id x y, 0.4 s per 10 frames), or a "
                         "THOR .csv as CLiFF-LHMP ships it (time_s,person_id,x,y,speed,motion_angle)")
    args = ap.parse_args()
    if args.table:
        tables(args.out)
        return
    args.out = args.out[0]
    measure(args)


if __name__ == "__main__":
    main()
