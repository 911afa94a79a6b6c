"""The sensor's occlusion test: people behind people or walls are hidden, people beside are seen,
the partial rule (at least ``min_visible`` of a person's angular width in view), and the loop
hands the tracker only the visible people."""

from __future__ import annotations

import numpy as np
import pytest

from fipp_cli.config import FippConfig, SettingError, config_from_dict
from fipp_cli.experiment.occlusion import Occlusion, visible_fraction, wall_ranges
from fipp_cli.experiment.world import Sensing
from fipp_cli.sim.scenarios import Area

R = 0.25
RES = float(np.deg2rad(0.2))
ORIGIN = np.zeros(2)
# the share of beams is quantised by the beam step: a person at 5 m spans 2 asin(0.25 / 5) = 5.7 deg = 29 beams
FRACTION_TOL = 2.0 / 29


def test_a_person_directly_behind_another_is_hidden_and_one_beside_is_seen() -> None:
    pos = np.array([[2.0, 0.0], [5.0, 0.0], [5.0, 1.5], [-5.0, 0.0]])  # front, behind it, beside, opposite side
    frac = visible_fraction(ORIGIN, pos, R, np.zeros((0, 2, 2)), RES)
    assert frac[0] == pytest.approx(1.0)
    assert frac[1] == 0.0  # entirely inside the nearer person's shadow (it is wider seen from here)
    assert frac[2] == pytest.approx(1.0) and frac[3] == pytest.approx(1.0)
    assert Occlusion(R).visible(ORIGIN, pos).tolist() == [True, False, True, True]


def test_order_does_not_matter_and_the_nearer_one_is_always_seen() -> None:
    rng = np.random.default_rng(3)
    pos = rng.uniform(-6, 6, (40, 2))
    frac = visible_fraction(ORIGIN, pos, R, np.zeros((0, 2, 2)), RES)
    perm = rng.permutation(40)
    assert np.array_equal(visible_fraction(ORIGIN, pos[perm], R, np.zeros((0, 2, 2)), RES), frac[perm])
    nearest = int(np.argmin(np.hypot(*pos.T)))
    assert frac[nearest] == pytest.approx(1.0)


def test_a_wall_hides_the_people_behind_it_only() -> None:
    wall = np.array([[[3.0, -1.0], [3.0, 1.0]]])  # a 2 m wall 3 m ahead, across the x axis
    pos = np.array([[5.0, 0.0], [2.0, 0.0], [5.0, 3.0]])  # behind it, before it, beside it
    occ = Occlusion(R, wall)
    assert occ.visible(ORIGIN, pos).tolist() == [False, True, True]
    # the range to the wall along a beam: 3 m straight ahead, 3 / cos(15 deg) at 15 deg, nothing at 45 deg
    r = wall_ranges(ORIGIN, np.deg2rad([0.0, 15.0, 45.0]), wall)
    assert r[0] == pytest.approx(3.0, abs=1e-9) and r[1] == pytest.approx(3.0 / np.cos(np.deg2rad(15)), abs=1e-9)
    assert np.isinf(r[2])
    # the scenario's own walls hide nobody inside the area
    walls = Area(-15, -10, 15, 10).walls()
    inside = np.random.default_rng(0).uniform([-14, -9], [14, 9], (30, 2))
    sensor = np.array([-14.0, -9.0])
    assert np.array_equal(visible_fraction(sensor, inside, R, walls, RES),
                          visible_fraction(sensor, inside, R, np.zeros((0, 2, 2)), RES))


@pytest.mark.parametrize("offset", [0.0, 0.1, 0.25, 0.4, 0.75])
def test_partial_occlusion_is_the_share_of_the_width_in_view(offset: float) -> None:
    # an occluder at 2.5 m (angular half-width a_near) and a person at 5 m (a_far < a_near) whose
    # left part, a share ``offset`` of their angular width, sticks out of the occluder's shadow
    near = np.array([2.5, 0.0])
    a_near = np.arcsin(R / 2.5)
    a_far = np.arcsin(R / 5.0)
    bearing = a_near - a_far + 2 * offset * a_far
    far = 5.0 * np.array([np.cos(bearing), np.sin(bearing)])
    frac = visible_fraction(ORIGIN, np.stack([near, far]), R, np.zeros((0, 2, 2)), RES)
    assert frac[1] == pytest.approx(offset, abs=FRACTION_TOL)
    # the rule: visible from half the width in view (the default), or from any share set lower
    assert Occlusion(R).visible(ORIGIN, np.stack([near, far]))[1] == bool(frac[1] >= 0.5)
    assert Occlusion(R, min_visible=0.05).visible(ORIGIN, np.stack([near, far]))[1] == (offset >= 0.1)


def test_sensor_inside_a_body_sees_it_and_empty_frames_work() -> None:
    assert visible_fraction(ORIGIN, np.array([[0.1, 0.0], [3.0, 0.0]]), R, np.zeros((0, 2, 2)), RES)[0] == 1.0
    assert len(visible_fraction(ORIGIN, np.zeros((0, 2)), R, np.zeros((0, 2, 2)), RES)) == 0


def test_sensing_gives_the_tracker_only_visible_people_with_the_same_noise() -> None:
    cfg = config_from_dict({"simulate": {"tracker": {"confirm_frames": 1}}}).simulate.tracker
    ids = np.array([1, 2, 3], dtype=np.int64)
    pos = np.array([[2.0, 0.0], [5.0, 0.0], [0.0, 4.0]])  # 2 is behind 1
    seen = Sensing(cfg, np.random.default_rng(7), 0.9, Occlusion(R))
    blind = Sensing(cfg, np.random.default_rng(7), 0.9, None)
    tid, xy, _ = seen.step(0.0, ids, pos, ORIGIN)
    tid_all, xy_all, _ = blind.step(0.0, ids, pos, ORIGIN)
    assert len(tid) == 2 and len(tid_all) == 3
    # the visible people's measurements are the same draws as without occlusion (one noise stream)
    assert np.allclose(xy, xy_all[[0, 2]], atol=1e-12)


def test_occlusion_setting(tiny: FippConfig) -> None:
    assert FippConfig().experiment.occlusion is True
    with pytest.raises(SettingError, match="occlusion_min_visible must be in"):
        config_from_dict({"experiment": {"occlusion_min_visible": 0.0}}, tiny)


def test_the_loop_hands_the_tracker_only_what_the_occlusion_model_lets_through(
        tiny: FippConfig, monkeypatch: pytest.MonkeyPatch) -> None:
    from fipp_cli.experiment.episode import EpisodeSpec, run_episode

    spec = EpisodeSpec("double-flow", "shortest", 0)
    cfg = config_from_dict({"experiment": {"time_limit_s": 2.0}}, tiny)
    seen = run_episode(cfg, spec, keep_observations=True)
    assert any(len(o.track_ids) for o in seen.observations)
    monkeypatch.setattr(Occlusion, "visible", lambda self, sensor, pos: np.zeros(len(pos), dtype=bool))
    blind = run_episode(cfg, spec, keep_observations=True)
    assert all(len(o.track_ids) == 0 for o in blind.observations)
    off = run_episode(config_from_dict({"experiment": {"occlusion": False}}, cfg), spec, keep_observations=True)
    assert any(len(o.track_ids) for o in off.observations)  # the setting switches the model off
