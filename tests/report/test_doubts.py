"""The report shows the doubts about tracks fipp detected itself (detect/sanity.py) in a box of their own,
right after the summary, with the numbers of metrics.json."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.session import Session

from ..detect.test_ingest_people import _laser_recording
from ..detect.world import LegSpec


def test_the_report_shows_the_doubts_of_detected_tracks(tmp_path: Path) -> None:
    # a driving 2D laser recorded without tf: its scene moves, the doubt is given at ingest
    _laser_recording(tmp_path / "laser.bag", LegSpec(people=6, seconds=6.0, motion="moving", seed=41), with_tf=False)
    (tmp_path / "rules.yaml").write_text("detect:\n  laser:\n    classifier: rules\n")
    r = CliRunner().invoke(cli, ["ingest", str(tmp_path / "laser.bag"), "-o", str(tmp_path / "s"),
                                 "--config", str(tmp_path / "rules.yaml")])
    assert r.exit_code == 0, r.output
    doubts = (Session(tmp_path / "s").info.detection or {})["doubts"]
    assert doubts["warnings"]
    r = CliRunner().invoke(cli, ["report", str(tmp_path / "s"), "--json"])
    assert r.exit_code == 0, r.output
    html = (tmp_path / "s" / "report.html").read_text()
    summary, box = html.index('<section id="summary">'), html.index('<section id="doubts">')
    assert summary < box < html.index('<section id="recording">')  # right after the summary
    assert ">Tracks look like clutter<" in html and "look like clutter (" in html[summary:box]
    for line in doubts["warnings"]:
        assert line.replace("'", "&#x27;") in html
    metrics = json.loads((tmp_path / "s" / "metrics.json").read_text())["metrics"]
    assert metrics["detect.doubts"] == len(doubts["warnings"])
    assert metrics["detect.doubts.scene_overlap"] == doubts["scene_overlap"]  # copied, not recomputed
    md = (tmp_path / "s" / "report.md").read_text()
    assert "## Tracks look like clutter" in md and doubts["warnings"][0] in md
