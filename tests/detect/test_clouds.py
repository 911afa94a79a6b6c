"""Point-cloud detection + tracking on the independent cylinder world (tests/detect/world.py).

Seeds here (21, 22, 23) are not among those the thresholds were chosen on (1, 2, 3)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fipp_cli.config.detect import CloudDetectConfig, DetectConfig, TrackingConfig
from fipp_cli.detect import CloudScan, detect_clouds, score_tracks, track
from fipp_cli.detect.clouds import ground_heights
from fipp_cli.errors import BadInputError

from .world import WorldSpec, clouds, make_world

CFG = DetectConfig()


@pytest.fixture(scope="module")
def static_run():
    spec = WorldSpec(people=20, seconds=8.0, motion="static", sensor_height=1.1, tilt_deg=(1.5, -2.0), seed=21)
    world = make_world(spec)
    scans, truth = clouds(world)
    det = detect_clouds(lambda: iter(scans), CFG)
    return world, scans, truth, det, track(det, CFG)


@pytest.fixture(scope="module")
def moving_run():
    spec = WorldSpec(people=35, seconds=8.0, motion="moving", sensor_height=0.7, tilt_deg=(-2.0, 2.5),
                     slope=(0.02, -0.015), seed=22)
    world = make_world(spec)
    scans, truth = clouds(world)
    det = detect_clouds(lambda: iter(scans), CFG)
    return world, scans, truth, det, track(det, CFG)


def test_static_sensor_meets_targets(static_run):
    *_, truth, _det, tracks = static_run
    s = score_tracks(tracks, truth)
    assert s.mota >= 0.85 and s.idf1 >= 0.80 and s.motp_m <= 0.15, s


def test_moving_tilted_sensor_on_a_slope_meets_targets(moving_run):
    *_, truth, _det, tracks = moving_run
    s = score_tracks(tracks, truth)
    assert s.mota >= 0.80 and s.idf1 >= 0.75 and s.motp_m <= 0.15, s


@pytest.mark.parametrize("run", ["static_run", "moving_run"])
def test_bin_and_pillars_never_detected_or_tracked(run, request):
    world, _, _, det, tracks = request.getfixturevalue(run)
    spec = world.spec
    statics = np.array([*spec.pillars, (*spec.bin_xy, spec.bin_radius)])
    people = det.people()
    for x, y, r in statics:
        assert (np.hypot(tracks["x"] - x, tracks["y"] - y) > r + 0.3).all()
        assert (np.hypot(people["x"] - x, people["y"] - y) > r + 0.3).all()


def test_a_person_sized_static_object_is_removed_by_the_background_not_the_person_test():
    """A 1.6 m tall, 0.25 m radius static post passes every person test on its own (with
    the background disabled by a min_observed above the scan count); with the background
    it is never a detection nor a track."""
    spec = WorldSpec(people=10, seconds=4.0, bin_xy=(-3.0, 4.0), bin_height=1.6, seed=23)
    world = make_world(spec)
    scans, _ = clouds(world)
    off = DetectConfig(cloud=CloudDetectConfig(background_min_observed=10_000))
    det_off = detect_clouds(lambda: iter(scans), off)
    det_on = detect_clouds(lambda: iter(scans), CFG)
    bx, by = spec.bin_xy

    def near(df):
        return df[np.hypot(df["x"] - bx, df["y"] - by) < 0.6]

    assert near(det_off.people())["t"].nunique() >= 0.9 * len(scans)
    assert len(near(det_on.people())) == 0
    assert len(near(track(det_on, CFG))) == 0


def test_detection_table_columns_and_types(static_run):
    *_, det, _ = static_run
    assert list(det.table.columns) == ["t", "x", "y", "n_points", "size", "height", "score", "is_person"]
    assert det.table["is_person"].dtype == bool and det.table["n_points"].dtype == np.int64
    assert len(det.scan_times) == det.stats.scans == 80
    assert ((det.table["score"] >= 0) & (det.table["score"] <= 1)).all()


def test_track_table_velocities_follow_truth(static_run):
    world, *_, tracks = static_run
    assert list(tracks.columns) == ["t", "frame", "id", "x", "y", "vx", "vy"]
    # match rows to the nearest true person of the same frame and compare velocities
    dt = 1.0 / world.spec.rate_hz
    k = np.round((tracks["t"].to_numpy() - world.times[0]) / dt).astype(int)
    pos = world.people_xy[k]  # (n, P, 2)
    d = np.hypot(pos[..., 0] - tracks["x"].to_numpy()[:, None], pos[..., 1] - tracks["y"].to_numpy()[:, None])
    j = d.argmin(1)
    inner = (k > 0) & (k < len(world.times) - 1)
    nxt, prv = np.minimum(k + 1, len(world.times) - 1), np.maximum(k - 1, 0)
    v_true = (world.people_xy[nxt, j] - world.people_xy[prv, j]) / (2 * dt)
    err = np.hypot(v_true[inner, 0] - tracks["vx"].to_numpy()[inner], v_true[inner, 1] - tracks["vy"].to_numpy()[inner])
    assert np.median(err) < 0.25


def test_one_pass_iterable_matches_two_pass(static_run):
    _, scans, _, det, _ = static_run
    once = detect_clouds(iter(scans), CFG)
    a, b = det.people(), once.people()
    assert abs(len(a) - len(b)) <= 0.03 * len(a)


def test_ground_follows_tilt_and_slope():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-20, 20, (20000, 2))
    z = 0.05 * xy[:, 0] - 0.03 * xy[:, 1] + 0.3 + rng.normal(0, 0.02, len(xy))
    box = (np.abs(xy[:, 0] - 5) < 0.3) & (np.abs(xy[:, 1] - 5) < 0.3)  # an obstacle
    z[box] += 1.0
    h = ground_heights(np.c_[xy, z], (0.0, 0.0), CloudDetectConfig())
    cfg = CloudDetectConfig()
    assert (h[~box] < cfg.obstacle_min_height_m).all() and (h[~box] > -0.2).all()
    assert np.abs(np.median(h[~box])) < 0.06
    assert (h[box] > 0.85).all()


def test_empty_and_nonfinite_scans_are_dropped_with_counts():
    pts = np.array([[1.0, 2.0, np.nan], [np.inf, 0, 0], [3.0, 0.0, 0.1]])
    scans = [CloudScan(0.0, np.zeros((0, 3)), (0, 0, 1, 0)), CloudScan(0.1, pts, (0, 0, 1, 0)),
             CloudScan(0.2, pts, (np.nan, 0, 1, 0)), CloudScan(float("nan"), pts, (0, 0, 1, 0))]
    det = detect_clouds(lambda: iter(scans), CFG)
    assert det.stats.empty_scans == 1
    assert det.stats.points_dropped_nonfinite == 2
    assert det.stats.scans_dropped == 2
    assert det.stats.scans == 2
    assert len(det.table) == 0
    assert len(track(det, CFG)) == 0


def test_bad_point_array_is_a_clear_error():
    with pytest.raises(BadInputError, match=r"t=0\.5"):
        detect_clouds([CloudScan(0.5, np.zeros((10, 2)), (0, 0, 1, 0))], CFG)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError):
        CloudDetectConfig(person_min_height_m=2.5, person_max_height_m=2.0).validate()
    with pytest.raises(ValueError):
        TrackingConfig(gate_max_m=0).validate()
    DetectConfig().validate()
    assert dataclasses.is_dataclass(DetectConfig) and DetectConfig.__dataclass_params__.frozen  # type: ignore[attr-defined]


# -- the learned classifier (classifier: model, the default) and the rules -----------------------

RULES = DetectConfig(cloud=CloudDetectConfig(classifier="rules"))


def test_rules_give_todays_detections():
    """``classifier: rules`` is the person test as it was before the model: the same rows, flags and
    scores on this world as the code before the change gave (counted exactly: 315 clusters,
    303 people; score sum within 1e-6 of 298.14, the scores being shares of 5 tests times a ramp)."""
    spec = WorldSpec(people=12, seconds=3.0, motion="moving", sensor_height=0.8, seed=24)
    scans, _ = clouds(make_world(spec))
    det = detect_clouds(lambda: iter(scans), RULES)
    assert len(det.table) == 315 and int(det.table["is_person"].sum()) == 303
    assert abs(det.table["score"].sum() - 298.14) < 1e-6


def test_packaged_model_loads_with_its_feature_set():
    from fipp_cli.detect.cloud_features import FEATURE_SET, FEATURES
    from fipp_cli.detect.clouds import cloud_model
    from fipp_cli.detect.model import load_model, packaged_model_path

    m = cloud_model(DetectConfig())
    assert m is not None and m.feature_set == FEATURE_SET and m.features == FEATURES
    assert 0 < m.threshold < 1 and m.provenance["scores"]["cross_validation"] == "leave one world out"
    assert cloud_model(RULES) is None
    same = cloud_model(DetectConfig(model_path=str(packaged_model_path(FEATURE_SET))))
    assert same is not None and same.digest == m.digest
    assert load_model(packaged_model_path(FEATURE_SET)).name == m.name


def test_a_model_of_another_feature_set_is_refused(tmp_path):
    import dataclasses as dc

    from fipp_cli.detect.clouds import cloud_model
    from fipp_cli.detect.model import ModelError

    m = cloud_model(DetectConfig())
    assert m is not None
    other = tmp_path / "laser.npz"
    dc.replace(m, feature_set="laser-segment/2").save(other)
    with pytest.raises(ModelError, match="feature set"):
        detect_clouds([], DetectConfig(model_path=str(other)))


@pytest.fixture(scope="module")
def cluttered_detections():
    """A fipp-simulated world with clutter (not a training world: seed 41), detected with the
    background switched off so that only the person test stands between clutter and people."""
    from fipp_cli.config import config_from_dict
    from fipp_cli.sim.simulate import sensed_frames

    sim = config_from_dict({"simulate": {"scenario": "chaotic", "duration_s": 2.0, "seed": 41,
                                         "crowd": {"pedestrians": 12}, "clutter": {"count": 20}}}).simulate
    frames, objects = sensed_frames(sim)
    scans = [CloudScan(f.t, f.points, f.sensor_pose) for f in frames]
    off = {"background_min_observed": 10_000}
    out = {}
    for name in ("model", "rules"):
        cfg = DetectConfig(cloud=CloudDetectConfig(classifier=name, **off))
        out[name] = detect_clouds(lambda: iter(scans), cfg).table
    return frames, objects, out


def _near(table, xy, radius):
    d = np.hypot(table["x"].to_numpy()[:, None] - xy[None, :, 0], table["y"].to_numpy()[:, None] - xy[None, :, 1])
    return (d <= radius).any(axis=1) if len(xy) else np.zeros(len(table), bool)


def test_model_separates_people_from_tables_and_poles(cluttered_detections):
    frames, objects, out = cluttered_detections
    stamps = {round(f.t, 6): f.xy for f in frames}
    for name in ("model", "rules"):
        tab = out[name]
        person = np.zeros(len(tab), bool)
        for t, xy in stamps.items():
            rows = np.isclose(tab["t"].to_numpy(), t)
            person[rows] = _near(tab[rows], xy, 0.4)
        furniture = np.array([[o.x, o.y] for o in objects if o.kind in ("table", "pole", "bin", "bicycle")])
        on_clutter = _near(tab, furniture, 1.0) & ~person
        flags = tab["is_person"].to_numpy()
        if name == "model":
            assert flags[person].mean() >= 0.85  # people found
            assert flags[on_clutter].mean() <= 0.1  # clutter rejected
            model_fp = int(flags[on_clutter].sum())
        else:
            rules_fp = int(flags[on_clutter].sum())
    assert model_fp < 0.5 * rules_fp  # the rules take much of it for people
