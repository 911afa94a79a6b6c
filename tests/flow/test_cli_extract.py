"""``fipp extract`` end to end on a session and on a table."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.flow.field import FlowField
from tests.cliutil import assert_one_line_error

from .conftest import DATA


def test_extract_session_json(zara_session) -> None:
    res = CliRunner().invoke(cli, ["extract", str(zara_session.path), "--model", "kernel", "--resolution", "0.5",
                                   "--radius", "1.5", "--json", "--no-figures"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["model"] == "kernel" and out["resolution_m"] == 0.5 and out["radius_m"] == 1.5
    f = FlowField.load(out["output"])
    assert out["frames"] == len(f.times) and out["grid_shape"] == [f.grid.ny, f.grid.nx]
    rec = zara_session.info.summary("extract")
    assert rec["config"]["radius_m"] == 1.5 and rec["config"]["resolution_m"] == 0.5
    assert not (zara_session.path / "flow_mean.png").exists()


def test_extract_table_ingests_first_and_draws(tmp_path: Path) -> None:
    table = tmp_path / "zara.txt"
    shutil.copy(DATA / "zara01_head.txt", table)
    out_dir = tmp_path / "sess"
    res = CliRunner().invoke(
        cli, ["extract", str(table), "--format", "eth-ucy", "--dt", "0.4", "-o", str(out_dir), "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["model"] == "langevin"
    for p in out["figures"]:
        assert Path(p).stat().st_size > 1000
    with np.load(out["output"], allow_pickle=False) as z:  # plain numpy reads it
        assert z["u_00000"].dtype == np.float32 and z["times"].shape[0] == out["frames"]  # chunks of frames
        assert z["known_count"].shape == z["times"].shape


def test_bad_option_is_exit_2(zara_session) -> None:
    res = CliRunner().invoke(cli, ["extract", str(zara_session.path), "--radius", "-1"])
    assert_one_line_error(res, 2, "--radius -1", "must be > 0", "extract.radius_m")
    assert not (zara_session.path / "flow.npz").exists()  # refused before any work


def test_missing_session_is_exit_2(tmp_path: Path) -> None:
    missing = tmp_path / "nope"
    res = CliRunner().invoke(cli, ["extract", str(missing)])
    assert_one_line_error(res, 2, f"{missing}: no such file or folder")
    assert not missing.exists()


def test_unreadable_session_json_names_it(tmp_path: Path) -> None:
    folder = tmp_path / "broken"
    folder.mkdir()
    (folder / "session.json").write_text("{nope")
    res = CliRunner().invoke(cli, ["extract", str(folder)])
    assert_one_line_error(res, 2, f"{folder / 'session.json'}: not valid JSON")
    assert sorted(p.name for p in folder.iterdir()) == ["session.json"]


def test_table_that_is_not_numbers_names_it(tmp_path: Path) -> None:
    table = tmp_path / "garbage.txt"
    table.write_text("this is not a table\n1 2\n")
    out_dir = tmp_path / "sess"
    res = CliRunner().invoke(cli, ["extract", str(table), "--format", "eth-ucy", "--dt", "0.4", "-o", str(out_dir)])
    assert_one_line_error(res, 2, f"{table}: not a numeric table")
    assert not out_dir.exists()  # no half-made session
