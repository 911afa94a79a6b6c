"""``fipp info RECORDING``."""

from __future__ import annotations

import click

from ..ingest.info import recording_info
from .common import OptionTable, config_option, configure, dt_option, echo_json, format_option, json_option, processing

#: option -> setting
SETTINGS: OptionTable = {"dt": "ingest.dt_s", "tracker": "ingest.tracker"}


@click.command("info")
@click.argument("recording", type=click.Path())
@format_option
@dt_option
@click.option("--tracker", type=click.Choice(["auto", "topic", "clouds", "scan"]), default=None,
              help="Which source of people to report on (default auto; see fipp ingest --help).")
@config_option
@json_option
def command(recording: str, fmt: str | None, dt: float | None, tracker: str | None, config_path: str | None,
            as_json: bool) -> None:
    """Show what RECORDING holds and which topics fipp would use.

    RECORDING is a ROS1 .bag, a ROS2 bag folder or .db3, a .mcap (ros1 or ros2
    encoded), or a trajectory table (ETH/UCY, HERMES, THOR, generic CSV).
    Prints the container format, storage, time span, every topic with its type,
    message count, rate and the frame_id of its first message, and which topics
    would be read as people tracks and as point clouds, and why.
    """
    cfg = configure(config_path, SETTINGS, locals())
    processing(recording)
    info = recording_info(recording, cfg, fmt)
    if as_json:
        echo_json(info)
        return
    click.echo(f"{info['path']}")
    click.echo(f"  format    {info['format']} (storage {info['storage']}, encoding {info['encoding']})")
    span = f"{info['duration_s']:.3f} s"
    if "start_utc" in info:
        span += f"  ({info['start_utc']} .. {info['end_utc']})"
    click.echo(f"  duration  {span}")
    if info["topics"]:
        w = max(len(t["name"]) for t in info["topics"])
        wt = max(len(t["type"]) for t in info["topics"])
        click.echo(f"  {'topic'.ljust(w)}  {'type'.ljust(wt)}  {'count':>7}  {'rate':>8}  frame_id")
        for t in info["topics"]:
            rate = f"{t['rate_hz']:.2f} Hz" if t["rate_hz"] else "-"
            click.echo(
                f"  {t['name'].ljust(w)}  {t['type'].ljust(wt)}  {t['count']:>7}  {rate:>8}  {t['frame_id'] or '-'}"
            )
    else:
        click.echo(
            f"  rows      {info['rows']} positions of {info['people']} people in {info['frames']} frames "
            f"(velocities: {info['velocity_source']})"
        )
    click.echo(f"  people    {info['tracker']}: {info['people_topic'] or '-'}  ({info['tracker_why']})")
    click.echo(f"  tracks    {info['tracks_topic'] or '-'}  ({info['tracks_why']})")
    click.echo(f"  clouds    {info['cloud_topic'] or '-'}  ({info['cloud_why']})")
