"""``fipp extract SESSION|RECORDING``: the crowd flow field of a session."""

from __future__ import annotations

import click

from .common import (
    OptionTable,
    OutputPath,
    config_option,
    configure,
    default,
    dt_option,
    echo_json,
    format_option,
    json_option,
    processing,
    stage_bars,
)
from .render import extract_lines

#: option -> setting
SETTINGS: OptionTable = {
    "model": "extract.model",
    "resolution": "extract.resolution_m",
    "radius": "extract.radius_m",
    "dt": "ingest.dt_s",
}


@click.command("extract")
@click.argument("target", metavar="SESSION|RECORDING", type=click.Path())
@click.option("-o", "--output", "out", type=OutputPath("folder"), default=None,
              help="Session folder to ingest a RECORDING into (default ./<name>.fipp); not for a session.")
@click.option("--model", type=click.Choice(["paper", "langevin", "kernel"]), default=None,
              help="langevin: calibrated Active-Langevin field in m/s; paper: the equation as printed; kernel: "
                   f"smoothed pedestrian velocities (the baseline). Default {default('extract.model')}.")
@click.option("--resolution", type=float, default=None,
              help=f"Grid cell size in metres (default {default('extract.resolution_m')}).")
@click.option("--radius", type=float, default=None,
              help=f"Radius of influence h in metres (default {default('extract.radius_m')}).")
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
    from ..flow.stage import ExtractRequest
    from ..pipeline import run_stages

    cfg = configure(config_path, SETTINGS, locals())
    processing(target)
    res = run_stages(target, cfg, until="extract", out=out, fmt=fmt, force={"extract"},
                     params={"extract": ExtractRequest(figures)}, bars=stage_bars(not as_json))
    summary = {
        "session": str(res.session.path),
        "output": str(res.session.file(res.outputs["extract"].outputs[0])),
        **{k: v for k, v in res.summary_of("extract").items() if k not in ("output", "config")},
        "figures": [str(res.session.file(n)) for n in res.outputs["extract"].outputs[1:]],
        "timings_s": {s.name: round(s.seconds, 3) for s in res.stages},
    }
    if as_json:
        echo_json(summary)
        return
    for line in extract_lines(summary):
        click.echo(line)
