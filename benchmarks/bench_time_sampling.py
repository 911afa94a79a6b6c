"""Benchmark of validate's time sampling: the reconstruction's integration under ``linear``
(the baseline, measured in the same run), ``advect`` and ``tracks`` (the default).

A synthetic crowd (no data file needed): about 50 pedestrians at a time in two opposite lanes on 30 x 20 m,
frames 0.4 s apart (ETH/UCY's rate) for 60 s, each walker entering and leaving the area; the
default extract field (``langevin``, 0.15 m cells, h = 1 m) built once. Timed: integrating
every validated track at once (RK4, 0.1 s steps) through ``field_velocity(field, mode)``; the
field is built outside the timing. The mean reconstruction error of each mode is printed too
(walkers of one lane overtake each other without avoiding, so some are lost in every mode).

One core (thread pools limited to 1), CPU time of this process (``time.process_time``), best
of ``--repeat`` runs. Last line: one JSON object with the seconds and the ratios to ``linear``.

Usage: .venv/bin/python benchmarks/bench_time_sampling.py [--repeat 3]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fipp_cli.config.extract import ExtractConfig  # noqa: E402
from fipp_cli.flow.extract import compute_field, grid_for  # noqa: E402
from fipp_cli.tracks import Tracks, finite_difference_velocities  # noqa: E402
from fipp_cli.validate.integrate import field_velocity, integrate_paths  # noqa: E402
from fipp_cli.validate.protocols import DenseTracks, _errors  # noqa: E402

N_PED, DT, DURATION, LENGTH, WIDTH = 50, 0.4, 60.0, 30.0, 20.0


def crowd(seed: int = 7) -> Tracks:
    """Two opposite streams in two lanes (as crowds form them); every walker crosses the area
    once at 0.9-1.5 m/s with a slight sway, overtaking slower ones of its own lane."""
    rng = np.random.default_rng(seed)
    stamps = np.arange(0.0, DURATION + 1e-9, DT)
    rows = []
    for i in range(N_PED * 3):
        sign = 1.0 if i % 2 == 0 else -1.0
        speed = rng.uniform(0.9, 1.5)
        start = rng.uniform(-LENGTH / speed, DURATION)
        y0 = rng.uniform(1.0, WIDTH / 2 - 0.5) if sign > 0 else rng.uniform(WIDTH / 2 + 0.5, WIDTH - 1.0)
        t = stamps[(stamps >= start) & (stamps <= start + LENGTH / speed)]
        if len(t) < 6:
            continue
        x = (t - start) * speed if sign > 0 else LENGTH - (t - start) * speed
        y = y0 + 0.2 * np.sin(0.8 * (t - start) + i)
        rows.append(pd.DataFrame({"t": t, "id": i, "x": x, "y": y}))
    tab = pd.concat(rows, ignore_index=True).sort_values(["t", "id"], kind="stable").reset_index(drop=True)
    v = finite_difference_velocities(tab)
    return Tracks(tab.assign(vx=v[:, 0], vy=v[:, 1]), "world", "positions")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    cfg = ExtractConfig()
    tracks = crowd()
    field = compute_field(tracks, grid_for(tracks, cfg), cfg)
    dense = DenseTracks.of(tracks)
    sel = np.flatnonzero((dense.last > dense.first) & (dense.duration >= 2.0))
    starts = dense.pos[sel, dense.first[sel]]
    seconds, errors = {}, {}
    for mode in ("linear", "advect", "tracks"):
        best = np.inf
        for _ in range(args.repeat):
            t0 = time.process_time()
            vel = field_velocity(field, mode, "plain", tracks, cfg)  # type: ignore[arg-type]
            pred = integrate_paths(vel, starts, dense.times, dense.first[sel], dense.last[sel], "rk4", 0.1)
            best = min(best, time.process_time() - t0)
        seconds[mode] = best
        errors[mode] = float(np.nanmean(_errors(pred, dense.pos[sel], dense.first[sel])[0]))
        print(f"{mode:7s} {best:7.3f} s CPU  ({best / seconds['linear']:.2f}x linear)  "
              f"reconstruction mean {errors[mode]:.3f} m over {len(sel)} tracks", flush=True)
    print(json.dumps({"seconds": {k: round(v, 4) for k, v in seconds.items()},
                      "ratio_vs_linear": {k: round(v / seconds["linear"], 3) for k, v in seconds.items()},
                      "reconstruction_mean_m": {k: round(v, 4) for k, v in errors.items()},
                      "tracks": int(len(sel)), "frames": int(len(field.times))}))


if __name__ == "__main__":
    main()
