"""Peak memory of extract, validate and plan: a 10-minute recording against a 1-minute one, and
validation of 10,000 people coming and going against 100 over the same 10 minutes.

A crowd of 60 people walking in a 30 x 20 m hall (1.2 m/s, wandering headings, reflected
at the walls), tracked at 10 Hz for 1 and for 10 minutes, written as generic CSV tables
(``t,id,x,y,vx,vy``) and ingested into two sessions (not measured). Then, for each session,
``/usr/bin/time -v`` measures the peak resident memory of ``fipp extract`` (default grid:
0.15 m cells over the hall, 200 x 134 cells; every stamp stored: 600 or 6000 frames),
``fipp validate --protocol reconstruction``, ``fipp validate --protocol all`` (leave-one-out on
``--loo-tracks`` tracks, 4 by default: its memory is that of one track's lifespan, here the whole
recording, whatever the number of tracks; the time is ``benchmarks/bench_validate.py``'s) and
``fipp plan`` (across the hall, on the busiest frame), each in its own process. The field of 10
minutes is 6000 x 26 800 cells (1.45 GB in memory as it used to be held); the chunked store keeps
one chunk in memory.

People coming and going, over the same 10 minutes and the same 600,000 rows: 100 people in the
hall all the time (as above) against 10,000 people each walking through it for 6 s (from one side
towards the other, 1.2 m/s; about 100 in the hall at a time): 100 times the tracks, the same
rows; ``fipp validate --protocol all`` on both. (With as few rows per person as the many, 100
people for 6 s each, the rows and so the table grow 100-fold: ``--people-rows``.)

Last line: ``{"extract_ratio": ..., "validate_ratio": ..., "validate_all_ratio": ..., "plan_ratio": ...,
"people_validate_all_ratio": ...}`` (10 min / 1 min and 10,000 / 100 people peak RSS; the target is
at most 1.5), preceded by the MB figures and seconds.
Run with ``nice`` on a shared machine; ``--keep DIR`` keeps the sessions; ``--no-people`` skips
the second part.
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


def crowd_table(minutes: float, seed: int = 0, people: int = N_PEOPLE) -> pd.DataFrame:
    """``people`` (60) wandering in the hall for ``minutes`` (persistent ids), 10 Hz."""
    N_PEOPLE = people  # the module default, per table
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


def coming_and_going(people: int, minutes: float = 10.0, visible_s: float = 6.0, seed: int = 1) -> pd.DataFrame:
    """``people`` walking through the hall one after the other, each for ``visible_s`` (10 Hz), their
    entries spread evenly over ``minutes``; each a track of its own id."""
    rng = np.random.default_rng(seed)
    w, h = HALL
    steps = int(round(visible_s * RATE_HZ))
    span = minutes * 60 - visible_s
    start_k = np.round(np.sort(rng.uniform(0, span, people)) * RATE_HZ).astype(np.int64)
    east = rng.random(people) < 0.5
    x0 = np.where(east, rng.uniform(1, 8, people), rng.uniform(w - 8, w - 1, people))
    y0 = rng.uniform(2, h - 2, people)
    head = np.where(east, 0.0, np.pi) + rng.normal(0, 0.3, people)
    speed = rng.normal(1.2, 0.15, people)
    j = np.arange(steps)
    vx = (speed * np.cos(head))[:, None] * np.ones(steps)
    vy = (speed * np.sin(head))[:, None] * np.ones(steps)
    x = x0[:, None] + vx * j / RATE_HZ
    y = np.clip(y0[:, None] + vy * j / RATE_HZ, 0.5, h - 0.5)
    k = start_k[:, None] + j
    order = np.argsort(k.ravel(), kind="stable")
    ids = np.repeat(np.arange(1, people + 1), steps)
    return pd.DataFrame({"t": np.round(k.ravel()[order] / RATE_HZ, 3), "id": ids[order],
                         "x": x.ravel()[order].round(4), "y": y.ravel()[order].round(4),
                         "vx": vx.ravel()[order].round(4), "vy": vy.ravel()[order].round(4)})


def ingest(table: pd.DataFrame, work: Path, name: str) -> Path:
    """The table as a generic CSV, ingested into ``work/name`` (not measured)."""
    path = work / f"{name}.csv"
    table.to_csv(path, index=False)
    session = work / name
    subprocess.run([FIPP, "ingest", str(path), "--format", "csv", "-o", str(session), "--json"], check=True,
                   capture_output=True)
    return session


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
    ap.add_argument("--people", type=int, nargs=2, default=(100, 10_000), metavar=("FEW", "MANY"))
    ap.add_argument("--loo-tracks", type=int, default=4, help="leave-one-out tracks of validate --protocol all")
    ap.add_argument("--no-people", action="store_true", help="skip the people coming and going")
    ap.add_argument("--people-rows", action="store_true",
                    help="the few people walk 6 s each too (100 times fewer rows than the many)")
    args = ap.parse_args()
    loo = ["--loo-tracks", str(args.loo_tracks)]
    work = args.keep or Path(tempfile.mkdtemp(prefix="fipp-bench-memory-"))
    work.mkdir(parents=True, exist_ok=True)
    peaks: dict[str, dict[str, float]] = {}
    for minutes in args.minutes:
        session = ingest(crowd_table(minutes), work, f"crowd_{minutes:g}min")
        row: dict[str, float] = {}
        for stage, cmd in (("extract", ["extract", str(session), "--json"]),
                           ("validate", ["validate", str(session), "--protocol", "reconstruction", "--json"]),
                           ("validate_all", ["validate", str(session), "--protocol", "all", *loo, "--json"]),
                           ("plan", ["plan", str(session), "--start", "15,1", "--goal", "15,19", "--json"])):
            mb, s = timed(cmd)
            row[f"{stage}_mb"], row[f"{stage}_s"] = round(mb, 1), round(s, 1)
        flow = session / "flow.npz"
        row["flow_npz_mb"] = round(flow.stat().st_size / 1e6, 1)
        peaks[f"{minutes:g} min"] = row
        print(f"{minutes:g} min: " + ", ".join(f"{k} {v}" for k, v in row.items()), flush=True)
    short, long = (peaks[f"{m:g} min"] for m in args.minutes)
    ratios = {f"{s}_ratio": round(long[f"{s}_mb"] / short[f"{s}_mb"], 3)
              for s in ("extract", "validate", "validate_all", "plan")}
    if not args.no_people:
        crowd: list[float] = []
        for people in args.people:
            few = people == args.people[0] and not args.people_rows
            table = crowd_table(10.0, people=people) if few else coming_and_going(people)
            session = ingest(table, work, f"people_{people}{'_all' if few else ''}")
            subprocess.run([FIPP, "extract", str(session), "--json"], check=True, capture_output=True)
            mb, s = timed(["validate", str(session), "--protocol", "all", *loo, "--json"])
            crowd.append(mb)
            print(f"{people} people: validate_all_mb {mb:.1f}, validate_all_s {s:.1f}", flush=True)
        ratios["people_validate_all_ratio"] = round(crowd[1] / crowd[0], 3)
    print(json.dumps(ratios))


if __name__ == "__main__":
    main()
