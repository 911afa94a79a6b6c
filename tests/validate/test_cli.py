"""``fipp validate`` end to end on a real data cut: outputs, exit codes, JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.session import Session
from tests.cliutil import assert_one_line_error

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def session_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("zara") / "s"
    res = CliRunner().invoke(cli, ["validate", str(DATA / "zara01_head.txt"), "--dt", "0.4", "-o", str(out),
                                   "--model", "kernel", "--protocol", "reconstruction", "--threshold", "100",
                                   "--json"])
    assert res.exit_code == 0, res.output
    return out


def test_pass_writes_outputs_and_json(session_dir: Path) -> None:
    s = Session(session_dir)
    rows = pd.read_parquet(s.file("validation.parquet"))
    assert set(rows["protocol"]) == {"reconstruction"} and rows["id"].is_unique
    info = s.info.summary("validate")
    assert info["passed"] is True and info["threshold_m"] == 100.0
    assert info["config"]["validate"]["threshold_m"] == 100.0 and info["config"]["extract"]["model"] == "kernel"
    assert (session_dir / "validation_paths.png").stat().st_size > 1000
    assert (session_dir / "validation_errors.png").is_file()


def test_fail_exits_1_after_writing_and_json_has_the_keys(session_dir: Path) -> None:
    (session_dir / "validation.parquet").unlink()
    res = CliRunner().invoke(cli, ["validate", str(session_dir), "--model", "kernel", "--threshold", "0.001",
                                   "--protocol", "forecast", "--horizon", "4.8", "--no-figures", "--json"])
    assert res.exit_code == 1, res.output
    out = json.loads(res.stdout.splitlines()[0])
    for k in ("mean_error_m", "median_error_m", "p90_error_m", "tracks", "threshold_m", "passed",
              "loo_mean_error_m", "forecast"):
        assert k in out
    assert out["passed"] is False and out["loo_mean_error_m"] is None
    f = out["forecast"]["4.8"]
    assert f["cases"] > 0 and all(f[k] is not None for k in ("flow_ade_m", "cvm_ade_m", "flow_fde_m", "cvm_fde_m"))
    assert (session_dir / "validation.parquet").is_file()
    assert "exceeds the threshold" in res.stderr


def test_bad_input_exits_2(tmp_path: Path) -> None:
    missing = tmp_path / "nothing"
    res = CliRunner().invoke(cli, ["validate", str(missing)])
    assert_one_line_error(res, 2, f"{missing}: no such file or folder")
    out = tmp_path / "s"
    res = CliRunner().invoke(cli, ["validate", str(DATA / "zara01_head.txt"), "--dt", "0.4", "-o",
                                   str(out), "--threshold", "-1"])
    assert_one_line_error(res, 2, "--threshold -1", "must be > 0", "validate.threshold_m")
    assert not out.exists()  # refused before ingesting anything


def test_unusable_inputs_name_the_file_and_the_cause(tmp_path: Path) -> None:
    folder = tmp_path / "empty"
    folder.mkdir()
    res = CliRunner().invoke(cli, ["validate", str(folder)])
    assert_one_line_error(res, 2, f"{folder}: ", "not a ROS2 bag", "metadata.yaml")
    garbage = tmp_path / "garbage.txt"
    garbage.write_text("this is not a table\n1 2\n")
    res = CliRunner().invoke(cli, ["validate", str(garbage), "--format", "eth-ucy", "--dt", "0.4",
                                   "-o", str(tmp_path / "g")])
    assert_one_line_error(res, 2, f"{garbage}: not a numeric table")
    one_row = tmp_path / "one_row.txt"
    one_row.write_text("0 1 1.0 2.0\n")
    res = CliRunner().invoke(cli, ["validate", str(one_row), "--format", "eth-ucy", "--dt", "0.4",
                                   "-o", str(tmp_path / "o")])
    assert_one_line_error(res, 2, f"{one_row}: no track has at least 2 positions")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "garbage.txt", "one_row.txt"]  # no session left


def test_help_explains_the_protocols() -> None:
    res = CliRunner().invoke(cli, ["validate", "--help"])
    assert res.exit_code == 0
    for word in ("reconstruction", "loo", "forecast", "CVM", "--threshold", "--horizon"):
        assert word in res.output


def test_time_sampling_option_is_recorded_and_changes_the_reconstruction(session_dir: Path) -> None:
    means = {}
    for mode in ("tracks", "linear"):
        res = CliRunner().invoke(cli, ["validate", str(session_dir), "--model", "kernel", "--threshold", "100",
                                       "--protocol", "reconstruction", "--time-sampling", mode, "--no-figures",
                                       "--json"])
        assert res.exit_code == 0, res.output
        out = json.loads(res.stdout.splitlines()[0])
        assert out["config"]["validate"]["time_sampling"] == mode
        means[mode] = out["mean_error_m"]
    assert means["tracks"] != means["linear"] and 0 < means["tracks"] < 0.2
