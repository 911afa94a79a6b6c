"""``fipp run`` over many inputs (issue #19): every input a glob or folder names is listed with its
outcome, serial and on Dask alike; a damaged one fails with its cause, never silently drops out."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from fipp_cli import notices
from fipp_cli.pipeline.batch import expand_inputs
from tests.robustness.classes import assert_refused, fipp
from tests.robustness.derive import TEST_DATA

ZARA = TEST_DATA / "zara01_head.txt"
FAST = {"ingest": {"dt_s": 0.4}, "extract": {"model": "kernel", "resolution_m": 0.5},
        "validate": {"loo_max_tracks": 2, "horizons_s": [4.8]}, "report": {"compare_planners": [], "mcap": False}}
CAUSE = "unrecognised format"


def _damaged_table(dest: Path) -> Path:
    """zara01_head with its first bytes overwritten by non-UTF-8 ones: no format sniffs it."""
    raw = bytearray(ZARA.read_bytes()[:20000])
    raw[:2] = b"\xff\xfe"
    dest.write_bytes(bytes(raw))
    return dest


def test_a_glob_keeps_every_match_even_one_no_format_sniffs(tmp_path: Path) -> None:
    shutil.copy(ZARA, tmp_path / "a.txt")
    _damaged_table(tmp_path / "b.txt")
    (tmp_path / "notes.md").write_text("not a recording\n")
    paths, batch = expand_inputs((str(tmp_path / "*"),))
    assert batch and [p.name for p in paths] == ["a.txt", "b.txt", "notes.md"]


def test_a_folder_keeps_files_named_like_recordings_and_warns_about_the_rest(tmp_path: Path) -> None:
    shutil.copy(ZARA, tmp_path / "a.txt")
    _damaged_table(tmp_path / "b.txt")
    (tmp_path / "README.md").write_text("about these\n")
    (tmp_path / "figures").mkdir()
    with notices.collect() as said:
        paths, batch = expand_inputs((str(tmp_path),))
    assert batch and [p.name for p in paths] == ["a.txt", "b.txt"]
    assert len(said) == 1 and said[0].startswith(str(tmp_path)), said
    assert "skipped 2 entries that are not recordings" in said[0] and "README.md, figures/" in said[0]


def test_a_batch_never_takes_its_own_output_for_an_input(tmp_path: Path) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "index.html").write_text("<html></html>")
    shutil.copy(ZARA, tmp_path / "a.txt")
    from fipp_cli.config import config_from_dict
    from fipp_cli.errors import UsageError
    from fipp_cli.pipeline.batch import run_batch

    with pytest.raises(UsageError, match="besides this run's own output"):
        run_batch((str(out / "*"),), out, config_from_dict(FAST))


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    """``fipp run GLOB`` over a good table and a damaged one, in this process."""
    root = tmp_path_factory.mktemp("batch")
    (root / "in").mkdir()
    (root / "in" / "good.txt").write_bytes(b"".join(ZARA.read_bytes().splitlines(keepends=True)[:300]))
    _damaged_table(root / "in" / "bad.txt")
    (root / "fast.json").write_text(json.dumps(FAST))
    r = fipp("run", root / "in" / "*.txt", "-o", root / "out", "--config", root / "fast.json", "--json")
    return root, r


def test_a_damaged_table_in_a_serial_glob_is_listed_failed_and_fails_the_exit_code(serial) -> None:
    root, r = serial
    bad = root / "in" / "bad.txt"
    line = assert_refused(r, "1 of 2 recordings failed", "bad.txt", CAUSE)
    assert str(bad) in line
    doc = json.loads(r.stdout)
    assert [(Path(o["recording"]).name, o["status"]) for o in doc["recordings"]] == [("bad.txt", "failed"),
                                                                                  ("good.txt", "done")]
    assert CAUSE in doc["recordings"][0]["errors"][0] and doc["recordings"][1]["errors"] == []
    assert [Path(s["session"]).name for s in doc["sessions"]] == ["good"]
    index = (root / "out" / "index.html").read_text()
    assert 'href="good/report.html"' in index and "bad.txt" in index and "FAILED" in index and CAUSE in index


def test_a_damaged_table_in_a_dask_glob_is_listed_failed_and_fails_the_exit_code(serial) -> None:
    root, _ = serial
    out = root / "out"
    _damaged_table(out / "bad.txt")  # next to the finished session: the glob matches both (and index.html)
    r = fipp("run", out / "*", "-o", out, "--config", root / "fast.json", "--workers", "2", "--json")
    line = assert_refused(r, "1 of 2 recordings failed", "bad.txt", CAUSE)
    assert str(out / "bad.txt") in line
    doc = json.loads(r.stdout)
    assert [(Path(o["recording"]).name, o["status"]) for o in doc["recordings"]] == [("bad.txt", "failed"),
                                                                                  ("good", "done")]
    assert all(st["status"] == "skipped" for st in doc["sessions"][0]["stages"].values())
    index = (out / "index.html").read_text()
    assert 'href="good/report.html"' in index and "bad.txt" in index and "FAILED" in index
