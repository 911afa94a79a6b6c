"""One long recording: ``fipp run SESSION`` serially against ``fipp run SESSION --workers 2`` (extract by time windows).

The 30 x 20 m hall of ``bench_memory.py`` (60 people, 10 Hz, default 10 minutes) written as a CSV
table and ingested once (not measured); each round copies that session and runs ``fipp run`` on
the copy, serially and with ``--workers 2`` (cluster start-up included), in alternating order,
under ``nice``. Printed per run: wall seconds, the CPU seconds of the command and its children
(the Dask workers), the 1-minute load average before it, and the stage seconds ``--json`` gives;
then whether ``metrics.json`` (timings aside) and ``flow.npz`` are identical between the two.
``--config FILE`` passes a configuration to both (e.g. a lighter validation, so that what the
split changes is not drowned by the serial stages). The machine is shared: the load is printed.

Last line: ``{"minutes": ..., "serial_s": [...], "workers2_s": [...], "ratio": serial/workers2 of the medians,
"metrics_identical": ..., "flow_identical": ..., "stages_s": {...}, "load": [...]}``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_memory import crowd_table  # the same hall

FIPP = str(Path(sys.executable).with_name("fipp"))


def _untimed(doc: Any) -> Any:
    """metrics.json without what measures time or names the folder."""
    if isinstance(doc, dict):
        return {k: _untimed(v) for k, v in doc.items() if not (k.endswith(("seconds", "_ms")) or k == "session")}
    if isinstance(doc, list):
        return [_untimed(v) for v in doc]
    return doc


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run_once(base: Path, dest: Path, workers: int, config: Path | None) -> dict[str, Any]:
    """``nice fipp run`` on a fresh copy of the ingested session: wall, CPU, load, stage seconds."""
    shutil.copytree(base, dest)
    cmd = ["nice", "-n", "10", FIPP, "run", str(dest), "--json"]
    if workers > 1:
        cmd += ["--workers", str(workers)]
    if config is not None:
        cmd += ["--config", str(config)]
    load, c0, t0 = os.getloadavg()[0], _cpu_children(), time.perf_counter()
    res = subprocess.run(cmd, capture_output=True, text=True)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - c0
    if res.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(cmd)} failed ({res.returncode}):\n{res.stderr[-2000:]}")
    stages = json.loads(res.stdout)["sessions"][0]["stages"]
    return {"wall_s": round(wall, 1), "cpu_s": round(cpu, 1), "load": round(load, 2),
            "stages_s": {k: v["seconds"] for k, v in stages.items()},
            "metrics": _untimed(json.loads((dest / "metrics.json").read_text())),
            "flow": hashlib.sha256((dest / "flow.npz").read_bytes()).hexdigest()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--config", type=Path, default=None, help="a fipp configuration for both runs")
    ap.add_argument("--keep", type=Path, default=None, help="keep the table and sessions in this folder")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="fipp-bench-split-"))
    work.mkdir(parents=True, exist_ok=True)
    table, base = work / "hall.csv", work / "hall"
    crowd_table(args.minutes).to_csv(table, index=False)
    subprocess.run([FIPP, "ingest", str(table), "--format", "csv", "-o", str(base), "--json"], check=True,
                   capture_output=True)
    runs: dict[str, list[dict[str, Any]]] = {"serial": [], "workers": []}
    try:
        for r in range(args.rounds):
            order = ("serial", "workers") if r % 2 == 0 else ("workers", "serial")
            for mode in order:
                out = run_once(base, work / f"{mode}_{r}", args.workers if mode == "workers" else 1, args.config)
                runs[mode].append(out)
                print(f"round {r + 1} {mode:<7}: {out['wall_s']} s wall, {out['cpu_s']} CPU-s, load "
                      f"{out['load']}, stages {out['stages_s']}", flush=True)
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    every = runs["serial"] + runs["workers"]
    same_metrics = all(o["metrics"] == every[0]["metrics"] for o in every)
    same_flow = all(o["flow"] == every[0]["flow"] for o in every)
    print(f"metrics.json identical (timings aside): {same_metrics}; flow.npz identical: {same_flow}")

    def median(mode: str, key: str = "wall_s") -> float:
        vals = sorted(o[key] for o in runs[mode])
        return vals[len(vals) // 2] if len(vals) % 2 else (vals[len(vals) // 2 - 1] + vals[len(vals) // 2]) / 2

    stages = {mode: {k: round(sum(o["stages_s"][k] for o in runs[mode]) / len(runs[mode]), 1)
                     for k in runs[mode][0]["stages_s"]} for mode in runs}
    print(json.dumps({"minutes": args.minutes, "workers": args.workers,
                      "serial_s": [o["wall_s"] for o in runs["serial"]],
                      "workers2_s": [o["wall_s"] for o in runs["workers"]],
                      "ratio": round(median("serial") / median("workers"), 3),
                      "cpu_s": {m: [o["cpu_s"] for o in runs[m]] for m in runs},
                      "metrics_identical": same_metrics, "flow_identical": same_flow,
                      "stages_s": stages, "load": [o["load"] for o in every]}))


if __name__ == "__main__":
    main()
