"""Salvage of cut recordings (issue #15, item 5): a ROS1 bag without index, an MCAP without summary,
a ROS2 bag whose last file is cut; MCAP chunk CRCs checked."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from tests.robustness.classes import assert_refused, assert_warned, fipp
from tests.robustness.derive import ROS2_BAG, SAMPLES, overwrite, truncate

CUT = 0.6


def _cut(tmp_path: Path, name: str) -> tuple[Path, Path]:
    """The cut input and the file inside it that was cut."""
    if name == "ros2":
        rec = tmp_path / "ros2"
        shutil.copytree(ROS2_BAG, rec)
        inner = rec / "double_flow_ros2.mcap"
        truncate(inner, inner, int(inner.stat().st_size * CUT))
        return rec, inner
    rec = tmp_path / f"cut_{name}"
    src = SAMPLES / name
    truncate(src, rec, int(src.stat().st_size * CUT))
    return rec, rec


@pytest.fixture(scope="module")
def full_tracks(tmp_path_factory: pytest.TempPathFactory) -> dict[str, pd.DataFrame]:
    out = {}
    for name, src in (("single_flow.bag", SAMPLES / "single_flow.bag"), ("chaotic.mcap", SAMPLES / "chaotic.mcap"),
                      ("ros2", ROS2_BAG)):
        s = tmp_path_factory.mktemp("full") / "s"
        assert fipp("ingest", src, "-o", s).exit_code == 0
        out[name] = pd.read_parquet(s / "tracks.parquet")
    return out


@pytest.mark.parametrize("name", ["single_flow.bag", "chaotic.mcap", "ros2"])
def test_a_cut_recording_is_salvaged_to_within_one_chunk(tmp_path: Path, name: str,
                                                         full_tracks: dict[str, pd.DataFrame]) -> None:
    rec, inner = _cut(tmp_path, name)
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), rec, "--salvage")
    assert not (tmp_path / "s").exists()
    r = fipp("ingest", rec, "-o", tmp_path / "s", "--salvage")
    line = assert_warned(r, str(inner), "salvaged", "complete messages", "ends in damage at byte")
    info = json.loads((tmp_path / "s" / "session.json").read_text())
    (rep,) = info["stages"]["ingest"]["summary"]["salvage"]
    assert rep["size_bytes"] == inner.stat().st_size and rep["ends_at_byte"] <= rep["size_bytes"]
    assert f"byte {rep['ends_at_byte']}" in line
    got = pd.read_parquet(tmp_path / "s" / "tracks.parquet")
    full = full_tracks[name]
    t0 = full["t"].min()
    # within one chunk (about 1.5 s of messages here) of the cut, which falls about 60 % into the 20 s
    assert got["t"].max() - t0 >= 20 * CUT - 4.0
    # what was salvaged is what the whole recording says up to there (tracks shorter at the end aside): the
    # values read (x_raw, id_raw), since cleaning a track (ingest.recorded_tracks) looks at its later rows too
    before = full[full["t"] <= got["t"].max() - 1.0]
    merged = before.merge(got, on=["t", "id_raw"], suffixes=("", "_s"))
    assert len(merged) >= 0.97 * len(before)
    assert (merged["x_raw"] - merged["x_raw_s"]).abs().max() < 1e-9


def test_a_damaged_mcap_chunk_fails_its_crc_or_is_skipped_under_salvage(tmp_path: Path) -> None:
    src = SAMPLES / "chaotic.mcap"
    rec = overwrite(src, tmp_path / "dmg.mcap", int(src.stat().st_size * 0.4), 4, seed=1)
    line = assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), rec, "--salvage")
    assert "crc validation failed" in line or "Data corruption" in line, line
    r = fipp("ingest", rec, "-o", tmp_path / "s", "--salvage")
    assert_warned(r, str(rec), "the file is complete", "1 damaged chunk(s) skipped")


@pytest.mark.parametrize("size", [0, 5, 10, 20, 40])
def test_an_mcap_cut_inside_its_header_is_refused_by_info_and_ingest(tmp_path: Path, size: int) -> None:
    rec = truncate(SAMPLES / "chaotic.mcap", tmp_path / "cut.mcap", size)
    for args in (("info", rec), ("ingest", rec, "-o", tmp_path / "s")):
        line = assert_refused(fipp(*args), rec)
        assert not line.rstrip().endswith(":"), line  # never an empty cause


def test_salvage_of_a_complete_recording_is_the_same_result(tmp_path: Path,
                                                            full_tracks: dict[str, pd.DataFrame]) -> None:
    r = fipp("ingest", SAMPLES / "chaotic.mcap", "-o", tmp_path / "s", "--salvage")
    assert r.exit_code == 0 and "fipp: warning" not in r.stderr, r.stderr
    got = pd.read_parquet(tmp_path / "s" / "tracks.parquet")
    pd.testing.assert_frame_equal(got, full_tracks["chaotic.mcap"])
