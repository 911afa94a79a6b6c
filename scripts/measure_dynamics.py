"""The map-of-dynamics predictor's settings on the shared real sets: forecast ADE against CVM.

Only the ``dynamics``, ``cvm`` and ``static`` predictors are meaningful here: the flow field
of the forecast protocol is replaced by an empty one (so it costs nothing), which leaves
the cases (they depend on the tracks only) and those three predictors exactly as
``fipp validate`` computes them; the ``flow`` and ``blend`` columns of the same runs are not
reported. Used to choose ``extract.dynamics_*`` on first halves (docs/validation.md).

Usage:
  .venv/bin/python scripts/measure_dynamics.py OUT.jsonl --part first [--sets hotel,...] \\
      NAME='{"dynamics_pull_gain": 0.2}' [NAME2='{...}' ...]

Appends one JSON object per (set, part, setting): per horizon the cases and ADE of CVM,
static and dynamics.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> None:
    from measure_generalisation import SETS, part, with_others

    from fipp_cli.config import FippConfig
    from fipp_cli.flow.dynamics import dynamics_forecaster
    from fipp_cli.flow.extract import grid_for
    from fipp_cli.flow.field import FlowField
    from fipp_cli.recordings.tables import read_table
    from fipp_cli.tracks import Tracks, finite_difference_velocities
    from fipp_cli.validate.protocols import run_validation

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--part", default="first", choices=["first", "second", "whole"])
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("settings", nargs="+", metavar="NAME=JSON")
    ap.add_argument("--other", action="append", default=[], metavar="NAME=FILE",
                    help="also this table (not shipped): ETH/UCY layout, or a THOR .csv as CLiFF-LHMP ships it")
    args = ap.parse_args()
    sets, names = with_others(args.other, args.sets)
    variants = {k: json.loads(v) for k, v in (a.split("=", 1) for a in args.settings)}
    cfg = FippConfig()
    for name in names:
        path, fmt, dt = sets[name]
        base = read_table(path, fmt, dt)
        tab = part(base.table, args.part).sort_values(["t", "id"], kind="stable").reset_index(drop=True)
        v = finite_difference_velocities(tab)
        tab = tab.assign(vx=v[:, 0], vy=v[:, 1])
        tracks = Tracks(tab, base.frame_id, base.velocity_source)
        grid = grid_for(tracks, cfg.extract)

        def empty(times: Any, grid: Any = grid) -> FlowField:
            z = np.zeros((len(times), grid.ny, grid.nx), np.float32)
            return FlowField(grid, np.asarray(times, float), z, z, np.zeros(z.shape, bool))

        span = np.array([float(tab["t"].min()), float(tab["t"].max())])
        for label, over in variants.items():
            ecfg = dataclasses.replace(cfg.extract, **over)
            res = run_validation(tracks, empty(span), cfg.validate, lambda sub, times: empty(times),
                                 ["forecast"], forecaster=dynamics_forecaster(grid, ecfg), extract=ecfg)
            fc = res.summary()["forecast"]
            row = {"set": name, "part": args.part, "label": label, "settings": over,
                   **{h: {k: fc[h].get(k) for k in ("cases", "cvm_ade_m", "static_ade_m", "dynamics_ade_m")}
                      for h in fc}}
            with Path(args.out).open("a") as fh:
                fh.write(json.dumps(row) + "\n")
            print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
