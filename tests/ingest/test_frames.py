"""The tf buffer composes, inverts and interpolates transforms, and refuses to guess."""

from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fipp_cli.errors import TransformError
from fipp_cli.ingest.frames import TfBuffer, yaw_of

S = 1_000_000_000


def _add(b: TfBuffer, parent: str, child: str, ns: int, xyz, yaw: float, static: bool) -> None:
    q = Rotation.from_euler("z", yaw).as_quat()
    b.add(parent, child, ns, NS(x=xyz[0], y=xyz[1], z=xyz[2]), NS(x=q[0], y=q[1], z=q[2], w=q[3]), static)


@pytest.fixture()
def buf() -> TfBuffer:
    b = TfBuffer(tolerance_s=0.1)
    _add(b, "map", "base_link", 0, (1, 0, 0), 0.0, False)
    _add(b, "map", "base_link", S, (2, 0, 0), np.pi / 2, False)
    _add(b, "/base_link", "velodyne", 0, (0.5, 0, 1.0), 0.0, True)
    return b.finalize()


def test_chain_composes_and_interpolates(buf: TfBuffer) -> None:
    R, p = buf.lookup("map", "velodyne", np.array([0, S // 2, S]))
    pts = np.einsum("nij,j->ni", R, [1.0, 0, 0]) + p
    np.testing.assert_allclose(pts[0], [2.5, 0, 1])
    np.testing.assert_allclose(pts[2], [2.0, 1.5, 1])
    np.testing.assert_allclose(yaw_of(R), [0, np.pi / 4, np.pi / 2], atol=1e-12)  # slerp halfway


def test_inverse_direction(buf: TfBuffer) -> None:
    R, p = buf.lookup("velodyne", "map", np.array([S]))
    np.testing.assert_allclose(R[0] @ [2.5, 2, 1] + p[0], [1.5, -0.5, 0], atol=1e-12)


def test_extrapolation_beyond_tolerance_is_refused(buf: TfBuffer) -> None:
    buf.lookup("map", "velodyne", np.array([S + S // 20]))  # within 0.1 s
    with pytest.raises(TransformError, match=r"needed at 2\.000"):
        buf.lookup("map", "velodyne", np.array([2 * S]))


def test_disconnected_frames_are_refused(buf: TfBuffer) -> None:
    with pytest.raises(TransformError, match="no transform from frame 'camera'"):
        buf.lookup("map", "camera", np.array([0]))


def test_roots_and_static_paths(buf: TfBuffer) -> None:
    assert buf.roots() == ["map"]
    assert buf.root_of("velodyne") == "map"
    assert buf.is_static_path("base_link", "velodyne")
    assert not buf.is_static_path("map", "velodyne")
    assert buf.coverage("map", "velodyne") == (0, S)
