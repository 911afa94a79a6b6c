"""``fipp ingest RECORDING -o SESSION``."""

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
from .render import ingest_lines

#: ``--person-class`` (repeated): shared with ``fipp run``
person_class_option = click.option(
    "--person-class", "person_class", multiple=True, metavar="LABEL",
    help=f"A class label that is a person (repeat for several; case-insensitive; replaces the default "
         f"{default('ingest.person_classes')}). Entries of a labelled people topic (Detection3DArray, Autoware "
         "objects, ...) with another label are dropped. Numeric ids differ by detector: name yours (e.g. "
         "--person-class 0).")

#: option -> setting
SETTINGS: OptionTable = {
    "tracker": "ingest.tracker",
    "scan_topic": "ingest.scan_topic",
    "tracks_topic": "ingest.tracks_topic",
    "cloud_topic": "ingest.cloud_topic",
    "fixed_frame": "ingest.fixed_frame",
    "dt": "ingest.dt_s",
    "time_source": "ingest.time_source",
    "salvage": ("ingest.salvage", lambda v: True if v else None),
    "detector_model": ("detect.model_path", model_path),
    "person_class": ("ingest.person_classes", tuple),
}


@click.command("ingest")
@click.argument("recording", type=click.Path())
@click.option("-o", "--output", "out", type=OutputPath("folder"), required=True, help="Session folder to write.")
@click.option("--tracker", type=click.Choice(["auto", "topic", "clouds", "scan"]), default=None,
              help="Where people come from: auto (default) = the recorded track topic when there is one (a "
                   "simulator's ground truth aside), else people detected and tracked in the point-cloud topic, "
                   "else in a LaserScan topic; topic, clouds or scan force one. docs/detection.md.")
@click.option("--tracks-topic", default=None,
              help="People topic: tracks, or 3D detections that fipp then tracks (default: auto-detected by type, "
                   "tracks before detections, ground truth last; docs/ingest.md).")
@click.option("--scan-topic", default=None, help="LaserScan topic for --tracker scan (default: auto-detected).")
@click.option("--cloud-topic", default=None,
              help="Point-cloud topic: PointCloud2, PointCloud or Livox CustomMsg (default: auto-detected).")
@click.option("--fixed-frame", default=None, help="Frame to place tracks in (default: root of the tf tree).")
@person_class_option
@detector_model_option
@format_option
@dt_option
@click.option("--time-source", type=click.Choice(["header", "log"]), default=None,
              help="Message time: header.stamp (default) or the log time.")
@click.option("--salvage", is_flag=True, default=False,
              help="Read a cut recording (power lost while recording) up to the damage: every complete message, "
                   "damaged MCAP chunks skipped; a warning says what was recovered (recorded in session.json).")
@config_option
@json_option
def command(recording: str, out: str, tracker: str | None, tracks_topic: str | None, scan_topic: str | None,
            cloud_topic: str | None, fixed_frame: str | None, person_class: tuple[str, ...], detector_model: str | None,
            fmt: str | None, dt: float | None, time_source: str | None, salvage: bool, config_path: str | None,
            as_json: bool) -> None:
    """Read RECORDING into the session folder OUT.

    Writes tracks.parquet (people in the fixed frame, with velocities), and, when the
    recording has point clouds, poses.parquet (sensor pose per cloud) and
    visibility.npz (observed cells per frame, static obstacles), plus session.json
    with what was read and the effective configuration. Clouds are streamed, never
    stored. A missing transform is an error, never an identity.

    Without tracker output (or with --tracker clouds|scan), people are detected in every
    scan (ground and static background removed, clusters classified) and tracked
    offline (Kalman filter, global assignment, backward smoothing, re-linking across
    short occlusions); the detections go to detections.parquet. `fipp score` rates the
    tracks against ground truth.
    """
    from ..pipeline import run_stages

    cfg = configure(config_path, SETTINGS, locals())
    processing(recording)
    res = run_stages(recording, cfg, until="ingest", out=out, fmt=fmt, force={"ingest"},
                     bars=stage_bars(not as_json))
    info = res.session.info
    summary = {
        "session": str(res.session.path),
        "format": info.source.format,
        "fixed_frame": info.fixed_frame,
        "duration_s": info.time.duration_s,
        "tracks_topic": info.tracks.topic,
        "people": info.tracks.people,
        "rows": info.tracks.rows,
        "velocity_source": info.tracks.velocity_source,
        "cloud_topic": info.cloud.topic if info.cloud else None,
        "cloud_frames": info.cloud.frames if info.cloud else 0,
        "tracker": "topic" if info.detection is None else info.detection.get("kind"),
        "tracked_by": "fipp" if info.detection is not None else "recording",
        "tracks_why": info.tracks.why,
        "detection": info.detection,
        "smoothing": info.smoothing,
    }
    if as_json:
        echo_json(summary)
        return
    for line in ingest_lines(summary):
        click.echo(line)
