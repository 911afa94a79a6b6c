"""Speed-up of ``fipp run`` over several recordings with 1, 2 and 4 Dask workers.

Four copies of ``tests/data/zara01_head.txt`` (ETH/UCY, 0.4 s frames) run as one batch
(``fipp run A B C D -o OUT``, default settings) serially (``--workers 1``) and on a local
Dask cluster (``--workers 2``, ``--workers 4``), each in a fresh output folder, wall time of
the whole command (cluster start-up included). The speed-up is bounded by the machine's
cores (``os.cpu_count()`` is printed) and, on a shared machine, by the other processes.
Last line: ``{"cores": ..., "seconds": {"1": ..., "2": ..., "4": ...}, "speedup": {"2": ..., "4": ...}}``.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FIPP = str(Path(sys.executable).with_name("fipp"))


def main() -> None:
    work = Path(tempfile.mkdtemp(prefix="fipp-bench-batch-"))
    recs = []
    for i in range(4):
        p = work / f"zara_{i}.txt"
        shutil.copy(ROOT / "tests" / "data" / "zara01_head.txt", p)
        recs.append(str(p))
    seconds: dict[str, float] = {}
    try:
        for n in (1, 2, 4):
            out = work / f"out_{n}"
            t0 = time.perf_counter()
            subprocess.run([FIPP, "run", *recs, "--format", "eth-ucy", "--dt", "0.4", "-o", str(out),
                            "--workers", str(n), "--json"], check=True, capture_output=True)
            seconds[str(n)] = round(time.perf_counter() - t0, 1)
            print(f"{n} worker(s): {seconds[str(n)]} s", flush=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    speedup = {n: round(seconds["1"] / seconds[n], 2) for n in ("2", "4")}
    print(json.dumps({"cores": os.cpu_count(), "seconds": seconds, "speedup": speedup}))


if __name__ == "__main__":
    main()
