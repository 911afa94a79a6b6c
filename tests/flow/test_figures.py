"""draw_field draws on any axes (other stages put paths on top); field_figures writes PNGs."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from fipp_cli.config.extract import ExtractConfig
from fipp_cli.flow.extract import compute_field, grid_for
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid
from fipp_cli.report.figures.field import draw_field, field_figures


def test_draw_field_frame_and_mean(zara_tracks, tmp_path: Path) -> None:
    cfg = ExtractConfig(resolution_m=0.5)
    f = compute_field(zara_tracks, grid_for(zara_tracks, cfg, None), cfg, times=zara_tracks.times[::20])
    fig, axes = plt.subplots(1, 2)
    assert draw_field(axes[0], f, frame=3) is not None
    assert draw_field(axes[1], f) is not None
    assert axes[0].get_xlim()[1] > axes[0].get_xlim()[0]
    plt.close(fig)
    paths = field_figures(f, tmp_path)
    assert [p.name for p in paths] == ["flow_frame.png", "flow_mean.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


def test_draw_empty_field() -> None:
    g = Grid(0, 0, 1.0, 3, 2)
    z = np.zeros((0, 2, 3), dtype=np.float32)
    f = FlowField(g, np.zeros(0), z, z, z.astype(bool))
    fig, ax = plt.subplots()
    assert draw_field(ax, f) is None
    plt.close(fig)
