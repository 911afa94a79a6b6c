"""Does the Active-Langevin force predict how pedestrians' velocities change?

For every tracked row with a next row of the same pedestrian, regress the velocity change
``dv = v(t + dt) - v(t)`` on the force ``F = -mu*v + alpha*(v - v_rel) + xi*v`` of the
``langevin`` model at the pedestrian's own cell and frame: the least-squares gain
``g = sum(dv . F) / sum(F . F)`` (seconds per frame step; ``force_gain_s`` is the same
quantity) and the share of variance of dv it explains.

Usage: .venv/bin/python scripts/measure_flow_force.py [--sets zara01,...] [--set key=value ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fipp_cli.config.extract import ExtractConfig
from fipp_cli.flow.extract import compute_field, grid_for
from fipp_cli.recordings.tables import read_table
from fipp_cli.tracks import finite_difference_velocities

sys.path.insert(0, str(Path(__file__).resolve().parent))
from measure_flow_reconstruction import SETS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    changes = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    base = dataclasses.replace(ExtractConfig(), **changes, memory_s=0.0, max_speed_mps=1e3, fill_gaps_s=0.0,
                               output_rate_hz=None)
    out = {}
    for name in args.sets.split(","):
        path, fmt, dt = SETS[name]
        tr = read_table(path, fmt, dt)
        grid = grid_for(tr, base, None)
        f1 = compute_field(tr, grid, dataclasses.replace(base, model="langevin", force_gain_s=1.0))
        f0 = compute_field(tr, grid, dataclasses.replace(base, model="kernel"))
        tab = tr.table.sort_values(["id", "t"]).reset_index(drop=True)
        v = finite_difference_velocities(tab)
        nxt = np.r_[tab["id"].to_numpy()[1:] == tab["id"].to_numpy()[:-1], False]
        k = np.searchsorted(f1.times, tab["t"].to_numpy())
        iy, ix, inside = grid.index(tab["x"].to_numpy(), tab["y"].to_numpy())
        sel = nxt & inside
        idx = np.flatnonzero(sel)
        F = np.stack([f1.u[k[idx], iy[idx], ix[idx]] - f0.u[k[idx], iy[idx], ix[idx]],
                      f1.v[k[idx], iy[idx], ix[idx]] - f0.v[k[idx], iy[idx], ix[idx]]], axis=1).astype(float)
        dv = v[idx + 1] - v[idx]
        g = float((dv * F).sum() / max((F * F).sum(), 1e-12))
        r2 = 1.0 - float(((dv - g * F) ** 2).sum() / max((dv ** 2).sum(), 1e-12))
        # the friction/propulsion part alone, and the influence part alone
        out[name] = {
            "gain_s": round(g, 4),
            "r2": round(r2, 4),
            "rows": int(len(idx)),
            "mean_|F|": round(float(np.hypot(*F.T).mean()), 3),
            "mean_|dv|": round(float(np.hypot(*dv.T).mean()), 3),
        }
        print(json.dumps({"set": name, **out[name]}), flush=True)
    print(json.dumps({"changes": changes, "per_set": out}))


if __name__ == "__main__":
    main()
