"""``fipp score SESSION|RECORDING``: how good are the tracks? CLEAR-MOT and identity scores against truth."""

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
from .render import score_lines

#: option -> setting
SETTINGS: OptionTable = {
    "gate": "detect.score_gate_m",
    "tracker": "ingest.tracker",
    "dt": "ingest.dt_s",
}


@click.command("score")
@click.argument("target", metavar="SESSION|RECORDING", type=click.Path())
@click.option("-o", "--output", "out", type=OutputPath("folder"), default=None,
              help="Session folder to ingest a RECORDING into (default ./<name>.fipp); not for a session.")
@click.option("--truth", "truth_csv", type=click.Path(dir_okay=False), default=None, metavar="FILE.csv",
              help="Truth table t,id,x,y (s on the recording's clock, m in the session's fixed frame); default: "
                   "the recording's ground-truth track topic (e.g. fipp simulate's /fipp/ground_truth).")
@click.option("--truth-topic", default=None, help="The ground-truth track topic to read (default: auto).")
@click.option("--gate", type=float, default=None, metavar="M",
              help="A track and a truth position farther apart never match "
                   f"(default {default('detect.score_gate_m')} m).")
@click.option("--tracker", type=click.Choice(["auto", "topic", "clouds", "scan"]), default=None,
              help="Where a RECORDING's people come from when it is ingested (see fipp ingest --help).")
@format_option
@dt_option
@config_option
@json_option
def command(target: str, out: str | None, truth_csv: str | None, truth_topic: str | None, gate: float | None,
            tracker: str | None, fmt: str | None, dt: float | None, config_path: str | None, as_json: bool) -> None:
    """Score SESSION's tracks against ground truth: MOTA, MOTP, IDF1, ID switches, false
    positives and misses (CLEAR-MOT and identity metrics, computed with motmetrics).

    Frames are matched by stamp; in each, tracks and truth are paired by the Hungarian
    method on distance, never farther than --gate. Only truth within the detector's range
    of the sensor (detect.cloud.max_range_m) counts. Writes SESSION/track_scores.json; the
    report shows it. Exit 2 when there is no truth. See docs/detection.md.

    \b
    Examples:
      fipp score sample_data/raw_lidar.mcap -o raw
      fipp score SESSION --truth people.csv --gate 0.3 --json
    """
    from ..detect.stage import ScoreRequest
    from ..pipeline import run_stages

    cfg = configure(config_path, SETTINGS, locals())
    processing(target)
    request = ScoreRequest.make(truth_csv, truth_topic, required=True)
    res = run_stages(target, cfg, until="score", out=out, fmt=fmt, force={"score"}, params={"score": request},
                     bars=stage_bars(not as_json))
    summary = {"session": str(res.session.path), **res.summary_of("score")}
    if as_json:
        echo_json(summary)
        return
    for line in score_lines(summary):
        click.echo(line)
