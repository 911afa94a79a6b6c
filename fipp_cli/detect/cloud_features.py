"""Shape features of the clusters of one 3D scan, for the learned person classifier.

Each cluster is the obstacle points (fixed-frame x, y and height above ground) of one label;
every feature is computed for all clusters at once from ``np.bincount`` / ``np.minimum.at``
over the labels (no Python loop over clusters or points). They describe what separates a
standing or walking body from person-sized clutter seen by a spinning LiDAR:

=================  ======================================================================
n_points           returns on the cluster
top_m              highest point above ground
bottom_m           lowest point above ground (legs reach down; a table top floats)
vertical_m         top - bottom
length_m           footprint's long side: sqrt(12 x the larger principal variance)
width_m            footprint's short side (the smaller principal variance)
aspect             width / length (1 round, 0 a line)
linearity          (l1 - l2) / l1 of the footprint's principal variances
range_m            horizontal distance of the centroid from the sensor
points_r2          n_points x (range / 10 m)^2: a spinning LiDAR puts ~1/range^2 points on
                   an object, so this is the count an object of that size gets at 10 m
density_r2         points_r2 per m^2 of footprint (length x width + 0.01)
widest_slice_m     height of the 0.2 m slice whose extent along the long axis is largest
                   (shoulders on a person, the top of a table, handlebars of a bicycle)
z_std_m            standard deviation of the heights
upper_share        share of points in the upper third of the vertical extent
upper_spread       horizontal spread (rms distance from the centroid) of the upper third
                   over that of the whole cluster (a table's top is wider than its legs)
slice_fill         share of the 0.2 m slices between bottom and top holding a point
                   (a table or a bicycle has empty slices, a body or a bush few)
=================  ======================================================================
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

#: the feature set's name: a model trained on these columns refuses any other set
FEATURE_SET = "cloud-cluster/1"
FEATURES: tuple[str, ...] = (
    "n_points", "top_m", "bottom_m", "vertical_m", "length_m", "width_m", "aspect", "linearity", "range_m",
    "points_r2", "density_r2", "widest_slice_m", "z_std_m", "upper_share", "upper_spread", "slice_fill",
)
SLICE_M = 0.2  # height of one slice
SLICES = 14  # slices from 0 to 2.8 m above ground (obstacle points end at 2.3 m by default)


class Moments(NamedTuple):
    """Per-cluster footprint moments: counts, centroids, each point's offset from its centroid, the
    2x2 covariance and its eigenvalues (``l1`` the long axis')."""

    n: np.ndarray
    x: np.ndarray
    y: np.ndarray
    dx: np.ndarray
    dy: np.ndarray
    cxx: np.ndarray
    cyy: np.ndarray
    cxy: np.ndarray
    l1: np.ndarray
    l2: np.ndarray


def footprint_moments(xy: np.ndarray, lab: np.ndarray, k: int) -> Moments:
    """The moments of the ``k`` clusters' footprints (bincounts over points, closed-form 2x2 eigenvalues)."""
    n = np.bincount(lab, minlength=k).astype(np.float64)
    mx = np.bincount(lab, xy[:, 0], k) / n
    my = np.bincount(lab, xy[:, 1], k) / n
    dx = xy[:, 0] - mx[lab]
    dy = xy[:, 1] - my[lab]
    cxx = np.bincount(lab, dx * dx, k) / n
    cyy = np.bincount(lab, dy * dy, k) / n
    cxy = np.bincount(lab, dx * dy, k) / n
    tr = cxx + cyy
    disc = np.sqrt(np.maximum((cxx - cyy) ** 2 / 4 + cxy * cxy, 0.0))
    return Moments(n, mx, my, dx, dy, cxx, cyy, cxy, tr / 2 + disc, np.maximum(tr / 2 - disc, 0.0))


def cluster_features(xy: np.ndarray, h: np.ndarray, lab: np.ndarray, k: int,
                     sensor_xy: tuple[float, float]) -> np.ndarray:
    """(k, len(FEATURES)) features of clusters ``0..k-1``; ``lab`` (m,) labels the points
    ``xy`` (m, 2) with heights ``h`` (m,). Every cluster must hold at least one point."""
    if k == 0:
        return np.zeros((0, len(FEATURES)))
    xy = np.asarray(xy, np.float64)
    h = np.asarray(h, np.float64)
    m = footprint_moments(xy, lab, k)
    n, mx, my, dx, dy, l1, l2 = m.n, m.x, m.y, m.dx, m.dy, m.l1, m.l2
    tr = m.cxx + m.cyy
    length = np.sqrt(12 * l1)
    width = np.sqrt(12 * l2)
    top = np.full(k, -np.inf)
    np.maximum.at(top, lab, h)
    bottom = np.full(k, np.inf)
    np.minimum.at(bottom, lab, h)
    vertical = top - bottom
    rng_m = np.hypot(mx - sensor_xy[0], my - sensor_xy[1])
    points_r2 = n * (rng_m / 10.0) ** 2
    mh = np.bincount(lab, h, k) / n
    z_std = np.sqrt(np.maximum(np.bincount(lab, (h - mh[lab]) ** 2, k) / n, 0.0))
    upper = h >= (bottom + 2.0 / 3.0 * vertical)[lab]
    n_up = np.bincount(lab, upper.astype(np.float64), k)
    r2 = dx * dx + dy * dy
    spread_all = np.sqrt(tr)
    spread_up = np.sqrt(np.bincount(lab, np.where(upper, r2, 0.0), k) / np.maximum(n_up, 1.0))
    # slices: extent along the long axis of each (cluster, slice)
    theta = 0.5 * np.arctan2(2 * m.cxy, m.cxx - m.cyy)
    u = dx * np.cos(theta)[lab] + dy * np.sin(theta)[lab]
    sl = np.clip(np.floor(h / SLICE_M).astype(np.int64), 0, SLICES - 1)
    key = lab * SLICES + sl
    umin = np.full(k * SLICES, np.inf)
    umax = np.full(k * SLICES, -np.inf)
    np.minimum.at(umin, key, u)
    np.maximum.at(umax, key, u)
    extent = np.where(np.isfinite(umin), umax - umin, -1.0).reshape(k, SLICES)
    widest = (np.argmax(extent, axis=1) + 0.5) * SLICE_M
    occupied = (extent >= 0).sum(axis=1)
    spanned = (np.clip(np.floor(top / SLICE_M), 0, SLICES - 1) - np.clip(np.floor(bottom / SLICE_M), 0, SLICES - 1)
               + 1)
    return np.column_stack([
        n, top, bottom, vertical, length, width,
        width / np.maximum(length, 1e-6),
        (l1 - l2) / np.maximum(l1, 1e-12),
        rng_m, points_r2, points_r2 / (length * width + 0.01), widest, z_std,
        n_up / n, spread_up / np.maximum(spread_all, 1e-6), occupied / spanned,
    ])
