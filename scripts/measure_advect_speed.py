"""Speed of ``validate.time_sampling: advect`` before and after ``AdvectedSampler``, same results.

Per set (first half in time, the default extract field): the reconstruction's integration
of every validated track at once, and of 5 tracks one at a time (as leave-one-out does),
through (a) the first shipped formulation (8 ``FlowField.sample`` calls per velocity,
``reference_sampler`` below), (b) ``field_velocity(field, "advect")`` and (c) ``"linear"``;
prints the seconds and the largest difference between (a) and (b) over every position.

Usage: .venv/bin/python scripts/measure_advect_speed.py [--sets hotel,zara01,...]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def reference_sampler(field: Any) -> Any:
    """The advected velocity exactly as first shipped: only ``FlowField.sample``, 8 calls."""
    times = np.asarray(field.times, dtype=np.float64)

    def fr(x: np.ndarray, y: np.ndarray, tk: float) -> np.ndarray:
        return np.stack(field.sample(x, y, tk), axis=1)

    def vel(p: np.ndarray, t: float, idx: np.ndarray) -> np.ndarray:
        x, y = p[:, 0], p[:, 1]
        if len(times) < 2 or not times[0] < t < times[-1]:
            return fr(x, y, t)
        k1 = int(np.clip(np.searchsorted(times, t, side="right"), 1, len(times) - 1))
        ta, tb = float(times[k1 - 1]), float(times[k1])
        if not tb > ta or t <= ta:
            return fr(x, y, t)
        w, back, ahead = (t - ta) / (tb - ta), t - ta, tb - t

        def step(c: np.ndarray) -> np.ndarray:
            out: np.ndarray = (1.0 - w) * fr(x - back * c[:, 0], y - back * c[:, 1], ta) + w * fr(
                x + ahead * c[:, 0], y + ahead * c[:, 1], tb)
            return out

        sa, sb = fr(x, y, ta), fr(x, y, tb)
        na, nb = step(sa), step(sb)
        use_a = np.linalg.norm(na - sa, axis=1) <= np.linalg.norm(nb - sb, axis=1)
        return step(np.where(use_a[:, None], na, nb))

    return vel


def main() -> None:
    from measure_generalisation import SETS, part

    from fipp_cli.config import FippConfig
    from fipp_cli.flow.extract import compute_field, grid_for
    from fipp_cli.recordings.tables import read_table
    from fipp_cli.tracks import Tracks, finite_difference_velocities
    from fipp_cli.validate.integrate import field_velocity, integrate_paths
    from fipp_cli.validate.protocols import DenseTracks, select_tracks

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sets", default=",".join(SETS))
    args = ap.parse_args()
    cfg = FippConfig()
    step = cfg.validate.max_step_s
    for name in args.sets.split(","):
        path, fmt, dt = SETS[name]
        base = read_table(path, fmt, dt)
        tab = part(base.table, "first").sort_values(["t", "id"], kind="stable").reset_index(drop=True)
        v = finite_difference_velocities(tab)
        tab = tab.assign(vx=v[:, 0], vy=v[:, 1])
        tracks = Tracks(tab, base.frame_id, base.velocity_source)
        grid = grid_for(tracks, cfg.extract)
        field = compute_field(tracks, grid, cfg.extract)
        dense = DenseTracks.of(tracks)
        sel = select_tracks(dense, cfg.validate)
        si, ei = dense.first[sel], dense.last[sel]
        starts = dense.pos[sel, si]
        makers = {"old": lambda f=field: reference_sampler(f), "new": lambda f=field: field_velocity(f, "advect"),
                  "linear": lambda f=field: field_velocity(f, "linear")}
        paths: dict[str, np.ndarray] = {}
        together: dict[str, float] = {}
        single: dict[str, float] = {}
        for label, make in makers.items():
            t0 = time.perf_counter()
            paths[label] = integrate_paths(make(), starts, dense.times, si, ei, "rk4", step)
            together[label] = time.perf_counter() - t0
            t0 = time.perf_counter()
            for j in range(min(5, len(sel))):
                integrate_paths(make(), starts[j:j + 1], dense.times, si[j:j + 1], ei[j:j + 1], "rk4", step)
            single[label] = time.perf_counter() - t0
        diff = float(np.nanmax(np.abs(paths["old"] - paths["new"])))
        print(f"| {name} | {len(sel)} | {together['old']:.2f} | {together['new']:.2f} | "
              f"{together['old'] / together['new']:.1f}x | {together['linear']:.2f} | {single['old']:.2f} | "
              f"{single['new']:.2f} | {single['old'] / single['new']:.1f}x | {diff:.1e} |", flush=True)


if __name__ == "__main__":
    main()
