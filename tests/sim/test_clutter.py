"""Static clutter in fipp's simulator: placed from the seed, raycast, static, never in the truth, off by default."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fipp_cli.config import config_from_dict
from fipp_cli.config.simulate import CLUTTER_KINDS, ClutterConfig, SimulateConfig
from fipp_cli.sim.clutter import object_mesh
from fipp_cli.sim.simulate import sensed_frames


def _cfg(count: int, seed: int = 3, motion: str = "static") -> SimulateConfig:
    return config_from_dict({"simulate": {"duration_s": 1.0, "seed": seed, "crowd": {"pedestrians": 8},
                                          "robot": {"motion": motion}, "clutter": {"count": count}}}).simulate


@pytest.fixture(scope="module")
def cluttered():
    return sensed_frames(_cfg(10))


def test_default_is_off_and_the_scene_is_unchanged():
    assert SimulateConfig().clutter.count == 0
    plain, objects = sensed_frames(_cfg(0))
    assert objects == []
    again, _ = sensed_frames(_cfg(0))
    assert all(np.array_equal(a.points, b.points) for a, b in zip(plain, again, strict=True))


def test_every_kind_is_placed_clear_of_the_robot_and_each_other(cluttered):
    _, objects = cluttered
    assert len(objects) == 10
    assert {o.kind for o in objects} == set(CLUTTER_KINDS)
    xy = np.array([[o.x, o.y] for o in objects])
    r = np.array([o.radius for o in objects])
    gap = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) - r[:, None] - r[None]
    np.fill_diagonal(gap, np.inf)
    assert gap.min() >= 1.2 - 1e-9  # min_gap_m
    for o in objects:  # person-sized: 1.2-3 m poles, the rest 0.7-2 m
        assert 0.7 <= o.height <= 3.0


def test_objects_are_hit_by_the_lidar_and_stay_put(cluttered):
    frames, objects = cluttered
    for o in objects:
        v, _ = object_mesh(o)
        lo, hi = v.min(0) - 0.1, v.max(0) + 0.1
        counts = []
        for f in frames:
            p = f.points
            inside = ((p >= lo) & (p <= hi)).all(1) & (p[:, 2] > 0.15)
            counts.append(int(inside.sum()))
        # a static sensor sees each unoccluded object in most scans; a pole far away gets few returns
        assert max(counts) >= 3, (o.kind, counts)
    first = frames[0].points
    last = frames[-1].points
    o = max(objects, key=lambda o: o.radius)
    v, _ = object_mesh(o)
    lo, hi = v.min(0) - 0.1, v.max(0) + 0.1

    def centroid(p: np.ndarray) -> np.ndarray:
        inside = ((p >= lo) & (p <= hi)).all(1) & (p[:, 2] > 0.15)
        return p[inside, :2].mean(0)

    assert np.hypot(*(centroid(first) - centroid(last))) < 0.1  # static: same place (within the noise, m)


def test_clutter_is_not_in_the_ground_truth_and_people_keep_out(cluttered):
    frames, objects = cluttered
    circles = np.array([[o.x, o.y, o.radius] for o in objects])
    for f in frames:
        d = np.hypot(f.xy[:, None, 0] - circles[None, :, 0], f.xy[:, None, 1] - circles[None, :, 1])
        d -= circles[None, :, 2]
        assert (d > 0.0).all()  # no true person stands inside an object's footprint
    assert all(len(f.ids) == 8 for f in frames)  # the truth holds the people, only


def test_reproducible_by_seed():
    a, objs_a = sensed_frames(_cfg(6, seed=9, motion="moving"))
    b, objs_b = sensed_frames(_cfg(6, seed=9, motion="moving"))
    _, objs_c = sensed_frames(_cfg(6, seed=10, motion="moving"))
    assert objs_a == objs_b and objs_a != objs_c
    assert all(np.array_equal(x.points, y.points) for x, y in zip(a, b, strict=True))


def test_bad_clutter_settings_are_refused():
    with pytest.raises(ValueError, match="kinds"):
        dataclasses.replace(SimulateConfig().clutter, kinds=("sofa",)).validate()
    with pytest.raises(ValueError, match="generated"):
        SimulateConfig(scenario="replay", clutter=ClutterConfig(count=3)).validate()
