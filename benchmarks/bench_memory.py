"""Peak memory of extract, validate (reconstruction) and plan: a 10-minute recording against a 1-minute one.

A crowd of 60 people walking in a 30 x 20 m hall (1.2 m/s, wandering headings, reflected
at the walls), tracked at 10 Hz for 1 and for 10 minutes, written as generic CSV tables
(``t,id,x,y,vx,vy``) and ingested into two sessions (not measured). Then, for each session,
``/usr/bin/time -v`` measures the peak resident memory of ``fipp extract`` (default grid:
0.15 m cells over the hall, 200 x 134 cells; every stamp stored: 600 or 6000 frames),
``fipp validate --protocol reconstruction`` and ``fipp plan`` (across the hall, on the busiest frame), each
in its own process. The field of 10 minutes is 6000 x 26 800 cells (1.45 GB in memory as
it used to be held); the chunked store keeps one chunk in memory.

Last line: ``{"extract_ratio": ..., "validate_ratio": ..., "plan_ratio": ...}`` (10 min / 1 min
peak RSS; the target is at most 1.5), preceded by the MB figures and seconds.
Run with ``nice`` on a shared machine; ``--keep DIR`` keeps the sessions.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
FIPP = str(Path(sys.executable).with_name("fipp"))
N_PEOPLE, RATE_HZ, HALL = 60, 10.0, (30.0, 20.0)


def crowd_table(minutes: float, seed: int = 0) -> pd.DataFrame:
    """60 people wandering in the hall for ``minutes`` (persistent ids), 10 Hz."""
    rng = np.random.default_rng(seed)
    steps = int(round(minutes * 60 * RATE_HZ))
    dt = 1.0 / RATE_HZ
    w, h = HALL
    pos = np.column_stack([rng.uniform(1, w - 1, N_PEOPLE), rng.uniform(1, h - 1, N_PEOPLE)])
    head = rng.uniform(-np.pi, np.pi, N_PEOPLE)
    # two main streams (half east, half west) with wandering
    head = np.where(np.arange(N_PEOPLE) % 2 == 0, 0.0, np.pi) + rng.normal(0, 0.3, N_PEOPLE)
    speed = rng.normal(1.2, 0.15, N_PEOPLE)
    out = np.empty((steps, N_PEOPLE, 4))
    for k in range(steps):
        head += rng.normal(0, 0.05, N_PEOPLE)
        vel = speed[:, None] * np.column_stack([np.cos(head), np.sin(head)])
        nxt = pos + vel * dt
        for axis, hi in ((0, w - 0.5), (1, h - 0.5)):  # reflect at the walls
            bounce = (nxt[:, axis] < 0.5) | (nxt[:, axis] > hi)
            vel[bounce, axis] *= -1
            head[bounce] = np.arctan2(vel[bounce, 1], vel[bounce, 0])
            nxt[bounce, axis] = pos[bounce, axis] + vel[bounce, axis] * dt
        pos = nxt
        out[k, :, :2] = pos
        out[k, :, 2:] = vel
    t = np.repeat(np.arange(steps) * dt, N_PEOPLE)
    ids = np.tile(np.arange(1, N_PEOPLE + 1), steps)
    flat = out.reshape(-1, 4)
    return pd.DataFrame({"t": np.round(t, 3), "id": ids, "x": flat[:, 0].round(4), "y": flat[:, 1].round(4),
                         "vx": flat[:, 2].round(4), "vy": flat[:, 3].round(4)})


def timed(args: list[str]) -> tuple[float, float]:
    """(peak RSS MB, wall s) of one fipp command under /usr/bin/time -v."""
    res = subprocess.run(["/usr/bin/time", "-v", FIPP, *args], capture_output=True, text=True)
    if res.returncode not in (0, 1):  # 1: a failed validation check is still a measurement
        raise SystemExit(f"fipp {' '.join(args)} failed ({res.returncode}):\n{res.stderr[-2000:]}")
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", res.stderr)
    wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([\d:.]+)", res.stderr)
    assert rss and wall, res.stderr[-500:]
    parts = [float(p) for p in wall.group(1).split(":")]
    seconds = sum(p * 60 ** i for i, p in enumerate(reversed(parts)))
    return int(rss.group(1)) / 1024, seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--keep", type=Path, default=None, help="keep the tables and sessions in this folder")
    ap.add_argument("--minutes", type=float, nargs=2, default=(1.0, 10.0), metavar=("SHORT", "LONG"))
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="fipp-bench-memory-"))
    work.mkdir(parents=True, exist_ok=True)
    peaks: dict[str, dict[str, float]] = {}
    for minutes in args.minutes:
        name = f"crowd_{minutes:g}min"
        table = work / f"{name}.csv"
        crowd_table(minutes).to_csv(table, index=False)
        session = work / name
        subprocess.run([FIPP, "ingest", str(table), "--format", "csv", "-o", str(session), "--json"], check=True,
                       capture_output=True)
        row: dict[str, float] = {}
        for stage, cmd in (("extract", ["extract", str(session), "--json"]),
                           ("validate", ["validate", str(session), "--protocol", "reconstruction", "--json"]),
                           ("plan", ["plan", str(session), "--start", "15,1", "--goal", "15,19", "--json"])):
            mb, s = timed(cmd)
            row[f"{stage}_mb"], row[f"{stage}_s"] = round(mb, 1), round(s, 1)
        flow = session / "flow.npz"
        row["flow_npz_mb"] = round(flow.stat().st_size / 1e6, 1)
        peaks[f"{minutes:g} min"] = row
        print(f"{minutes:g} min: " + ", ".join(f"{k} {v}" for k, v in row.items()), flush=True)
    short, long = (peaks[f"{m:g} min"] for m in args.minutes)
    ratios = {f"{s}_ratio": round(long[f"{s}_mb"] / short[f"{s}_mb"], 3) for s in ("extract", "validate", "plan")}
    print(json.dumps(ratios))


if __name__ == "__main__":
    main()
