"""fipp plan's default frame: the one with the most known cells, not the (possibly empty) last one."""

from __future__ import annotations

import numpy as np
import pytest

from fipp_cli.cli.plan import parse_time
from fipp_cli.errors import UsageError
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid
from fipp_cli.plan.stage import busiest_time, sweep_times


def _field() -> FlowField:
    g = Grid(0.0, 0.0, 1.0, 4, 3)
    T = 30
    known = np.zeros((T, 3, 4), dtype=bool)
    known[5, :, :3] = True  # the busiest frame
    known[6, :, :1] = True
    u = np.where(known, 1.0, 0.0).astype(np.float32)
    return FlowField(g, np.arange(T) * 0.5, u, np.zeros_like(u), known)


def test_default_is_the_frame_with_most_known_cells_not_the_empty_last_one() -> None:
    f = _field()
    assert not f.known[-1].any()
    assert busiest_time(f) == pytest.approx(2.5)


def test_sweeps() -> None:
    f = _field()
    assert len(sweep_times(f, "all")) == 12
    assert sweep_times(f, 5.0) == [0.0, 5.0, 10.0]
    with pytest.raises(UsageError):
        sweep_times(f, -1.0)


def test_time_option() -> None:
    assert parse_time(None) == (None, None)
    assert parse_time("12.5") == (12.5, None)
    assert parse_time("all") == (None, "all")
    assert parse_time("every:2") == (None, 2.0)
    with pytest.raises(UsageError):
        parse_time("soon")
