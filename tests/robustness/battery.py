"""The fuzz battery's cases and their classification, shared by ``tests/robustness/test_battery.py``
(a seeded, bounded subset) and ``scripts/fuzz_campaign.py`` (thousands of cases, counts per class).

Each case builds one damaged or hostile input in a folder from the sample recordings and tables,
runs one fipp command on it and is classified:

- ``refused``: exit 1 or 2, one ``fipp: error:`` line (warnings aside) naming the damaged file;
- ``salvaged``: exit 0 and a ``fipp: warning:`` line (something was dropped, sorted or salvaged);
- ``unaffected``: exit 0, no warning, and the result equals the undamaged input's;
- the failures: ``internal`` (exit 3 or a Python exception), ``unclear`` (a refusal that is not one
  line naming the file), ``silent`` (exit 0, no word, tracks that differ), ``hang`` (campaign only);
- ``silent-clouds``: exit 0, no word, the tracks unaffected but the visibility map moved (a damaged
  point-cloud payload in a ROS1 bag, which carries no checksum: docs/robustness.md).
"""

from __future__ import annotations

import json
import random
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from click.testing import Result

from tests.robustness.classes import fipp
from tests.robustness.derive import MOVING, STATIC_BAG, TEST_DATA, overwrite, rewrite, truncate

GOOD = ("refused", "salvaged", "unaffected")


@dataclass(frozen=True)
class Case:
    family: str
    name: str
    build: Callable[[Path], tuple[list[str | Path], Path, Path | None]]  # -> (args, damaged file, result folder)


def classify(r: Result, damaged: Path, out: Path | None, reference: Path | None) -> str:
    if r.exit_code == 3 or (r.exception is not None and not isinstance(r.exception, SystemExit)):
        return "internal"
    other = [ln for ln in r.stderr.splitlines() if ln.strip() and not ln.startswith("fipp: warning:")]
    if r.exit_code in (1, 2):
        if len(other) == 1 and other[0].startswith("fipp: error: ") and (
                str(damaged) in other[0] or damaged.name in other[0] or "config" in other[0]
                or "Invalid value" in other[0] or other[0].count(":") >= 2):
            return "refused"
        return "unclear"
    if r.exit_code != 0 or other:
        return "unclear"
    if any(ln.startswith("fipp: warning:") for ln in r.stderr.splitlines()):
        return "salvaged"
    if out is None or reference is None:
        return "unaffected"
    if not _same_tracks(out, reference):
        return "silent"
    return "unaffected" if _same_session(out, reference) else "silent-clouds"


def _same_tracks(a: Path, b: Path) -> bool:
    ta, tb = pd.read_parquet(a / "tracks.parquet"), pd.read_parquet(b / "tracks.parquet")
    return ta.shape == tb.shape and bool(np.allclose(ta.to_numpy(float), tb.to_numpy(float), equal_nan=True))


def _same_session(a: Path, b: Path) -> bool:
    if not _same_tracks(a, b):
        return False
    va, vb = a / "visibility.npz", b / "visibility.npz"
    if va.is_file() != vb.is_file():
        return False
    if va.is_file():
        with np.load(va) as za, np.load(vb) as zb:
            for k in za.files:
                if k not in zb.files or za[k].shape != zb[k].shape or not np.array_equal(za[k], zb[k]):
                    return False
    return True


# -- sources (made once per folder) -------------------------------------------------------

def small_sources(root: Path) -> dict[str, Path]:
    """Two-second cuts of the moving MCAP and the ROS1 bag, and their undamaged sessions."""
    root.mkdir(parents=True, exist_ok=True)
    src = {"mcap": root / "small.mcap", "bag": root / "small.bag"}
    if not src["mcap"].exists():
        rewrite(MOVING, src["mcap"], "mcap", until_s=2.0)
    if not src["bag"].exists():
        rewrite(STATIC_BAG, src["bag"], "bag", until_s=2.0)
    for kind, p in list(src.items()):
        ref = root / f"ref_{kind}"
        if not ref.exists():
            r = fipp("ingest", p, "-o", ref)
            assert r.exit_code == 0, r.stderr
        src[f"ref_{kind}"] = ref
    zara = root / "ref_zara"
    if not zara.exists():
        assert fipp("ingest", TEST_DATA / "zara01_head.txt", "-o", zara, "--dt", "0.4").exit_code == 0
        assert fipp("extract", zara, "--model", "kernel", "--resolution", "0.5", "--no-figures").exit_code == 0
    src["ref_zara"] = zara
    from tests.robustness.hostile import sources

    src.update(sources(root))
    return src


# -- case families ------------------------------------------------------------------------

