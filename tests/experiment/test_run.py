"""fipp experiment end to end: outputs, recomputable episodes, determinism across workers, bad input."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import yaml
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.config import FippConfig, config_from_dict
from fipp_cli.experiment.metrics import violation_entries
from fipp_cli.experiment.run import run_experiment

from .conftest import TINY

TIMING_KEYS = {"wall_s", "workers", "planning_ms_mean", "outputs", "config"}


def _strip(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def test_outputs_and_recomputable_episodes(tiny: FippConfig, tmp_path: Path) -> None:
    res = run_experiment(tiny, tmp_path / "out")
    doc = json.loads((tmp_path / "out" / "experiment.json").read_text())
    assert doc["violation_distance_m"] == 0.5
    agg = doc["scenarios"]["double-flow"]["fipp"]
    for key in ("episodes", "violations_mean", "violations_ci95", "violation_time_s_mean", "min_distance_m_mean",
                "success_rate", "time_to_goal_s_mean", "path_length_m_mean", "efficiency_mps_mean",
                "efficiency_ci95", "planning_ms_mean", "time_to_goal_s_ci95", "path_irregularity_radpm_mean",
                "path_irregularity_radpm_ci95", "intimate_time_s_mean", "intimate_time_s_ci95", "personal_time_s_mean",
                "personal_time_s_ci95", "jerk_mps3_mean", "jerk_mps3_ci95", "min_distance_m_quantiles"):
        assert key in agg
    assert agg["episodes"] == 2
    assert doc["paired_differences"]["double-flow"]["fipp_minus_tr"]["pairs"] == 2
    for name in ("report.html", "report.md", "experiment_bars.png", "experiment_paths.png", "experiment.mcap"):
        assert (tmp_path / "out" / name).stat().st_size > 0
    # every episode's numbers can be recomputed from its parquet file
    for row in doc["episodes"]:
        name = f"{row['scenario']}_{row['planner']}_{row['seed']}.parquet"
        df = pd.read_parquet(tmp_path / "out" / "episodes" / name)
        assert list(df.columns) == ["t", "agent", "x", "y"]
        robot = df[df["agent"] == "robot"].set_index("t")
        peds = df[df["agent"] != "robot"]
        r = robot.loc[peds["t"]]
        d = np.hypot(peds["x"].to_numpy() - r["x"].to_numpy(), peds["y"].to_numpy() - r["y"].to_numpy())
        step = np.round(peds["t"].to_numpy() / 0.1).astype(np.int64)
        assert violation_entries(step, peds["agent"].astype(np.int64).to_numpy(), d < 0.5) == row["violations"]
        assert abs(d.min() - row["min_distance_m"]) < 1e-5
        path = np.hypot(*np.diff(robot[["x", "y"]].to_numpy(), axis=0).T).sum()
        assert abs(path - row["path_length_m"]) < 1e-5
        # the social-navigation metrics too (tolerance: the parquet's float64 against the same numbers rounded to 1e-6)
        nearest = pd.Series(d).groupby(peds["t"].to_numpy()).min()
        assert abs((nearest < 0.45).sum() * 0.1 - row["intimate_time_s"]) < 1e-5
        assert abs(((nearest >= 0.45) & (nearest < 1.2)).sum() * 0.1 - row["personal_time_s"]) < 1e-5
        seg = np.diff(robot[["x", "y"]].to_numpy(), axis=0)
        seg = seg[np.hypot(*seg.T) >= 1e-4]
        turns = np.angle(np.exp(1j * np.diff(np.arctan2(seg[:, 1], seg[:, 0]))))
        assert abs(np.abs(turns).sum() / path - row["path_irregularity_radpm"]) < 1e-5
        jerk = np.hypot(*(np.diff(robot[["x", "y"]].to_numpy(), n=3, axis=0) / 0.1**3).T).mean()
        assert abs(jerk - row["jerk_mps3"]) < 1e-4
    assert len(res.episodes) == 4


def test_one_or_two_workers_give_the_same_experiment(tmp_path: Path) -> None:
    over = {"experiment": {**TINY["experiment"], "mcap": False, "report": False, "time_limit_s": 4.0,
                           "planners": ["fipp", "shortest"]}}
    docs = []
    for w in (1, 2):
        cfg = config_from_dict({"experiment": {**over["experiment"], "workers": w}})
        run_experiment(cfg, tmp_path / f"w{w}")
        docs.append(json.loads((tmp_path / f"w{w}" / "experiment.json").read_text()))
    assert docs[0]["workers"] == 1 and docs[1]["workers"] == 2
    assert _strip(docs[0]) == _strip(docs[1])
    a = pd.read_parquet(tmp_path / "w1" / "episodes" / "double-flow_fipp_1.parquet")
    b = pd.read_parquet(tmp_path / "w2" / "episodes" / "double-flow_fipp_1.parquet")
    pd.testing.assert_frame_equal(a, b)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--scenario", "mall"], "mall"),
        (["--planner", "fipp,teleport"], "teleport"),
        (["--seeds", "0"], "--seeds 0: must be >= 1"),
        (["--start", "99,0", "--goal", "0,0"], "start (99, 0) m is not inside"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, args: list[str], needle: str) -> None:
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    r = CliRunner().invoke(cli, ["experiment", "-o", str(tmp_path / "o"), "--config", str(cfg), *args])
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0]


def test_cli_json(tmp_path: Path) -> None:
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({"experiment": {**TINY["experiment"], "seeds": 1, "mcap": False}}))
    r = CliRunner().invoke(cli, ["experiment", "-o", str(tmp_path / "o"), "--config", str(cfg), "--json",
                                 "--non-reactive", "--planner", "shortest,tr"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output)
    assert set(doc["scenarios"]["double-flow"]) == {"shortest", "tr"}
    saved = json.loads((tmp_path / "o" / "experiment.json").read_text())
    assert saved["reactive"] is False
