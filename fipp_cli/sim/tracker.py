"""A people tracker like hdl_people_tracking, fed by the simulated LiDAR.

Detection: a pedestrian is detected in a frame when at least ``min_hits`` LiDAR returns
lie on their body and they are within ``detection_range_m`` (hdl_people_tracking's
clusters need a minimum number of points too). The measurement is the centroid of those
returns (so it is biased towards the sensor, as a real cluster centroid is) plus
Gaussian noise of ``position_noise_m``. Without a LiDAR (``--lidar none``) everybody
within range is detected at their true position plus that noise.

Tracking: one constant-velocity Kalman filter per track, vectorised over tracks. A track
is published once it has been detected ``confirm_frames`` frames in a row; it coasts on
its prediction while unseen and is dropped after ``max_missed_s``. A pedestrian seen
again after that gets a new track id. Detections are assigned to the predicted tracks by
global nearest neighbour within ``gate_m`` (so close passes can swap ids, as in a real
tracker), or by true identity (``association: identity``). Ids count up from 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..config.simulate import TrackerConfig

MEAS_SURFACE_SIGMA_M = 0.1  # extra measurement sigma for the centroid of a body's visible side


@dataclass
class Detections:
    """What the detector gives for the people of one frame (map frame)."""

    gid: np.ndarray  # int64 (m,) ground-truth id of each detection
    xyz: np.ndarray  # float64 (m, 3) measured centroid
    box_min: np.ndarray  # float64 (m, 3) cluster bounding box (frame of the published tracks)
    box_max: np.ndarray  # float64 (m, 3)


@dataclass
class TrackOutput:
    """Published tracks of one frame, in ``map``."""

    ids: np.ndarray  # int64 (k,)
    pos: np.ndarray  # float64 (k, 3)
    vel: np.ndarray  # float64 (k, 3)
    pos_cov: np.ndarray  # float64 (k, 3, 3)
    vel_cov: np.ndarray  # float64 (k, 3, 3)
    age: np.ndarray  # float64 (k,) s since the track started
    gid: np.ndarray  # int64 (k,) ground-truth id behind each track (not published)
    box_min: np.ndarray  # float64 (k, 3) NaN when not detected this frame
    box_max: np.ndarray  # float64 (k, 3)
    centroid: np.ndarray  # float64 (k, 3)


def detect_from_hits(gid: np.ndarray, person: np.ndarray, points_map: np.ndarray, box_points: np.ndarray,
                     min_hits: int, sensor_xy: np.ndarray, max_range: float, rng: np.random.Generator,
                     noise_m: float) -> Detections:
    """Cluster the returns by the person they hit; keep people with ``min_hits`` returns.

    Centroids are taken in ``map`` (``points_map``), cluster boxes from ``box_points`` (the
    same returns in the frame the tracks are published in).
    """
    n = len(gid)
    on = person >= 0
    p, xyz, bxyz = person[on], points_map[on], box_points[on]
    counts = np.bincount(p, minlength=n)[:n] if n else np.zeros(0, np.int64)
    sums = (
        np.stack([np.bincount(p, weights=xyz[:, j], minlength=n)[:n] for j in range(3)], -1) if n else np.zeros((0, 3))
    )
    lo = np.full((n, 3), np.inf)
    hi = np.full((n, 3), -np.inf)
    np.minimum.at(lo, p, bxyz)
    np.maximum.at(hi, p, bxyz)
    cen = sums / np.maximum(counts, 1)[:, None]
    in_range = np.hypot(cen[:, 0] - sensor_xy[0], cen[:, 1] - sensor_xy[1]) <= max_range
    det = (counts >= min_hits) & in_range
    noise = rng.normal(0.0, noise_m, (n, 2))
    meas = cen.copy()
    meas[:, :2] += noise
    return Detections(gid[det], meas[det], lo[det], hi[det])


def detect_without_sensor(
    gid: np.ndarray,
    pos: np.ndarray,
    z: float,
    sensor_xy: np.ndarray,
    max_range: float,
    rng: np.random.Generator,
    noise_m: float,
) -> Detections:
    """Everybody within range, at the true position plus noise (no occlusion model)."""
    noise = rng.normal(0.0, noise_m, pos.shape)
    det = np.hypot(pos[:, 0] - sensor_xy[0], pos[:, 1] - sensor_xy[1]) <= max_range
    xyz = np.concatenate([pos + noise, np.full((len(pos), 1), z)], -1)[det]
    nan = np.full((int(det.sum()), 3), np.nan)
    return Detections(gid[det], xyz, nan, nan.copy())


class Tracker:
    """Constant-velocity Kalman tracks, created, confirmed, coasted and dropped per frame."""

    def __init__(self, cfg: TrackerConfig) -> None:
        self.cfg = cfg
        self.gid = np.zeros(0, np.int64)
        self.tid = np.zeros(0, np.int64)
        self.x = np.zeros((0, 4))  # x, y, vx, vy
        self.P = np.zeros((0, 4, 4))
        self.z = np.zeros(0)
        self.streak = np.zeros(0, np.int64)
        self.confirmed = np.zeros(0, bool)
        self.missed_s = np.zeros(0)
        self.start = np.zeros(0)
        self.next_id = 1
        self.r2 = cfg.position_noise_m**2 + MEAS_SURFACE_SIGMA_M**2

    def _keep(self, m: np.ndarray) -> None:
        for name in ("gid", "tid", "x", "P", "z", "streak", "confirmed", "missed_s", "start"):
            setattr(self, name, getattr(self, name)[m])

    def _associate(self, det: Detections) -> np.ndarray:
        """Track row of each detection (-1: none, starts a new track).

        ``nearest``: a global nearest-neighbour assignment (Hungarian) of detections to the
        predicted track positions within ``gate_m``, as trackers do; people passing close
        to each other can swap ids. ``identity``: by true identity (never swaps).
        """
        m = len(det.gid)
        if self.cfg.association == "identity":
            row_of = {int(g): i for i, g in enumerate(self.gid)}
            return np.array([row_of.get(int(g), -1) for g in det.gid], dtype=np.int64)
        rows = np.full(m, -1, np.int64)
        if m == 0 or len(self.gid) == 0:
            return rows
        d = np.sqrt(((self.x[:, None, :2] - det.xyz[None, :, :2]) ** 2).sum(-1))
        gate = self.cfg.gate_m
        cost = np.where(d <= gate, d, gate * 1e3 + d)
        ri, ci = linear_sum_assignment(cost)
        ok = d[ri, ci] <= gate
        rows[ci[ok]] = ri[ok]
        self.gid[ri[ok]] = det.gid[ci[ok]]  # whom each track follows now (bookkeeping only)
        return rows

    def step(self, t: float, dt: float, det: Detections) -> TrackOutput:
        """Predict every track by ``dt``, update with this frame's detections, publish."""
        c = self.cfg
        self._predict(dt)
        rows = self._associate(det)
        old = rows >= 0
        seen = self._update(det, rows, old)
        self.streak[seen] += 1
        self.missed_s[seen] = 0.0
        self.missed_s[~seen] += dt
        self.streak[~seen & ~self.confirmed] = 0
        self.confirmed |= self.streak >= c.confirm_frames
        alive = np.where(self.confirmed, self.missed_s <= c.max_missed_s, seen)
        # remember the detection boxes of updated rows before filtering
        box_lo = np.full((len(self.gid), 3), np.nan)
        box_hi = np.full((len(self.gid), 3), np.nan)
        cen = np.full((len(self.gid), 3), np.nan)
        if old.any():
            box_lo[rows[old]] = det.box_min[old]
            box_hi[rows[old]] = det.box_max[old]
            cen[rows[old]] = det.xyz[old]
        self._keep(alive)
        box_lo, box_hi, cen = box_lo[alive], box_hi[alive], cen[alive]
        new = ~old
        if new.any():
            self._born(t, det, new)
            box_lo = np.concatenate([box_lo, det.box_min[new]])
            box_hi = np.concatenate([box_hi, det.box_max[new]])
            cen = np.concatenate([cen, det.xyz[new]])
        # ids are given on confirmation, in a stable order
        fresh = np.flatnonzero(self.confirmed & (self.tid < 0))
        self.tid[fresh] = self.next_id + np.arange(len(fresh))
        self.next_id += len(fresh)
        return self._publish(t, box_lo, box_hi, cen)

    def _predict(self, dt: float) -> None:
        """Constant-velocity prediction of every track by ``dt``."""
        F = np.eye(4)
        F[0, 2] = F[1, 3] = dt
        q = self.cfg.process_noise_mps2**2
        Q1 = q * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
        Q = np.zeros((4, 4))
        Q[np.ix_([0, 2], [0, 2])] = Q1
        Q[np.ix_([1, 3], [1, 3])] = Q1
        self.x = self.x @ F.T
        self.P = F @ self.P @ F.T + Q

    def _update(self, det: Detections, rows: np.ndarray, old: np.ndarray) -> np.ndarray:
        """Kalman update of the tracks the detections ``old`` were associated with (their ``rows``);
        returns which tracks were seen."""
        seen = np.zeros(len(self.gid), bool)
        if old.any():
            r = rows[old]
            seen[r] = True
            zmeas = det.xyz[old, :2]
            P = self.P[r]
            S = P[:, :2, :2] + self.r2 * np.eye(2)
            K = P[:, :, :2] @ np.linalg.inv(S)
            innov = zmeas - self.x[r, :2]
            self.x[r] = self.x[r] + np.einsum("nij,nj->ni", K, innov)
            self.P[r] = P - K @ P[:, :2, :]
            self.z[r] = det.xyz[old, 2]
        return seen

    def _born(self, t: float, det: Detections, new: np.ndarray) -> None:
        """New tentative tracks at the detections ``new`` (associated with no track)."""
        k = int(new.sum())
        x0 = np.zeros((k, 4))
        x0[:, :2] = det.xyz[new, :2]
        P0 = np.zeros((k, 4, 4))
        P0[:, 0, 0] = P0[:, 1, 1] = self.r2
        P0[:, 2, 2] = P0[:, 3, 3] = 1.0
        self.gid = np.concatenate([self.gid, det.gid[new]])
        self.tid = np.concatenate([self.tid, np.full(k, -1, np.int64)])
        self.x = np.concatenate([self.x, x0])
        self.P = np.concatenate([self.P, P0])
        self.z = np.concatenate([self.z, det.xyz[new, 2]])
        self.streak = np.concatenate([self.streak, np.ones(k, np.int64)])
        self.confirmed = np.concatenate([self.confirmed, np.full(k, self.cfg.confirm_frames <= 1)])
        self.missed_s = np.concatenate([self.missed_s, np.zeros(k)])
        self.start = np.concatenate([self.start, np.full(k, t)])

    def _publish(self, t: float, box_lo: np.ndarray, box_hi: np.ndarray, cen: np.ndarray) -> TrackOutput:
        """The confirmed tracks at time ``t``, ordered by id, with their detection boxes (NaN when unseen)."""
        pub = self.confirmed
        n = int(pub.sum())
        pos = np.stack([self.x[pub, 0], self.x[pub, 1], self.z[pub]], -1)
        vel = np.stack([self.x[pub, 2], self.x[pub, 3], np.zeros(n)], -1)
        pc = np.zeros((n, 3, 3))
        vc = np.zeros((n, 3, 3))
        pc[:, :2, :2] = self.P[pub][:, :2, :2]
        vc[:, :2, :2] = self.P[pub][:, 2:, 2:]
        order = np.argsort(self.tid[pub], kind="stable")
        return TrackOutput(
            self.tid[pub][order],
            pos[order],
            vel[order],
            pc[order],
            vc[order],
            (t - self.start[pub])[order],
            self.gid[pub][order],
            box_lo[pub][order],
            box_hi[pub][order],
            cen[pub][order],
        )
