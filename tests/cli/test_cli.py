"""The command line: help, --json, exit codes, one-line errors, --debug tracebacks."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from tests.recfactory import make_recording

DATA = Path(__file__).resolve().parents[1] / "data"


def run(*args: str):
    return CliRunner().invoke(cli, list(args))


def test_help_lists_commands_and_exit_codes() -> None:
    r = run("--help")
    assert r.exit_code == 0
    for cmd in ("info", "ingest"):
        assert cmd in r.output
    assert "Exit codes" in r.output


def test_info_json_has_the_documented_keys(tmp_path: Path) -> None:
    make_recording(tmp_path / "r.bag", "bag", frames=4)
    r = run("info", str(tmp_path / "r.bag"), "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["format"] == "rosbag1"
    assert d["duration_s"] == pytest.approx(0.3)
    assert d["tracks_topic"] == "/tracks" and d["cloud_topic"] == "/velodyne_points"
    by = {t["name"]: t for t in d["topics"]}
    assert by["/tracks"]["frame_id"] == "velodyne"
    assert by["/tracks"]["count"] == 4
    assert by["/tf"]["frame_id"] == "map"
    assert by["/tracks"]["rate_hz"] == pytest.approx(10.0)


def test_info_text_says_why(tmp_path: Path) -> None:
    make_recording(tmp_path / "r.mcap", "mcap", frames=3, extra_track_topic=True)
    r = run("info", str(tmp_path / "r.mcap"))
    assert r.exit_code == 0
    assert "ground-truth topics last" in r.output


def test_ingest_json(tmp_path: Path) -> None:
    r = run("ingest", str(DATA / "zara01_head.txt"), "--dt", "0.4", "-o", str(tmp_path / "s"), "--json")
    assert r.exit_code == 0, r.output
    d = json.loads(r.output)
    assert d["people"] == 26 and d["format"] == "eth-ucy"


@pytest.mark.parametrize("args, needle", [
    (["info", "/no/such.bag"], "no such file"),
    (["ingest", "DATA/zara01_head.txt", "-o", "OUT"], "--dt"),
    (["ingest", "DATA/zara01_head.txt", "-o", "OUT", "--dt", "-1"], "--dt -1: must be > 0"),
])
def test_bad_input_is_one_line_exit_2(tmp_path: Path, args: list[str], needle: str) -> None:
    args = [a.replace("DATA", str(DATA)).replace("OUT", str(tmp_path / "s")) for a in args]
    r = CliRunner().invoke(cli, args)
    assert r.exit_code == 2
    err = r.stderr if hasattr(r, "stderr") else r.output
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("fipp: error:") and needle in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "s").exists()


def test_corrupt_recording_names_the_file(tmp_path: Path) -> None:
    p = tmp_path / "bad.bag"
    make_recording(p, "bag", frames=6)
    p.write_bytes(p.read_bytes()[:300])
    r = run("ingest", str(p), "-o", str(tmp_path / "s"))
    assert r.exit_code == 2
    assert str(p) in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "s").exists()


def test_debug_shows_the_traceback() -> None:
    r = run("--debug", "info", "/no/such.bag")
    assert r.exit_code == 2
    assert "Traceback" in r.stderr


def test_bad_option_value_is_usage_exit_2(tmp_path: Path) -> None:
    r = run("ingest", str(DATA / "thor1_head.csv"), "-o", str(tmp_path / "s"), "--format", "zip")
    assert r.exit_code == 2
