"""The field between its frames with the people moving (fipp_cli/flow/between.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from fipp_cli.config.extract import ExtractConfig
from fipp_cli.config.validate import ValidateConfig
from fipp_cli.errors import UsageError
from fipp_cli.flow.between import TrackedSampler
from fipp_cli.flow.extract import compute_field
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid
from fipp_cli.tracks import Tracks, finite_difference_velocities
from fipp_cli.validate.protocols import run_validation

CFG = ExtractConfig()
GRID = Grid(0.0, 0.0, 0.15, 80, 20)  # 12 x 3 m


def _tracks(rows: list[tuple[float, int, float, float]]) -> Tracks:
    tab = pd.DataFrame(rows, columns=["t", "id", "x", "y"]).sort_values(["t", "id"], kind="stable")
    tab = tab.reset_index(drop=True)
    v = finite_difference_velocities(tab)
    return Tracks(tab.assign(vx=v[:, 0], vy=v[:, 1]), "world", "positions")


def _crossing(dt: float = 0.8, speed: float = 1.2, lateral: float = 0.3) -> Tracks:
    """Two walkers on parallel lines ``lateral`` apart, in opposite directions, frames ``dt`` apart:
    they pass each other between two frames."""
    t = np.arange(0.0, 8.0 + 1e-9, dt)
    rows = [(ti, 1, 1.0 + speed * ti, 1.5) for ti in t]
    rows += [(ti, 2, 11.0 - speed * ti, 1.5 + lateral) for ti in t]
    return _tracks(rows)


def test_at_a_stamp_it_is_the_stored_frame() -> None:
    tr = _crossing()
    f = compute_field(tr, GRID, CFG)
    s = TrackedSampler(f, tr, CFG)
    x, y = np.meshgrid(np.linspace(0.2, 11.8, 30), np.linspace(0.2, 2.8, 7))
    for t in (0.0, 1.6, 4.0, 8.0):
        got = s(x.ravel(), y.ravel(), t)
        want = f.sample(x.ravel(), y.ravel(), t)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_between_frames_a_walker_carries_its_velocity_where_it_is() -> None:
    tr = _crossing()
    f = compute_field(tr, GRID, CFG)
    s = TrackedSampler(f, tr, CFG)
    t = 2.0  # between the frames at 1.6 and 2.4: walker 1 at x = 3.4, walker 2 at x = 8.6
    u, v = s(np.array([1.0 + 1.2 * t, 11.0 - 1.2 * t]), np.array([1.5, 1.8]), t)
    assert np.allclose(u, [1.2, -1.2], atol=0.02) and np.allclose(v, 0.0, atol=0.02)
    # where walker 1 stood at 1.6 s nobody is now: the frame's held estimate stays (memory)
    u_old, _ = s(np.array([1.0 + 1.2 * 1.6]), np.array([1.5]), t)
    assert np.isclose(u_old[0], 1.2, atol=0.02)
    pos, _ = s.people_at(t)
    assert len(pos) == 2 and np.allclose(np.sort(pos[:, 0]), [3.4, 8.6])


def test_people_appear_at_their_first_stamp_not_before() -> None:
    rows = [(ti, 1, 1.0 + 1.0 * ti, 1.5) for ti in np.arange(0.0, 4.01, 0.4)]
    rows += [(ti, 2, 6.0 - 1.0 * (ti - 2.0), 1.5) for ti in np.arange(2.0, 4.01, 0.4)]
    tr = _tracks(rows)
    f = compute_field(tr, GRID, CFG)
    s = TrackedSampler(f, tr, CFG)
    # just before walker 2's first stamp nothing is known at its start; at the stamp it is there
    before, _ = s(np.array([6.0]), np.array([1.5]), 2.0 - 1e-9)
    at, _ = s(np.array([6.0]), np.array([1.5]), 2.0)
    assert before[0] == 0.0 and np.isclose(at[0], -1.0, atol=0.02)


def test_crossing_walkers_are_followed_where_fixed_cells_lose_them() -> None:
    tr = _crossing()
    f = compute_field(tr, GRID, CFG)
    extract = dataclasses.replace(CFG)
    tracked = run_validation(tr, f, ValidateConfig(time_sampling="tracks"), protocols=(), extract=extract)
    linear = run_validation(tr, f, ValidateConfig(time_sampling="linear"), protocols=())
    assert tracked.reconstruction.mean_error_m < 0.05
    assert linear.reconstruction.mean_error_m > 4 * tracked.reconstruction.mean_error_m


def test_the_field_records_its_extract_settings_and_a_bare_field_is_refused() -> None:
    tr = _crossing()
    f = compute_field(tr, GRID, dataclasses.replace(CFG, radius_m=0.6))
    # the settings come from the field's record when none are given: same result as passing them
    rec = run_validation(tr, f, ValidateConfig(), protocols=()).reconstruction.mean_error_m
    given = run_validation(tr, f, ValidateConfig(), protocols=(),
                           extract=dataclasses.replace(CFG, radius_m=0.6)).reconstruction.mean_error_m
    assert rec == given
    bare = FlowField(f.grid, f.times, f.u, f.v, f.known)
    with pytest.raises(UsageError, match="time_sampling"):
        run_validation(tr, bare, ValidateConfig(time_sampling="tracks"), protocols=())


def test_zeroed_empty_cells_are_zero_between_frames_where_nobody_is() -> None:
    tr = _crossing()
    # x = 2.0: within h of walker 1 at 1.6 s (x = 2.92), farther than h from it at 2.0 s (x = 3.4)
    x, y = np.array([2.0, 3.4]), np.array([1.5, 1.5])
    for empty, want in (("zero", 0.0), ("hold", 1.2)):
        cfg = dataclasses.replace(CFG, empty_cells=empty)
        f = compute_field(tr, GRID, cfg)
        u, _ = TrackedSampler(f, tr, cfg)(x, y, 2.0)
        assert np.isclose(u[0], want, atol=0.02) and np.isclose(u[1], 1.2, atol=0.02)


def test_only_a_few_frames_are_kept() -> None:
    tr = _crossing(dt=0.4)
    f = compute_field(tr, GRID, CFG)
    s = TrackedSampler(f, tr, CFG)
    for t in np.linspace(0.05, 7.95, 200):
        s(np.array([5.0]), np.array([1.5]), float(t))
    assert len(s._cache) <= 8


@pytest.mark.parametrize("model, empty", [("langevin", "hold"), ("langevin", "zero"), ("kernel", "hold"),
                                          ("paper", "hold")])
def test_a_few_points_read_the_same_values_as_the_whole_frame(model: str, empty: str) -> None:
    """Leave-one-out moves one particle: the model is then evaluated with the people near it
    only (the frame's averages still over everybody), and must give the very same values."""
    rng = np.random.default_rng(5)
    rows = []
    for pid in range(30):
        x0, y0 = rng.uniform(0.5, 11.5), rng.uniform(0.3, 2.7)
        vx, vy = rng.normal(0, 1.0), rng.normal(0, 0.2)
        rows += [(ti, pid, x0 + vx * ti, y0 + vy * ti) for ti in np.arange(0.0, 4.01, 0.4)]
    tr = _tracks(rows)
    cfg = dataclasses.replace(CFG, model=model, empty_cells=empty)
    f = compute_field(tr, GRID, cfg)
    whole, local = TrackedSampler(f, tr, cfg), TrackedSampler(f, tr, cfg)
    many = np.stack([rng.uniform(0, 12, 40), rng.uniform(0, 3, 40)], axis=1)  # > LOCAL_MAX_POINTS: whole frame
    for t in np.linspace(0.05, 3.95, 40):
        p = np.stack([rng.uniform(0, 12, 2), rng.uniform(0, 3, 2)], axis=1)
        for q in (p, p + 0.3):  # a second query at the same time, within the slack: the cached local frame
            got = local(q[:, 0], q[:, 1], float(t))
            ref = whole(np.r_[q[:, 0], many[:, 0]], np.r_[q[:, 1], many[:, 1]], float(t))
            assert np.array_equal(got[0], ref[0][:2]) and np.array_equal(got[1], ref[1][:2])
