"""``fipp score SESSION|RECORDING``: how good are the tracks? CLEAR-MOT and identity scores against truth."""

from __future__ import annotations

import click

from .common import (
    OptionTable,
    OutputPath,
    config_option,
    configure,
    default,
    detector_model_option,
    dt_option,
    echo_json,
    format_option,
    json_option,
    model_path,
    processing,
    stage_bars,
)
from .render import score_lines

#: option -> setting
SETTINGS: OptionTable = {
    "gate": "detect.score_gate_m",
    "tracker": "ingest.tracker",
    "dt": "ingest.dt_s",
    "detector_model": ("detect.model_path", model_path),
}


@click.command("score")
@click.argument("target", metavar="SESSION|RECORDING", type=click.Path())
@click.option("-o", "--output", "out", type=OutputPath("folder"), default=None,
              help="Session folder to ingest a RECORDING into (default ./<name>.fipp); not for a session.")
@click.option("--truth", "truth", type=click.Path(), default=None, metavar="FILE.csv|RECORDING",
              help="Truth: a table t,id,x,y of people or t,x,y of legs (s on the recording's clock, m in the "
                   "session's fixed frame), or a recording (ROS1 bag, ROS2 bag folder, MCAP) with a ground-truth "
                   "track topic or a geometry_msgs/PoseArray topic of labelled legs (leg_tracker's); default: the "
                   "recording's ground-truth track topic (e.g. fipp simulate's /fipp/ground_truth).")
@click.option("--truth-topic", default=None,
              help="The ground-truth track topic or PoseArray label topic to read (default: auto).")
@click.option("--gate", type=float, default=None, metavar="M",
              help="A track and a truth position farther apart never match "
                   f"(default {default('detect.score_gate_m')} m).")
@click.option("--tracker", type=click.Choice(["auto", "topic", "clouds", "scan"]), default=None,
              help="Where a RECORDING's people come from when it is ingested (see fipp ingest --help).")
@detector_model_option
@format_option
@dt_option
@config_option
@json_option
def command(target: str, out: str | None, truth: str | None, truth_topic: str | None, gate: float | None,
            tracker: str | None, detector_model: str | None, fmt: str | None, dt: float | None,
            config_path: str | None, as_json: bool) -> None:
    """Score SESSION's tracks against ground truth: MOTA, MOTP, IDF1, ID switches, false
    positives and misses (CLEAR-MOT and identity metrics, computed with motmetrics).

    Frames are matched by stamp; in each, tracks and truth are paired by the Hungarian
    method on distance, never farther than --gate. Only truth within the detector's range
    of the sensor (detect.cloud.max_range_m) counts. Leg labels (a PoseArray topic, a CSV
    t,x,y) are paired into people and scored only at the labelled scans. Writes
    SESSION/track_scores.json; the report shows it. Exit 2 when there is no truth. See
    docs/detection.md.

    \b
    Examples:
      fipp score sample_data/raw_lidar.mcap -o raw
      fipp score SESSION --truth people.csv --gate 0.3 --json
      fipp score SESSION --truth positive_2_extracted.bag --truth-topic /leg_cluster_positions
    """
    from ..detect.stage import ScoreRequest
    from ..pipeline import run_stages

    cfg = configure(config_path, SETTINGS, locals())
    processing(target)
    request = ScoreRequest.make(truth, truth_topic, required=True)
    res = run_stages(target, cfg, until="score", out=out, fmt=fmt, force={"score"}, params={"score": request},
                     bars=stage_bars(not as_json))
    summary = {"session": str(res.session.path), **res.summary_of("score")}
    if as_json:
        echo_json(summary)
        return
    for line in score_lines(summary):
        click.echo(line)
