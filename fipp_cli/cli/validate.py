"""``fipp validate SESSION|RECORDING``: move pedestrians through the flow field and compare."""

from __future__ import annotations

import click

from ..errors import CheckFailedError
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
from .render import validate_lines

#: option -> setting
SETTINGS: OptionTable = {
    "threshold": "validate.threshold_m",
    "model": "extract.model",
    "loo_tracks": "validate.loo_max_tracks",
    "dt": "ingest.dt_s",
    "horizons": ("validate.horizons_s", list),
    "time_sampling": "validate.time_sampling",
}


@click.command("validate")
@click.argument("target", metavar="SESSION|RECORDING", type=click.Path())
@click.option("-o", "--output", "out", type=OutputPath("folder"), default=None,
              help="Session folder to ingest a RECORDING into (default ./<name>.fipp); not for a session.")
@click.option("--threshold", type=float, default=None, metavar="M",
              help="Pass when the mean reconstruction error is at most M metres "
                   f"(default {default('validate.threshold_m')}, the paper's).")
@click.option("--protocol", type=click.Choice(["reconstruction", "loo", "forecast", "all"]), default="all",
              show_default=True,
              help="Which protocols to run besides the paper's reconstruction (always run: it is the check).")
@click.option("--horizon", "horizons", type=float, multiple=True, metavar="S",
              help=f"Forecast horizon in seconds; repeat for several (default {default('validate.horizons_s')}).")
@click.option("--model", type=click.Choice(["paper", "langevin", "kernel"]), default=None,
              help=f"Flow model to validate (default extract.model, {default('extract.model')}); the field is "
                   "recomputed if needed.")
@click.option("--loo-tracks", type=click.IntRange(min=1), default=None, metavar="N",
              help="Leave-one-out on at most N tracks, evenly spread (default: every track).")
@click.option("--time-sampling", type=click.Choice(["tracks", "advect", "linear", "hold"]), default=None,
              help="The field between two frames: tracks = the people move and the model is evaluated where "
                   "they are; advect = the frames interpolated along the motion; linear = at fixed cells; hold = "
                   f"the earlier frame (default {default('validate.time_sampling')}; docs/validation.md).")
@click.option("--cliff", "cliff_path", type=click.Path(dir_okay=False), default=None,
              help="A CLiFF-map CSV (e.g. thor1_cliff.csv) to compare directions with, per cell.")
@format_option
@dt_option
@click.option("--figures/--no-figures", default=True, show_default=True,
              help="Write validation_*.png into the session.")
@config_option
@json_option
def command(target: str, out: str | None, threshold: float | None, protocol: str, horizons: tuple[float, ...],
            model: str | None, loo_tracks: int | None, time_sampling: str | None, cliff_path: str | None,
            fmt: str | None, dt: float | None, figures: bool, config_path: str | None, as_json: bool) -> None:
    """Check SESSION's flow field against its tracks (RECORDING: ingested and extracted first).

    \b
    reconstruction  the paper's check, in-sample: every track of at least
                    validate.min_duration_s starts at its first tracked position and is
                    moved (RK4 by default) through the time-dependent field; its error is the mean
                    distance to the tracked positions at the same stamps. Passes when the
                    mean over tracks is at most --threshold (exit 0; else exit 1).
    loo             the same through a field built without that pedestrian.
    forecast        from origins t0, a field built only from observations up to t0
                    predicts each pedestrian's next S seconds; compared on the same cases
                    with the constant-velocity model (CVM), a blend of the own velocity
                    and the flow, and standing still. ADE and FDE per horizon.

    Writes SESSION/validation.parquet (one row per track and protocol, per forecast
    case), a summary with the effective configuration into session.json, and figures
    (validation_paths.png: tracked blue, predicted red over the field; _errors, _horizon,
    _cliff). Exit codes: 0 pass, 1 fail, 2 bad input. See docs/validation.md.

    Example: fipp validate crowds_zara01.txt --dt 0.4 -o zara --model kernel --horizon 4.8 --json
    """
    from ..pipeline import run_stages
    from ..validate.stage import ValidateRequest

    cfg = configure(config_path, SETTINGS, locals())
    processing(target)
    protocols = ("reconstruction", "loo", "forecast") if protocol == "all" else (protocol,)
    request = ValidateRequest.make(protocols, cliff_path, figures)
    res = run_stages(target, cfg, until="validate", out=out, fmt=fmt, force={"validate"},
                     params={"validate": request}, bars=stage_bars(not as_json))
    summary = {"session": str(res.session.path), **res.summary_of("validate")}
    if as_json:
        echo_json(summary)
    else:
        for line in validate_lines(summary):
            click.echo(line)
    if summary["passed"] is False:
        raise CheckFailedError(
            f"mean reconstruction error {summary['mean_error_m']:.3f} m exceeds the threshold "
            f"{summary['threshold_m']:g} m", res.session.path,
        )
