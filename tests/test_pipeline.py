"""fipp run: a stage whose inputs and settings did not change is not recomputed; a changed
setting reruns exactly the stages downstream of it; the automatic query crosses the flow."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.config import config_from_dict, replace_path
from fipp_cli.errors import UsageError
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid
from fipp_cli.pipeline import STAGES, auto_query, run

DATA = Path(__file__).resolve().parent / "data"
TABLE = DATA / "zara01_head.txt"
FAST = {"ingest": {"dt_s": 0.4}, "validate": {"loo_max_tracks": 2, "horizons_s": [4.8]},
        "report": {"compare_planners": [], "mcap": False}}


def _statuses(res) -> dict[str, str]:
    return {s.name: s.status for s in res.stages}


def _mtimes(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in folder.iterdir() if p.is_file()}


def test_rerun_is_a_no_op_and_changes_rerun_only_downstream(tmp_path: Path) -> None:
    cfg = config_from_dict(FAST)
    out = tmp_path / "zara"
    first = run(TABLE, out, cfg)
    assert _statuses(first) == dict.fromkeys(STAGES, "ran")
    before = _mtimes(out)

    again = run(TABLE, out, cfg)
    assert _statuses(again) == dict.fromkeys(STAGES, "skipped")
    after = _mtimes(out)
    assert {k: v for k, v in after.items() if k != "session.json"} == \
        {k: v for k, v in before.items() if k != "session.json"}

    cases = [
        ("report.flow_frames", 2, {"report"}),
        ("plan.flow_weight", 1.0, {"plan", "report"}),
        ("validate.threshold_m", 0.5, {"validate", "report"}),
        ("extract.radius_m", 1.2, {"extract", "validate", "plan", "report"}),
        ("ingest.min_track_points", 3, set(STAGES)),
    ]
    for key, value, rerun in cases:
        cfg = replace_path(cfg, key, value)
        res = run(TABLE, out, cfg)
        assert {n for n, s in _statuses(res).items() if s == "ran"} == rerun, key
        assert _statuses(run(TABLE, out, cfg)) == dict.fromkeys(STAGES, "skipped"), key
    info = json.loads((out / "session.json").read_text())
    for stage in STAGES:
        rec = info["stages"][stage]
        assert rec["inputs_hash"] and rec["config_hash"], stage
    assert info["stages"]["report"]["outputs"]["metrics.json"]

    # an output deleted (or overwritten by another command) reruns its stage and what follows
    (out / "plan.json").unlink()
    res = run(TABLE, out, cfg)
    assert {n for n, s in _statuses(res).items() if s == "ran"} == {"plan", "report"}
    assert (out / "plan.json").is_file()

    # a stage that cannot run on this input is recorded, reported, retried, and fails the command
    cfg = replace_path(cfg, "report.query_min_speed_mps", 50.0)
    res = run(TABLE, out, cfg)
    assert _statuses(res)["plan"] == "failed" and _statuses(res)["report"] == "ran"
    assert [name for name, _ in res.errors] == ["plan"] and isinstance(res.errors[0][1], UsageError)
    html = (out / "report.html").read_text()
    assert "Planning could not run" in html and "query_min_speed_mps" in html
    assert "plan.astar.length_m" not in json.loads((out / "metrics.json").read_text())["metrics"]
    again = run(TABLE, out, cfg)
    assert _statuses(again)["plan"] == "failed" and _statuses(again)["validate"] == "skipped"
    r = CliRunner().invoke(cli, ["run", str(out), "--config", str(_yaml(tmp_path, cfg))])
    assert r.exit_code == 2 and "plan:" in r.output


def _uniform_field(u: float, v: float) -> FlowField:
    grid = Grid(-10.0, -6.0, 0.25, 80, 48)  # x -10..10, y -6..6
    T = 3
    known = np.zeros((T, grid.ny, grid.nx), dtype=bool)
    xs, ys = grid.mesh()
    band = np.abs(ys - 1.0) < 2.0  # the crowd walks in a 4 m band around y = 1
    known[:] = band
    U = np.where(known, u, 0).astype(np.float32)
    V = np.where(known, v, 0).astype(np.float32)
    return FlowField(grid, np.array([0.0, 1.0, 2.0]), U, V, known, "test")


@pytest.mark.parametrize("u, v", [(1.2, 0.0), (-1.2, 0.0)])
def test_auto_query_crosses_the_dominant_flow(u: float, v: float) -> None:
    cfg = config_from_dict({"report": {"query_margin_m": 1.0}})
    q = auto_query(_uniform_field(u, v), None, cfg)
    (x0, y0), (x1, y1) = q.start, q.goal
    assert abs(x1 - x0) < 0.3  # perpendicular to the flow along x
    assert min(y0, y1) < -1.0 + 0.2 and max(y0, y1) > 3.0 - 0.2  # from one edge of the band to beyond the other
    assert abs(abs(q.detail["flow_direction_deg"]) - (0 if u > 0 else 180)) < 1e-6
    assert q.source == "auto"


def test_auto_query_refuses_without_flow() -> None:
    with pytest.raises(UsageError, match="--start"):
        auto_query(_uniform_field(0.05, 0.0), None, config_from_dict({}))


def test_cli_run_several_recordings_index_and_json(tmp_path: Path) -> None:
    recs = tmp_path / "recs"
    recs.mkdir()
    for name in ("a.txt", "b.txt"):
        (recs / name).write_bytes(TABLE.read_bytes())
    (tmp_path / "fast.yaml").write_text(json.dumps(FAST))
    runner = CliRunner()
    r = runner.invoke(cli, ["run", str(recs), "-o", str(tmp_path / "out"), "--config", str(tmp_path / "fast.yaml"),
                            "--start", "2,5", "--goal", "12,5", "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert [Path(s["session"]).name for s in doc["sessions"]] == ["a", "b"]
    assert all(s["query"]["source"] == "given" and s["query"]["start"] == [2.0, 5.0] for s in doc["sessions"])
    index = (tmp_path / "out" / "index.html").read_text()
    assert 'href="a/report.html"' in index and 'href="b/report.html"' in index
    # the same recordings by a glob: same sessions, nothing recomputed
    r = runner.invoke(cli, ["run", str(recs / "*.txt"), "-o", str(tmp_path / "out"), "--config",
                            str(tmp_path / "fast.yaml"), "--start", "2,5", "--goal", "12,5", "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert [Path(s["session"]).name for s in doc["sessions"]] == ["a", "b"]
    assert all(st["status"] == "skipped" for s in doc["sessions"] for st in s["stages"].values())
    # text mode: one progress line per stage and recording, then where the reports are
    r = runner.invoke(cli, ["run", str(recs), "-o", str(tmp_path / "out"), "--config", str(tmp_path / "fast.yaml"),
                            "--start", "2,5", "--goal", "12,5"])
    assert r.exit_code == 0, r.output
    assert r.output.count("unchanged, skipped") == 2 * len(STAGES)
    assert "[1/2]" in r.output and "[2/2]" in r.output
    assert f"index    {tmp_path / 'out' / 'index.html'}" in r.output
    assert sum(line.startswith("report   ") and line.endswith("(validation PASS)")
               for line in r.output.splitlines()) == 2
    r = runner.invoke(cli, ["run", str(TABLE), "--start", "2,5", "-o", str(tmp_path / "x")])
    assert r.exit_code == 2 and "--goal" in r.output
    r = runner.invoke(cli, ["run", str(tmp_path / "nothing*.bag"), "-o", str(tmp_path / "x")])
    assert r.exit_code == 2


def _yaml(tmp_path: Path, cfg) -> Path:
    import yaml

    p = tmp_path / "cfg.yaml"
    p.write_text(yaml.safe_dump({k: v for k, v in cfg.to_dict().items() if k != "simulate"}))
    return p
