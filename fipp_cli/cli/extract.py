"""``fipp extract SESSION|RECORDING``: the crowd flow field of a session."""

from __future__ import annotations

import time
from pathlib import Path

import click

from ..config import replace_path
from ..config.extract import ExtractConfig
from ..flow.extract import FLOW_FILE, extract, write_flow
from .common import config_option, dt_option, echo_json, format_option, json_option, load, progress_bar

_D = ExtractConfig()


@click.command("extract")
@click.argument("target", metavar="SESSION|RECORDING", type=click.Path())
@click.option("-o", "--output", "out", type=click.Path(file_okay=False), default=None,
              help="Session folder to ingest a RECORDING into (default: beside it).")
@click.option("--model", type=click.Choice(["paper", "langevin", "kernel"]), default=None,
              help="langevin: calibrated Active-Langevin field in m/s (default); paper: the equation as "
                   "printed; kernel: smoothed pedestrian velocities (the baseline).")
@click.option("--resolution", type=float, default=None, help=f"Grid cell size in metres (default {_D.resolution_m}).")
@click.option("--radius", type=float, default=None, help=f"Radius of influence h in metres (default {_D.radius_m}).")
@format_option
@dt_option
@click.option("--figures/--no-figures", default=True, show_default=True,
              help="Write flow_frame.png and flow_mean.png into the session.")
@config_option
@json_option
def command(target: str, out: str | None, model: str | None, resolution: float | None, radius: float | None,
            fmt: str | None, dt: float | None, figures: bool, config_path: str | None, as_json: bool) -> None:
    """Extract the per-frame crowd flow field of SESSION (or of RECORDING, ingested first).

    Lays a grid over the area the sensor has seen (or, for a table, the tracks' extent
    plus a margin), maps each tracked pedestrian to its cell and applies the flow model
    at every cell and frame. Cells out of view keep their last estimate for
    extract.memory_s. Writes SESSION/flow.npz (float32, compressed, plain numpy: u, v,
    known, times, grid geometry, model, effective configuration) and records the stage
    in session.json. Model choices and their measurements: docs/flow-model.md.

    \b
    Examples:
      fipp extract SESSION
      fipp extract crowds_zara01.txt --dt 0.4 -o zara --model paper --json
    """
    from ..pipeline import open_or_ingest

    cfg = load(config_path)
    for key, val in (("extract.model", model), ("extract.resolution_m", resolution),
                     ("extract.radius_m", radius), ("ingest.dt_s", dt)):
        if val is not None:
            cfg = replace_path(cfg, key, val)
    t0 = time.perf_counter()
    with progress_bar("ingest", enabled=not as_json) as bar:
        session = open_or_ingest(target, out, cfg, fmt, bar)
    t1 = time.perf_counter()
    with progress_bar("extract", enabled=not as_json) as bar:
        field = extract(session, cfg, bar)
    t2 = time.perf_counter()
    write_flow(session, field)
    fig_paths: list[Path] = []
    if figures:
        from ..report.figures.field import field_figures

        fig_paths = field_figures(field, session.path)
    t3 = time.perf_counter()
    g = field.grid
    summary = {
        "session": str(session.path),
        "output": str(session.file(FLOW_FILE)),
        "model": field.model,
        "frames": int(len(field.times)),
        "grid_shape": [g.ny, g.nx],
        "resolution_m": g.resolution,
        "radius_m": cfg.extract.radius_m,
        "known_share": round(float(field.known.mean()), 4) if field.known.size else 0.0,
        "figures": [str(p) for p in fig_paths],
        "timings_s": {"ingest": round(t1 - t0, 3), "extract": round(t2 - t1, 3), "write": round(t3 - t2, 3)},
    }
    if as_json:
        echo_json(summary)
        return
    click.echo(f"flow     {summary['output']}")
    click.echo(f"model    {field.model}, {summary['frames']} frames on a {g.ny} x {g.nx} grid of {g.resolution} m "
               f"(h = {cfg.extract.radius_m} m)")
    if fig_paths:
        click.echo(f"figures  {', '.join(p.name for p in fig_paths)}")
    click.echo(f"time     {t2 - t1:.2f} s extract, {t3 - t2:.2f} s write")
