"""``fipp validate SESSION|RECORDING``: move pedestrians through the flow field and compare."""

from __future__ import annotations

import time
from pathlib import Path

import click

from ..config import replace_path
from ..errors import CheckFailedError
from .common import config_option, dt_option, echo_json, format_option, json_option, load, progress_bar


def _fmt(v: float | None, unit: str = " m") -> str:
    return "n/a" if v is None else f"{v:.3f}{unit}"


@click.command("validate")
@click.argument("target", metavar="SESSION|RECORDING", type=click.Path())
@click.option("-o", "--output", "out", type=click.Path(file_okay=False), default=None,
              help="Session folder to ingest a RECORDING into (default: beside it).")
@click.option("--threshold", type=float, default=None, metavar="M",
              help="Pass when the mean reconstruction error is at most M metres (default 0.20, the paper's).")
@click.option("--protocol", type=click.Choice(["reconstruction", "loo", "forecast", "all"]), default="all",
              show_default=True,
              help="Which protocols to run besides the paper's reconstruction (always run: it is the check).")
@click.option("--horizon", "horizons", type=float, multiple=True, metavar="S",
              help="Forecast horizon in seconds; repeat for several (default 4.8 and 20).")
@click.option("--model", type=click.Choice(["paper", "langevin", "kernel"]), default=None,
              help="Flow model to validate (default: extract.model, langevin); the field is recomputed if needed.")
@click.option("--loo-tracks", type=int, default=None, metavar="N",
              help="Leave-one-out on at most N tracks, evenly spread (default: every track).")
@click.option("--cliff", "cliff_path", type=click.Path(dir_okay=False), default=None,
              help="A CLiFF-map CSV (e.g. thor1_cliff.csv) to compare directions with, per cell.")
@format_option
@dt_option
@click.option("--figures/--no-figures", default=True, show_default=True,
              help="Write validation_*.png into the session.")
@config_option
@json_option
def command(target: str, out: str | None, threshold: float | None, protocol: str, horizons: tuple[float, ...],
            model: str | None, loo_tracks: int | None, cliff_path: str | None, fmt: str | None, dt: float | None,
            figures: bool, config_path: str | None, as_json: bool) -> None:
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
    from ..pipeline import ensure_flow, open_or_ingest
    from ..report.figures.validate import validation_figures
    from ..validate import cliff_for, cliff_reference, validate_session, write_validation

    cfg = load(config_path)
    for key, val in (("validate.threshold_m", threshold), ("extract.model", model),
                     ("validate.loo_max_tracks", loo_tracks), ("ingest.dt_s", dt),
                     ("validate.horizons_s", list(horizons) if horizons else None)):
        if val is not None:
            cfg = replace_path(cfg, key, val)
    protocols = ("reconstruction", "loo", "forecast") if protocol == "all" else (protocol,)
    t0 = time.perf_counter()
    with progress_bar("ingest", enabled=not as_json) as bar:
        session = open_or_ingest(target, out, cfg, fmt, bar)
    with progress_bar("extract", enabled=not as_json) as bar:
        field = ensure_flow(session, cfg, bar)
    with progress_bar("validate", enabled=not as_json) as bar:
        result = validate_session(session, field, cfg, protocols, bar)
    cliff = cliff_for(field, cliff_path, cfg) if cliff_path else None
    cliff_ref = cliff_reference(session.read_tracks(), cliff_path, cfg) if cliff_path else None
    fig_paths: list[Path] = []
    if figures:
        fig_paths = validation_figures(result, field, session.path, cliff, cfg.validate.figure_tracks)
    summary = write_validation(session, result, cliff, fig_paths if figures else None, time.perf_counter() - t0,
                               cliff_ref)
    summary = {"session": str(session.path), **summary}
    if as_json:
        echo_json(summary)
    else:
        r = summary
        verdict = {True: "PASS", False: "FAIL", None: "n/a"}[r["passed"]]
        click.echo(f"session         {session.path} (model {r['model']})")
        click.echo(f"reconstruction  {r['tracks']} tracks: mean {_fmt(r['mean_error_m'])}, median "
                   f"{_fmt(r['median_error_m'])}, p90 {_fmt(r['p90_error_m'])}  "
                   f"[{verdict} at {r['threshold_m']:g} m]")
        if r["loo_tracks"] is not None:
            click.echo(f"leave-one-out   {r['loo_tracks']} tracks: mean {_fmt(r['loo_mean_error_m'])}, median "
                       f"{_fmt(r['loo_median_error_m'])}, p90 {_fmt(r['loo_p90_error_m'])}")
        for h, s in r["forecast"].items():
            click.echo(f"forecast {h:>5} s {s['cases']} cases: ADE flow {_fmt(s['flow_ade_m'])}, CVM "
                       f"{_fmt(s['cvm_ade_m'])}, blend {_fmt(s['blend_ade_m'])}, static {_fmt(s['static_ade_m'])}; FDE flow "
                       f"{_fmt(s['flow_fde_m'])}, CVM {_fmt(s['cvm_fde_m'])}, blend {_fmt(s['blend_fde_m'])}")
        if cliff is not None:
            c = summary["cliff"]
            click.echo(f"CLiFF-map       {c['cells_compared']} of {c['cliff_cells']} cells: mean angle "
                       f"{_fmt(c.get('mean_angle_deg'), ' deg')}, median {_fmt(c.get('median_angle_deg'), ' deg')} "
                       f"(nearest component: mean {_fmt(c.get('nearest_component_mean_deg'), ' deg')}); the tracks "
                       f"themselves: mean {_fmt(summary['cliff_tracks_reference'].get('mean_angle_deg'), ' deg')}")
        if fig_paths:
            click.echo(f"figures         {', '.join(p.name for p in fig_paths)}")
        click.echo(f"output          {session.file(r['output'])}")
    if summary["passed"] is False:
        raise CheckFailedError(
            f"mean reconstruction error {summary['mean_error_m']:.3f} m exceeds the threshold "
            f"{summary['threshold_m']:g} m", session.path,
        )