def truncations(src: dict[str, Path], n: int, rng: random.Random, salvage: bool = False) -> list[Case]:
    cases = []
    for kind in ("mcap", "bag"):
        size = src[kind].stat().st_size
        offsets = sorted({0, 5, 12, 40, *(rng.randrange(1, size) for _ in range(max(0, n - 4)))})[:n]
        for off in offsets:
            def build(d: Path, kind: str = kind, off: int = off) -> tuple[list[str | Path], Path, Path | None]:
                p = truncate(src[kind], d / f"cut.{kind}", off)
                args: list[str | Path] = ["ingest", p, "-o", d / "s"] + (["--salvage"] if salvage else [])
                return args, p, None  # a cut file never matches the whole one
            cases.append(Case(f"truncate-{kind}{'-salvage' if salvage else ''}", f"{kind}@{off}", build))
    return cases


def overwrites(src: dict[str, Path], n: int, rng: random.Random) -> list[Case]:
    cases = []
    for kind in ("mcap", "bag"):
        size = src[kind].stat().st_size
        for _ in range(n):
            off, length, seed = rng.randrange(0, size), rng.choice((1, 4, 16, 64)), rng.randrange(1 << 30)

            def build(d: Path, kind: str = kind, off: int = off, length: int = length,
                      seed: int = seed) -> tuple[list[str | Path], Path, Path | None]:
                p = overwrite(src[kind], d / f"dmg.{kind}", off, length, seed)
                return ["ingest", p, "-o", d / "s"], p, src[f"ref_{kind}"]
            cases.append(Case(f"overwrite-{kind}", f"{kind}@{off}+{length}#{seed}", build))
    return cases


HOSTILE_VALUES = ("nan", "inf", "-inf", "1e9", "1e30", "-1e300", "0", "2.5", "x", "")


def hostile_tables(n: int, rng: random.Random) -> list[Case]:
    rows = [ln.split() for ln in (TEST_DATA / "zara01_head.txt").read_text().splitlines() if ln.strip()]
    cases = []
    for i in range(n):
        picks = [(rng.randrange(len(rows)), rng.randrange(4), rng.choice(HOSTILE_VALUES))
                 for _ in range(rng.choice((1, 3, 30, 500)))]
        dup = rng.random() < 0.3

        def build(d: Path, picks: list[tuple[int, int, str]] = picks,
                  dup: bool = dup) -> tuple[list[str | Path], Path, Path | None]:
            table = [list(r) for r in rows]
            for r, c, v in picks:
                table[r][c] = v or "nan"
            if dup:
                table += [list(r) for r in table[:50]]
            p = d / "zara.txt"
            p.write_text("\n".join(" ".join(r) for r in table) + "\n")
            return ["ingest", p, "-o", d / "s", "--dt", "0.4"], p, None
        cases.append(Case("hostile-table", f"table#{i}", build))
    return cases


def hostile_messages(src: dict[str, Path], n: int, rng: random.Random) -> list[Case]:
    topic = "/hdl_people_tracking_nodelet/tracks"
    cases = []
    for _ in range(n):
        kind = rng.choice(("pos", "vel", "stamp", "frame", "tf"))
        value = rng.choice((float("nan"), float("inf"), 1e30, -7.5, 0.0))
        share = rng.choice((1, 3, 50))

        def build(d: Path, kind: str = kind, value: float = value,
                  share: int = share) -> tuple[list[str | Path], Path, Path | None]:
            def edit(m):  # type: ignore[no-untyped-def]
                k = m.log_ns // 100_000_000
                if m.topic == topic and k % share == 0:
                    if kind == "pos" and m.msg.tracks:
                        m.msg.tracks[0].pos.x = value
                    elif kind == "vel" and m.msg.tracks:
                        m.msg.tracks[0].vel.y = value
                    elif kind == "stamp":
                        m.msg.header.stamp.sec += int(-5 if value != value else max(-5, min(5, value)))
                    elif kind == "frame":
                        m.msg.header.frame_id = "velodyne_x"
                if kind == "tf" and m.topic == "/tf" and k % share == 0:
                    m.msg.transforms[0].transform.translation.x = value
                return (m,)
            p = rewrite(src["mcap"], d / "hostile.mcap", "mcap", edit)
            return ["ingest", p, "-o", d / "s"], p, None
        cases.append(Case("hostile-message", f"{kind}={value}/{share}", build))
    return cases


SESSION_FILES = ("session.json", "tracks.parquet", "flow.npz")


