"""Validation speed: seconds per protocol and recording seconds validated per wall second.

Recordings: the generated hall of ``bench_memory.py`` (60 people, 10 Hz; ``--minutes``, 10 by
default) and, with ``--sets``, the shared real sets (``scripts/measure_validation.py``'s names:
hotel, zara01, students003, hermes-uo, hermes-bo, thor1; read from /work/shared/data). Each is
ingested and extracted first (not measured). Then, in this process, ``run_validation`` with the
default settings and every protocol, once; its progress ticks split the time into
``reconstruction``, ``loo`` and ``forecast`` (wall and, with one worker, ``_cpu`` seconds; the
CPU share is robust to a loaded machine, the wall time is not); ``all`` is their sum. The baseline,
measured in the same run on the same recordings: ``validate.workers = 1`` against ``--workers``
(2); with ``--dense`` also issue 21's dense implementation (``tests/validate/dense_reference.py``,
reconstruction and forecast; its leave-one-out is the same per track, its time is quadratic in
the table only through copying it).

``--loo-tracks N`` limits leave-one-out to N evenly spread tracks (its time then is scaled to
every track, reported as ``loo_s`` with ``loo_measured_tracks``); 0, the default, measures every
track. Last line: one JSON object ``{recording: {workers: {protocol: seconds, ..., "realtime": x}}}``
(``realtime``: recording seconds per wall second of ``all``; the target is >= 2 on the hall,
>= 1 on the densest real set). Run with ``nice`` on a shared machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.util
import json
import resource
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "scripts"))

from bench_memory import crowd_table  # noqa: E402
from measure_validation import SETS  # noqa: E402  (the same shared real sets, one list)

from fipp_cli.config import FippConfig, replace_path  # noqa: E402
from fipp_cli.flow.dynamics import dynamics_forecaster  # noqa: E402
from fipp_cli.flow.extract import view_mask  # noqa: E402
from fipp_cli.pipeline import ensure_flow, open_or_ingest  # noqa: E402
from fipp_cli.session import Session  # noqa: E402
from fipp_cli.validate import protocols  # noqa: E402
from fipp_cli.validate.stage import extract_builder  # noqa: E402


def dense_module() -> Any:
    """Issue 21's dense validation, as the test suite keeps it."""
    spec = importlib.util.spec_from_file_location("dense_reference", ROOT / "tests/validate/dense_reference.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules["dense_reference"] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def sessions(args: argparse.Namespace, work: Path) -> dict[str, tuple[Session, FippConfig]]:
    """The recordings, ingested and extracted (not measured)."""
    out: dict[str, tuple[Session, FippConfig]] = {}
    if args.minutes > 0:
        table = work / f"hall_{args.minutes:g}min.csv"
        crowd_table(args.minutes).to_csv(table, index=False)
        cfg = FippConfig()
        session = open_or_ingest(table, work / f"hall_{args.minutes:g}min", cfg, "csv")
        out[f"hall_{args.minutes:g}min"] = (session, cfg)
    for name in [s for s in args.sets.split(",") if s]:
        path, fmt, dt = SETS[name]
        cfg = FippConfig() if dt is None else replace_path(FippConfig(), "ingest.dt_s", dt)
        out[name] = (open_or_ingest(path, work / name, cfg, fmt), cfg)
    return out


def measure(module: Any, session: Session, cfg: FippConfig, chosen: tuple[str, ...]) -> dict[str, float]:
    """Wall and CPU seconds of each protocol of ``chosen``, in one run: the progress ticks say
    when the reconstruction, the leave-one-out tracks and the forecast origins are done (CPU:
    this process and the worker processes it waited for)."""
    field = ensure_flow(session, cfg)
    tracks = session.read_tracks()
    visibility = session.read_visibility()
    builder = extract_builder(field, cfg, visibility)
    ticks: list[tuple[int, float, float]] = []

    def cpu() -> float:
        me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime

    def progress(done: int, total: int) -> None:
        ticks.append((done, time.perf_counter(), cpu()))

    t0, c0 = time.perf_counter(), cpu()
    result = module.run_validation(tracks, field, cfg.validate, builder, chosen, progress,
                                   forecaster=dynamics_forecaster(field.grid, cfg.extract), extract=cfg.extract,
                                   view=view_mask(visibility, field.grid))
    t_end, c_end = time.perf_counter(), cpu()
    n_loo = 0 if result.loo is None else result.loo.tracks
    at = {d: (t, c) for d, t, c in ticks}
    t_rec, c_rec = at.get(1, (t_end, c_end))
    t_loo, c_loo = at.get(1 + n_loo, (t_rec, c_rec)) if n_loo else (t_rec, c_rec)
    out = {"reconstruction": t_rec - t0, "reconstruction_cpu": c_rec - c0}
    if "loo" in chosen:
        out.update(loo=t_loo - t_rec, loo_cpu=c_loo - c_rec)
    if "forecast" in chosen:
        out.update(forecast=t_end - t_loo, forecast_cpu=c_end - c_loo)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="length of the generated hall (0: none)")
    ap.add_argument("--sets", default="", help="shared real sets, comma-separated (e.g. hermes-uo,thor1)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--loo-tracks", type=int, default=0)
    ap.add_argument("--dense", action="store_true", help="also time the dense implementation of issue 21")
    ap.add_argument("--keep", type=Path, default=None)
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="fipp-bench-validate-"))
    work.mkdir(parents=True, exist_ok=True)
    report: dict[str, dict[str, dict[str, float]]] = {}
    for name, (session, cfg0) in sessions(args, work).items():
        tracks = session.read_tracks()
        t = tracks.table["t"].to_numpy()
        duration = float(t.max() - t.min())
        n_tracks = int(tracks.table["id"].nunique())
        report[name] = {}
        variants: list[tuple[str, Any, int]] = [("workers1", protocols, 1), (f"workers{args.workers}", protocols,
                                                                              args.workers)]
        if args.dense:
            variants.insert(0, ("dense", dense_module(), 1))
        for label, module, workers in variants:
            v = dataclasses.replace(cfg0.validate, workers=workers, loo_max_tracks=args.loo_tracks)
            cfg = dataclasses.replace(cfg0, validate=v)
            chosen = ("reconstruction", "forecast") if label == "dense" else ("reconstruction", "loo", "forecast")
            secs = measure(module, session, cfg, chosen)
            if "loo" in secs and args.loo_tracks:
                measured = min(args.loo_tracks, n_tracks)
                secs["loo_measured_tracks"] = measured
                for key in ("loo", "loo_cpu"):  # scaled to every track (an upper bound: short tracks are skipped)
                    secs[key] *= n_tracks / measured
            total = sum(s for k, s in secs.items() if k in protocols.PROTOCOLS)
            secs["all_cpu"] = sum(s for k, s in secs.items() if k.endswith("_cpu"))
            secs = {k: round(s, 2) for k, s in secs.items()}
            secs["all"] = round(total, 2)
            secs["realtime"] = round(duration / total, 3) if total > 0 and "loo" in secs else float("nan")
            has_all = "loo" in secs and secs["all_cpu"] > 0
            secs["realtime_cpu"] = round(duration / secs["all_cpu"], 3) if has_all else float("nan")
            if workers > 1:  # the forked workers' CPU is not this process's (nor reliably its children's)
                secs = {k: v for k, v in secs.items() if not k.endswith("_cpu")}
            report[name][label] = secs
            print(f"{name} ({duration:.0f} s, {n_tracks} tracks) {label}: "
                  + ", ".join(f"{k} {v}" for k, v in secs.items()), flush=True)
        base, par = report[name]["workers1"], report[name][f"workers{args.workers}"]
        report[name]["speedup_workers"] = {"all": round(base["all"] / par["all"], 3) if par["all"] else np.nan}
    print(json.dumps(report))


if __name__ == "__main__":
    main()
