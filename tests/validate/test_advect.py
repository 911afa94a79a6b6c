"""Sampling between frames along the motion, and the worst-track listing."""

from __future__ import annotations

from pathlib import Path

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
    cfg = ValidateConfig(time_sampling="advect")  # a synthetic field records no extract settings
    res = run_validation(Tracks(tab, "world", "positions"), f, cfg, protocols=["reconstruction"])
    worst = res.summary()["worst_tracks"]
    assert [w["id"] for w in worst] == [2, 1]
    assert worst[0]["left_at_s"] is not None and 2.0 < worst[0]["left_at_s"] <= 2.8
    assert worst[1]["left_at_s"] is None and worst[1]["cause"] == "none"


def _reference(f: FlowField, x: np.ndarray, y: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """The fixed-point iteration written with ``FlowField.sample`` only (8 calls), as first shipped."""
    times = f.times
    if not times[0] < t < times[-1]:
        return f.sample(x, y, t)
    k1 = int(np.searchsorted(times, t, side="right"))
    ta, tb = float(times[k1 - 1]), float(times[k1])
    w, back, ahead = (t - ta) / (tb - ta), t - ta, tb - t

    def fr(px: np.ndarray, py: np.ndarray, tk: float) -> np.ndarray:
        return np.stack(f.sample(px, py, tk), axis=1)

    def step(c: np.ndarray) -> np.ndarray:
        return (1.0 - w) * fr(x - back * c[:, 0], y - back * c[:, 1], ta) + w * fr(
            x + ahead * c[:, 0], y + ahead * c[:, 1], tb)

    sa, sb = fr(x, y, ta), fr(x, y, tb)
    na, nb = step(sa), step(sb)
    use_a = np.linalg.norm(na - sa, axis=1) <= np.linalg.norm(nb - sb, axis=1)
    c = step(np.where(use_a[:, None], na, nb))
    return c[:, 0], c[:, 1]


def test_fast_sampler_equals_the_reference_in_memory_and_stored(tmp_path: Path) -> None:
    from fipp_cli.flow.advect import AdvectedSampler

    rng = np.random.default_rng(3)
    g = Grid(-1.0, 2.0, 0.25, 17, 11)
    times = np.array([0.0, 0.4, 0.8, 1.6, 2.0])
    u = rng.normal(0, 1.2, (5, 11, 17)).astype(np.float32)
    v = rng.normal(0, 1.2, (5, 11, 17)).astype(np.float32)
    f = FlowField(g, times, u, v, np.ones(u.shape, bool))
    f.save(tmp_path / "flow.npz")
    stored = FlowField.load(tmp_path / "flow.npz")
    x = rng.uniform(-2.0, 4.0, 200)  # some outside the grid (0 there)
    y = rng.uniform(1.0, 5.5, 200)
    for field in (f, stored):
        sampler = AdvectedSampler(field)
        for t in (-0.5, 0.0, 0.13, 0.4, 0.61, 1.1, 1.59, 1.99, 2.0, 3.0):
            got = sampler(x, y, t)
            want = _reference(field, x, y, t)
            assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
