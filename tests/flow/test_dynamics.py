"""The map of dynamics: causal, decayed, and the CLiFF-LHMP-style predictor."""

from __future__ import annotations

import dataclasses

import numpy as np

from fipp_cli.config.extract import ExtractConfig
from fipp_cli.flow.dynamics import DynamicsMap, dynamics_series, predict
from fipp_cli.flow.grid import Grid

GRID = Grid(0.0, 0.0, 1.0, 20, 10)
CFG = ExtractConfig()


def _lane(n: int = 100, vx: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) * 0.4
    xy = np.stack([np.mod(t * abs(vx), 20.0), np.full(n, 5.2)], axis=1)
    return t, xy, np.tile([vx, 0.0], (n, 1))


def test_empty_map_is_the_constant_velocity_model() -> None:
    m = DynamicsMap.empty(GRID, CFG)
    out = predict(m, np.array([[1.0, 5.2]]), np.array([[1.0, 0.3]]), np.array([0.4, 2.0, 4.8]), CFG)
    assert np.allclose(out[0], [[1.4, 5.32], [3.0, 5.8], [5.8, 6.64]])


def test_lane_pulls_heading_not_speed_by_default() -> None:
    t, xy, vel = _lane()
    m = DynamicsMap.empty(GRID, CFG).advance(t, xy, vel, float(t[-1]))
    full = dataclasses.replace(CFG, dynamics_pull_gain=1.0)  # CLiFF-LHMP: all the way each step
    out = predict(m, np.array([[1.0, 5.2]]), np.array([[0.5, 0.2]]), np.array([4.8]), full)
    # heading pulled onto the lane (+x): y stays near the lane, speed |v| = 0.539 kept
    assert abs(out[0, 0, 1] - 5.2) < 0.3
    assert out[0, 0, 0] > 1.0 + 0.9 * 0.539 * 4.8 * 0.9
    # the default pulls a share per step: between the full pull and CVM (y = 5.2 + 0.2 * 4.8)
    part = predict(m, np.array([[1.0, 5.2]]), np.array([[0.5, 0.2]]), np.array([4.8]), CFG)
    assert out[0, 0, 1] < part[0, 0, 1] < 5.2 + 0.2 * 4.8 - 0.1
    assert np.isclose(np.hypot(*(part[0, 0] - [1.0, 5.2])), 0.539 * 4.8, rtol=0.05)


def test_map_is_causal_and_decays() -> None:
    t, xy, vel = _lane()
    cfg = dataclasses.replace(CFG, dynamics_tau_s=10.0)
    series = dynamics_series_from(t, xy, vel, cfg, np.array([5.0, 20.0]))
    early = series[0].weight.sum()
    assert np.isclose(early, np.sum(np.exp(-(5.0 - t[t <= 5.0]) / 10.0)))
    direct = DynamicsMap.empty(GRID, cfg).advance(t, xy, vel, 20.0)
    assert np.allclose(series[1].weight, direct.weight)
    # the opposite lane is not in the map
    pi, angle, _, _ = direct.components()
    assert np.all(np.abs(angle[pi > 0]) < 0.1)


def dynamics_series_from(t: np.ndarray, xy: np.ndarray, vel: np.ndarray, cfg: ExtractConfig,
                         times: np.ndarray) -> list[DynamicsMap]:
    import pandas as pd

    from fipp_cli.tracks import Tracks

    tab = pd.DataFrame({"t": t, "frame": np.arange(len(t)), "id": 1, "x": xy[:, 0], "y": xy[:, 1],
                        "vx": vel[:, 0], "vy": vel[:, 1]})
    return dynamics_series(Tracks(tab, "world", "positions"), GRID, cfg, times)


def test_to_flow_field_points_along_the_lane() -> None:
    t, xy, vel = _lane()
    f = DynamicsMap.empty(GRID, CFG).advance(t, xy, vel, float(t[-1])).to_flow_field()
    u, v = f.sample(np.array([5.5]), np.array([5.5]), 0.0)
    assert u[0] > 0.5 and abs(v[0]) < 1e-6


def test_stop_where_nobody_was_ever_seen() -> None:
    """A walker leaving the lane (y = 5.2) straight up: with ``dynamics_unknown: stop`` it stops
    at the first cell nobody was observed in (y >= 6), with ``keep`` it walks on."""
    t, xy, vel = _lane()
    m = DynamicsMap.empty(GRID, CFG).advance(t, xy, vel, float(t[-1]))
    start, v = np.array([[3.5, 5.2]]), np.array([[0.0, 1.0]])
    leads = np.array([0.4, 4.8])
    keep = predict(m, start, v, leads, CFG)
    stop = predict(m, start, v, leads, dataclasses.replace(CFG, dynamics_unknown="stop"))
    assert keep[0, 1, 1] > 9.0  # on at its own speed (its heading bent a little by the lane cell it left)
    assert 5.5 < stop[0, 1, 1] < 6.0  # the cells from y = 6 up never saw anybody
    empty = predict(DynamicsMap.empty(GRID, CFG), start, v, leads, dataclasses.replace(CFG, dynamics_unknown="stop"))
    assert np.allclose(empty[0], [start[0], start[0]])  # a map that saw nobody: nowhere to go
