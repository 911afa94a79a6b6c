"""The regression gate's shared parts: which recordings, which settings, where the baselines live.

Used by ``test_regression.py`` (compare) and ``python -m tests.regression.gate --update``
(``scripts/update_baselines.sh``: rewrite the baselines).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / "sample_data"
CONFIG = Path(__file__).resolve().parent / "config.yaml"
BASELINES = Path(__file__).resolve().parent / "baselines"


def sample_recordings() -> list[Path]:
    """Every recording in sample_data/ (bags, MCAPs, ROS2 bag folders; not the trajectory tables)."""
    from fipp_cli.errors import FippError
    from fipp_cli.recordings.registry import detect_format

    out = []
    for p in sorted(SAMPLES.iterdir()):
        if p.name.startswith(".") or p.name == "trajectories":
            continue
        try:
            fmt = detect_format(p)
        except FippError:
            continue
        if fmt.kind != "table":
            out.append(p)
    return out


def baseline_path(recording: Path) -> Path:
    return BASELINES / f"{recording.name}.json"


def run_sample(recording: Path, out: Path) -> Path:
    """The whole job on ``recording`` with the gate's settings; the path of its metrics.json."""
    from fipp_cli.config import load_config
    from fipp_cli.pipeline import run

    cfg = load_config(CONFIG)
    res = run(recording, out, cfg)
    return res.session.file("metrics.json")


def baseline_document(metrics_json: Path, recording: Path) -> dict[str, Any]:
    """What a baseline file keeps of a metrics.json: the metrics, labels and versions (no paths)."""
    doc = json.loads(metrics_json.read_text())
    return {
        "recording": recording.name,
        "config": str(CONFIG.relative_to(ROOT)),
        "labels": doc.get("labels", {}),
        "versions": doc.get("versions", {}),
        "metrics": doc["metrics"],
    }


def update(names: list[str] | None = None) -> list[Path]:
    """Rerun the gate's pipeline on the sample recordings and rewrite their baselines."""
    from fipp_cli.session import write_json_atomic

    written = []
    with tempfile.TemporaryDirectory(prefix="fipp-baselines-") as tmp:
        for rec in sample_recordings():
            if names and rec.name not in names:
                continue
            print(f"{rec.name} ...", file=sys.stderr, flush=True)
            metrics = run_sample(rec, Path(tmp) / rec.name)
            dest = baseline_path(rec)
            write_json_atomic(dest, baseline_document(metrics, rec))
            written.append(dest)
            print(f"  wrote {dest.relative_to(ROOT)}", file=sys.stderr, flush=True)
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Regression gate baselines of the sample recordings.")
    ap.add_argument("--update", action="store_true", help="rerun the pipeline and rewrite the baselines")
    ap.add_argument("names", nargs="*", help="only these recordings (file names in sample_data/)")
    args = ap.parse_args(argv)
    if not args.update:
        ap.print_help()
        return 2
    known = {p.name for p in sample_recordings()}
    unknown = sorted(set(args.names) - known)
    if unknown:
        print(f"unknown sample recording(s): {', '.join(unknown)}; known: {', '.join(sorted(known))}", file=sys.stderr)
        return 2
    update(args.names or None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
