"""PointCloud2 decoding honours fields, endianness, padding, row_step and NaN points."""

from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest

from fipp_cli.errors import BadInputError
from fipp_cli.recordings.pointcloud import cloud_to_array, cloud_xyz


def _msg(arr: np.ndarray, fields, big: bool = False, height: int = 1, row_pad: int = 0):
    step = arr.dtype.itemsize
    width = arr.size // height
    rows = arr.reshape(height, width).view(np.uint8).reshape(height, width * step)
    if row_pad:
        rows = np.hstack([rows, np.full((height, row_pad), 0xAB, np.uint8)])
    return NS(height=height, width=width, fields=fields, is_bigendian=big, point_step=step,
              row_step=width * step + row_pad, data=rows.reshape(-1), is_dense=False)


def F(name, off, dt=7, count=1):
    return NS(name=name, offset=off, datatype=dt, count=count)


def test_padded_points_view_without_copy() -> None:
    dt = np.dtype(
        {"names": ["x", "y", "z", "intensity"], "formats": ["<f4"] * 4, "offsets": [0, 4, 8, 16], "itemsize": 32}
    )
    arr = np.zeros(5, dtype=dt)
    arr["x"] = np.arange(5)
    msg = _msg(arr, [F("x", 0), F("y", 4), F("z", 8), F("intensity", 16)])
    out = cloud_to_array(msg)
    assert np.shares_memory(out, msg.data)
    assert list(out["x"]) == [0, 1, 2, 3, 4]


def test_big_endian_float64_fields() -> None:
    dt = np.dtype([("x", ">f8"), ("y", ">f8"), ("z", ">f8")])
    arr = np.array([(1.5, -2.0, 3.25)], dtype=dt)
    msg = _msg(arr, [F("x", 0, 8), F("y", 8, 8), F("z", 16, 8)], big=True)
    xyz, inten = cloud_xyz(msg)
    assert xyz.tolist() == [[1.5, -2.0, 3.25]]
    assert inten is None  # missing intensity is reported, not invented


def test_row_step_padding_is_skipped() -> None:
    dt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    arr = np.zeros(6, dtype=dt)
    arr["x"] = np.arange(6)
    msg = _msg(arr, [F("x", 0), F("y", 4), F("z", 8)], height=2, row_pad=7)
    xyz, _ = cloud_xyz(msg)
    assert xyz[:, 0].tolist() == [0, 1, 2, 3, 4, 5]


def test_nan_points_are_dropped() -> None:
    dt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
    arr = np.array([(1, 2, 3, 9), (np.nan, 0, 0, 8), (4, 5, np.inf, 7)], dtype=dt)
    xyz, inten = cloud_xyz(_msg(arr, [F("x", 0), F("y", 4), F("z", 8), F("intensity", 12)]))
    assert xyz.tolist() == [[1, 2, 3]]
    assert inten.tolist() == [9]


def test_short_buffer_and_missing_xyz_are_bad_input() -> None:
    dt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    msg = _msg(np.zeros(4, dtype=dt), [F("x", 0), F("y", 4), F("z", 8)])
    msg.data = msg.data[:20]
    with pytest.raises(BadInputError, match="too few"):
        cloud_xyz(msg, "rec.bag")
    msg2 = _msg(np.zeros(2, dtype=np.dtype([("a", "<f4")])), [F("a", 0)])
    with pytest.raises(BadInputError, match="lacks x/y/z"):
        cloud_xyz(msg2)
