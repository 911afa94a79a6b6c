"""A seeded fuzz campaign over fipp: thousands of damaged and hostile inputs, counts per class.

    .venv/bin/python scripts/fuzz_campaign.py --seed 7 --scale 60 [--timeout 120] [--show internal,silent]

Cases (tests/robustness/battery.py): truncations and byte overwrites of a cut of the moving MCAP and
the ROS1 bag, salvage of truncations, hostile tables and message contents, tampered sessions and
hostile configs. Each case runs in a child process under a timeout (a hang is a class too); the
last line is one JSON object with the counts per class and per family.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.robustness.battery import GOOD, all_cases, run_case, small_sources  # noqa: E402


def _child(args: tuple[int, int, int, str, str]) -> tuple[str, str, str, str]:
    seed, scale, index, src_root, work = args
    src = small_sources(Path(src_root))
    case = all_cases(src, seed, scale)[index]
    try:
        cls, tail = run_case(case, Path(work) / f"c{index}")
    except Exception as exc:  # a case that could not even be built counts as internal
        cls, tail = "internal", f"{type(exc).__name__}: {exc}"[:200]
    return case.family, case.name, cls, tail


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scale", type=int, default=40, help="cases per family and container")
    ap.add_argument("--timeout", type=float, default=120.0, help="s per case; longer is a hang")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--show", default="internal,unclear,silent,hang", help="classes whose cases are listed")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="fipp-fuzz-") as tmp:
        src_root = Path(tmp) / "src"
        src = small_sources(src_root)
        n = len(all_cases(src, a.seed, a.scale))
        counts: Counter[str] = Counter()
        families: dict[str, Counter[str]] = {}
        shown = set(a.show.split(","))
        t0 = time.time()
        ctx = mp.get_context("fork")
        with ctx.Pool(a.jobs, maxtasksperchild=20) as pool:
            pending = [(i, pool.apply_async(_child, ((a.seed, a.scale, i, str(src_root), tmp),))) for i in range(n)]
            for i, res in pending:
                try:
                    family, name, cls, tail = res.get(timeout=a.timeout)
                except mp.TimeoutError:
                    family, name, cls, tail = "?", f"case {i}", "hang", f"over {a.timeout:g} s"
                counts[cls] += 1
                families.setdefault(family, Counter())[cls] += 1
                if cls in shown:
                    print(f"{cls:10s} {family:24s} {name:40s} {tail}", flush=True)
        bad = sum(v for k, v in counts.items() if k not in GOOD)
        print(f"{n} cases in {time.time() - t0:.0f} s: " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))
              + f"; failures {bad}")
        print(json.dumps({"seed": a.seed, "cases": n, "classes": dict(counts),
                          "families": {f: dict(c) for f, c in sorted(families.items())}}))


if __name__ == "__main__":
    main()
