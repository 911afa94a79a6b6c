"""report.html is self-contained and shows every part; report.md and metrics.json agree with it."""

from __future__ import annotations

import base64
import json
import re

from fipp_cli.pipeline import RunResult
from fipp_cli.report.compare import read_metrics

PNG = b"\x89PNG\r\n\x1a\n"


def test_html_is_self_contained(sample_run: RunResult) -> None:
    text = sample_run.session.file("report.html").read_text()
    srcs = re.findall(r'<img[^>]*\ssrc="([^"]+)"', text)
    assert len(srcs) >= 8
    for src in srcs:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == PNG
    assert not re.search(r'(src|href)="(https?:)?//', text)
    assert "<script" not in text and "@import" not in text and "url(" not in text


def test_html_has_every_section_and_figure(sample_run: RunResult) -> None:
    s = sample_run.session
    text = s.file("report.html").read_text()
    titles = ("Summary", "Recording", "People", "Flow field", "Validation", "Planning", "Configuration and versions")
    for title in titles:
        assert f">{title}<" in text
    for topic in s.info.topics:
        assert topic.name in text
    for name in s.info.summary("validate")["figures"] + ["flow_mean.png", "report_flow_frames.png", "plan_compare.png",
                                                 "report_recording.png"]:
        assert f"<code>{name}</code>" in text
    for proto in ("reconstruction (in-sample)", "leave-one-out", "ADE CVM"):
        assert proto in text
    for planner in ("astar", "shortest", "rollout"):
        assert f"<td>{planner}</td>" in text
    assert "flow_weight:" in text and "numpy" in text  # effective configuration and versions


def test_report_numbers_come_from_metrics(sample_run: RunResult) -> None:
    s = sample_run.session
    doc = json.loads(s.file("metrics.json").read_text())
    m = read_metrics(s.file("metrics.json"))
    assert doc["schema"] == "fipp-metrics/1" and doc["config"]["validate"]["loo_max_tracks"] == 3
    val = s.info.summary("validate")
    assert m["validate.reconstruction.mean_error_m"] == round(val["mean_error_m"], 6)
    assert m["validate.loo.tracks"] == val["loo_tracks"] == 3
    assert m["validate.passed"] == val["passed"]
    assert m["recording.people"] == s.info.tracks.people
    plans = json.loads(s.file("plan_compare.json").read_text())
    for p in plans["plans"]:
        assert m[f"plan.{p['planner']}.flow_cost"] == round(p["flow_cost"], 6)
    assert m["plan.astar_vs_shortest.delta_flow_cost"] == round(
        m["plan.astar.flow_cost"] - m["plan.shortest.flow_cost"], 6)
    md = s.file("report.md").read_text()
    html = s.file("report.html").read_text()
    for key in ("validate.reconstruction.mean_error_m", "validate.loo.mean_error_m",
                "validate.forecast.4_8s.cvm_ade_m", "plan.astar.length_m"):
        digits = 2 if key.startswith("plan.") else 3
        shown = f"{m[key]:.{digits}f}"
        assert shown in md and shown in html, key
    assert "![" in md and "(plan_compare.png)" in md


def test_stable_metric_keys(sample_run: RunResult) -> None:
    m = read_metrics(sample_run.session.file("metrics.json"))
    required = {
        "recording.duration_s", "recording.people", "recording.track_rows", "recording.cloud_frames",
        "recording.topics", "flow.frames", "flow.grid_nx", "flow.grid_ny", "flow.known_share",
        "flow.mean_speed_mps", "validate.passed", "validate.threshold_m", "validate.reconstruction.tracks",
        "validate.reconstruction.mean_error_m", "validate.reconstruction.p90_error_m", "validate.loo.mean_error_m",
        "validate.forecast_origins", "validate.forecast.4_8s.cases", "validate.forecast.4_8s.flow_ade_m",
        "validate.forecast.4_8s.blend_fde_m", "plan.query.start_x", "plan.query.goal_y", "plan.query.time_offset_s",
        "plan.astar.length_m", "plan.astar.flow_cost", "plan.astar.counterflow_m",
        "plan.astar.min_pedestrian_distance_m", "plan.shortest.length_m", "plan.rollout.length_m",
        "plan.astar_vs_shortest.delta_flow_cost",
    }
    assert required <= set(m)
    assert all(v is None or isinstance(v, (bool, int, float)) for v in m.values())
