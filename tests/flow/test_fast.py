"""The compiled langevin pass gives the numpy model's cells exactly and its velocities to the last bits
(a square root of the sum of squares where numpy's path calls ``hypot``: 1e-12 m/s bounds the difference)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fipp_cli.config.extract import ExtractConfig
from fipp_cli.flow.fast import evaluate, fast_path, langevin_values
from fipp_cli.flow.grid import Grid
from fipp_cli.flow.models import MODELS, CellValues, langevin, neighbours

GRID = Grid(-1.0, -1.0, 0.15, 60, 44)


def _numpy(pos: np.ndarray, vel: np.ndarray, cfg: ExtractConfig, frame_vel: np.ndarray | None = None) -> CellValues:
    return langevin(neighbours(GRID, pos, vel, cfg.radius_m, frame_vel), cfg)


#: m/s: the compiled pass and numpy may differ in the last bits of a speed (sqrt vs hypot), no more
ATOL = 1e-12


def _same(a: CellValues, b: CellValues) -> None:
    np.testing.assert_array_equal(a.cells, b.cells)
    assert a.vel.shape == b.vel.shape
    np.testing.assert_allclose(a.vel, b.vel, rtol=0, atol=ATOL)
    assert (a.capped, a.everywhere) == (b.capped, b.everywhere)
    assert abs(a.peak_mps - b.peak_mps) <= ATOL


@pytest.mark.parametrize("weighting", ["nearest", "distance"])
@pytest.mark.parametrize("v_rel, alpha", [("mean", "speed"), ("sum", "vector"), ("mean", "vector")])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_equals_numpy_on_a_crowd(weighting: str, v_rel: str, alpha: str, seed: int) -> None:
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-2.0, 9.0, (70, 2))  # some outside the grid, their stencils cut at its edges
    pos[5] = pos[6]  # two people in one cell
    vel = rng.normal(0.0, 1.2, (70, 2))
    cfg = dataclasses.replace(ExtractConfig(), kernel_weighting=weighting, v_rel=v_rel, alpha=alpha,
                              alpha_max=2.0, force_gain_s=0.2, radius_m=1.0)
    assert fast_path(cfg)
    got = langevin_values(GRID, pos, vel, cfg)
    assert len(got.cells) > 100
    _same(got, _numpy(pos, vel, cfg))


def test_frame_velocities_of_everybody_set_the_mean_speed() -> None:
    rng = np.random.default_rng(4)
    pos = rng.uniform(0.0, 6.0, (8, 2))
    vel = rng.normal(0.0, 1.0, (8, 2))
    everybody = np.vstack([vel, rng.normal(0.0, 3.0, (30, 2))])
    cfg = ExtractConfig()
    got = evaluate(GRID, pos, vel, cfg, frame_vel=everybody)
    _same(got, _numpy(pos, vel, cfg, everybody))
    alone = evaluate(GRID, pos, vel, cfg)
    assert np.abs(alone.vel - got.vel).max() > 1e-6  # the frame's speed changes alpha


def test_degenerate_inputs_match_numpy() -> None:
    cfg = ExtractConfig()
    nobody = evaluate(GRID, np.zeros((0, 2)), np.zeros((0, 2)), cfg)
    assert len(nobody.cells) == 0 and nobody.vel.shape == (0, 2)
    far = np.array([[500.0, 500.0], [np.nan, 1.0]])
    _same(evaluate(GRID, far, np.ones((2, 2)), cfg), _numpy(far, np.ones((2, 2)), cfg))
    # absurd speeds: capped at max_speed_mps, non-finite components read as 0, as numpy does
    pos = np.array([[2.0, 2.0], [2.3, 2.1], [2.2, 2.6]])
    vel = np.array([[1e30, -1e30], [np.inf, 0.5], [np.nan, -0.4]])
    got = evaluate(GRID, pos, vel, cfg)
    _same(got, _numpy(pos, vel, cfg))
    assert np.hypot(got.vel[:, 0], got.vel[:, 1]).max() <= cfg.max_speed_mps + 1e-12


def test_other_models_and_agreement_take_the_numpy_path() -> None:
    rng = np.random.default_rng(5)
    pos = rng.uniform(0.0, 6.0, (20, 2))
    vel = rng.normal(0.0, 1.0, (20, 2))
    base = ExtractConfig()
    for cfg in (dataclasses.replace(base, kernel_weighting="agreement"), dataclasses.replace(base, model="kernel"),
                dataclasses.replace(base, model="paper")):
        assert not fast_path(cfg)
        got, ref = evaluate(GRID, pos, vel, cfg), MODELS[cfg.model](neighbours(GRID, pos, vel, cfg.radius_m), cfg)
        assert got.vel.tobytes() == ref.vel.tobytes()  # the very same code
