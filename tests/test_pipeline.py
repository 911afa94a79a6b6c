"""fipp run: a stage whose inputs and settings did not change is not recomputed; a changed
setting reruns exactly the stages downstream of it; the automatic query crosses the flow."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.config import config_from_dict, replace_path
from fipp_cli.errors import UsageError
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid
from fipp_cli.pipeline import STAGE_NAMES, run
from fipp_cli.plan.stage import auto_query
from fipp_cli.session import file_hash

DATA = Path(__file__).resolve().parent / "data"
TABLE = DATA / "zara01_head.txt"
FAST = {"ingest": {"dt_s": 0.4}, "validate": {"loo_max_tracks": 2, "horizons_s": [4.8]},
        "report": {"compare_planners": [], "mcap": False}}


def _statuses(res) -> dict[str, str]:
    return {s.name: s.status for s in res.stages}


def _mtimes(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in folder.iterdir() if p.is_file()}


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One full run on the zara01 head; each test works on its own copy of the session."""
    out = tmp_path_factory.mktemp("first") / "zara"
    res = run(TABLE, out, config_from_dict(FAST))
    assert _statuses(res) == dict.fromkeys(STAGE_NAMES, "ran")
    return out


@pytest.fixture()
def session(first_run: Path, tmp_path: Path) -> Path:
    out = tmp_path / "zara"
    shutil.copytree(first_run, out)
    return out


def test_rerun_is_a_no_op(session: Path) -> None:
    before = _mtimes(session)
    again = run(TABLE, session, config_from_dict(FAST))
    assert _statuses(again) == dict.fromkeys(STAGE_NAMES, "skipped")
    after = _mtimes(session)
    assert {k: v for k, v in after.items() if k != "session.json"} == \
        {k: v for k, v in before.items() if k != "session.json"}


@pytest.mark.parametrize("key, value, rerun", [
    ("report.flow_frames", 2, {"report"}),
    ("plan.flow_weight", 1.0, {"plan", "report"}),
    ("validate.threshold_m", 0.5, {"validate", "report"}),
    ("extract.radius_m", 1.2, {"extract", "validate", "plan", "report"}),
    ("ingest.min_track_points", 3, set(STAGE_NAMES)),
])
def test_a_changed_setting_reruns_exactly_the_stages_downstream(session: Path, key: str, value: object,
                                                                 rerun: set[str]) -> None:
    cfg = replace_path(config_from_dict(FAST), key, value)
    res = run(TABLE, session, cfg)
    assert {n for n, s in _statuses(res).items() if s == "ran"} == rerun
    assert _statuses(run(TABLE, session, cfg)) == dict.fromkeys(STAGE_NAMES, "skipped")


def test_every_stage_records_its_hashes_outputs_and_time(session: Path) -> None:
    info = json.loads((session / "session.json").read_text())
    assert info["schema_version"] == 2
    for stage in STAGE_NAMES:
        rec = info["stages"][stage]
        assert len(rec["inputs_hash"]) == 16 and len(rec["config_hash"]) == 16, stage
        assert rec["outputs"] and all(file_hash(session / n) == h for n, h in rec["outputs"].items()), stage
        assert rec["seconds"] >= 0, stage
    assert set(info["stages"]["ingest"]["outputs"]) == {"tracks.parquet"}  # a table: no clouds
    assert info["stages"]["validate"]["summary"]["passed"] in (True, False)
    assert info["stages"]["report"]["outputs"]["metrics.json"]


def test_a_deleted_output_reruns_its_stage_and_what_follows(session: Path) -> None:
    (session / "plan.json").unlink()
    res = run(TABLE, session, config_from_dict(FAST))
    assert {n for n, s in _statuses(res).items() if s == "ran"} == {"plan", "report"}
    assert (session / "plan.json").is_file()


def test_a_replaced_output_is_not_taken_as_current(session: Path, tmp_path: Path) -> None:
    own = file_hash(session / "flow.npz")
    other = tmp_path / "other"
    run(TABLE, other, replace_path(config_from_dict(FAST), "extract.radius_m", 1.2))
    shutil.copy(other / "flow.npz", session / "flow.npz")
    res = run(TABLE, session, config_from_dict(FAST))
    # extract reruns; its output is byte-identical to the recorded one (deterministic files), so what
    # read it stays current
    assert {n for n, s in _statuses(res).items() if s == "ran"} == {"extract"}
    assert file_hash(session / "flow.npz") == own


def test_a_stage_that_cannot_run_is_recorded_reported_and_retried(session: Path, tmp_path: Path) -> None:
    cfg = replace_path(config_from_dict(FAST), "report.query_min_speed_mps", 50.0)
    res = run(TABLE, session, cfg)
    assert _statuses(res)["plan"] == "failed" and _statuses(res)["report"] == "ran"
    assert [name for name, _ in res.errors] == ["plan"] and isinstance(res.errors[0][1], UsageError)
    info = json.loads((session / "session.json").read_text())
    assert "query_min_speed_mps" in info["stages"]["plan"]["error"] and info["stages"]["plan"]["outputs"] == {}
    html = (session / "report.html").read_text()
    assert "Planning could not run" in html and "query_min_speed_mps" in html
    assert "plan.astar.length_m" not in json.loads((session / "metrics.json").read_text())["metrics"]
    again = run(TABLE, session, cfg)
    assert _statuses(again)["plan"] == "failed" and _statuses(again)["validate"] == "skipped"
    r = CliRunner().invoke(cli, ["run", str(session), "--config", str(_yaml(tmp_path, cfg))])
    assert r.exit_code == 2 and "plan:" in r.output and "query_min_speed_mps" in r.output


def _uniform_field(u: float, v: float) -> FlowField:
    grid = Grid(-10.0, -6.0, 0.25, 80, 48)  # x -10..10, y -6..6
    T = 3
    known = np.zeros((T, grid.ny, grid.nx), dtype=bool)
    _xs, ys = grid.mesh()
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
    assert r.output.count("unchanged, skipped") == 2 * len(STAGE_NAMES)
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
