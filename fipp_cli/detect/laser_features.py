"""Geometric features of the segments of one 2D laser scan, for the learned leg classifier.

The features follow leg_tracker (Leigh et al., ICRA 2015) and Arras et al. 2007 ("Using boosted
features for the detection of people in 2D range data"), computed for every segment of a scan at
once (sums per segment with ``np.bincount``, batched 2x2 and 3x3 algebra; no loop over segments or
beams). Positions are relative to the sensor, so a feature does not depend on where the sensor
stands in the fixed frame. ``FEATURES`` names the columns in order; the set is versioned
(``FEATURE_SET``): a model trained on another version is refused.

| feature | what it separates |
|---|---|
| width | first to last point: legs 5-20 cm; walls, tables, doors wider |
| depth | range spread inside the segment: a leg is shallow |
| std_dev | root mean square distance of the points from their centroid |
| median_dev | mean distance of the points from the segment's median point |
| linearity | root mean square distance from the best line (principal axes): walls and door frames are lines |
| elongation | root mean square spread along the principal axis |
| circularity | root mean square distance from the best circle (algebraic fit) |
| radius | that circle's radius (clipped to 2 m): a leg's is 4-10 cm |
| boundary_length | the polyline's length through the points |
| boundary_regularity | standard deviation of the distances between neighbouring points over their mean |
| iav_mean | inscribed angle (at each inner point, between the ends): about 90-135 deg on a circle's arc |
| iav_std | its spread: small on an arc, large on a corner |
| jump_prev | range of the segment's first point minus its neighbour's before it (capped): a leg stands in front |
| jump_next | the same after the last point |

No feature counts beams: the count depends on the scanner's angular resolution (and so did the
first feature set's ``n_points`` and ``n_points * range``: a model trained on 0.35 deg Hokuyo scans
lost half the legs of a 0.25 deg scanner, docs/detection.md); the point count is a gate outside the
model (``laser.min_points``).
"""

from __future__ import annotations

import numpy as np

FEATURE_SET = "laser-segment/2"
FEATURES: tuple[str, ...] = (
    "width", "depth", "std_dev", "median_dev", "linearity", "elongation", "circularity", "radius",
    "boundary_length", "boundary_regularity", "iav_mean", "iav_std", "jump_prev", "jump_next",
)
#: m: the jump to a neighbour beyond this, or to no neighbour at all (an end of the scan, a run of
#: missing beams), is recorded as this
JUMP_CAP_M = 3.0
#: m: a fitted circle's radius is clipped here (a line's circle is huge)
RADIUS_CAP_M = 2.0


