"""draw_field draws on any axes (other stages put paths on top); field_figures writes PNGs."""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import pytest

from fipp_cli.config.extract import ExtractConfig
from fipp_cli.flow.extract import compute_field, grid_for
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid
from fipp_cli.report.figures import field as field_module
from fipp_cli.report.figures.field import MAX_ARROWS, draw_field, field_figures
from fipp_cli.tracks import Tracks

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def zara_field(zara_tracks: Tracks) -> FlowField:
    cfg = ExtractConfig(resolution_m=0.5)
    return compute_field(zara_tracks, grid_for(zara_tracks, cfg, None), cfg, times=zara_tracks.times[::20])


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from the PNG's IHDR chunk, after checking the signature."""
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_SIGNATURE and head[12:16] == b"IHDR", f"{path.name} is not a PNG"
    width, height = struct.unpack(">II", head[16:24])
    return width, height


def rendered(f: FlowField, frame: int | None, arrows: bool) -> np.ndarray:
    """The pixels of ``draw_field`` on a small figure of its own."""
    fig, ax = plt.subplots(figsize=(4, 3))
    draw_field(ax, f, frame=frame, arrows=arrows, colorbar=False)
    fig.canvas.draw()
    pixels = np.asarray(fig.canvas.buffer_rgba()).copy()
    plt.close(fig)
    return pixels


def test_frame_image_is_the_known_speed_of_that_frame(zara_field: FlowField) -> None:
    f = zara_field
    fig, ax = plt.subplots()
    im = draw_field(ax, f, frame=3)
    speed = np.ma.getdata(im.get_array())
    mask = np.ma.getmaskarray(im.get_array())
    np.testing.assert_array_equal(mask, ~f.known[3])  # unknown cells are masked (drawn grey)
    np.testing.assert_allclose(speed[f.known[3]], np.hypot(f.u[3], f.v[3])[f.known[3]], rtol=1e-6)
    assert tuple(im.get_extent()) == pytest.approx(f.grid.extent)
    assert ax.get_xlim() == pytest.approx(f.grid.extent[:2])
    assert ax.get_title() == f"flow ({f.model}), frame 3 (t = {f.times[3] - f.times[0]:.1f} s)"
    assert len(fig.axes) == 2  # the colorbar
    plt.close(fig)


def test_arrows_sit_on_known_moving_cells_with_their_velocity(zara_field: FlowField) -> None:
    f = zara_field
    g = f.grid
    fig, ax = plt.subplots()
    draw_field(ax, f, frame=3, colorbar=False)
    (quiver,) = ax.collections
    assert 0 < quiver.N <= MAX_ARROWS * MAX_ARROWS
    xy = np.asarray(quiver.get_offsets())
    iy, ix, inside = g.index(xy[:, 0], xy[:, 1])
    assert inside.all()
    assert f.known[3][iy, ix].all()
    np.testing.assert_allclose(quiver.U, f.u[3][iy, ix], rtol=1e-6)
    np.testing.assert_allclose(quiver.V, f.v[3][iy, ix], rtol=1e-6)
    assert (np.hypot(quiver.U, quiver.V) > 1e-3).all()
    plt.close(fig)


def test_mean_is_the_time_average_and_frames_wrap(zara_field: FlowField) -> None:
    f = zara_field
    fig, axes = plt.subplots(1, 3)
    mean_im = draw_field(axes[0], f)
    wrapped_im = draw_field(axes[1], f, frame=len(f.times) + 3)
    frame3_im = draw_field(axes[2], f, frame=3)
    u, v, ever = f.mean()
    np.testing.assert_array_equal(np.ma.getmaskarray(mean_im.get_array()), ~ever)
    np.testing.assert_allclose(np.ma.getdata(mean_im.get_array())[ever], np.hypot(u, v)[ever], rtol=1e-6)
    assert axes[0].get_title() == f"flow ({f.model}), time-averaged"
    assert axes[1].get_title() == axes[2].get_title()  # an index past the end wraps around
    np.testing.assert_array_equal(np.ma.getmaskarray(wrapped_im.get_array()), np.ma.getmaskarray(frame3_im.get_array()))
    np.testing.assert_array_equal(np.ma.getdata(wrapped_im.get_array()), np.ma.getdata(frame3_im.get_array()))
    plt.close(fig)


def test_arrows_show_the_direction_the_speed_map_cannot(zara_field: FlowField) -> None:
    f = zara_field
    reversed_flow = FlowField(f.grid, f.times, -f.u, -f.v, f.known, f.model, f.meta)
    # the same speeds: without arrows the pictures are the same, with arrows they differ
    np.testing.assert_array_equal(rendered(f, 3, arrows=False), rendered(reversed_flow, 3, arrows=False))
    assert not np.array_equal(rendered(f, 3, arrows=True), rendered(reversed_flow, 3, arrows=True))
    assert not np.array_equal(rendered(f, 3, arrows=True), rendered(f, None, arrows=True))


def test_field_figures_write_two_real_pngs(zara_field: FlowField, tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    f = zara_field
    frames_drawn: list[int | None] = []

    def recording_draw_field(ax: Any, field: FlowField, frame: int | None = None, **kw: Any) -> Any:
        frames_drawn.append(frame)
        return draw_field(ax, field, frame, **kw)

    monkeypatch.setattr(field_module, "draw_field", recording_draw_field)
    paths = field_figures(f, tmp_path)
    assert [p.name for p in paths] == ["flow_frame.png", "flow_mean.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flow_frame.png", "flow_mean.png"]  # no temporary left
    moving = (f.known & ((f.u != 0) | (f.v != 0))).reshape(len(f.times), -1).sum(axis=1)
    assert frames_drawn == [int(np.argmax(moving)), None]  # the busiest frame, then the mean
    images = []
    for p in paths:
        width, height = png_size(p)
        assert 400 <= width <= 1200 and 300 <= height <= 1000, (p.name, width, height)  # 7x6 in at 110 dpi, trimmed
        assert p.stat().st_size > 20_000
        image = plt.imread(p)
        assert image.shape[:2] == (height, width)
        assert len(np.unique(image.reshape(-1, image.shape[-1]), axis=0)) > 100  # drawn, not blank
        images.append(image)
    assert images[0].shape != images[1].shape or not np.array_equal(images[0], images[1])


def test_draw_empty_field(tmp_path: Path) -> None:
    g = Grid(0, 0, 1.0, 3, 2)
    z = np.zeros((0, 2, 3), dtype=np.float32)
    f = FlowField(g, np.zeros(0), z, z, z.astype(bool))
    fig, ax = plt.subplots()
    assert draw_field(ax, f) is None
    assert ax.get_title() == "empty flow field"
    assert not ax.images and not ax.collections and len(fig.axes) == 1  # nothing drawn, no colorbar
    plt.close(fig)
    paths = field_figures(f, tmp_path)  # still two readable figures saying so
    for p in paths:
        width, height = png_size(p)
        assert width > 100 and height > 100
