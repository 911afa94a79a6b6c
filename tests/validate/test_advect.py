"""Sampling between frames along the motion, and the worst-track listing."""

from __future__ import annotations

import numpy as np

from fipp_cli.flow.advect import sample_advected
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid


def _two_walkers() -> FlowField:
    """Frame 0: A at x=2 walks -x at 1 m/s (cells x 1.5..2.5); frame 1 (0.8 s later): A at
    x=1.2, and B, walking +x, has arrived at x=2 (cells 1.6..2.4 hold +1)."""
    g = Grid(0.0, 0.0, 0.1, 40, 10)
    xs, _ = g.mesh()
    u = np.zeros((2, 10, 40), np.float32)
    u[0][np.abs(xs - 2.0) <= 0.5] = -1.0
    u[1][np.abs(xs - 1.2) <= 0.35] = -1.0
    u[1][np.abs(xs - 2.0) <= 0.35] = 1.0
    return FlowField(g, np.array([0.0, 0.8]), u, np.zeros_like(u), np.ones(u.shape, bool))


def test_frames_are_kept_at_their_stamps() -> None:
    f = _two_walkers()
    for t in (0.0, 0.8):
        u, _ = sample_advected(f, np.array([2.0, 1.2]), np.array([0.5, 0.5]), t)
        u0, _ = f.sample(np.array([2.0, 1.2]), np.array([0.5, 0.5]), t)
        assert np.allclose(u, u0)


def test_walker_is_not_captured_by_the_one_coming_the_other_way() -> None:
    f = _two_walkers()
    x = np.array([2.0 - 0.3])  # where A is at t = 0.3
    lin, _ = f.sample(x, np.array([0.5]), 0.3)
    adv, _ = sample_advected(f, x, np.array([0.5]), 0.3)
    assert lin[0] > -0.7  # the fixed-point mix slows A down (B's +1 mixed in)
    assert np.isclose(adv[0], -1.0)


def test_steady_field_is_unchanged() -> None:
    g = Grid(0.0, 0.0, 0.5, 10, 10)
    u = np.full((3, 10, 10), 0.7, np.float32)
    f = FlowField(g, np.array([0.0, 1.0, 2.0]), u, u * 0.5, np.ones(u.shape, bool))
    a, b = sample_advected(f, np.array([2.2, 3.1]), np.array([1.0, 4.0]), 1.37)
    assert np.allclose(a, 0.7) and np.allclose(b, 0.35)


def test_worst_tracks_say_where_the_reconstruction_left() -> None:
    import pandas as pd

    from fipp_cli.config.validate import ValidateConfig
    from fipp_cli.tracks import Tracks
    from fipp_cli.validate.protocols import run_validation

    g = Grid(0.0, 0.0, 0.5, 20, 4)
    t = np.arange(0.0, 4.01, 0.4)
    rows = [(ti, k, 1, 0.5 + ti, 1.0, 1.0, 0.0) for k, ti in enumerate(t)]
    # track 2 turns at t = 2 s where the (zero) field does not follow
    rows += [(ti, k, 2, 0.5 + ti, 0.5 + max(0.0, ti - 2.0) * 2.0, 1.0, 0.0) for k, ti in enumerate(t)]
    tab = pd.DataFrame(rows, columns=["t", "frame", "id", "x", "y", "vx", "vy"])
    u = np.ones((len(t), 4, 20), np.float32)
    f = FlowField(g, t, u, np.zeros_like(u), np.ones(u.shape, bool))
    res = run_validation(Tracks(tab, "world", "positions"), f, ValidateConfig(), protocols=["reconstruction"])
    worst = res.summary()["worst_tracks"]
    assert [w["id"] for w in worst] == [2, 1]
    assert worst[0]["left_at_s"] is not None and 2.0 < worst[0]["left_at_s"] <= 2.8
    assert worst[1]["left_at_s"] is None and worst[1]["cause"] == "none"
