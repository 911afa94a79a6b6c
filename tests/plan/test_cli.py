"""``fipp plan`` end to end on a small real table (ETH/UCY zara01 head)."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from tests.cliutil import assert_one_line_error

KEYS = (
    "planner",
    "cost",
    "length_m",
    "flow_cost",
    "counterflow_m",
    "min_pedestrian_distance_m",
    "planning_ms",
    "expanded",
)


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory, repo_root: Path) -> Path:
    tmp = tmp_path_factory.mktemp("plan")
    cfg = tmp / "c.yaml"
    cfg.write_text("ingest:\n  dt_s: 0.4\n")
    out = tmp / "zara.fipp"
    res = CliRunner().invoke(
        cli,
        [
            "plan",
            str(repo_root / "tests/data/zara01_head.txt"),
            "-o",
            str(out),
            "--start",
            "0,3",
            "--goal",
            "15,6",
            "--time",
            "20",
            "--config",
            str(cfg),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    return out


def test_plan_json_outputs_and_baseline(session: Path) -> None:
    res = CliRunner().invoke(cli, ["plan", str(session), "--start", "0,3", "--goal", "15,6", "--time", "20", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    for k in KEYS:
        assert k in out
    assert out["planner"] == "astar" and out["pedestrian_source"] == "tracks"
    assert out["baseline"]["planner"] == "shortest"
    assert out["counterflow_m"] <= out["baseline"]["counterflow_m"]
    assert out["length_m"] >= out["baseline"]["length_m"] - 1e-9
    df = pd.read_csv(session / "plan.csv")
    assert list(df.columns) == ["x", "y"] and len(df) == out["path_points"]
    doc = json.loads((session / "plan.json").read_text())
    assert doc["config"]["plan"]["connectivity"] == 8
    assert doc["comparison"]["baseline"]["planner"] == "shortest"
    assert doc["query"]["time_s"] == pytest.approx(20.0)
    assert (session / "plan.png").stat().st_size > 10_000


@pytest.mark.parametrize("planner", ["lao", "rollout"])
def test_other_planners_run(session: Path, planner: str) -> None:
    res = CliRunner().invoke(
        cli, ["plan", str(session), "--start", "0,3", "--goal", "15,6", "--planner", planner, "--no-figure", "--json"]
    )
    assert res.exit_code == 0, res.output
    assert json.loads(res.output)["planner"] == planner
    assert (session / "plan_policy.npz").is_file() == (planner == "lao")


def test_through_time_changes_the_planner_and_says_so(session: Path) -> None:
    args = ["plan", str(session), "--start", "0,3", "--goal", "15,6", "--time", "20", "--no-figure"]
    res = CliRunner().invoke(cli, [*args, "--through-time", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.output)
    assert out["planner"] == "astar-time" and out["through_time"] is True
    assert out["time_frames"] > 1 and out["time_frame_s"] == pytest.approx(0.4)
    assert out["baseline"]["planner"] == "shortest"
    doc = json.loads((session / "plan.json").read_text())
    assert doc["summary"]["planner"] == "astar-time" and doc["config"]["plan"]["through_time"] is True
    text = CliRunner().invoke(cli, [*args, "--through-time"])
    assert text.exit_code == 0 and "astar-time" in text.output and "through time:" in text.output
    # the frames differ along the path: not the frozen-frame A* path
    frozen = json.loads(CliRunner().invoke(cli, [*args, "--json"]).output)
    assert frozen["planner"] == "astar" and "through_time" not in frozen
    assert json.loads((session / "plan.json").read_text())["config"]["plan"]["through_time"] is False
    r = CliRunner().invoke(cli, [*args, "--through-time", "--planner", "lao"])
    assert_one_line_error(r, 2, "--through-time plans A* on the fipp cost")


def test_bad_queries_exit_2_with_the_cause(session: Path) -> None:
    before = {name: (session / name).read_bytes() for name in ("plan.json", "plan.csv")}
    r = CliRunner().invoke(cli, ["plan", str(session), "--start", "0,3", "--goal", "150,6"])
    assert_one_line_error(r, 2, f"{session / 'flow.npz'}: ", "goal (150, 6) m lies outside the grid")
    r = CliRunner().invoke(cli, ["plan", str(session), "--start", "0;3", "--goal", "1,1"])
    assert_one_line_error(r, 2, "--start must be X,Y", "'0;3'")
    missing = session / "nope"
    r = CliRunner().invoke(cli, ["plan", str(missing), "--start", "0,3", "--goal", "1,1"])
    assert_one_line_error(r, 2, f"{missing}: no such file or folder")
    assert not missing.exists()
    # a refused query leaves the last plan as it was
    assert {name: (session / name).read_bytes() for name in before} == before


def test_unusable_table_names_the_file_and_the_cause(tmp_path: Path) -> None:
    garbage = tmp_path / "garbage.txt"
    garbage.write_text("this is not a table\n1 2\n")
    out = tmp_path / "g.fipp"
    r = CliRunner().invoke(
        cli,
        ["plan", str(garbage), "--format", "eth-ucy", "--dt", "0.4", "-o", str(out), "--start", "0,3", "--goal", "1,1"],
    )
    assert_one_line_error(r, 2, f"{garbage}: not a numeric table")
    assert not out.exists()


def test_help_explains(session: Path) -> None:
    r = CliRunner().invoke(cli, ["plan", "--help"])
    assert r.exit_code == 0 and "flow-unaware" in r.output and "--planner" in r.output and "--through-time" in r.output
