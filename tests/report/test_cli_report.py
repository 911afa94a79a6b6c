"""fipp report on a session made stage by stage (some stages missing), and its errors."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.config import FippConfig, replace_path
from fipp_cli.pipeline import ensure_flow, open_or_ingest

DATA = Path(__file__).resolve().parents[1] / "data"


def test_report_of_a_partial_session(tmp_path: Path) -> None:
    cfg = replace_path(replace_path(FippConfig(), "ingest.dt_s", 0.4), "extract.model", "kernel")
    s = open_or_ingest(DATA / "zara01_head.txt", tmp_path / "zara", cfg)
    ensure_flow(s, cfg)  # ingested and extracted: no validation, no plan
    r = CliRunner().invoke(cli, ["report", str(s.path), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout.strip().splitlines()[-1])["outputs"]
    assert {"html", "markdown", "metrics", "mcap"} <= set(out)
    html = (s.path / "report.html").read_text()
    assert "Not validated" in html and "No plan" in html and "Flow field" in html
    assert "as recorded in flow.npz" in html  # the configuration the field was made with
    assert "model: kernel" in html
    doc = json.loads((s.path / "metrics.json").read_text())
    assert doc["labels"]["flow.model"] == "kernel"
    assert not any(k.startswith(("validate.", "plan.")) for k in doc["metrics"])
    assert doc["metrics"]["recording.cloud_frames"] == 0
    # a table has no clouds: no obstacle channel; the frame is the table's
    from mcap.reader import make_reader

    with open(s.path / "fipp.mcap", "rb") as fh:
        topics = {c.topic for c in make_reader(fh).get_summary().channels.values()}
    assert "/fipp/flow" in topics and "/fipp/obstacles" not in topics and "/fipp/plan" not in topics


def test_report_errors(tmp_path: Path) -> None:
    r = CliRunner().invoke(cli, ["report", str(tmp_path)])
    assert r.exit_code == 2 and "not a fipp session" in r.output
