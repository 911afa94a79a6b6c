"""Benchmark of the extract stage: time per frame, and the ratio against a per-cell Python loop.

A 200 x 200 grid of the default resolution (0.15 m cells: 30 x 30 m) and 50 pedestrians
walking in two opposite streams; the default model (``langevin``) and radius (1 m). The vectorised step is
timed as ``compute_field`` runs it per frame (neighbour pairs, model, memory update, output
frame). The loop baseline is ``fipp_cli.flow.models.reference_loop`` (the same equations,
one cell at a time in plain Python), timed on a few frames; both outputs must agree to 1e-9.

Runs on one core: BLAS/OpenMP thread pools are limited to 1 thread before numpy loads.
Times are CPU time of this (single-threaded) process, ``time.process_time``, best of several
runs: on a shared machine wall time mostly measures the other processes; the wall time of
the same runs is printed too.
Last line: one JSON object ``{"ratio_vs_loop": ..., "ms_per_frame": ...}``.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ[_v] = "1"

import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fipp_cli.config.extract import ExtractConfig  # noqa: E402
from fipp_cli.flow.extract import compute_field  # noqa: E402
from fipp_cli.flow.grid import Grid  # noqa: E402
from fipp_cli.flow.models import MODELS, neighbours, reference_loop  # noqa: E402
from fipp_cli.tracks import Tracks  # noqa: E402

N_PED, N_FRAMES, DT = 50, 200, 0.1


def crowd(rng: np.random.Generator, size: float) -> Tracks:
    """50 pedestrians in two opposite streams crossing a square of ``size`` m, N_FRAMES frames."""
    lo, hi = 0.1 * size, 0.9 * size
    y0 = rng.uniform(lo, hi, N_PED)
    x0 = rng.uniform(lo, hi, N_PED)
    vx = np.where(np.arange(N_PED) % 2 == 0, 1.3, -1.3) + rng.normal(0, 0.1, N_PED)
    vy = rng.normal(0, 0.2, N_PED)
    t = np.repeat(np.arange(N_FRAMES) * DT, N_PED)
    k = np.tile(np.arange(N_PED), N_FRAMES)
    x = (x0[k] + vx[k] * t - lo) % (hi - lo) + lo
    y = y0[k] + vy[k] * t
    df = pd.DataFrame({"t": t, "frame": np.repeat(np.arange(N_FRAMES), N_PED), "id": k,
                       "x": x, "y": y, "vx": vx[k], "vy": vy[k]})
    return Tracks(df, "world", "table")


def main() -> None:
    rng = np.random.default_rng(0)
    cfg = ExtractConfig(velocities="tracks", fill_gaps_s=0.0, output_rate_hz=None)
    grid = Grid(0.0, 0.0, cfg.resolution_m, 200, 200)
    tracks = crowd(rng, 200 * cfg.resolution_m)
    print(
        f"grid {grid.ny}x{grid.nx} of {grid.resolution} m, {N_PED} pedestrians, {N_FRAMES} frames, model {cfg.model}, "
        f"radius {cfg.radius_m} m, one thread"
    )
    compute_field(tracks, grid, cfg)  # warm-up
    # best of several runs, CPU time (the machine may be shared), wall time alongside
    cpu_runs, wall_runs = [], []
    for _ in range(5):
        c0, w0 = time.process_time(), time.perf_counter()
        field = compute_field(tracks, grid, cfg)
        cpu_runs.append(time.process_time() - c0)
        wall_runs.append(time.perf_counter() - w0)
    ms_frame = min(cpu_runs) / N_FRAMES * 1e3
    ms_frame_wall = min(wall_runs) / N_FRAMES * 1e3
    # the model step alone (neighbour pairs + model), all frames, best of 5
    frames = [tracks.table[tracks.table["frame"] == f] for f in range(N_FRAMES)]
    arrays = [
        (np.ascontiguousarray(f[["x", "y"]].to_numpy()), np.ascontiguousarray(f[["vx", "vy"]].to_numpy()))
        for f in frames
    ]
    step = []
    for _ in range(5):
        c0 = time.process_time()
        for pos, vel in arrays:
            MODELS[cfg.model](neighbours(grid, pos, vel, cfg.radius_m), cfg)
        step.append(time.process_time() - c0)
    ms_model = min(step) / N_FRAMES * 1e3
    # the per-cell loop on a few frames, and agreement
    n_loop = 3
    worst = 0.0
    loop_times, loop_out = [], []
    for pos, vel in arrays[:n_loop]:
        c0 = time.process_time()
        loop_out.append(reference_loop(grid, pos, vel, cfg))
        loop_times.append(time.process_time() - c0)
    ms_loop = min(loop_times) * 1e3
    for (pos, vel), (ref, ref_sup) in zip(arrays[:n_loop], loop_out, strict=False):
        got, sup = MODELS[cfg.model](neighbours(grid, pos, vel, cfg.radius_m), cfg).dense(grid.nx * grid.ny)
        worst = max(worst, float(np.abs(got - ref).max()))
        assert (sup == ref_sup).all(), "support masks differ"
    assert worst <= 1e-9, f"vectorised and loop outputs differ by {worst}"
    assert np.isfinite(field.u).all()
    ratio = ms_loop / ms_model
    print(
        f"vectorised model step: {ms_model:.3f} ms/frame; whole compute_field: {ms_frame:.3f} ms/frame "
        f"CPU (best of 5 runs; wall {ms_frame_wall:.3f} ms/frame)"
    )
    print(f"per-cell Python loop: {ms_loop:.1f} ms/frame CPU (best of {n_loop} frames); max |difference| {worst:.2e}")
    print(
        f"ratio (loop / vectorised model step): {ratio:.0f}x; (loop / whole compute_field): {ms_loop / ms_frame:.0f}x"
    )
    print(
        json.dumps(
            {
                "ratio_vs_loop": round(ms_loop / ms_frame, 1),
                "ms_per_frame": round(ms_frame, 3),
                "ms_per_frame_wall": round(ms_frame_wall, 3),
                "timer": "process_time",
                "ms_per_frame_model_step": round(ms_model, 3),
                "ms_per_frame_loop": round(ms_loop, 1),
                "max_abs_diff": worst,
                "grid": [grid.ny, grid.nx],
                "pedestrians": N_PED,
                "threads": 1,
            }
        )
    )


if __name__ == "__main__":
    main()
