"""Each table format is read with the right units and frame period, or refused clearly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fipp_cli.errors import BadInputError, UsageError
from fipp_cli.recordings.tables import frame_step, read_table, sniff_table

DATA = Path(__file__).resolve().parents[1] / "data"


def test_eth_ucy_needs_dt_and_uses_present_frame_spacing() -> None:
    with pytest.raises(UsageError, match="--dt"):
        read_table(DATA / "zara01_head.txt", "eth-ucy")
    tr = read_table(DATA / "zara01_head.txt", "eth-ucy", 0.4)
    t = tr.times
    np.testing.assert_allclose(np.diff(t)[:5], 0.4)
    assert tr.velocity_source == "finite_difference"
    assert sniff_table(DATA / "zara01_head.txt") == "eth-ucy"


def test_hermes_is_centimetres_at_16_fps() -> None:
    tr = read_table(DATA / "hermes_uo_head.txt", "hermes")
    raw = np.loadtxt(DATA / "hermes_uo_head.txt", max_rows=1)
    row = tr.table[(tr.table["id"] == int(raw[0]))].sort_values("t").iloc[0]
    assert row["x"] == pytest.approx(raw[2] / 100)
    assert row["t"] == pytest.approx(raw[1] / 16)
    assert sniff_table(DATA / "hermes_uo_head.txt") == "hermes"


def test_thor_velocities_come_from_speed_and_angle() -> None:
    tr = read_table(DATA / "thor1_head.csv", "thor")
    assert tr.velocity_source == "table"
    raw = np.loadtxt(DATA / "thor1_head.csv", delimiter=",", max_rows=1)
    row = tr.table.iloc[0]
    assert row["vx"] == pytest.approx(raw[4] * np.cos(raw[5]))
    assert sniff_table(DATA / "thor1_head.csv") == "thor"


def test_generic_csv_with_and_without_velocity(tmp_path: Path) -> None:
    p = tmp_path / "a.csv"
    p.write_text("t,id,x,y\n0,1,0,0\n0.5,1,1,0\n1.0,1,2,0\n")
    tr = read_table(p, "csv")
    assert tr.velocity_source == "finite_difference"
    np.testing.assert_allclose(tr.table["vx"], 2.0)
    p2 = tmp_path / "b.csv"
    p2.write_text("t,id,x,y,vx,vy\n0,1,0,0,3,4\n1,1,1,0,3,4\n")
    tr2 = read_table(p2, "csv")
    assert tr2.velocity_source == "table" and tr2.table["vy"].tolist() == [4, 4]
    assert sniff_table(p) == "csv"


@pytest.mark.parametrize("text, fmt, needle", [
    ("t,id,x\n0,1,2\n", "csv", "lacks column"),
    ("t,id,x,y\n0,1,a,b\n", "csv", "non-numeric"),
    ("1 2 3\n", "eth-ucy", "expected 4"),
    ("0 1 x y\n", "eth-ucy", "not a numeric table"),
    ("", "hermes", "empty"),
])
def test_bad_tables_name_the_cause(tmp_path: Path, text: str, fmt: str, needle: str) -> None:
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(BadInputError, match=needle) as err:
        read_table(p, fmt, 0.4)
    assert str(p) in str(err.value)


def test_frame_step_is_gcd_of_present_frames() -> None:
    assert frame_step(np.array([0, 10, 20, 40])) == 10
    assert frame_step(np.array([5])) == 1