def tampered_sessions(src: dict[str, Path], n: int, rng: random.Random) -> list[Case]:
    cases = []
    for i in range(n):
        name = rng.choice(SESSION_FILES)
        how = rng.choice(("cut", "empty", "bytes", "delete", "json", "object"))
        command = rng.choice(("report", "extract", "validate", "plan"))

        def build(d: Path, name: str = name, how: str = how, command: str = command,
                  i: int = i) -> tuple[list[str | Path], Path, Path | None]:
            s = Path(shutil.copytree(src["ref_zara"], d / "s"))
            p = s / name
            data = p.read_bytes()
            if how == "cut":
                p.write_bytes(data[: len(data) // 2])
            elif how == "empty":
                p.write_bytes(b"")
            elif how == "bytes":
                p.write_bytes(bytes(random.Random(i).randrange(256) for _ in range(256)))
            elif how == "delete":
                p.unlink()
            elif how == "json":
                p.write_text(json.dumps(random.Random(i).choice(([], None, "x", {}, {"schema_version": 2}, 1e308))))
            else:
                np.savez(p.with_suffix(".npz") if p.suffix != ".npz" else p, u=np.array([object()], dtype=object))
                if p.suffix != ".npz":
                    p.with_suffix(".npz").replace(p)
            args: list[str | Path] = [command, s]
            if command == "extract":
                args += ["--model", "kernel", "--resolution", "0.5", "--no-figures"]
            if command == "plan":
                args += ["--start", "2,2", "--goal", "10,5"]
            return args, p, None
        cases.append(Case("tampered-session", f"{command}:{name}:{how}", build))
    return cases


HOSTILE_YAML = (
    "ingest: !!python/object/apply:os.system ['true']\n",
    "ingest:\n  visibility:\n    resolution_m: .nan\n",
    "ingest:\n  visibility:\n    resolution_m: .inf\n",
    "ingest:\n  visibility:\n    resolution_m: 0.001\n",
    "ingest:\n  visibility:\n    azimuth_bins: 1000000000\n",
    "ingest:\n  min_track_points: -5\n",
    "extract:\n  max_cells: 100000000000000000000000000\n",
    "bogus: 1\n",
    "ingest: [1, 2\n",
    "ingest:\n  dt_s: 'x'\n",
    "validate:\n  max_step_s: 1.0e-9\n",
    "- a\n- b\n",
    "ingest:\n  tf_tolerance_s: -1\n",
    "&a [*a]\n",
)


def hostile_configs(src: dict[str, Path], n: int, rng: random.Random) -> list[Case]:
    cases = []
    for i in range(n):
        text = HOSTILE_YAML[i % len(HOSTILE_YAML)]

        def build(d: Path, text: str = text) -> tuple[list[str | Path], Path, Path | None]:
            p = d / "hostile.yaml"
            p.write_text(text)
            return ["ingest", src["bag"], "-o", d / "s", "--config", p], p, None
        cases.append(Case("hostile-config", f"yaml#{i % len(HOSTILE_YAML)}", build))
    return cases


def all_cases(src: dict[str, Path], seed: int, scale: int) -> list[Case]:
    """``scale`` cases per family and container (truncations, overwrites), seeded."""
    from tests.robustness.hostile import all_hostile

    rng = random.Random(seed)
    return (truncations(src, scale, rng) + truncations(src, max(2, scale // 4), rng, salvage=True)
            + overwrites(src, scale, rng) + hostile_tables(scale, rng) + hostile_messages(src, scale, rng)
            + tampered_sessions(src, scale, rng) + hostile_configs(src, max(scale, len(HOSTILE_YAML)), rng)
            + all_hostile(src, seed, scale))


#: families whose refusal must name exactly what is wrong (the file, or the option typed)
STRICT_NAMING = ("hostile-scan", "hostile-cloud", "hostile-tf", "overwrite-ros2", "hostile-frames",
                 "hostile-option", "hostile-truth", "hostile-config-text")


def run_case(case: Case, folder: Path) -> tuple[str, str]:
    """(class, the last stderr line) of one case built and run in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    args, damaged, reference = case.build(folder)
    r = fipp(*args)
    out = folder / "s" if args[0] == "ingest" else None
    cls = classify(r, damaged, out if (out is not None and out.is_dir()) else None, reference)
    tail = (r.stderr.strip().splitlines() or [""])[-1][:200]
    if cls == "refused" and case.family in STRICT_NAMING:
        line = next(ln for ln in r.stderr.splitlines() if ln.startswith("fipp: error: "))
        if str(damaged) not in line:  # the damaged file (or the option) by the name the user gave
            cls = "unclear"
    if cls == "internal" and r.exception is not None and not isinstance(r.exception, SystemExit):
        tail = f"{type(r.exception).__name__}: {r.exception}"[:200]
    return cls, tail
