"""compute_field / grid_for / extract / write_flow on a real table."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from fipp_cli.config import FippConfig
from fipp_cli.config.extract import ExtractConfig
from fipp_cli.flow.extract import compute_field, extract, grid_for, write_flow
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.grid import Grid
from fipp_cli.flow.stage import ExtractRequest
from fipp_cli.pipeline import run_stages
from fipp_cli.schema import VisibilityMap
from fipp_cli.session import file_hash
from fipp_cli.tracks import Tracks


def _subset(tracks: Tracks, mask: np.ndarray) -> Tracks:
    return Tracks(tracks.table[mask].reset_index(drop=True), tracks.frame_id, tracks.velocity_source)


@pytest.mark.parametrize("model", ["kernel", "langevin", "paper"])
def test_field_shapes_and_finite(zara_tracks: Tracks, model: str) -> None:
    cfg = ExtractConfig(model=model)
    grid = grid_for(zara_tracks, cfg, None)
    f = compute_field(zara_tracks, grid, cfg)
    assert f.u.shape == (len(zara_tracks.times), grid.ny, grid.nx)
    assert f.u.dtype == np.float32
    assert np.isfinite(f.u).all() and np.isfinite(f.v).all()
    np.testing.assert_allclose(f.times, zara_tracks.times)


def test_grid_covers_tracks_plus_margin(zara_tracks: Tracks) -> None:
    cfg = ExtractConfig(resolution_m=0.5, margin_m=1.0)
    g = grid_for(zara_tracks, cfg, None)
    x, y = zara_tracks.table["x"], zara_tracks.table["y"]
    xmin, xmax, ymin, ymax = g.extent
    assert xmin <= x.min() - 1.0 and xmax >= x.max() + 1.0
    assert ymin <= y.min() - 1.0 and ymax >= y.max() + 1.0
    assert g.resolution == 0.5


def test_kernel_field_equals_velocity_at_a_lone_walker(zara_tracks: Tracks) -> None:
    """At a pedestrian's own cell, with nobody else within h, the kernel field is their velocity."""
    tab = zara_tracks.table
    one = _subset(zara_tracks, (tab["id"] == tab["id"].iloc[0]).to_numpy())
    cfg = ExtractConfig(model="kernel", memory_s=0.0)
    grid = grid_for(zara_tracks, cfg, None)
    f = compute_field(one, grid, cfg)
    row = one.table.iloc[len(one.table) // 2]
    iy, ix, inside = grid.index(np.array([row.x]), np.array([row.y]))
    k = f.frame_index(row.t)
    assert inside[0] and f.known[k, iy[0], ix[0]]
    assert f.u[k, iy[0], ix[0]] == pytest.approx(row.vx, abs=1e-5)
    assert f.v[k, iy[0], ix[0]] == pytest.approx(row.vy, abs=1e-5)


def test_times_restricts_frames_and_forecast_subset(zara_tracks: Tracks) -> None:
    # velocities as given: differences of positions would see the cut at t0
    cfg = ExtractConfig(model="kernel", velocities="tracks")
    grid = grid_for(zara_tracks, cfg, None)
    t0 = float(zara_tracks.times[40])
    past = _subset(zara_tracks, (zara_tracks.table["t"] <= t0).to_numpy())
    full = compute_field(zara_tracks, grid, cfg)
    f = compute_field(past, grid, cfg, times=np.array([t0]))
    assert f.u.shape == (1, grid.ny, grid.nx)
    np.testing.assert_array_equal(f.u[0], full.u[40])
    np.testing.assert_array_equal(f.known[0], full.known[40])


def test_memory_holds_then_forgets(zara_tracks: Tracks) -> None:
    tab = zara_tracks.table
    pid = tab["id"].value_counts().index[0]
    one = _subset(zara_tracks, (tab["id"] == pid).to_numpy())
    t_end = float(one.table["t"].max())
    grid = grid_for(zara_tracks, ExtractConfig(), None)
    times = np.array([t_end, t_end + 1.0, t_end + 3.0])
    f = compute_field(one, grid, ExtractConfig(model="kernel", memory_s=2.0), times=times)
    assert f.known[0].sum() == f.known[1].sum() > 0
    assert f.known[2].sum() == 0 and not f.u[2].any()


def test_output_rate_thins_frames(zara_tracks: Tracks) -> None:
    cfg = ExtractConfig(model="kernel", output_rate_hz=1.0)
    grid = grid_for(zara_tracks, cfg, None)
    f = compute_field(zara_tracks, grid, cfg)
    slots = np.round(f.times - zara_tracks.times[0])
    assert len(np.unique(slots)) == len(slots)  # at most one stored frame per 1/rate
    assert len(f.times) == pytest.approx((zara_tracks.times[-1] - zara_tracks.times[0]) + 1, abs=1)


def test_visibility_decides_grid_and_empty_cells(zara_tracks: Tracks) -> None:
    """The grid covers observed_ever; with empty_cells=zero, visible empty cells are known 0,
    cells out of view only hold estimates near people for memory_s."""
    vg = Grid.covering(-2, 16, -2, 16, 0.5)
    ever = np.zeros(vg.shape, dtype=bool)
    ever[:, : vg.nx // 2] = True  # left half observed
    stamps = zara_tracks.times[:1]
    obs = np.packbits(ever.ravel())[None, :]
    vis = VisibilityMap.from_arrays({**vg.to_arrays(), "stamps": stamps, "observed": obs, "observed_ever": ever,
                                     "obstacles": np.zeros(vg.shape, bool)})
    cfg = ExtractConfig(model="kernel", empty_cells="zero", memory_s=0.0)
    grid = grid_for(zara_tracks, cfg, vis)
    assert grid.extent[1] <= vg.x0 + vg.nx // 2 * 0.5 + grid.resolution  # aligned to its own cells
    full = grid_for(zara_tracks, cfg, None)
    f = compute_field(zara_tracks, full, cfg, vis)
    xs, ys = full.mesh()
    iy, ix, inside = vg.index(xs, ys)
    left = inside & ever[np.clip(iy, 0, vg.ny - 1), np.clip(ix, 0, vg.nx - 1)]
    assert f.known[:, left].all()  # seen: known, 0 where nobody is
    right = f.known[:, ~left]
    assert 0 < right.mean() < 0.5  # unseen: only around tracked people
    hold = compute_field(zara_tracks, full, ExtractConfig(model="kernel", memory_s=0.0), vis)
    assert hold.known[:, left].mean() < 0.5  # hold: nothing new where nobody is


def test_extract_stage_writes_the_field_and_records_it(zara_session) -> None:
    cfg = FippConfig(extract=ExtractConfig(model="kernel"))
    f = extract(zara_session, cfg)
    write_flow(zara_session, f)
    g = FlowField.load(zara_session.file("flow.npz"))
    np.testing.assert_array_equal(g.u, f.u)
    assert zara_session.info.stage("extract") is None  # write_flow alone records nothing
    res = run_stages(zara_session, cfg, until="extract", params={"extract": ExtractRequest(figures=False)})
    rec = zara_session.info.stage("extract")
    assert rec is not None and rec.summary["model"] == "kernel"
    assert rec.summary["config"] == cfg.to_dict()["extract"]
    assert rec.outputs == {"flow.npz": file_hash(zara_session.file("flow.npz"))}
    np.testing.assert_array_equal(res.outputs["extract"].result.u, f.u)
    meta = json.loads(str(np.load(zara_session.file("flow.npz"))["meta_json"]))
    assert meta["config"]["extract"]["model"] == "kernel"


def test_bad_config_values_refused() -> None:
    with pytest.raises(ValueError):
        dataclasses.replace(ExtractConfig(), radius_m=0.0).validate()
    with pytest.raises(ValueError):
        dataclasses.replace(ExtractConfig(), output_rate_hz=-1.0).validate()


def test_errors_name_the_cause(zara_tracks: Tracks) -> None:
    from fipp_cli.errors import BadInputError, UsageError

    empty = _subset(zara_tracks, np.zeros(len(zara_tracks.table), dtype=bool))
    with pytest.raises(BadInputError, match="no tracked positions"):
        grid_for(empty, ExtractConfig(), None)
    with pytest.raises(UsageError, match="max_cells"):
        grid_for(zara_tracks, ExtractConfig(resolution_m=0.01, max_cells=1000), None)
    grid = grid_for(zara_tracks, ExtractConfig(), None)
    with pytest.raises(UsageError, match="max_output_mb"):
        compute_field(zara_tracks, grid, ExtractConfig(max_output_mb=0.001))


def test_empty_table_gives_an_empty_field(zara_tracks: Tracks) -> None:
    empty = _subset(zara_tracks, np.zeros(len(zara_tracks.table), dtype=bool))
    grid = grid_for(zara_tracks, ExtractConfig(), None)
    f = compute_field(empty, grid, ExtractConfig())
    assert len(f.times) == 0
    g = compute_field(empty, grid, ExtractConfig(), times=np.array([1.0, 2.0]))
    assert g.u.shape == (2, grid.ny, grid.nx) and not g.known.any()
