"""THOR1 flow fields against the published CLiFF-map: per-cell angles, per model.

Usage: .venv/bin/python scripts/measure_validation_cliff.py [OUT_DIR]
Reads OUT_DIR/thor1-<model>/ sessions made by scripts/measure_validation.py (their
flow.npz and tracks), writes validation_cliff.png into each and prints one JSON line per
model plus one for the tracks themselves (the reference any field of these tracks can reach).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

CLIFF = Path("/work/shared/data/thor/thor1_cliff.csv")


def main() -> int:
    from fipp_cli.config import FippConfig
    from fipp_cli.flow.field import FlowField
    from fipp_cli.report.figures.validate import CLIFF_PNG, cliff_figure
    from fipp_cli.session import Session
    from fipp_cli.validate.cliff import compare_cliff, read_cliff, track_directions_vs_cliff

    out = Path(sys.argv[1] if len(sys.argv) > 1 else "/tmp/fipp-validation")
    cfg = FippConfig().validate
    cliff = read_cliff(CLIFF)
    done_ref = False
    for sdir in sorted(out.glob("thor1-*")):
        s = Session(sdir)
        field = FlowField.load(s.file("flow.npz"))
        cmp = compare_cliff(field, cliff, cfg.cliff_min_speed_mps)
        cliff_figure(cmp, field, sdir / CLIFF_PNG)
        print(json.dumps({"session": str(sdir), "model": field.model, **cmp.summary()}))
        if not done_ref:
            ref = track_directions_vs_cliff(s.read_tracks(), cliff, cfg.cliff_min_speed_mps)
            print(json.dumps({"session": str(sdir), "model": "tracks themselves", **ref.summary()}))
            done_ref = True
    return 0


if __name__ == "__main__":
    sys.exit(main())
