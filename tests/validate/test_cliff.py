"""CLiFF-map comparison: dominant component per cell, wrapped angles, bad files refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fipp_cli.errors import BadInputError
from fipp_cli.validate.cliff import compare_cliff, dominant_directions, read_cliff

from .conftest import uniform_field


def _write(path: Path, rows: list[tuple[float, ...]]) -> Path:
    path.write_text("\n".join(",".join(f"{v:.12g}" for v in r) for r in rows) + "\n")
    return path


def _row(x: float, y: float, ang: float, w: float) -> tuple[float, ...]:
    return (x, y, ang, 1.0, 0.1, 0.0, 0.0, 0.1, w, 1.0, 0.5)


def test_dominant_direction_is_the_heaviest_component(tmp_path: Path) -> None:
    p = _write(tmp_path / "c.csv", [_row(0, 0, 0.0, 0.3), _row(0, 0, np.pi / 2, 0.7), _row(1, 0, np.pi, 1.0)])
    dom = dominant_directions(read_cliff(p)).sort_values("x")
    np.testing.assert_allclose(dom["angle"], [np.pi / 2, np.pi])


def test_angles_wrap_and_slow_or_unknown_cells_are_not_compared(tmp_path: Path) -> None:
    # our flow points east (angle 0) everywhere
    f = uniform_field(1.0, 0.0, np.array([0.0, 1.0]))
    rows = [_row(0, 0, np.radians(358.0), 1.0), _row(1, 1, np.pi, 1.0), _row(2, 2, np.radians(90), 1.0),
            _row(500, 500, 0.0, 1.0)]  # the last one lies outside our grid
    cmp = compare_cliff(f, read_cliff(_write(tmp_path / "c.csv", rows)), 0.05)
    cells = cmp.cells.sort_values("x")
    np.testing.assert_allclose(cells["angle_deg"].to_numpy()[:3], [2.0, 180.0, 90.0], atol=1e-4)
    assert cells["compared"].tolist() == [True, True, True, False]
    s = cmp.summary()
    assert s["cells_compared"] == 3 and s["mean_angle_deg"] == pytest.approx((2 + 180 + 90) / 3, abs=1e-4)
    slow = compare_cliff(uniform_field(0.01, 0.0, np.array([0.0])), read_cliff(tmp_path / "c.csv"), 0.05)
    assert slow.compared == 0


@pytest.mark.parametrize("text", ["1,2,3\n", "a,b,c,d,e,f,g,h,i,j,k\n", ""])
def test_bad_cliff_file_names_file(tmp_path: Path, text: str) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(BadInputError) as err:
        read_cliff(p)
    assert str(p) in str(err.value)