def segment_features(xy: np.ndarray, r: np.ndarray, seg: np.ndarray, k: int, beam: np.ndarray | None = None,
                     max_gap_beams: int = 2) -> np.ndarray:
    """Features (k, len(FEATURES)) of ``k`` segments.

    ``xy`` (n, 2) the returns relative to the sensor (m), in beam order; ``r`` (n,) their ranges;
    ``seg`` (n,) the segment of each return, non-decreasing from 0 to k-1 (segments are runs of
    neighbouring returns); ``beam`` (n,) the beam index of each return (a neighbour more than
    ``max_gap_beams`` beams away counts as none)."""
    n = len(r)
    out = np.zeros((k, len(FEATURES)))
    if k == 0:
        return out
    xy = np.asarray(xy, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    seg = np.asarray(seg, dtype=np.int64)
    cnt = np.bincount(seg, minlength=k).astype(np.float64)
    starts = np.concatenate(([0], np.cumsum(cnt)[:-1])).astype(np.int64)
    ends = starts + cnt.astype(np.int64) - 1

    def ssum(v: np.ndarray) -> np.ndarray:
        return np.bincount(seg, v, k)

    c = np.stack([ssum(xy[:, 0]), ssum(xy[:, 1])], axis=1) / cnt[:, None]
    d = xy - c[seg]  # centred coordinates per segment
    sxx, syy, sxy = ssum(d[:, 0] ** 2) / cnt, ssum(d[:, 1] ** 2) / cnt, ssum(d[:, 0] * d[:, 1]) / cnt
    # principal axes of the 2x2 covariance in closed form
    half_tr = (sxx + syy) / 2
    disc = np.sqrt(np.maximum(((sxx - syy) / 2) ** 2 + sxy**2, 0.0))
    lam_small, lam_big = np.maximum(half_tr - disc, 0.0), np.maximum(half_tr + disc, 0.0)
    width = np.hypot(*(xy[ends] - xy[starts]).T)
    depth = np.maximum.reduceat(r, starts) - np.minimum.reduceat(r, starts)
    std_dev = np.sqrt(sxx + syy)
    median = np.stack([_segment_median(xy[:, 0], seg, starts, cnt), _segment_median(xy[:, 1], seg, starts, cnt)],
                      axis=1)
    median_dev = ssum(np.hypot(*(xy - median[seg]).T)) / cnt
    radius, circ = _circle_fit(d, seg, k, cnt, ssum)
    step = np.hypot(*np.diff(xy, axis=0).T)  # distance from each return to the next
    inner_step = seg[1:] == seg[:-1]  # the step stays inside one segment
    sidx = seg[:-1][inner_step]
    steps_n = np.bincount(sidx, minlength=k).astype(np.float64)
    boundary = np.bincount(sidx, step[inner_step], k)
    mean_step = np.divide(boundary, steps_n, out=np.zeros(k), where=steps_n > 0)
    reg = np.bincount(sidx, (step[inner_step] - mean_step[sidx]) ** 2, k)
    regularity = np.divide(np.sqrt(np.divide(reg, steps_n, out=np.zeros(k), where=steps_n > 0)), mean_step,
                           out=np.zeros(k), where=mean_step > 0)
    iav_mean, iav_std = _inscribed_angles(xy, seg, starts, ends, k, cnt)
    jump_prev, jump_next = _jumps(r, starts, ends, n, beam, max_gap_beams)
    out[:] = np.stack([width, depth, std_dev, median_dev, np.sqrt(lam_small), np.sqrt(lam_big), circ, radius,
                    boundary, regularity, iav_mean, iav_std, jump_prev, jump_next], axis=1)
    return out


def _segment_median(v: np.ndarray, seg: np.ndarray, starts: np.ndarray, cnt: np.ndarray) -> np.ndarray:
    """Each segment's median of ``v`` (sort within segments by a lexsort, pick the middle)."""
    order = np.lexsort((v, seg))
    sv = v[order]
    lo = starts + (cnt.astype(np.int64) - 1) // 2
    hi = starts + cnt.astype(np.int64) // 2
    out: np.ndarray = (sv[lo] + sv[hi]) / 2
    return out


def _circle_fit(d: np.ndarray, seg: np.ndarray, k: int, cnt: np.ndarray,
                ssum: object) -> tuple[np.ndarray, np.ndarray]:
    """Algebraic (Kasa) circle fit of every segment in its centred coordinates: radius and the
    root mean square distance of the points from that circle."""
    x, y = d[:, 0], d[:, 1]
    z = x * x + y * y

    def s(v: np.ndarray) -> np.ndarray:
        return np.bincount(seg, v, k)

    # minimise sum (z + a x + b y + c)^2: normal equations A [a b c] = -rhs
    A = np.empty((k, 3, 3))
    A[:, 0, 0], A[:, 0, 1], A[:, 0, 2] = s(x * x), s(x * y), s(x)
    A[:, 1, 1], A[:, 1, 2], A[:, 2, 2] = s(y * y), s(y), cnt
    A[:, 1, 0], A[:, 2, 0], A[:, 2, 1] = A[:, 0, 1], A[:, 0, 2], A[:, 1, 2]
    rhs = -np.stack([s(x * z), s(y * z), s(z)], axis=1)
    scale = np.maximum(A[:, 0, 0] + A[:, 1, 1], 1e-12)
    A = A + (1e-9 * scale)[:, None, None] * np.eye(3)[None]  # a straight or two-point segment stays solvable
    sol = np.linalg.solve(A, rhs[..., None])[..., 0]
    cx, cy = -sol[:, 0] / 2, -sol[:, 1] / 2
    rad = np.sqrt(np.maximum(cx**2 + cy**2 - sol[:, 2], 0.0))
    rad = np.where(np.isfinite(rad), np.minimum(rad, RADIUS_CAP_M), RADIUS_CAP_M)
    cxs, cys = np.where(np.isfinite(cx), cx, 0.0), np.where(np.isfinite(cy), cy, 0.0)
    resid = np.hypot(x - cxs[seg], y - cys[seg]) - rad[seg]
    circ = np.sqrt(np.bincount(seg, resid**2, k) / cnt)
    return rad, np.minimum(circ, RADIUS_CAP_M)


def _inscribed_angles(xy: np.ndarray, seg: np.ndarray, starts: np.ndarray, ends: np.ndarray, k: int,
                      cnt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation of the angle at each inner point between the segment's two ends
    (rad; segments of fewer than 3 points: pi and 0, a straight line's)."""
    idx = np.arange(len(seg))
    inner = (idx != starts[seg]) & (idx != ends[seg])
    a = xy[starts[seg[inner]]] - xy[inner]
    b = xy[ends[seg[inner]]] - xy[inner]
    cosang = np.einsum("ij,ij->i", a, b) / np.maximum(np.hypot(*a.T) * np.hypot(*b.T), 1e-12)
    ang = np.arccos(np.clip(cosang, -1.0, 1.0))
    si = seg[inner]
    m = np.bincount(si, minlength=k).astype(np.float64)
    mean = np.divide(np.bincount(si, ang, k), m, out=np.full(k, np.pi), where=m > 0)
    var = np.divide(np.bincount(si, (ang - mean[si]) ** 2, k), m, out=np.zeros(k), where=m > 0)
    return mean, np.sqrt(var)


def _jumps(r: np.ndarray, starts: np.ndarray, ends: np.ndarray, n: int, beam: np.ndarray | None,
           max_gap: int) -> tuple[np.ndarray, np.ndarray]:
    """Range of each segment's end point minus its neighbouring return's outside it (positive: the
    neighbour lies behind), ``JUMP_CAP_M`` without a near neighbour."""
    prev = starts - 1
    nxt = ends + 1
    has_prev, has_next = prev >= 0, nxt < n
    pi, ni = np.clip(prev, 0, n - 1), np.clip(nxt, 0, n - 1)
    if beam is not None:
        has_prev &= (beam[starts] - beam[pi]) <= max_gap + 1
        has_next &= (beam[ni] - beam[ends]) <= max_gap + 1
    jp = np.where(has_prev, r[pi] - r[starts], JUMP_CAP_M)
    jn = np.where(has_next, r[ni] - r[ends], JUMP_CAP_M)
    return np.clip(jp, -JUMP_CAP_M, JUMP_CAP_M), np.clip(jn, -JUMP_CAP_M, JUMP_CAP_M)
