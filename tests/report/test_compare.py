"""fipp compare: directions, tolerances, missing metrics, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.errors import UsageError
from fipp_cli.report.compare import RULES, compare_metrics, parse_tolerance, rule_for

BASE = {
    "validate.reconstruction.mean_error_m": 0.10,
    "validate.passed": True,
    "plan.astar.flow_cost": 10.0,
    "plan.astar.min_pedestrian_distance_m": 1.0,
    "plan.astar.planning_ms": 3.0,
    "recording.people": 96,
    "flow.mean_speed_mps": 1.3,
}


def _status(cur: dict, base: dict = BASE, over=()) -> dict[str, str]:
    return {c.key: c.status for c in compare_metrics(cur, base, over).changes}


def test_identical_passes() -> None:
    res = compare_metrics(dict(BASE), BASE)
    assert res.passed and set(res.counts()) == {"ok"}


@pytest.mark.parametrize("key, value, status", [
    ("validate.reconstruction.mean_error_m", 0.104, "changed"),   # within max(1 cm, 5 %)
    ("validate.reconstruction.mean_error_m", 0.12, "worse"),      # 2 cm more error
    ("validate.reconstruction.mean_error_m", 0.05, "better"),
    ("validate.passed", False, "worse"),
    ("plan.astar.flow_cost", 10.4, "changed"),                     # 5 % of 10
    ("plan.astar.flow_cost", 11.0, "worse"),
    ("plan.astar.flow_cost", 8.0, "better"),
    ("plan.astar.min_pedestrian_distance_m", 0.8, "worse"),        # closer to people: worse
    ("plan.astar.min_pedestrian_distance_m", 1.5, "better"),
    ("plan.astar.planning_ms", 300.0, "changed"),                  # timings never fail
    ("recording.people", 95, "worse"),                             # the input was read differently
    ("recording.people", 97, "worse"),
    ("flow.mean_speed_mps", 1.5, "worse"),
    ("flow.mean_speed_mps", 1.31, "changed"),
])
def test_direction_and_default_tolerance(key: str, value, status: str) -> None:
    assert _status({**BASE, key: value})[key] == status


def test_missing_undefined_and_added() -> None:
    cur = {k: v for k, v in BASE.items() if k != "plan.astar.flow_cost"}
    cur["validate.reconstruction.mean_error_m"] = None
    cur["plan.rollout.length_m"] = 12.0
    st = _status(cur)
    assert st["plan.astar.flow_cost"] == "missing"
    assert st["validate.reconstruction.mean_error_m"] == "undefined"
    assert st["plan.rollout.length_m"] == "added"
    assert not compare_metrics(cur, BASE).passed
    assert compare_metrics({**BASE, "x.new": 1.0}, BASE).passed


def test_tolerance_overrides() -> None:
    cur = {**BASE, "validate.reconstruction.mean_error_m": 0.12}
    assert (
        _status(cur, over=[parse_tolerance("validate.*_m=0.05")])["validate.reconstruction.mean_error_m"] == "changed"
    )
    assert (
        _status(cur, over=[parse_tolerance("validate.reconstruction.mean_error_m=25%")])[
            "validate.reconstruction.mean_error_m"
        ]
        == "changed"
    )
    assert (
        _status(cur, over=[parse_tolerance("validate.*=ignore")])["validate.reconstruction.mean_error_m"] == "changed"
    )
    # a tighter tolerance fails what the default allows; the direction stays (better is never worse)
    assert (
        _status({**BASE, "plan.astar.flow_cost": 10.2}, over=[parse_tolerance("plan.*=0")])["plan.astar.flow_cost"]
        == "worse"
    )
    assert (
        _status({**BASE, "plan.astar.flow_cost": 9.0}, over=[parse_tolerance("plan.*=0")])["plan.astar.flow_cost"]
        == "better"
    )
    for bad in ("nokey", "=1", "a=", "a=fast", "a=-1", "a=nan%"):
        with pytest.raises(UsageError):
            parse_tolerance(bad)


def test_every_key_has_a_rule() -> None:
    assert RULES[-1].pattern == "*"
    assert rule_for("validate.forecast.4_8s.flow_ade_m").direction == "lower"
    assert rule_for("validate.forecast.4_8s.flow_beats_cvm").direction == "higher"
    assert rule_for("validate.forecast.4_8s.cases").direction == "match"
    assert rule_for("plan.astar_vs_shortest.delta_flow_cost").direction == "lower"
    assert rule_for("plan.astar_vs_shortest.delta_length_m").direction == "info"


def _write(path: Path, metrics: dict) -> Path:
    path.write_text(json.dumps({"schema": "fipp-metrics/1", "metrics": metrics}))
    return path


def test_cli_exit_codes(tmp_path: Path) -> None:
    runner = CliRunner()
    base = _write(tmp_path / "base.json", BASE)
    same = _write(tmp_path / "same.json", BASE)
    worse = _write(tmp_path / "worse.json", {**BASE, "plan.astar.flow_cost": 12.0, "validate.passed": False})
    r = runner.invoke(cli, ["compare", str(same), str(base)])
    assert r.exit_code == 0, r.output
    assert "7 ok" in r.output
    r = runner.invoke(cli, ["compare", str(worse), str(base)])
    assert r.exit_code == 1
    assert "plan.astar.flow_cost" in r.output and "WORSE" in r.output
    r = runner.invoke(cli, ["compare", str(worse), str(base), "--json"])
    assert r.exit_code == 1
    doc = json.loads(r.stdout.strip().splitlines()[0])
    assert doc["passed"] is False and {c["key"] for c in doc["worse"]} == {"plan.astar.flow_cost", "validate.passed"}
    r = runner.invoke(
        cli, ["compare", str(worse), str(base), "--tolerance", "plan.*=25%", "--tolerance", "validate.passed=ignore"]
    )
    assert r.exit_code == 0, r.output
    r = runner.invoke(cli, ["compare", str(worse), str(base), "--tolerance", "plan.*=lots"])
    assert r.exit_code == 2
    (tmp_path / "broken.json").write_text("{not json")
    for args in (
        ["compare", str(tmp_path / "broken.json"), str(base)],
        ["compare", str(same), str(tmp_path / "absent.json")],
    ):
        r = runner.invoke(cli, args)
        assert r.exit_code == 2
        assert "error:" in r.output
    (tmp_path / "strings.json").write_text(json.dumps({"metrics": {"a": "fast"}}))
    assert runner.invoke(cli, ["compare", str(tmp_path / "strings.json"), str(base)]).exit_code == 2


def test_a_real_metrics_file_against_itself_and_a_worse_copy(sample_run, tmp_path: Path) -> None:
    metrics = sample_run.session.file("metrics.json")
    runner = CliRunner()
    r = runner.invoke(cli, ["compare", str(metrics), str(metrics)])
    assert r.exit_code == 0, r.output
    doc = json.loads(metrics.read_text())
    doc["metrics"]["validate.reconstruction.mean_error_m"] += 0.5
    worse = tmp_path / "worse.json"
    worse.write_text(json.dumps(doc))
    r = runner.invoke(cli, ["compare", str(worse), str(metrics)])
    assert r.exit_code == 1 and "validate.reconstruction.mean_error_m" in r.output
