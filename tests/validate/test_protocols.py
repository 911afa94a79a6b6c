"""The protocols: errors measured right, no future data in forecasts, the same cases for every predictor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fipp_cli.config.validate import ValidateConfig
from fipp_cli.errors import BadInputError, UsageError
from fipp_cli.flow.field import FlowField
from fipp_cli.tracks import Tracks, make_table
from fipp_cli.validate import run_validation
from fipp_cli.validate.protocols import DenseTracks, observed_until

from .conftest import straight_tracks, uniform_field

# synthetic fields record no extract settings, so they are sampled along the motion
CFG = ValidateConfig(horizons_s=(2.0, 4.0), forecast_stride_s=1.2, time_sampling="advect")


def test_reconstruction_is_exact_in_the_pedestrians_own_uniform_flow(tracks: Tracks) -> None:
    f = uniform_field(1.0, 0.5, tracks.times)
    r = run_validation(tracks, f, CFG, protocols=("reconstruction",))
    assert r.reconstruction is not None and r.reconstruction.tracks == 5
    assert r.reconstruction.mean_error_m < 1e-5
    assert r.passed is True
    rows = r.rows[r.rows["protocol"] == "reconstruction"]
    assert len(rows) == 5 and (rows["n_points"] == 29).all()


def test_reconstruction_error_is_the_mean_distance_after_the_start(tracks: Tracks) -> None:
    # zero field: the predicted pedestrian stays put, error at lead tau is |v| tau
    f = uniform_field(0.0, 0.0, tracks.times)
    r = run_validation(tracks, f, CFG, protocols=("reconstruction",))
    speed = np.hypot(1.0, 0.5)
    leads = np.arange(1, 30) * 0.4
    assert r.reconstruction.mean_error_m == pytest.approx(speed * leads.mean(), rel=1e-9)
    assert r.reconstruction.p90_error_m == pytest.approx(speed * leads.mean(), rel=1e-9)
    assert r.rows["flow_fde_m"].iloc[0] == pytest.approx(speed * leads[-1], rel=1e-9)
    assert r.passed is False


def test_threshold_decides_pass_and_fail(tracks: Tracks) -> None:
    f = uniform_field(1.0, 0.4, tracks.times)  # 0.1 m/s off in y
    err = run_validation(tracks, f, CFG, protocols=("reconstruction",)).reconstruction.mean_error_m
    assert 0.2 < err < 1.0
    assert run_validation(tracks, f, dataclasses.replace(CFG, threshold_m=err + 1e-6), protocols=()).passed is True
    assert run_validation(tracks, f, dataclasses.replace(CFG, threshold_m=err - 1e-6), protocols=()).passed is False


def test_short_tracks_are_skipped_and_none_left_is_bad_input(tracks: Tracks) -> None:
    f = uniform_field(1.0, 0.5, tracks.times)
    with pytest.raises(BadInputError, match="min_duration_s"):
        run_validation(tracks, f, dataclasses.replace(CFG, min_duration_s=100.0), protocols=(), source="S")


def test_unknown_protocol_and_missing_builder_are_usage_errors(tracks: Tracks) -> None:
    f = uniform_field(1.0, 0.5, tracks.times)
    with pytest.raises(UsageError):
        run_validation(tracks, f, CFG, protocols=("nope",))
    with pytest.raises(UsageError):
        run_validation(tracks, f, CFG, builder=None, protocols=("loo",))


def test_leave_one_out_builds_without_the_pedestrian_on_its_lifespan(tracks: Tracks) -> None:
    calls = []

    def builder(sub: Tracks, times: np.ndarray) -> FlowField:
        calls.append((set(sub.table["id"]), times.copy()))
        return uniform_field(1.0, 0.5, times)

    seen = []
    r = run_validation(tracks, uniform_field(1.0, 0.5, tracks.times), CFG, builder, ("loo",),
                       progress=lambda d, t: seen.append((d, t)))
    dense = DenseTracks.of(tracks)
    assert len(calls) == 5
    for (ids, times), i in zip(calls, range(5), strict=False):
        assert dense.ids[i] not in ids and len(ids) == 4
        np.testing.assert_array_equal(times, dense.times[dense.first[i] : dense.last[i] + 1])
    assert r.loo is not None and r.loo.mean_error_m < 1e-5
    assert seen[-1] == (6, 6)  # 1 reconstruction + 5 tracks


def test_loo_max_tracks_spreads_the_subset(tracks: Tracks) -> None:
    n = []
    run_validation(tracks, uniform_field(1.0, 0.5, tracks.times), dataclasses.replace(CFG, loo_max_tracks=2),
                   lambda s, t: (n.append(1), uniform_field(1.0, 0.5, t))[1], ("loo",))
    assert len(n) == 2


def test_forecast_sees_no_future_and_cvm_is_exact_on_straight_lines(tracks: Tracks) -> None:
    origins = []

    def builder(sub: Tracks, times: np.ndarray) -> FlowField:
        t0 = float(times.max())
        assert sub.table["t"].max() <= t0 + 1e-9  # nothing after t0 reaches the field
        origins.append(t0)
        return uniform_field(0.0, 0.0, times)  # an empty field: the flow predictor stands still

    r = run_validation(tracks, uniform_field(0.0, 0.0, tracks.times), CFG, builder, ("forecast",))
    assert origins and r.forecast_origins == len(origins)
    for h, s in r.forecast.items():
        assert s.cases > 0
        assert s.cvm_ade_m < 1e-9 and s.cvm_fde_m < 1e-9
        assert s.flow_fde_m == pytest.approx(np.hypot(1.0, 0.5) * h, rel=1e-6)
        assert s.cvm_ade_m <= s.blend_ade_m <= s.flow_ade_m
        assert s.static_fde_m == pytest.approx(np.hypot(1.0, 0.5) * h, rel=1e-6)  # the empty field stops them too
        assert s.flow_beats_cvm is False
    rows = r.rows[r.rows["protocol"] == "forecast"]
    # every predictor has a number on every case: the same cases
    assert (
        rows[["flow_ade_m", "cvm_ade_m", "blend_ade_m", "flow_fde_m", "cvm_fde_m", "blend_fde_m"]].notna().all().all()
    )
    assert set(np.round(rows["horizon_s"], 6)) == {2.0, 4.0}
    assert (r.lead_curve["cvm_m"] < 1e-9).all()


def test_forecast_through_the_right_flow_beats_cvm_on_a_turn() -> None:
    # pedestrians walk east, then turn north at t = 6 s; the field (everyone turns) knows it
    dt = 0.4
    t = np.arange(0, 12.01, dt)
    x = np.where(t < 6, t, 6.0)
    y = np.where(t < 6, 0.0, t - 6)
    table, src = make_table(np.r_[t, t], np.r_[np.ones_like(t), 2 * np.ones_like(t)], np.r_[x, x + 0.3], np.r_[y, y])
    tr = Tracks(table, "world", src)

    def builder(sub: Tracks, times: np.ndarray) -> FlowField:
        f = uniform_field(1.0, 0.0, times)
        u = f.u.copy()
        v = f.v.copy()
        xs, _ = f.grid.mesh()
        north = xs >= 6.0
        u[:, north] = 0.0
        v[:, north] = 1.0
        return FlowField(f.grid, f.times, u, v, f.known)

    cfg = ValidateConfig(horizons_s=(4.0,), forecast_stride_s=0.8, time_sampling="advect")
    r = run_validation(tr, builder(tr, tr.times), cfg, builder, ("forecast",))
    s = r.forecast[4.0]
    assert s.cases > 0 and s.flow_ade_m < s.cvm_ade_m and s.flow_beats_cvm


def test_observed_until_rederives_velocities_backward() -> None:
    tr = straight_tracks(n=1, steps=10)
    df = tr.table.copy()
    df.loc[df.index[5], "x"] += 1.0  # a jump at row 5
    tr = Tracks(df, "world", "finite_difference")
    t4 = df["t"].iloc[4]
    sub = observed_until(tr, t4)
    assert sub.table["t"].max() == t4
    # at t4 the velocity must not see the jump at t5 (a central difference would)
    assert sub.table["vx"].iloc[-1] == pytest.approx(1.0)
    msg = observed_until(Tracks(df, "world", "message"), t4)
    assert msg.table["vx"].iloc[-1] == df["vx"].iloc[4]  # tracker velocities are kept as given


def test_result_summary_has_the_documented_keys(tracks: Tracks) -> None:
    r = run_validation(
        tracks,
        uniform_field(1.0, 0.5, tracks.times),
        CFG,
        lambda s, t: uniform_field(1.0, 0.5, t),
        ("reconstruction", "loo", "forecast"),
    )
    s = r.summary()
    for k in (
        "mean_error_m",
        "median_error_m",
        "p90_error_m",
        "tracks",
        "threshold_m",
        "passed",
        "loo_mean_error_m",
        "forecast",
        "config",
    ):
        assert k in s
    for h in s["forecast"].values():
        for k in ("flow_ade_m", "cvm_ade_m", "flow_fde_m", "cvm_fde_m", "blend_ade_m", "cases"):
            assert k in h
    assert set(r.rows["protocol"]) == {"reconstruction", "loo", "forecast"}


def _cleaned_walkers(turn_after_s: float | None) -> Tracks:
    """Two noisy walkers east, cleaned as ingest cleans recorded tracks; optionally turning north
    after ``turn_after_s``."""
    from fipp_cli.ingest.smooth import smooth_tracks

    rng = np.random.default_rng(3)
    t = np.arange(0.0, 12.01, 0.4)
    ts, ids, xs, ys = [], [], [], []
    for pid, y0 in ((1, 0.0), (2, 1.5)):
        y = y0 + (0.0 if turn_after_s is None else np.where(t > turn_after_s, t - turn_after_s, 0.0))
        ts.append(t)
        ids.append(np.full(len(t), pid))
        xs.append(t + rng.normal(0, 0.03, len(t)))
        ys.append(y + rng.normal(0, 0.03, len(t)))
    table, src = make_table(np.concatenate(ts), np.concatenate(ids), np.concatenate(xs), np.concatenate(ys))
    cleaned, _ = smooth_tracks(Tracks(table, "world", src))
    return cleaned


@pytest.mark.parametrize("positions", ["filtered", "smoothed"])
def test_forecasts_from_cleaned_tracks_start_from_the_past_only_with_filtered_positions(positions: str) -> None:
    """A turn after t = 8 s must not move where a forecast from t <= 6.4 s starts (the smoother's
    positions there do see it; the outlier test looks at most 3 rows, 1.2 s, ahead)."""
    from fipp_cli.validate.protocols import RaggedTracks, _origin_cases, _velocity_window_stamp, forecast_view

    cfg = dataclasses.replace(CFG, forecast_positions=positions)  # type: ignore[arg-type]
    starts = []
    for turn in (None, 8.0):
        tracks = _cleaned_walkers(turn)
        dense = RaggedTracks.of(tracks)
        seen_tracks, seen = forecast_view(tracks, dense, cfg)
        origin = int(np.searchsorted(dense.times, 6.4 - 1e-9))
        cases = _origin_cases(dense, origin, _velocity_window_stamp(dense, origin, cfg), [2.0, 4.0], 0.2 + 1e-9,
                              seen)
        assert cases is not None and cases.tracks.size == 2
        past = seen_tracks.table[seen_tracks.table["t"] <= 6.4 + 1e-9]
        starts.append((cases.start, cases.velocity, past[["x", "y"]].to_numpy()))
        r = run_validation(tracks, uniform_field(1.0, 0.0, tracks.times), cfg,
                           lambda s, t: uniform_field(1.0, 0.0, t), ("forecast",))
        assert r.summary()["forecast_positions"] == positions
    (s0, v0, p0), (s1, v1, p1) = starts
    if positions == "filtered":
        np.testing.assert_array_equal(s0, s1)
        np.testing.assert_array_equal(v0, v1)
        np.testing.assert_array_equal(p0, p1)  # the field's rows too
    else:
        assert np.abs(p0 - p1).max() > 1e-6  # the smoother's past moves with the future


def test_tracks_without_filtered_positions_forecast_from_their_x_y(tracks: Tracks) -> None:
    r = run_validation(tracks, uniform_field(1.0, 0.5, tracks.times), CFG,
                       lambda s, t: uniform_field(1.0, 0.5, t), ("forecast",))
    assert r.summary()["forecast_positions"] == "x, y (the tracks hold no filtered positions)"
