"""``fipp info RECORDING``."""

from __future__ import annotations

import click

from ..ingest.info import recording_info
from .common import OptionTable, config_option, configure, dt_option, echo_json, format_option, json_option, processing
from .render import info_lines

#: option -> setting
SETTINGS: OptionTable = {"dt": "ingest.dt_s", "tracker": "ingest.tracker", "tracks_topic": "ingest.tracks_topic"}


@click.command("info")
@click.argument("recording", type=click.Path())
@format_option
@dt_option
@click.option("--tracker", type=click.Choice(["auto", "topic", "clouds", "scan"]), default=None,
              help="Which source of people to report on (default auto; see fipp ingest --help).")
@click.option("--tracks-topic", default=None,
              help="The people topic to report on (as fipp ingest --tracks-topic; default: auto-detected).")
@config_option
@json_option
def command(recording: str, fmt: str | None, dt: float | None, tracker: str | None, tracks_topic: str | None,
            config_path: str | None, as_json: bool) -> None:
    """Show what RECORDING holds and which topics fipp would use.

    RECORDING is a ROS1 .bag, a ROS2 bag folder or .db3, a .mcap (ros1 or ros2
    encoded), or a trajectory table (ETH/UCY, HERMES, THOR, generic CSV).
    Prints the container format, storage, time span, every topic with its type,
    message count, rate and the frame_id of its first message; every people topic
    (tracks, detections fipp would track, or a type it refuses) with the one it would
    use; and which topics would be read as people and as point clouds, and why.
    """
    cfg = configure(config_path, SETTINGS, locals())
    processing(recording)
    info = recording_info(recording, cfg, fmt)
    if as_json:
        echo_json(info)
        return
    for line in info_lines(info):
        click.echo(line)
