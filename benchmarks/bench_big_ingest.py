"""Ingest of a multi-gigabyte recording: peak resident memory and rate.

Writes (into a temporary folder, removed at the end; never committed) a ROS1 bag of at
least ``--gb`` GB: the scene of ``bench_ingest.py`` (a VLP-16-like scan of ground, walls and
30 people per frame, /tf of a robot driving at 0.3 m/s, /tf_static, a people-track topic),
uncompressed chunks because they are the fastest to write. Then runs ``fipp ingest`` on it
as a child process under ``/usr/bin/time -v`` (the child's own resource accounting when that
tool is missing) and prints the child's peak resident memory (target < 500 MB) and the
ingest rate: recording seconds and MB per second of wall time. The last line is one JSON
object. Not part of the test run.

Usage: nice python benchmarks/bench_big_ingest.py [--gb 2.0] [--points 30000] [--dir /tmp]
"""

from __future__ import annotations

import argparse
import json
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_ingest import make  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gb", type=float, default=2.0, help="size of the recording to write (GB)")
    ap.add_argument("--points", type=int, default=30000)
    ap.add_argument("--dir", default=None, help="where the temporary folder goes (default: the system's)")
    a = ap.parse_args()
    per_frame = a.points * 16 + 4000  # x y z intensity float32, plus tf and tracks
    frames = int(a.gb * 1e9 / per_frame) + 1
    fipp = Path(sys.executable).with_name("fipp")
    with tempfile.TemporaryDirectory(prefix="fipp-big-", dir=a.dir) as d:
        rec, out = Path(d) / "big.bag", Path(d) / "session"
        t = time.perf_counter()
        make(rec, "bag", frames, a.points, compress=False)
        write_s = time.perf_counter() - t
        size = rec.stat().st_size
        print(f"recording: {frames} frames x {a.points} points ({frames / 10:.0f} s), {size / 1e9:.2f} GB, "
              f"written in {write_s:.0f} s")
        cmd = [str(fipp), "ingest", str(rec), "-o", str(out)]
        timed = Path("/usr/bin/time").exists()
        t = time.perf_counter()
        proc = subprocess.run(["/usr/bin/time", "-v", *cmd] if timed else cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t
        if proc.returncode != 0:
            sys.exit(f"fipp ingest failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
        found = re.search(r"Maximum resident set size \(kbytes\): (\d+)", proc.stderr) if timed else None
        peak_kb = int(found.group(1)) if found else resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
        info = json.loads((out / "session.json").read_text())
        duration = float(info["time"]["duration_s"])
        frames_seen = int(info["cloud"]["frames"])
        shutil.rmtree(out, ignore_errors=True)
    peak_mb = peak_kb / 1024
    print(f"fipp ingest: {wall:.1f} s, peak resident memory {peak_mb:.0f} MB (target < 500), "
          f"{duration / wall:.1f} recording s/s, {size / 1e6 / wall:.0f} MB/s, {frames_seen} clouds")
    print(json.dumps({"size_gb": round(size / 1e9, 3), "frames": frames, "points_per_frame": a.points,
                      "recording_s": round(duration, 1), "ingest_s": round(wall, 1), "write_s": round(write_s, 1),
                      "peak_rss_mb": round(peak_mb, 1), "recording_s_per_s": round(duration / wall, 2),
                      "mb_per_s": round(size / 1e6 / wall, 1), "peak_ok": peak_mb < 500}))


if __name__ == "__main__":
    main()
