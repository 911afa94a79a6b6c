"""The tracker model: only what the sensor sees, noise of the set size, persistent ids."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fipp_cli.config.simulate import TrackerConfig
from fipp_cli.sim.tracker import Detections, Tracker, detect_from_hits, detect_without_sensor

DT = 0.1


def walk(n_frames: int, v=(1.2, 0.3)) -> np.ndarray:
    t = np.arange(n_frames) * DT
    return np.stack([1.0 + v[0] * t, 2.0 + v[1] * t], -1)


def run(cfg: TrackerConfig, truth: np.ndarray, visible: np.ndarray, seed: int = 0) -> list:
    """Track one person along ``truth`` (n, 2), detected only where ``visible``."""
    rng = np.random.default_rng(seed)
    tr = Tracker(cfg)
    out = []
    for k, p in enumerate(truth):
        det = detect_without_sensor(np.array([7]), p[None], 0.85, np.zeros(2), 50.0, rng, cfg.position_noise_m)
        if not visible[k]:
            det = Detections(det.gid[:0], det.xyz[:0], det.box_min[:0], det.box_max[:0])
        out.append(tr.step(k * DT, DT if k else 0.0, det))
    return out


def test_position_noise_and_velocity() -> None:
    cfg = TrackerConfig(position_noise_m=0.1)
    truth = walk(300)
    out = run(cfg, truth, np.ones(300, bool))
    assert all(len(o.ids) == 0 for o in out[: cfg.confirm_frames - 1])  # tentative first
    assert all(len(o.ids) == 1 for o in out[cfg.confirm_frames - 1:])
    err = np.array([o.pos[0, :2] - truth[k] for k, o in enumerate(out) if len(o.ids)])
    vel = np.array([o.vel[0, :2] for o in out[50:]])
    # the filter smooths the measurement noise but does not remove it
    assert 0.01 < np.sqrt((err[20:] ** 2).mean()) < 0.1
    assert np.abs(vel.mean(0) - [1.2, 0.3]).max() < 0.05
    assert 0.01 < vel.std(0).max() < 0.5
    # covariances are reported and positive
    assert (out[-1].pos_cov[0, [0, 1], [0, 1]] > 0).all() and (out[-1].vel_cov[0, [0, 1], [0, 1]] > 0).all()
    # a noiseless detector still gives noisy tracks only through the filter's lag: tiny errors
    exact = run(dataclasses.replace(cfg, position_noise_m=0.0), truth, np.ones(300, bool))
    err0 = np.array([o.pos[0, :2] - truth[k] for k, o in enumerate(exact) if len(o.ids)])
    assert np.sqrt((err0[20:] ** 2).mean()) < 0.01


def test_ids_persist_through_short_occlusions_and_change_after_long_ones() -> None:
    cfg = TrackerConfig(max_missed_s=1.0)
    vis = np.ones(120, bool)
    vis[30:36] = False  # 0.6 s hidden: the track coasts
    vis[60:80] = False  # 2 s hidden: dropped, a new id afterwards
    out = run(cfg, walk(120), vis)
    ids = [o.ids.tolist() for o in out]
    assert ids[29] == ids[33] == ids[45] == [1]
    # coasting: predicted position keeps moving
    assert out[33].pos[0, 0] > out[30].pos[0, 0]
    assert ids[75] == []
    assert ids[79 + cfg.confirm_frames] == [2]
    assert out[79 + cfg.confirm_frames].age[0] == pytest.approx((cfg.confirm_frames - 1) * DT)


def test_detection_needs_enough_hits_and_range() -> None:
    gid = np.array([10, 11, 12])
    person = np.concatenate([np.zeros(30, int), np.ones(5, int), np.full(40, 2)]).astype(np.int32)
    centres = np.array([[2.0, 0.0], [3.0, 1.0], [40.0, 0.0]])
    pts = np.c_[centres[person], np.full(len(person), 0.9)]
    rng = np.random.default_rng(0)
    det = detect_from_hits(gid, person, pts, pts, 10, np.zeros(2), 30.0, rng, 0.0)
    assert det.gid.tolist() == [10]  # 11 has too few returns, 12 is out of range
    assert det.xyz[0] == pytest.approx([2.0, 0.0, 0.9])
    unseen = detect_from_hits(gid, np.full(10, -1, np.int32), pts[:10], pts[:10], 10, np.zeros(2), 30.0, rng, 0.0)
    assert len(unseen.gid) == 0


def test_nearest_association_follows_positions_not_identities() -> None:
    """Person 1 vanishes and person 2 appears right where 1 would be next: a real tracker
    keeps the track (and its id) going; identity association starts a new one. A
    detection outside the gate always starts a new track."""
    def feed(cfg: TrackerConfig) -> list:
        tr = Tracker(cfg)
        out = []
        for k in range(20):
            gid = 1 if k < 10 else 2
            p = np.array([[1.0 + 0.12 * k, 0.0, 0.9]])
            det = Detections(np.array([gid]), p, np.full((1, 3), np.nan), np.full((1, 3), np.nan))
            if k >= 15:  # plus a stranger far away
                far = np.array([[8.0, 5.0, 0.9]])
                det = Detections(np.array([2, 3]), np.r_[p, far], np.full((2, 3), np.nan), np.full((2, 3), np.nan))
            out.append(tr.step(k * DT, DT if k else 0.0, det))
        return out

    near = feed(TrackerConfig(association="nearest", position_noise_m=0.0))
    assert [o.ids.tolist() for o in near[9:13]] == [[1], [1], [1], [1]]
    assert near[12].gid.tolist() == [2]  # the track now follows person 2
    ident = feed(TrackerConfig(association="identity", position_noise_m=0.0))
    assert ident[10].ids.tolist() == [1]  # coasting
    assert ident[12].ids.tolist() == [1, 2]  # person 2 confirmed as a new track, 1 still coasting
    assert len(near[16].ids) == 1 and near[17].ids.tolist() == [1, 2]  # the stranger: a new track, confirmed
