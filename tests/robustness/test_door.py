"""Values checked at the door: non-finite, impossible and repeated values are dropped with one
warning per source, refused past ``ingest.max_dropped_share``; stamps checked (issue #15, item 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fipp_cli.recordings.base import Message
from tests.robustness.classes import assert_refused, assert_warned, fipp
from tests.robustness.derive import MOVING, TEST_DATA, rewrite

ZARA = TEST_DATA / "zara01_head.txt"
THOR = TEST_DATA / "thor1_head.csv"
TOPIC = "/hdl_people_tracking_nodelet/tracks"


def _zara(tmp_path: Path, edit) -> Path:
    rows = [ln.split() for ln in ZARA.read_text().splitlines() if ln.strip()]
    edit(rows)
    p = tmp_path / "zara.txt"
    p.write_text("\n".join(" ".join(r) for r in rows) + "\n")
    return p


def _tracks(session: Path) -> pd.DataFrame:
    return pd.read_parquet(session / "tracks.parquet")


@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "1e9"])
def test_a_table_row_with_an_impossible_position_is_dropped_with_a_warning(tmp_path: Path, value: str) -> None:
    def edit(rows: list[list[str]]) -> None:
        rows[10][2] = value

    p = _zara(tmp_path, edit)
    r = fipp("ingest", p, "-o", tmp_path / "s", "--dt", "0.4")
    assert_warned(r, str(p), "table", "dropped 1 of 879")
    df = _tracks(tmp_path / "s")
    assert len(df) == 878 and np.abs(df[["x", "y"]].to_numpy()).max() < 100


@pytest.mark.parametrize("value", ["nan", "1e30", "2.5"])
def test_a_table_id_that_is_no_integer_is_dropped_without_a_raw_python_warning(tmp_path: Path, value: str) -> None:
    def edit(rows: list[list[str]]) -> None:
        rows[3][1] = value

    p = _zara(tmp_path, edit)
    r = fipp("ingest", p, "-o", tmp_path / "s", "--dt", "0.4")
    assert_warned(r, "an id that is not an integer")
    assert "RuntimeWarning" not in r.stderr


def test_a_table_mostly_non_finite_is_refused_naming_the_setting(tmp_path: Path) -> None:
    def edit(rows: list[list[str]]) -> None:
        for row in rows[: len(rows) // 2]:
            row[3] = "nan"

    p = _zara(tmp_path, edit)
    assert_refused(fipp("ingest", p, "-o", tmp_path / "s", "--dt", "0.4"), p, "ingest.max_dropped_share")
    assert not (tmp_path / "s").exists()


def test_repeated_table_rows_are_dropped_with_a_count(tmp_path: Path) -> None:
    def edit(rows: list[list[str]]) -> None:
        rows.extend([list(r) for r in rows[:20]])

    p = _zara(tmp_path, edit)
    assert_warned(fipp("ingest", p, "-o", tmp_path / "s", "--dt", "0.4"), "dropped 20 of 899", "repeated (stamp, id)")


def test_a_position_no_person_reaches_is_dropped(tmp_path: Path) -> None:
    lines = THOR.read_text().splitlines()
    parts = lines[5].split(",")
    parts[2] = str(float(parts[2]) + 40.0)  # 40 m away for one row (0.4 s): 100 m/s
    lines[5] = ",".join(parts)
    p = tmp_path / "thor.csv"
    p.write_text("\n".join(lines) + "\n")
    assert_warned(fipp("ingest", p, "-o", tmp_path / "s"), "reached faster than 12 m/s")
    assert np.abs(_tracks(tmp_path / "s")["x"]).max() < 30


def _positions(kind: str, share: int):
    def edit(m: Message):
        if m.topic == TOPIC:
            for k, tr in enumerate(m.msg.tracks):
                if (k + m.log_ns // 100_000_000) % share == 0:
                    if kind == "vel":
                        tr.vel.x = float("nan")
                    else:
                        tr.pos.x = float(kind)
        return (m,)
    return edit


@pytest.mark.parametrize("kind", ["nan", "inf", "1e30"])
def test_some_bad_message_positions_are_dropped_and_counted_per_topic(tmp_path: Path, kind: str) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _positions(kind, 40), until_s=3)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_warned(r, str(rec), TOPIC, "dropped")
    df = _tracks(tmp_path / "s")
    assert np.isfinite(df[["x", "y", "vx", "vy"]].to_numpy()).all() and np.abs(df["x"]).max() < 100


def test_all_bad_message_positions_are_refused(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _positions("nan", 1), until_s=2)
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), rec, TOPIC, "ingest.max_dropped_share")


def test_nan_velocities_are_recomputed_with_a_warning(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _positions("vel", 3), until_s=2)
    assert_warned(fipp("ingest", rec, "-o", tmp_path / "s"), "velocities non-finite", "recomputed")
    assert np.isfinite(_tracks(tmp_path / "s")[["vx", "vy"]].to_numpy()).all()


def _stamp(shift_s: float, which: set[int]):
    state = {"k": 0}

    def edit(m: Message):
        if m.topic == TOPIC:
            if state["k"] in which:
                ns = m.msg.header.stamp.sec * 1_000_000_000 + m.msg.header.stamp.nanosec + int(shift_s * 1e9)
                m.msg.header.stamp.sec, m.msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
            state["k"] += 1
        return (m,)
    return edit


def test_one_stamp_5_s_in_the_past_is_dropped_with_a_warning(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _stamp(-5.0, {12}), until_s=3)
    assert_warned(fipp("ingest", rec, "-o", tmp_path / "s"), TOPIC, "1 of", "header stamp off their log time")


def test_stamps_running_backwards_are_sorted_or_refused(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _stamp(-0.25, {5, 9}), until_s=3)
    assert_warned(fipp("ingest", rec, "-o", tmp_path / "s"), "run backwards 2 time(s)", "sorted")
    cfg = tmp_path / "refuse.yaml"
    cfg.write_text("ingest:\n  backward_stamps: refuse\n")
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s2", "--config", cfg), rec, "run backwards", "refused")


def test_guard_people_per_frame_names_the_limit_the_value_and_the_setting(tmp_path: Path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("ingest:\n  max_people_per_frame: 5\n")
    r = fipp("ingest", ZARA, "-o", tmp_path / "s", "--dt", "0.4", "--config", cfg)
    assert_refused(r, ZARA, "people in one frame", "ingest.max_people_per_frame = 5")
