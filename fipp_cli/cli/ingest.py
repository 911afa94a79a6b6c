"""``fipp ingest RECORDING -o SESSION``."""

from __future__ import annotations

import click

from ..config import replace_path
from ..ingest.ingest import ingest
from .common import config_option, dt_option, echo_json, format_option, json_option, load, progress_bar


@click.command("ingest")
@click.argument("recording", type=click.Path())
@click.option("-o", "--output", "out", type=click.Path(file_okay=False), required=True, help="Session folder to write.")
@click.option("--tracks-topic", default=None, help="People-track topic (default: auto-detected by type).")
@click.option("--cloud-topic", default=None, help="PointCloud2 topic (default: auto-detected).")
@click.option("--fixed-frame", default=None, help="Frame to place tracks in (default: root of the tf tree).")
@format_option
@dt_option
@click.option("--time-source", type=click.Choice(["header", "log"]), default=None, help="Message time: header.stamp (default) or the log time.")
@config_option
@json_option
def command(recording: str, out: str, tracks_topic: str | None, cloud_topic: str | None, fixed_frame: str | None,
            fmt: str | None, dt: float | None, time_source: str | None, config_path: str | None, as_json: bool) -> None:
    """Read RECORDING into the session folder OUT.

    Writes tracks.parquet (people in the fixed frame, with velocities), and, when the
    recording has point clouds, poses.parquet (sensor pose per cloud) and
    visibility.npz (observed cells per frame, static obstacles), plus session.json
    with what was read and the effective configuration. Clouds are streamed, never
    stored. A missing transform is an error, never an identity.
    """
    cfg = load(config_path)
    for key, val in (("tracks_topic", tracks_topic), ("cloud_topic", cloud_topic), ("fixed_frame", fixed_frame),
                     ("dt_s", dt), ("time_source", time_source)):
        if val is not None:
            cfg = replace_path(cfg, f"ingest.{key}", val)
    with progress_bar("ingest", enabled=not as_json) as bar:
        res = ingest(recording, out, cfg, fmt, bar)
    info = res.info
    summary = {
        "session": str(res.session.path),
        "format": info["source"]["format"],
        "fixed_frame": info["fixed_frame"],
        "duration_s": info["time"]["duration_s"],
        "tracks_topic": info["tracks"]["topic"],
        "people": info["tracks"]["people"],
        "rows": info["tracks"]["rows"],
        "velocity_source": info["tracks"]["velocity_source"],
        "cloud_topic": (info["cloud"] or {}).get("topic"),
        "cloud_frames": (info["cloud"] or {}).get("frames", 0),
    }
    if as_json:
        echo_json(summary)
        return
    click.echo(f"session  {summary['session']}")
    click.echo(f"tracks   {summary['people']} people, {summary['rows']} positions in '{summary['fixed_frame']}' "
               f"from {summary['tracks_topic'] or 'table'} (velocities: {summary['velocity_source']})")
    if summary["cloud_topic"]:
        click.echo(f"clouds   {summary['cloud_frames']} frames from {summary['cloud_topic']} -> visibility.npz")
    else:
        click.echo("clouds   none (no visibility map; later stages use the tracks' extent)")
