"""tests/approx.py: computed floats compare within their tolerance, everything else exactly."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest

from fipp_cli.recordings.registry import open_recording
from tests.approx import CLOUD_ATOL_M, POSITION_ATOL_M, messages_differ
from tests.robustness.derive import SAMPLES


@pytest.fixture(scope="module")
def first() -> dict[str, Any]:
    """The first message of each topic of the committed intersection sample."""
    out: dict[str, Any] = {}
    with open_recording(SAMPLES / "intersection.mcap") as r:
        for m in r.messages([t.name for t in r.topics()]):
            out.setdefault(m.topic, m.msg)
            if len(out) == 5:
                break
    return out


def test_last_bit_differences_in_positions_pass_and_centimetres_fail(first: dict[str, Any]) -> None:
    gt = first["/fipp/ground_truth"]
    near, far = copy.deepcopy(gt), copy.deepcopy(gt)
    near.tracks[3].pos.x += 9e-15  # what another CPU gave after 20 s
    far.tracks[3].pos.x += 0.01
    assert messages_differ(gt, near) is None
    diff = messages_differ(gt, far, where="gt")
    assert diff is not None and "gt.tracks[3].pos.x" in diff and str(POSITION_ATOL_M) in diff


def test_ids_and_frame_names_compare_exactly(first: dict[str, Any]) -> None:
    gt = first["/fipp/ground_truth"]
    other_id, other_frame = copy.deepcopy(gt), copy.deepcopy(gt)
    other_id.tracks[0].id += 1
    other_frame.header.frame_id = "odom"
    assert "tracks[0].id" in (messages_differ(gt, other_id) or "")
    assert "frame_id" in (messages_differ(gt, other_frame) or "")
    fewer = copy.deepcopy(gt)
    fewer.tracks = fewer.tracks[:-1]
    assert "lengths" in (messages_differ(gt, fewer) or "")


def _shifted_cloud(cloud: Any, dx: float) -> Any:
    out = copy.deepcopy(cloud)
    data = np.asarray(out.data, dtype=np.uint8).copy()
    pts = data.view("<f4").reshape(-1, cloud.point_step // 4)
    pts[:, 0] = (pts[:, 0].astype(np.float64) + dx).astype(np.float32)
    out.data = data
    return out


def test_cloud_points_compare_as_float32_values_not_bytes(first: dict[str, Any]) -> None:
    cloud = first["/velodyne_points"]
    ulp = _shifted_cloud(cloud, 5e-6)  # a float32 ulp or so: other bytes, same points
    assert not np.array_equal(np.asarray(ulp.data), np.asarray(cloud.data))
    assert messages_differ(cloud, ulp) is None
    moved = messages_differ(cloud, _shifted_cloud(cloud, 10 * CLOUD_ATOL_M), where="c")
    assert moved is not None and moved.startswith("c.data: points differ")
    fewer = copy.deepcopy(cloud)
    fewer.data = np.asarray(cloud.data)[: -cloud.point_step]
    assert "points" in (messages_differ(cloud, fewer) or "")
