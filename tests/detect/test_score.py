"""score_tracks wraps motmetrics: check what it reports on cases worked out by hand."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from fipp_cli.detect import score_tracks
from fipp_cli.errors import BadInputError


def _truth():
    t = np.repeat(np.arange(10) * 0.1, 2)
    return pd.DataFrame({"t": t, "id": np.tile([1, 2], 10), "x": np.tile([0.0, 5.0], 10), "y": 0.0})


def test_perfect_tracks():
    s = score_tracks(_truth().assign(id=lambda d: d["id"] + 100), _truth())
    assert s.mota == 1.0 and s.idf1 == 1.0 and s.motp_m == 0.0 and s.id_switches == 0


def test_offset_misses_false_positives_and_switch():
    h = _truth()
    h["x"] += 0.1
    h.loc[(h["t"] > 0.45) & (h["id"] == 1), "id"] = 7  # person 1 changes track id once
    h = h[~((h["id"] == 2) & (h["t"] < 0.25))]  # person 2 missed in 3 frames
    h = pd.concat([h, pd.DataFrame({"t": [0.0], "id": [9], "x": [20.0], "y": [0.0]})])  # a far false positive
    s = score_tracks(h, _truth(), gate_m=0.5)
    assert s.misses == 3 and s.false_positives == 1 and s.id_switches == 1
    assert s.mota == pytest.approx(1 - (3 + 1 + 1) / 20)
    assert s.motp_m == pytest.approx(0.1)


def test_gate_and_columns():
    far = _truth().assign(x=lambda d: d["x"] + 0.6)
    assert score_tracks(far, _truth(), gate_m=0.5).misses == 20
    with pytest.raises(BadInputError):
        score_tracks(_truth().drop(columns="id"), _truth())


def test_frames_without_rows_are_counted_and_change_no_score():
    base = score_tracks(_truth(), _truth())
    s = score_tracks(_truth(), _truth(), frames=np.array([5.0, 0.0]))  # 5.0 s: a frame nobody is in
    assert s.frames == base.frames + 1 == 11
    assert (s.mota, s.false_positives, s.misses) == (base.mota, base.false_positives, base.misses)
