"""The tf buffer finalized batch by batch (as ingest does at every batch of clouds) holds the same
edges, and refuses the same transforms with the same messages, as one finalize of every row."""

from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fipp_cli.errors import TransformError
from fipp_cli.ingest.frames import TfBuffer

S = 1_000_000_000
Row = tuple[str, str, int, tuple[float, float, float], float, bool]


def _add(b: TfBuffer, row: Row) -> None:
    parent, child, ns, xyz, yaw, static = row
    q = Rotation.from_euler("z", yaw).as_quat()
    b.add(parent, child, ns, NS(x=xyz[0], y=xyz[1], z=xyz[2]), NS(x=q[0], y=q[1], z=q[2], w=q[3]), static)


def _drive(n: int, seed: int = 0) -> list[Row]:
    """A robot driving at about 1 m/s with jittered stamps (some repeated), a static sensor link
    republished now and then, and a second moving link."""
    rng = np.random.default_rng(seed)
    rows: list[Row] = [("base_link", "velodyne", 0, (0.2, 0.0, 0.8), 0.0, True)]
    for k in range(n):
        ns = k * 100_000_000 + int(rng.integers(0, 3_000_000))
        rows.append(("map", "base_link", ns, (0.1 * k + rng.normal(0, 0.01), 0.0, 0.0), 0.01 * k, False))
        if k % 7 == 3:
            rows.append(("map", "base_link", ns, rows[-1][3], rows[-1][4], False))  # the same value again
        if k % 50 == 10:
            rows.append(("base_link", "velodyne", ns, (0.2, 0.0, 0.8), 0.0, True))
        rows.append(("base_link", "arm", ns + 1000, (0.5, 0.01 * k, 1.0), 0.0, False))
    return rows


def _finalized(rows: list[Row], every: int | None) -> TfBuffer:
    """The buffer after ``rows``, finalized every ``every`` rows (None: once at the end)."""
    b = TfBuffer(tolerance_s=0.5)
    for k, row in enumerate(rows):
        _add(b, row)
        if every is not None and k % every == every - 1:
            b.finalize()
    return b.finalize()


def _message(rows: list[Row], every: int | None) -> str:
    with pytest.raises(TransformError) as info:
        _finalized(rows, every)
    return info.value.message


@pytest.mark.parametrize("every", [1, 5, 32])
def test_edges_are_those_of_one_finalize(every: int) -> None:
    rows = _drive(400)
    once, steps = _finalized(rows, None), _finalized(rows, every)
    assert set(once._edges) == set(steps._edges)
    for key, e in once._edges.items():
        s = steps._edges[key]
        assert s.static == e.static
        np.testing.assert_array_equal(s.times, e.times)  # stored values: exact
        np.testing.assert_array_equal(s.trans, e.trans)
        np.testing.assert_array_equal(s.quat, e.quat)
    stamps = np.arange(0, 399 * S // 10, 37_000_000)
    for a, b in zip(once.lookup("map", "velodyne", stamps), steps.lookup("map", "velodyne", stamps), strict=True):
        np.testing.assert_array_equal(a, b)  # the same rows: the same arithmetic


def test_rows_arriving_out_of_order_are_sorted_as_in_one_finalize() -> None:
    rows = _drive(120)
    late = rows[:150] + rows[200:] + rows[150:200]  # a block of transforms comes after later ones
    once, steps = _finalized(late, None), _finalized(late, 10)
    for key, e in once._edges.items():
        np.testing.assert_array_equal(steps._edges[key].times, e.times)
        np.testing.assert_array_equal(steps._edges[key].trans, e.trans)
    assert np.all(np.diff(steps._edges[("map", "base_link")].times) > 0)


def test_a_teleport_after_earlier_batches_is_refused_with_the_same_message() -> None:
    rows = _drive(200)
    k = next(i for i, r in enumerate(rows) if r[1] == "base_link" and r[2] > 150 * S // 10
             and rows[i + 1][:3] != r[:3] != rows[i - 1][:3])  # a stamp given once
    parent, child, ns, xyz, yaw, static = rows[k]
    rows[k] = (parent, child, ns, (xyz[0] + 50.0, xyz[1], xyz[2]), yaw, static)
    expected = _message(rows, None)
    assert "faster than ingest.max_link_speed_mps" in expected
    for every in (1, 16, 64):
        assert _message(rows, every) == expected


def test_a_second_value_at_a_stamp_across_batches_is_refused_with_the_same_message() -> None:
    rows = _drive(100)
    k = max(i for i, r in enumerate(rows) if r[1] == "base_link" and r[2] < 60 * S // 10)
    parent, child, ns, xyz, yaw, static = rows[k]
    rows.insert(k + 40, (parent, child, ns, (xyz[0] + 0.5, xyz[1], xyz[2]), yaw, static))  # after a flush
    expected = _message(rows, None)
    assert "has two values at" in expected
    for every in (1, 8, 39):
        assert _message(rows, every) == expected


def test_a_moved_static_link_is_refused_with_the_same_message() -> None:
    rows = _drive(200)
    rows.append(("base_link", "velodyne", 170 * S // 10, (0.2, 0.3, 0.8), 0.0, True))
    rows.sort(key=lambda r: r[2])
    expected = _message(rows, None)
    assert "a static link does not move" in expected
    for every in (1, 16):
        assert _message(rows, every) == expected


def test_a_link_turning_dynamic_is_rebuilt() -> None:
    rows = [("map", "odom", 0, (0.0, 0.0, 0.0), 0.0, True)] + [
        ("map", "odom", k * S // 10, (0.01 * k, 0.0, 0.0), 0.0, False) for k in range(1, 50)]
    once, steps = _finalized(rows, None), _finalized(rows, 1)
    e, s = once._edges[("map", "odom")], steps._edges[("map", "odom")]
    assert not e.static and not s.static
    np.testing.assert_array_equal(s.times, e.times)
    np.testing.assert_array_equal(s.trans, e.trans)
