"""The vectorised models equal the per-cell loop; degenerate inputs never give NaN or inf."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from fipp_cli.config.extract import ExtractConfig
from fipp_cli.flow.extract import compute_field
from fipp_cli.flow.grid import Grid
from fipp_cli.flow.models import MODELS, neighbours, reference_loop
from fipp_cli.tracks import Tracks

GRID = Grid(-1.0, -1.0, 0.25, 24, 20)
MODEL_NAMES = list(MODELS)


def _run(model: str, pos: np.ndarray, vel: np.ndarray, **kw) -> tuple[np.ndarray, np.ndarray]:
    cfg = dataclasses.replace(ExtractConfig(), model=model, **kw)
    return MODELS[model](neighbours(GRID, pos, vel, cfg.radius_m), cfg).dense(GRID.nx * GRID.ny)


@pytest.mark.parametrize("model", MODEL_NAMES)
@pytest.mark.parametrize("v_rel, alpha", [("sum", "vector"), ("mean", "speed"), ("mean", "vector")])
@pytest.mark.parametrize("weighting", ["distance", "nearest", "agreement"])
def test_vectorised_equals_loop(model: str, v_rel: str, alpha: str, weighting: str) -> None:
    rng = np.random.default_rng(3)
    pos = rng.uniform(-2, 6, (25, 2))
    pos[5] = pos[6]  # coincident pair
    vel = rng.normal(0, 1.0, (25, 2))
    cfg = dataclasses.replace(ExtractConfig(), model=model, v_rel=v_rel, alpha=alpha, alpha_max=3.0,
                              force_gain_s=0.3, radius_m=1.1, kernel_weighting=weighting)
    got, sup = MODELS[model](neighbours(GRID, pos, vel, cfg.radius_m), cfg).dense(GRID.nx * GRID.ny)
    ref, ref_sup = reference_loop(GRID, pos, vel, cfg)
    np.testing.assert_allclose(got, ref, atol=1e-9, rtol=0)
    np.testing.assert_array_equal(sup, ref_sup)


def test_paper_literal_terms_by_hand() -> None:
    """Two pedestrians 0.5 m apart: check mu, v_rel, alpha and F at one of them by hand."""
    pos = np.array([[1.1, 1.1], [1.6, 1.1]])  # cells (ix 8, iy 8) and (10, 8)
    vel = np.array([[1.0, 0.0], [0.0, 1.0]])
    out, sup = _run("paper", pos, vel, radius_m=1.0)
    c = 8 * GRID.nx + 8
    # one neighbour: mu = 1 - d/d = 0; v_rel = (0, 1); v_avg = (0.5, 0.5); alpha = 1/0.7071
    alpha = 1.0 / np.hypot(0.5, 0.5)
    expect = (0.5 - 0.0 + alpha) * vel[0] - alpha * vel[1]
    np.testing.assert_allclose(out[c], expect)
    assert sup.all()


def test_kernel_of_one_pedestrian_is_its_velocity_within_h() -> None:
    out, sup = _run("kernel", np.array([[2.0, 2.0]]), np.array([[0.7, -0.2]]), radius_m=0.6)
    assert sup.sum() > 1
    np.testing.assert_allclose(out[sup], np.tile([0.7, -0.2], (sup.sum(), 1)))
    assert not out[~sup].any()


def test_langevin_yields_walking_speeds_on_a_stream() -> None:
    """A uniform stream at 1.2 m/s: the calibrated field stays near 1.2 m/s (m/s, not a force sum)."""
    xs, ys = np.meshgrid(np.arange(0, 4, 0.5), np.arange(0, 3, 0.5))
    pos = np.stack([xs.ravel(), ys.ravel()], axis=1)
    vel = np.tile([1.2, 0.0], (len(pos), 1))
    out, sup = _run("langevin", pos, vel)
    speed = np.hypot(*out[sup].T)
    assert 0.8 < np.median(speed) < 1.6
    paper, _ = _run("paper", pos, vel)
    assert np.abs(paper).max() > 5.0  # the printed sum grows with the neighbour count


finite = st.floats(allow_nan=True, allow_infinity=True, width=64)
coords = st.one_of(st.floats(-3, 7), st.just(np.nan), st.just(np.inf))
vels = st.one_of(st.floats(-5, 5), st.just(0.0), st.just(np.nan), st.just(-np.inf), st.floats(-1e300, 1e300))


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 12),
    data=st.data(),
    model=st.sampled_from(MODEL_NAMES),
    coincident=st.booleans(),
    zero_v=st.booleans(),
)
def test_never_nan_or_inf(n: int, data, model: str, coincident: bool, zero_v: bool) -> None:
    pos = data.draw(arrays(np.float64, (n, 2), elements=coords))
    vel = data.draw(arrays(np.float64, (n, 2), elements=vels))
    if coincident and n > 1:
        pos[:] = pos[0]
    if zero_v:
        vel[:] = 0.0  # v_avg = 0
    out, _sup = _run(model, pos, vel)
    assert np.isfinite(out).all()
    assert np.isfinite(out.astype(np.float32)).all()


@settings(max_examples=25, deadline=None)
@given(
    rows=st.lists(
        st.tuples(st.integers(0, 5), st.integers(0, 3), coords, coords, vels, vels), min_size=0, max_size=25
    ),
    model=st.sampled_from(MODEL_NAMES),
    velocities=st.sampled_from(["tracks", "positions"]),
)
def test_compute_field_finite_on_any_table(rows, model: str, velocities: str) -> None:
    df = pd.DataFrame(rows, columns=["frame", "id", "x", "y", "vx", "vy"])
    df["t"] = df["frame"] * 0.4
    df = df.drop_duplicates(["t", "id"])
    tr = Tracks(df[["t", "frame", "id", "x", "y", "vx", "vy"]], "world", "table")
    cfg = dataclasses.replace(ExtractConfig(), model=model, velocities=velocities)
    with np.errstate(divide="raise", over="raise", invalid="raise", under="ignore"):
        f = compute_field(tr, GRID, cfg, times=np.array([0.0, 0.8, 1.6]))
    assert np.isfinite(f.u).all() and np.isfinite(f.v).all()
    assert f.u.shape == (3, GRID.ny, GRID.nx)


@pytest.mark.parametrize("model", ["kernel", "langevin"])
def test_agreement_and_nearest_keep_an_oncoming_walker_out(model: str) -> None:
    """Two walkers 0.15 m apart, coming at each other at 1 m/s: with distance weights each one's
    cell mixes in the other's velocity; weighted by agreement (or nearest only) it does not,
    and the supported cells are the same."""
    g = Grid(0.0, 0.0, 0.15, 20, 20)
    pos = np.array([[1.5 + 0.01, 1.5 + 0.01], [1.65 + 0.01, 1.5 + 0.01]])
    vel = np.array([[1.0, 0.0], [-1.0, 0.0]])
    nb = neighbours(g, pos, vel, 1.0)
    own = int(np.floor((pos[0, 1] - g.y0) / g.resolution) * g.nx + np.floor((pos[0, 0] - g.x0) / g.resolution))
    cfgs = {k: ExtractConfig(model=model, kernel_weighting=k) for k in ("distance", "agreement", "nearest")}
    out = {k: MODELS[model](nb, c) for k, c in cfgs.items()}
    at = {k: o.vel[np.searchsorted(o.cells, own), 0] for k, o in out.items()}
    assert at["distance"] < 0.6
    assert at["agreement"] > 0.99 and at["nearest"] > 0.99
    for k in ("agreement", "nearest"):
        assert np.array_equal(out[k].cells, out["distance"].cells) and np.isfinite(out[k].vel).all()


@pytest.mark.parametrize("speed", [2.2250738585e-313, 5e-324, 0.0, 3.9, 4.0])
def test_speed_caps_leave_slow_and_subnormal_velocities_alone_without_overflow(speed: float) -> None:
    """Found by the property test above: ``vmax / s`` was computed for every cell, and overflowed for a
    subnormal ``s`` although that cell was never capped."""
    from fipp_cli.flow.models import _bounded, _cap_speed

    v = np.array([[speed, 0.0], [30.0, 40.0], [300.0, -400.0]])
    with np.errstate(all="raise"):
        capped = _cap_speed(v, 4.0)
        bounded, n, peak = _bounded(v)
    assert capped[0, 0] == speed and np.allclose(capped[1:], [[2.4, 3.2], [2.4, -3.2]], rtol=1e-12)
    assert bounded[0, 0] == speed and n == 1 and peak == pytest.approx(500.0)
    assert np.hypot(*bounded[2]) == pytest.approx(100.0, rel=1e-12)
