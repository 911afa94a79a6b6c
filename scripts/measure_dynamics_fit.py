"""The map of dynamics: fipp's sector moments against Gaussian mixtures fitted per cell.

fipp's map (``fipp_cli/flow/dynamics.py``) is a discretised circular mixture: per 1 m cell,
one component per direction sector, its moments accumulated by one ``np.bincount``. The
library alternative is a mixture fitted to each cell's observed velocity vectors:
scikit-learn's ``GaussianMixture`` (full covariances, 1..``--kmax`` components chosen by BIC,
cells with fewer than ``--min-obs`` moving rows get one component, their mean). Both are used
by the same CLiFF-LHMP-style predictor (``predict``: the fitted components fill the map's
component slots), on exactly the forecast cases of ``fipp validate`` (causal: the map at an
origin holds only rows up to it). ``GaussianMixture`` takes no sample weights, so the fitted
map is undecayed; with ``dynamics_tau_s`` 600 s the sector map's weights over a half are
0.6-1.

Prints, per set and part, the dynamics predictor's ADE at each horizon under both maps (and
CVM on the same cases), and the mean time to build one map. Needs scikit-learn
(a dependency of fipp since fipp train-detector fits its detectors with it).

Usage:
  .venv/bin/python scripts/measure_dynamics_fit.py OUT.jsonl [--sets hotel,...] [--part first]
      [--kmax 3] [--min-obs 8] [--other NAME=FILE ...]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def gmm_map(observed: Any, grid: Any, cfg: Any, t0: float, kmax: int, min_obs: int, stats: dict[str, float]) -> Any:
    """A ``DynamicsMap`` whose component slots hold per-cell Gaussian mixtures of the velocities."""
    from sklearn.mixture import GaussianMixture

    from fipp_cli.flow.dynamics import DynamicsMap

    t_start = time.perf_counter()
    tab = observed.table
    t = tab["t"].to_numpy(dtype=np.float64)
    keep = t <= t0 + 1e-9
    xy = tab[["x", "y"]].to_numpy(dtype=np.float64)[keep]
    vel = tab[["vx", "vy"]].to_numpy(dtype=np.float64)[keep]
    ok = np.isfinite(xy).all(axis=1) & np.isfinite(vel).all(axis=1)
    xy, vel = xy[ok], vel[ok]
    m = DynamicsMap.empty(grid, cfg, t0)
    iy, ix, inside = grid.index(xy[:, 0], xy[:, 1])
    speed = np.hypot(vel[:, 0], vel[:, 1])
    moving = inside & (speed >= cfg.dynamics_min_speed_mps)
    still = inside & ~moving
    np.add.at(m.still, (iy[still], ix[still]), 1.0)
    cell = iy * grid.nx + ix
    order = np.argsort(cell[moving], kind="stable")
    cm, vm = cell[moving][order], vel[moving][order]
    bounds = np.flatnonzero(np.diff(cm)) + 1
    for a, b in zip(np.r_[0, bounds], np.r_[bounds, len(cm)], strict=False):
        if b <= a:
            continue
        c = int(cm[a])
        cy, cx = divmod(c, grid.nx)
        v = vm[a:b]
        n = len(v)
        if n < min_obs:
            means, weights, covs = v.mean(axis=0)[None], np.ones(1), np.zeros((1, 2, 2))
        else:
            best, best_bic = None, np.inf
            for k in range(1, min(kmax, n // min_obs) + 1):
                g = GaussianMixture(k, covariance_type="full", random_state=0, reg_covar=1e-4).fit(v)
                bic = g.bic(v)
                if bic < best_bic:
                    best, best_bic = g, bic
            assert best is not None
            means, weights, covs = best.means_, best.weights_, best.covariances_
        k = min(len(weights), m.bins)
        w = weights[:k] * n
        m.weight[cy, cx, :k] = w
        m.vx[cy, cx, :k] = means[:k, 0] * w
        m.vy[cy, cx, :k] = means[:k, 1] * w
        s = np.hypot(means[:k, 0], means[:k, 1])
        m.speed[cy, cx, :k] = s * w
        m.speed2[cy, cx, :k] = (s**2 + np.trace(covs[:k], axis1=1, axis2=2)) * w
    stats["maps"] = stats.get("maps", 0) + 1
    stats["seconds"] = stats.get("seconds", 0.0) + time.perf_counter() - t_start
    return m


def _f3(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("--sets", default="hotel,zara01,students003,hermes-uo,hermes-bo,thor1")
    ap.add_argument("--part", default="first")
    ap.add_argument("--kmax", type=int, default=3)
    ap.add_argument("--min-obs", type=int, default=8)
    ap.add_argument("--other", action="append", default=[], metavar="NAME=FILE")
    args = ap.parse_args()

    from measure_generalisation import part, with_others

    from fipp_cli.config import FippConfig
    from fipp_cli.flow.dynamics import build_dynamics, dynamics_grid, predict
    from fipp_cli.flow.extract import compute_field, grid_for
    from fipp_cli.recordings.tables import read_table
    from fipp_cli.tracks import Tracks, finite_difference_velocities
    from fipp_cli.validate.protocols import run_validation

    cfg = FippConfig()
    sets, names = with_others(args.other, args.sets)
    for name in names:
        path, fmt, dt = sets[name]
        base = read_table(path, fmt, dt)
        tab = part(base.table, args.part).sort_values(["t", "id"], kind="stable").reset_index(drop=True)
        v = finite_difference_velocities(tab)
        tracks = Tracks(tab.assign(vx=v[:, 0], vy=v[:, 1]), base.frame_id, base.velocity_source)
        grid = grid_for(tracks, cfg.extract)
        field = compute_field(tracks, grid, cfg.extract)
        dgrid = dynamics_grid(grid, cfg.extract)

        def build(sub: Any, times: np.ndarray, grid: Any = grid) -> Any:
            return compute_field(sub, grid, cfg.extract, None, times)

        result: dict[str, Any] = {"set": name, "part": args.part, "kmax": args.kmax, "min_obs": args.min_obs}
        for fit in ("sectors", "gmm"):
            stats: dict[str, float] = {}

            def forecaster(observed: Any, t0: float, start: np.ndarray, velocity: np.ndarray, leads: np.ndarray,
                           fit: str = fit, stats: dict[str, float] = stats, dgrid: Any = dgrid) -> np.ndarray:
                if fit == "gmm":
                    dmap = gmm_map(observed, dgrid, cfg.extract, t0, args.kmax, args.min_obs, stats)
                else:
                    t_start = time.perf_counter()
                    dmap = build_dynamics(observed, dgrid, cfg.extract, t0)
                    stats["maps"] = stats.get("maps", 0) + 1
                    stats["seconds"] = stats.get("seconds", 0.0) + time.perf_counter() - t_start
                return predict(dmap, start, velocity, leads, cfg.extract)

            res = run_validation(tracks, field, cfg.validate, build, ("forecast",), forecaster=forecaster,
                                 extract=cfg.extract)
            fc = res.summary()["forecast"]
            result[fit] = {h: {"cases": s["cases"], "dynamics_ade_m": s["dynamics_ade_m"], "cvm_ade_m": s["cvm_ade_m"]}
                           for h, s in fc.items()}
            result[fit]["ms_per_map"] = 1e3 * stats.get("seconds", 0.0) / max(stats.get("maps", 1), 1)
        with open(args.out, "a") as fh:
            fh.write(json.dumps(result) + "\n")
        for h in result["sectors"]:
            if h == "ms_per_map":
                continue
            s, g = result["sectors"][h], result["gmm"][h]
            print(f"| {name} | {args.part} | {h} | {s['cases']} | {_f3(s['cvm_ade_m'])} | {_f3(s['dynamics_ade_m'])} | "
                  f"{_f3(g['dynamics_ade_m'])} | {result['sectors']['ms_per_map']:.1f} | "
                  f"{result['gmm']['ms_per_map']:.0f} |", flush=True)


if __name__ == "__main__":
    main()
