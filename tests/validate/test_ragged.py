"""The per-track (ragged) validation gives today's dense numbers: every protocol's rows, the
worst tracks and the paths, within 1e-9 m (``POSITION_ATOL_M``; only sums change order).

The reference is issue 21's dense implementation, kept verbatim in ``dense_reference.py``.
Fixtures: people coming and going (short tracks, some shorter than ``min_duration_s``), rows
missing inside tracks (gaps shorter and longer than ``fill_gaps_s``, and longer than the time pad
of a window), one person on their own clock; the real extractor builds the fields, so the rows
cut per leave-one-out and forecast window and the lifespans split into chunks are exercised
(``LOO_CHUNK_MB`` made tiny). Without the margin rows of a window the first fixture fails.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from fipp_cli.config import FippConfig
from fipp_cli.flow.dynamics import dynamics_forecaster
from fipp_cli.flow.extract import compute_field
from fipp_cli.flow.grid import Grid
from fipp_cli.tracks import Tracks, make_table
from fipp_cli.validate import protocols
from fipp_cli.validate.ragged import RaggedTracks, RowIndex
from tests.approx import POSITION_ATOL_M

from . import dense_reference as ref

GRID = Grid(-1.0, -1.0, 0.25, 56, 32)  # 14 x 8 m


def _coming_and_going(seed: int, people: int, span_s: float, dt: float = 0.2) -> Tracks:
    """People entering at random times, walking 2-8 s across, with rows missing here and there."""
    rng = np.random.default_rng(seed)
    t, ids, x, y = [], [], [], []
    for i in range(people):
        start = rng.uniform(0, span_s - 2)
        dur = rng.choice([1.0, rng.uniform(2.5, 8.0)], p=[0.15, 0.85])
        clock = 0.05 if i == 3 else 0.0  # one person on their own clock
        tt = np.arange(np.round(start / dt) * dt, min(start + dur, span_s), dt) + clock
        if len(tt) < 2:
            continue
        keep = np.ones(len(tt), bool)
        if len(tt) > 12 and i % 3 == 0:
            keep[5:7] = False  # a 0.6 s gap (filled by the extractor)
        if len(tt) > 25 and i % 4 == 1:
            keep[12:20] = False  # a 1.8 s gap (not filled)
        if len(tt) > 30 and i % 4 == 2:
            keep[8:24] = False  # a 3.4 s gap: beyond the rows a window keeps by time
        tt = tt[keep]
        heading = rng.uniform(-0.6, 0.6) + (np.pi if i % 2 else 0.0)
        speed = rng.uniform(0.8, 1.5)
        x0 = 12.0 if i % 2 else 0.5
        y0 = rng.uniform(1.0, 5.0)
        wobble = 0.2 * np.sin(1.3 * (tt - tt[0]) + i)
        t.append(tt)
        ids.append(np.full(len(tt), 100 + i))
        x.append(x0 + speed * np.cos(heading) * (tt - tt[0]))
        y.append(y0 + speed * np.sin(heading) * (tt - tt[0]) + wobble)
    table, src = make_table(np.concatenate(t), np.concatenate(ids), np.concatenate(x), np.concatenate(y))
    return Tracks(table, "world", src)


def _run(module: object, tracks: Tracks, cfg: FippConfig) -> protocols.ValidationResult:
    extract = cfg.extract
    field = compute_field(tracks, GRID, extract)

    def builder(sub: Tracks, times: np.ndarray) -> object:
        return compute_field(sub, GRID, extract, None, times)

    run = module.run_validation  # type: ignore[attr-defined]
    result: protocols.ValidationResult = run(
        tracks, field, cfg.validate, builder, ("reconstruction", "loo", "forecast"),
        forecaster=dynamics_forecaster(GRID, extract), extract=extract,
    )
    return result


def _sorted(rows: pd.DataFrame) -> pd.DataFrame:
    return rows.sort_values(["protocol", "id", "t0_s", "horizon_s"], kind="stable").reset_index(drop=True)


def _same(new: protocols.ValidationResult, old: protocols.ValidationResult) -> None:
    a, b = _sorted(new.rows), _sorted(old.rows)
    assert len(a) == len(b) and len(a) > 0
    assert list(a["protocol"]) == list(b["protocol"])
    np.testing.assert_array_equal(a["id"].to_numpy(), b["id"].to_numpy())
    np.testing.assert_array_equal(a["n_points"].to_numpy(), b["n_points"].to_numpy())
    for c in protocols.ROW_COLUMNS[2:]:
        np.testing.assert_allclose(a[c].to_numpy(float), b[c].to_numpy(float), rtol=0, atol=POSITION_ATOL_M,
                                   err_msg=c)
    assert new.forecast_origins == old.forecast_origins
    assert [w["id"] for w in new.worst] == [w["id"] for w in old.worst]
    for w_new, w_old in zip(new.worst, old.worst, strict=True):
        for key, value in w_old.items():
            if isinstance(value, float):
                assert w_new[key] == pytest.approx(value, abs=POSITION_ATOL_M), key
            else:
                assert w_new[key] == value, key
    pd.testing.assert_frame_equal(new.lead_curve.reset_index(drop=True), old.lead_curve.reset_index(drop=True),
                                  check_exact=False, atol=POSITION_ATOL_M, rtol=0)
    # the paths read as the dense arrays did, at every tracked stamp
    p, q = new.paths, old.paths
    assert p is not None and q is not None
    np.testing.assert_array_equal(p.ids, q.ids)
    for j in range(len(p.ids)):
        tracked = p.tracked[j]
        np.testing.assert_array_equal(tracked, q.tracked[j])
        at = np.isfinite(tracked[:, 0])
        np.testing.assert_allclose(p.predicted[j][at], q.predicted[j][at], rtol=0, atol=POSITION_ATOL_M)
    k = int(np.argmax(np.isfinite(q.tracked[:, :, 0]).sum(axis=0)))
    np.testing.assert_array_equal(p.tracked[:, k], q.tracked[:, k])


@pytest.mark.parametrize(
    ("seed", "people", "span_s", "sampling"),
    [(1, 12, 12.0, "tracks"), (2, 20, 12.0, "tracks"), (3, 8, 10.0, "linear")],
)
def test_every_protocol_matches_the_dense_reference(seed: int, people: int, span_s: float, sampling: str,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    tracks = _coming_and_going(seed, people, span_s)
    base = FippConfig()
    cfg = dataclasses.replace(base, validate=dataclasses.replace(
        base.validate, horizons_s=(1.2, 3.0), forecast_stride_s=1.0, time_sampling=sampling))
    old = _run(ref, tracks, cfg)
    monkeypatch.setattr(protocols, "LOO_CHUNK_MB", 0.3)  # 37 frames of 1792 cells: lifespans in chunks
    new = _run(protocols, tracks, cfg)
    assert new.loo is not None and new.loo.tracks > 5
    _same(new, old)


def test_a_lifespan_in_windows_holds_one_windows_field_at_a_time(monkeypatch: pytest.MonkeyPatch) -> None:
    """Memory flat in track length: the previous window's frames are let go before the next is built."""
    import gc
    import weakref

    tracks = _coming_and_going(6, 6, 12.0)
    extract = FippConfig().extract
    field = compute_field(tracks, GRID, extract)
    alive: list[weakref.ref[object]] = []
    held: list[int] = []

    def builder(sub: Tracks, times: np.ndarray) -> object:
        gc.collect()
        held.append(sum(r() is not None for r in alive))
        f = compute_field(sub, GRID, extract, None, times)
        alive.append(weakref.ref(f))
        return f

    monkeypatch.setattr(protocols, "LOO_CHUNK_MB", 0.3)  # 37 frames of 1792 cells: lifespans in windows
    res = protocols.run_validation(tracks, field, FippConfig().validate, builder, ("reconstruction", "loo"),
                                   extract=extract)
    assert res.loo is not None and len(held) > 2 * res.loo.tracks  # several windows per lifespan
    assert max(held) == 0


