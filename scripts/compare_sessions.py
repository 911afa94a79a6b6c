"""Compare the ingest outputs of two session folders array by array (exact, not within a tolerance).

Used to show that a change of ingest's speed keeps its results: ``visibility.npz`` and
``detection_frame.npz`` member by member (dtype, shape, values; NaN equal to NaN),
``poses.parquet``, ``tracks.parquet`` and ``detections.parquet`` column by column,
``session.json`` key by key without what differs between two runs by nature (``created_utc``,
``stages``). Prints one line per difference; exits 1 when there is one, 0 when none.

Usage: python scripts/compare_sessions.py BEFORE_SESSION AFTER_SESSION
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fipp_cli.layout import DETECTION_FRAME, DETECTIONS, POSES, SESSION, TRACKS, VISIBILITY  # noqa: E402

#: session.json keys that differ between two runs of the same ingest
RUN_KEYS = ("created_utc", "stages")


def _same_array(a: np.ndarray, b: np.ndarray) -> bool:
    if a.dtype != b.dtype or a.shape != b.shape:
        return False
    if a.dtype.kind in "fc":
        return bool(np.array_equal(a, b, equal_nan=True))
    return bool(np.array_equal(a, b))


def compare_npz(a: Path, b: Path) -> list[str]:
    """Differences between two npz files, member by member."""
    with np.load(a, allow_pickle=False) as za, np.load(b, allow_pickle=False) as zb:
        out = [f"{a.name}: member {k} only in one" for k in sorted(set(za.files) ^ set(zb.files))]
        for k in sorted(set(za.files) & set(zb.files)):
            x, y = za[k], zb[k]
            if not _same_array(x, y):
                out.append(f"{a.name}: {k} differs ({x.dtype}{x.shape} vs {y.dtype}{y.shape})")
    return out


def compare_parquet(a: Path, b: Path) -> list[str]:
    """Differences between two parquet tables, column by column."""
    x, y = pd.read_parquet(a), pd.read_parquet(b)
    if list(x.columns) != list(y.columns) or len(x) != len(y):
        return [f"{a.name}: columns {list(x.columns)} x {len(x)} vs {list(y.columns)} x {len(y)}"]
    return [f"{a.name}: column {c} differs" for c in x.columns
            if not _same_array(x[c].to_numpy(), y[c].to_numpy())]


def compare_json(a: Path, b: Path) -> list[str]:
    """Differences between two session.json files, without the keys of :data:`RUN_KEYS`."""
    x: dict[str, Any] = json.loads(a.read_text())
    y: dict[str, Any] = json.loads(b.read_text())
    return [f"{a.name}: {k} differs" for k in sorted(set(x) | set(y))
            if k not in RUN_KEYS and x.get(k) != y.get(k)]


def compare_sessions(a: Path, b: Path) -> list[str]:
    """Every difference between the ingest outputs of session folders ``a`` and ``b``."""
    out: list[str] = []
    for name in (VISIBILITY, DETECTION_FRAME, POSES, TRACKS, DETECTIONS, SESSION):
        fa, fb = a / name, b / name
        if fa.exists() != fb.exists():
            out.append(f"{name}: only in {a if fa.exists() else b}")
        elif fa.exists():
            kind = Path(name).suffix
            out += compare_npz(fa, fb) if kind == ".npz" else (
                compare_parquet(fa, fb) if kind == ".parquet" else compare_json(fa, fb))
    return out


def main() -> None:
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    diffs = compare_sessions(Path(sys.argv[1]), Path(sys.argv[2]))
    for line in diffs:
        print(line)
    print("identical" if not diffs else f"{len(diffs)} differences")
    raise SystemExit(1 if diffs else 0)


if __name__ == "__main__":
    main()
