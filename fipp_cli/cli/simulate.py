"""``fipp simulate -o OUT --scenario ...``."""

from __future__ import annotations

from typing import Any

import click

from ..config import replace_path
from ..config.simulate import SCENARIOS
from ..errors import UsageError
from ..recordings.tables import TABLE_FORMATS
from ..recordings.writers import CONTAINER_FORMATS
from .common import (
    OptionTable,
    OutputPath,
    config_option,
    configure,
    default,
    echo_json,
    json_option,
    processing,
    progress_bar,
)

#: option -> setting
SETTINGS: OptionTable = {
    "raw": ("simulate.tracker.output", lambda flag: False if flag else None),
    "scenario": "simulate.scenario",
    "duration": "simulate.duration_s",
    "rate": "simulate.rate_hz",
    "seed": "simulate.seed",
    "fmt": "simulate.format",
    "pedestrians": "simulate.crowd.pedestrians",
    "clutter": "simulate.clutter.count",
    "robot": "simulate.robot.motion",
    "lidar": "simulate.lidar.model",
    "cloud_rate": "simulate.lidar.cloud_rate_hz",
    "azimuth_step": "simulate.lidar.azimuth_step_deg",
    "max_range": "simulate.lidar.max_range_m",
    "tracks_frame": "simulate.tracker.frame",
    "trajectories": "simulate.replay.trajectories",
    "table_format": "simulate.replay.table_format",
    "dt": "simulate.replay.dt_s",
    "start": "simulate.replay.start_s",
}


@click.command("simulate")
@click.option("-o", "--output", "output", required=True, type=OutputPath("new"),
              help="Recording to write: a .bag file, a ROS2 bag folder, or a .mcap file. Must not exist.")
@click.option("--scenario", type=click.Choice(SCENARIOS), default=None,
              help="Crowd layout (default single-flow). replay needs --trajectories and --table-format.")
@click.option("--trajectories", type=click.Path(dir_okay=False), default=None,
              help="replay: trajectory table to move the pedestrians along (ETH/UCY, HERMES, THOR, CSV).")