def test_two_workers_give_the_same_rows() -> None:
    tracks = _coming_and_going(4, 10, 9.0)
    base = FippConfig()
    v = dataclasses.replace(base.validate, horizons_s=(1.2, 3.0), forecast_stride_s=1.0)
    one = _run(protocols, tracks, dataclasses.replace(base, validate=v))
    two = _run(protocols, tracks, dataclasses.replace(base, validate=dataclasses.replace(v, workers=2)))
    pd.testing.assert_frame_equal(one.rows, two.rows)  # the same code on the same machine: exact


def test_ragged_lookups_match_the_dense_index() -> None:
    tracks = _coming_and_going(5, 12, 10.0)
    dense = ref.DenseTracks.of(tracks)
    rag = RaggedTracks.of(tracks)
    np.testing.assert_array_equal(rag.first, dense.first)
    np.testing.assert_array_equal(rag.last, dense.last)
    seen = ref._SeenIndex.of(dense)
    n, K = dense.pos.shape[:2]
    ii, kk = np.meshgrid(np.arange(n), np.arange(K), indexing="ij")
    np.testing.assert_array_equal(rag.last_at_or_before(ii.ravel(), kk.ravel()), seen.last_at_or_before.ravel())
    np.testing.assert_array_equal(rag.first_at_or_after(ii.ravel(), kk.ravel()), seen.first_at_or_after.ravel())
    np.testing.assert_array_equal(rag.row_at(ii.ravel(), kk.ravel()) >= 0, dense.tracked.ravel())
    np.testing.assert_array_equal(rag.window(np.arange(n), 3, 20), dense.pos[:, 3:23])
    assert rag.stamp_period() == ref._stamp_period(dense)


def test_window_rows_keep_two_rows_of_each_track_beyond_the_window() -> None:
    t = np.arange(0.0, 10.0, 1.0)
    table, _ = make_table(np.r_[t, t[:3]], np.r_[np.ones(10), 2 * np.ones(3)], np.r_[t, t[:3]], np.zeros(13))
    idx = RowIndex.of(table)
    rows = idx.window_rows(4.0, 5.0)
    got = table.iloc[rows]
    assert sorted(got.loc[got["id"] == 1, "t"]) == [2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    assert (got["id"] == 2).sum() == 0  # no row of track 2 in the window: none of it
    assert list(table.iloc[idx.window_rows(4.0, 5.0, drop_id=1)]["id"]) == []
