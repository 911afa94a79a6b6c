"""Cluster shape features of known shapes: a body-like cylinder, a table top, a thin pole."""

from __future__ import annotations

import numpy as np
import pytest

from fipp_cli.detect.cloud_features import FEATURES, cluster_features

F = {name: i for i, name in enumerate(FEATURES)}


def _cylinder(cx: float, cy: float, r: float, z0: float, z1: float, n_az: int, n_z: int) -> tuple[np.ndarray, ...]:
    """The sensor-facing half of a vertical cylinder (what a LiDAR at the origin sees)."""
    face = np.arctan2(-cy, -cx)
    az = face + np.linspace(-np.pi / 2, np.pi / 2, n_az)
    z = np.linspace(z0, z1, n_z)
    A, Z = np.meshgrid(az, z)
    return np.c_[cx + r * np.cos(A).ravel(), cy + r * np.sin(A).ravel()], Z.ravel()


def _shapes() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    body_xy, body_h = _cylinder(8.0, 0.0, 0.25, 0.2, 1.7, 12, 8)
    g = np.linspace(-0.5, 0.5, 11)
    gx, gy = np.meshgrid(g, 0.8 * g)
    table_xy = np.c_[gx.ravel(), gy.ravel()] + [0.0, 8.0]
    table_h = np.full(len(table_xy), 0.75)
    pole_xy, pole_h = _cylinder(-6.0, 0.0, 0.05, 0.2, 2.2, 3, 12)
    xy = np.concatenate([body_xy, table_xy, pole_xy])
    h = np.concatenate([body_h, table_h, pole_h])
    lab = np.repeat([0, 1, 2], [len(body_h), len(table_h), len(pole_h)])
    return xy, h, lab


def test_feature_table_shape_and_names():
    xy, h, lab = _shapes()
    X = cluster_features(xy, h, lab, 3, (0.0, 0.0))
    assert X.shape == (3, len(FEATURES)) and len(set(FEATURES)) == len(FEATURES)
    assert np.isfinite(X).all()
    assert cluster_features(np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64), 0, (0, 0)).shape == (0, len(FEATURES))


def test_body_table_and_pole_differ_as_their_shapes_do():
    xy, h, lab = _shapes()
    body, table, pole = cluster_features(xy, h, lab, 3, (0.0, 0.0))
    # counts and ranges are exact; heights within the grid's construction (1e-9 m)
    assert body[F["n_points"]] == 96 and table[F["n_points"]] == 121 and pole[F["n_points"]] == 36
    assert body[F["range_m"]] == pytest.approx(8.0 - 2 * 0.25 / np.pi, abs=0.02)  # the half ring's centroid
    assert body[F["top_m"]] == pytest.approx(1.7, abs=1e-9) and body[F["vertical_m"]] == pytest.approx(1.5, abs=1e-9)
    assert table[F["vertical_m"]] == pytest.approx(0.0, abs=1e-9) and table[F["z_std_m"]] < 1e-9
    assert pole[F["vertical_m"]] == pytest.approx(2.0, abs=1e-9)
    # footprint sides are sqrt(12 variance): a half ring of radius r has variance r^2 / 2 across
    # (0.25 sqrt(6) = 0.61 m; 12 discrete points add a little); the 11 x 11 grid of the 1.0 x 0.8 m
    # table top has variance 0.1 m^2 and 0.064 m^2 along its sides; the pole is thin
    assert body[F["length_m"]] == pytest.approx(0.25 * np.sqrt(6), abs=0.04)
    assert table[F["length_m"]] == pytest.approx(np.sqrt(1.2), rel=1e-9)
    assert table[F["width_m"]] == pytest.approx(np.sqrt(12 * 0.064), rel=1e-9)
    assert table[F["aspect"]] == pytest.approx(0.8, rel=1e-9) and table[F["linearity"]] == pytest.approx(0.36, rel=1e-9)
    assert pole[F["length_m"]] == pytest.approx(np.sqrt(12 * 2 / 3) * 0.05, rel=1e-9)  # 3 points: -r, 0, r
    # vertical distribution: a body is spread evenly (a third in its upper third), a flat top is one slice
    assert body[F["upper_share"]] == pytest.approx(3 / 8, abs=0.01)
    assert body[F["z_std_m"]] == pytest.approx(np.std(np.linspace(0.2, 1.7, 8)), abs=1e-9)
    assert table[F["slice_fill"]] == pytest.approx(1.0) and body[F["slice_fill"]] == pytest.approx(1.0)
    assert table[F["widest_slice_m"]] == pytest.approx(0.7, abs=1e-9)  # the 0.6-0.8 m slice holds the top
    # density normalised by range: the same object farther away gives the same points_r2 for n ~ 1/r^2
    assert body[F["points_r2"]] == pytest.approx(96 * body[F["range_m"]] ** 2 / 100, rel=1e-9)


def test_features_do_not_depend_on_the_label_order():
    xy, h, lab = _shapes()
    X = cluster_features(xy, h, lab, 3, (0.0, 0.0))
    perm = np.random.default_rng(0).permutation(len(lab))
    Y = cluster_features(xy[perm], h[perm], (2 - lab)[perm], 3, (0.0, 0.0))
    np.testing.assert_allclose(Y[::-1], X, rtol=1e-9, atol=1e-9)