@click.option(
    "--table-format", type=click.Choice(TABLE_FORMATS), default=None, help="replay: format of --trajectories."
)
@click.option(
    "--dt",
    type=float,
    default=None,
    help="replay: seconds between consecutive frame numbers of the table (needed for ETH/UCY, e.g. 0.4).",
)
@click.option(
    "--start",
    type=float,
    default=None,
    help=f"replay: seconds after the table's first time to start at (default {default('simulate.replay.start_s')}).",
)
@click.option(
    "--duration", type=float, default=None, help=f"Seconds to simulate (default {default('simulate.duration_s')})."
)
@click.option(
    "--rate",
    type=float,
    default=None,
    help=f"Frames per second: LiDAR revolutions, tf, tracks, ground truth (default {default('simulate.rate_hz')}).",
)
@click.option(
    "--cloud-rate",
    type=float,
    default=None,
    help="Point clouds written per second (default: every frame). The tracker still sees every frame.",
)
@click.option(
    "--pedestrians",
    type=int,
    default=None,
    help=f"Generated scenarios: people in the area at any time (default {default('simulate.crowd.pedestrians')}).",
)
@click.option(
    "--clutter",
    type=int,
    default=None,
    help="Generated scenarios: static objects of person size (poles, bins, tables, bushes, parked bicycles) "
    f"raycast like the walls, never in the ground truth (default {default('simulate.clutter.count')}).",
)
@click.option(
    "--seed",
    type=int,
    default=None,
    help=f"Random seed; the same seed and settings give the same recording (default {default('simulate.seed')}).",
)
@click.option(
    "--lidar",
    type=click.Choice(["vlp16", "none"]),
    default=None,
    help="vlp16: 16 rings over -15..+15 deg; none: no clouds, tracks of everyone within range.",
)
@click.option(
    "--azimuth-step",
    type=float,
    default=None,
    help=f"Degrees between LiDAR columns (default {default('simulate.lidar.azimuth_step_deg')}, VLP-16 at 10 Hz).",
)
@click.option(
    "--range",
    "max_range",
    type=float,
    default=None,
    help=f"Maximum LiDAR range in metres (default {default('simulate.lidar.max_range_m')}).",
)
@click.option(
    "--robot",
    type=click.Choice(["static", "moving"]),
    default=None,
    help="static: the robot stands among the crowd; moving: it drives a rounded-rectangle loop at 0.6 m/s.",
)
@click.option(
    "--tracks-frame",
    type=click.Choice(["velodyne", "map"]),
    default=None,
    help="Frame of the tracker's output (default velodyne, like a tracker on the robot; needs tf to place).",
)
@click.option(
    "--format",
    "fmt",
    type=click.Choice(CONTAINER_FORMATS),
    default=None,
    help="Container (default bag): bag = ROS1 LZ4 bag, ros2 = ROS2 bag folder with mcap storage, "
    "ros2-sqlite3, mcap = bare MCAP (cdr), mcap-ros1 = bare MCAP (ros1 encoding).",
)
@click.option(
    "--raw",
    is_flag=True,
    help="A raw-LiDAR recording: every scan, no tracker output (clouds, tf and ground truth only); "
    "fipp ingest then detects and tracks the people itself.",
)
@config_option
@json_option
def command(output: str, config_path: str | None, as_json: bool, **options: Any) -> None:
    """Write a simulated crowd recording with 3D LiDAR, tracker output and ground truth.

    Pedestrians move by a social force model in a walled area (chaotic, single-flow,
    double-flow, intersection: the paper's four scenarios) or along a real trajectory
    table (replay). A VLP-16-like LiDAR on a static or moving robot is raycast against
    ground, walls and every body, so occlusion is real; a tracker reports only people
    with enough returns on them, with noise, persistent ids and Kalman velocities.

    Topics: /velodyne_points (PointCloud2 x y z intensity, frame velodyne),
    /hdl_people_tracking_nodelet/tracks (hdl_people_tracking/TrackArray), /tf
    (map->base_link), /tf_static (base_link->velodyne), /fipp/ground_truth (every
    pedestrian, exact, frame map), /fipp/config (the settings as JSON).

    \b
    Examples:
      fipp simulate -o crowd.bag --scenario double-flow --duration 20
      fipp simulate -o crowd_ros2 --format ros2 --robot moving --seed 3
      fipp simulate -o zara.mcap --format mcap --scenario replay \\
          --trajectories crowds_zara01.txt --table-format eth-ucy --dt 0.4
    """
    from ..sim.simulate import simulate

    scenario = options.get("scenario") or configure(config_path, {}, {}).simulate.scenario
    if scenario == "replay" and options.get("pedestrians") is not None:
        raise UsageError("--pedestrians does not apply to --scenario replay: the table decides who walks")
    if scenario != "replay":
        for name in ("trajectories", "table_format", "dt", "start"):
            if options.get(name) is not None:
                raise UsageError(f"--{name.replace('_', '-')} applies to --scenario replay only, not {scenario}")
    cfg = configure(config_path, SETTINGS, options)
    processing(output)
    cfg = replace_path(cfg, "simulate.format", _pick_format(output, options.get("fmt"), cfg.simulate.format))
    with progress_bar("simulating", enabled=not as_json) as update:
        result = simulate(cfg.simulate, output, progress=update)
    if as_json:
        echo_json(result.to_dict())
        return
    click.echo(f"{result.path}")
    click.echo(
        f"  format       {result.format}, scenario {result.scenario}, {result.duration_s:g} s, {result.frames} frames"
    )
    click.echo(
        f"  pedestrians  {result.pedestrians} in all, {result.mean_present:.1f} present and "
        f"{result.mean_tracked:.1f} tracked per frame on average"
    )
    if result.clouds:
        click.echo(f"  clouds       {result.clouds}, {result.mean_points_per_cloud:.0f} points each on average")
    for topic, n in result.messages.items():
        click.echo(f"  {topic:<40} {n:>6} messages")
    click.echo(f"  size         {result.size_bytes / 1e6:.2f} MB")


def _pick_format(path: str, given: str | None, configured: str) -> str:
    """The container: ``--format`` if it fits the path, else the one the suffix names
    (.bag, .mcap; no suffix = a ROS2 bag folder), preferring the configured one."""
    low = path.lower().rstrip("/")
    if low.endswith(".bag"):
        fits: tuple[str, ...] = ("bag",)
    elif low.endswith(".mcap"):
        fits = ("mcap", "mcap-ros1")
    else:
        fits = ("ros2", "ros2-sqlite3")
    if given is not None:
        if given not in fits:
            raise UsageError(
                f"--format {given} does not fit the output name {path} "
                "(.bag for bag, .mcap for mcap/mcap-ros1, a folder name for ros2/ros2-sqlite3)"
            )
        return given
    return configured if configured in fits else fits[0]
