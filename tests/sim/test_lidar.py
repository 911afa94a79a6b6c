"""Raycast LiDAR geometry: rings and angles, points on surfaces, occlusion, fast == naive."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fipp_cli.config.simulate import LidarConfig
from fipp_cli.sim.lidar import (
    LABEL_GROUND,
    LABEL_PERSON,
    LABEL_WALL,
    Lidar,
    World,
    capsule,
    cast,
    cast_naive,
    person_reflectivity,
)
from fipp_cli.sim.scenarios import Area

AREA = Area(-10.0, -8.0, 12.0, 8.0)
BODY = capsule(0.25, 1.7)
EXACT = dataclasses.replace(LidarConfig(), range_noise_m=0.0, range_resolution_m=0.0, dropout=0.0)


def scan(people: np.ndarray, cfg: LidarConfig = EXACT, origin=(0.0, 0.0, 1.0), yaw: float = 0.0, seed: int = 0,
         wall_height: float = 2.0):
    lidar = Lidar(cfg)
    world = World(AREA, wall_height)
    o = np.array(origin, np.float32)
    key = (*origin, yaw)
    cast(world, BODY, o, lidar.world_dirs(yaw), people, key, cfg.rings)  # first frame: combined scene
    hits = cast(world, BODY, o, lidar.world_dirs(yaw), people, key, cfg.rings)  # then the cached path
    ids = np.arange(len(people))
    return lidar, hits, lidar.measure(hits, np.random.default_rng(seed), person_reflectivity(ids))


def test_capsule_is_human_sized() -> None:
    v = BODY.vertices
    assert v[:, 2].min() == pytest.approx(0.0) and v[:, 2].max() == pytest.approx(1.7)
    assert np.hypot(v[:, 0], v[:, 1]).max() == pytest.approx(0.25, abs=1e-6)


def test_ring_count_and_angles() -> None:
    lidar, _, s = scan(np.zeros((0, 2)), wall_height=10.0)  # tall walls: every ring returns
    p = s.points.astype(np.float64)
    elev = np.degrees(np.arctan2(p[:, 2], np.hypot(p[:, 0], p[:, 1])))
    expected = np.linspace(-15, 15, 16)
    nearest = np.abs(elev[:, None] - expected[None, :]).min(1)
    assert nearest.max() < 0.01
    assert len(np.unique(s.ring)) == 16
    # the ring index names the elevation of its laser
    assert np.abs(elev - expected[s.ring]).max() < 0.01
    az = np.degrees(np.arctan2(p[:, 1], p[:, 0])) % 360
    steps = np.unique(np.round(np.diff(np.sort(az[s.ring == 0])), 3))
    assert steps.min() == pytest.approx(0.2, abs=1e-3)
    assert lidar.n_rays == 16 * 1800
    assert len(s.points) == lidar.n_rays  # closed room, no dropout: one return per ray
    # with the usual 2 m walls the upper rings see nothing beyond the walls' top
    _, _, low = scan(np.zeros((0, 2)))
    assert len(np.unique(low.ring)) < 16 and (low.label[low.ring == 0] == LABEL_GROUND).all()


def test_points_lie_on_bodies_ground_or_walls() -> None:
    people = np.array([[3.0, 0.5], [-4.0, 2.0], [1.0, -5.0], [7.0, 6.0]])
    _, _hits, s = scan(people, origin=(0.5, -0.5, 1.0), yaw=0.7)
    yaw = 0.7
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    pm = s.points.astype(np.float64) @ R.T + np.array([0.5, -0.5, 1.0])
    g = s.label == LABEL_GROUND
    assert np.abs(pm[g, 2]).max() < 1e-3
    w = s.label == LABEL_WALL
    dx = np.minimum(np.abs(pm[w, 0] - AREA.x0), np.abs(pm[w, 0] - AREA.x1))
    dy = np.minimum(np.abs(pm[w, 1] - AREA.y0), np.abs(pm[w, 1] - AREA.y1))
    assert np.minimum(dx, dy).max() < 1e-3
    assert (pm[w, 2] >= -1e-3).all() and (pm[w, 2] <= 2.0 + 1e-3).all()
    on = s.label == LABEL_PERSON
    assert on.sum() > 100
    c = people[s.person[on]]
    z = np.clip(pm[on, 2], 0.25, 1.7 - 0.25)  # the capsule's axis segment
    d = np.sqrt((pm[on, 0] - c[:, 0]) ** 2 + (pm[on, 1] - c[:, 1]) ** 2 + (pm[on, 2] - z) ** 2)
    assert d.max() <= 0.25 + 1e-3 and d.min() >= 0.9 * 0.25
    assert (pm[on, 2] >= -1e-3).all() and (pm[on, 2] <= 1.7 + 1e-3).all()
    assert set(np.unique(s.label)) == {LABEL_GROUND, LABEL_WALL, LABEL_PERSON}


def test_noise_is_along_the_ray_and_of_the_set_size() -> None:
    people = np.array([[3.0, 0.5]])
    _, _hits, exact = scan(people)
    noisy_cfg = dataclasses.replace(EXACT, range_noise_m=0.03, range_resolution_m=0.002)
    _, _, noisy = scan(people, noisy_cfg)
    assert len(noisy.points) == len(exact.points)  # no dropout: same rays
    r0 = np.linalg.norm(exact.points, axis=1)
    r1 = np.linalg.norm(noisy.points, axis=1)
    assert np.std(r1 - r0) == pytest.approx(0.03, rel=0.1)
    cosang = (exact.points * noisy.points).sum(1) / (r0 * r1)
    assert cosang.min() > 1 - 1e-9 * 1e3
    drop_cfg = dataclasses.replace(EXACT, dropout=0.1)
    _, _, dropped = scan(people, drop_cfg)
    assert len(dropped.points) / len(exact.points) == pytest.approx(0.9, abs=0.01)


def test_a_pedestrian_behind_another_is_occluded() -> None:
    front, behind, aside = [3.0, 0.0], [6.0, 0.0], [6.0, 3.0]
    _, _, s = scan(np.array([front, behind, aside]))
    hits = s.hits_per_person(3)
    assert hits[0] > 50
    assert hits[1] == 0
    assert hits[2] > 10
    # without the one in front, the same place is seen
    _, _, s2 = scan(np.array([behind, aside]))
    assert s2.hits_per_person(2)[0] > 10


def test_fast_path_equals_naive_scene() -> None:
    rng = np.random.default_rng(3)
    people = rng.uniform([-9, -7], [11, 7], (50, 2))
    people = people[np.hypot(people[:, 0], people[:, 1]) > 1.0]
    lidar = Lidar(LidarConfig())
    world = World(AREA, 2.0)
    o = np.array([0.0, 0.0, 1.0], np.float32)
    d = lidar.world_dirs(0.3)
    naive = cast_naive(world, BODY, o, d, people)
    for _ in range(3):  # combined scene, then cached static world + culled people
        fast = cast(world, BODY, o, d, people, (0.0, 0.0, 1.0, 0.3), 16)
        assert np.array_equal(np.isfinite(fast.t), np.isfinite(naive.t))
        f = np.isfinite(fast.t)
        assert np.abs(fast.t[f] - naive.t[f]).max() < 1e-4
        assert np.array_equal(fast.label, naive.label)
        assert np.array_equal(fast.person, naive.person)


def test_column_culling_keeps_every_column_that_can_hit() -> None:
    from fipp_cli.sim.lidar import columns_near

    rng = np.random.default_rng(0)
    for _ in range(30):
        lidar = Lidar(dataclasses.replace(LidarConfig(), azimuth_step_deg=float(rng.choice([0.2, 0.4, 1.0]))))
        d = lidar.world_dirs(float(rng.uniform(-4, 4)))[::16]
        o = np.array([0.3, -0.2, 1.0])
        people = rng.uniform(-15, 15, (int(rng.integers(2, 50)), 2))
        people = people[np.hypot(people[:, 0] - 0.3, people[:, 1] + 0.2) > 0.5]  # not around the sensor
        mask = columns_near(o, d, people, 0.25)
        az = np.arctan2(d[:, 1], d[:, 0])
        dx, dy = people[:, 0] - o[0], people[:, 1] - o[1]
        dist = np.hypot(dx, dy)
        half = np.arcsin(np.minimum(1, 0.25 / dist))
        exact = (np.abs(np.mod(az[:, None] - np.arctan2(dy, dx)[None] + np.pi, 2 * np.pi) - np.pi) <= half[None]).any(1)
        assert (mask | ~exact).all()
        # extra columns: at most the 5 % widening plus 6 per body (rounding out, one guard column each side)
        step = 2 * np.pi / len(d)
        extra = (np.arcsin(np.minimum(1, 0.2625 / dist)) - half) * 2 + 6 * step
        assert mask.mean() <= exact.mean() + extra.sum() / (2 * np.pi) + 1e-9
