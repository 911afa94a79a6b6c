"""``fipp plan SESSION|RECORDING --start X,Y --goal X,Y``."""

from __future__ import annotations

import math

import click

from ..errors import UsageError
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
    parse_point,
    processing,
    stage_bars,
)
from .render import plan_lines

TIME_GRAMMAR = "--time takes T (s, recording clock), 'all' or 'every:STEP' (STEP > 0 s)"


def parse_time(text: str | None) -> tuple[float | None, str | float | None]:
    """``--time``: (frame time or None for the default, sweep: None, ``all`` or a step in s).

    A time or step that is not a finite number (``nan``, ``inf``), a step <= 0 and anything
    else is refused naming ``--time`` and its grammar; how many times a step gives is guarded
    by the plan stage (``plan.max_sweep_times``), which knows the field's span.
    """
    if text is None:
        return None, None
    if text == "all":
        return None, "all"
    if text.startswith("every:"):
        step = _number(text.split(":", 1)[1])
        if step is None or not step > 0:
            raise UsageError(f"--time {text}: the step must be a finite number of seconds > 0; {TIME_GRAMMAR}")
        return None, step
    value = _number(text)
    if value is None:
        raise UsageError(f"--time {text}: not a finite time in seconds; {TIME_GRAMMAR}")
    return value, None


def _number(text: str) -> float | None:
    """A finite float, or None (``nan``, ``inf``, ``1e999`` and words are no time)."""
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


#: option -> setting
SETTINGS: OptionTable = {
    "planner": "plan.planner",
    "cost_model": "plan.cost",
    "connectivity": ("plan.connectivity", int),
    "no_baseline": ("plan.baseline", lambda flag: False if flag else None),
    "through_time": ("plan.through_time", lambda flag: True if flag else None),
    "dt": "ingest.dt_s",
}


@click.command("plan")
@click.argument("target", metavar="SESSION|RECORDING", type=click.Path())
@click.option("--start", required=True, metavar="X,Y", help="Robot start in metres, in the session's fixed frame.")
@click.option("--goal", required=True, metavar="X,Y", help="Goal in metres, in the session's fixed frame.")
@click.option("--time", "t", default=None, metavar="T|all|every:STEP",
              help="Plan on the flow frame nearest this time (s, recording clock). Default: the frame with the "
                   "most known cells (the one fipp run's automatic query uses; the last frame may be empty). "
                   "'all' also plans the query on 12 frames evenly spread, 'every:STEP' every STEP s, and "
                   "summarises.")
@click.option("--planner", type=click.Choice(["astar", "lao", "shortest", "rollout"]), default=None,
              help="astar: A* on the flow cost; lao: Flow-Informed LAO*, the flow may push the robot "
                   "off a move; shortest: flow-unaware A*; rollout: trajectory-rollout local planner (the paper's "
                   f"TR). Default {default('plan.planner')}.")
@click.option("--cost", "cost_model", type=click.Choice(["fipp", "paper", "dynamics"]), default=None,
              help="fipp: step length plus a flow term, admissible heuristic; paper: the literal "
                   "c_g + c_r + c_f of the paper; dynamics: the flow term from the map of dynamics of the tracks "
                   f"(fipp's where it knows nothing). Default {default('plan.cost')}. See docs/planning.md.")
@click.option("--connectivity", type=click.Choice(["4", "8", "16"]), default=None,
              help=f"Moves per cell (default {default('plan.connectivity')}).")
@click.option("-o", "--output", "out", type=OutputPath("folder"), default=None,
              help="Session folder to ingest a RECORDING into (default ./<name>.fipp); not for a session.")
@format_option
@dt_option
@click.option("--through-time", is_flag=True,
              help="A* through time (planner astar-time): a move costs the flow of the field frame at the time the "
                   "robot would start it (leaving at --time at plan.robot_speed_mps; the recorded frames up to "
                   f"plan.time_horizon_s = {default('plan.time_horizon_s')} s later, then the last) instead of one "
                   "frozen frame. fipp cost, 4 or 8 moves.")
@click.option("--no-baseline", is_flag=True, help="Skip the flow-unaware comparison plan.")
@click.option("--no-figure", is_flag=True, help="Do not draw plan.png.")
@config_option
@json_option
def command(target: str, start: str, goal: str, t: str | None, planner: str | None, cost_model: str | None,
            connectivity: str | None, out: str | None, fmt: str | None, dt: float | None, through_time: bool,
            no_baseline: bool, no_figure: bool, config_path: str | None, as_json: bool) -> None:
    """Plan a path from --start to --goal on the crowd's flow field.

    SESSION|RECORDING is a session folder or a recording (ingested first, into -o).
    The flow field is loaded from SESSION/flow.npz or extracted when missing or stale.
    The search runs on the field's grid frozen at one frame, with the static obstacles of
    visibility.npz inflated by the robot radius. The default cost makes a move cost its
    length, plus up to (flow_weight x flow speed / flow_ref_speed) times its length when
    it goes against the flow; A* with a distance heuristic stays optimal. With
    --through-time the frame changes along the path: each move uses the frame of the
    time the robot gets there.

    Writes SESSION/plan.csv (x, y of the path), SESSION/plan.json (metrics, the
    flow-unaware baseline on the same query and the effective configuration) and
    SESSION/plan.png (paths over the field). Metrics: length, flow cost, distance
    travelled against the flow, smallest distance to pedestrians (the recorded tracks
    while the robot follows the path at robot_speed_mps, else the crowd the field
    shows), planning time (numba compilation excluded) and states expanded.

    Errors (exit 2): start or goal outside the grid or in an inflated obstacle, or
    no path.
    """
    from ..pipeline import run_stages
    from ..plan.stage import PlanOutcome, PlanRequest

    cfg = configure(config_path, SETTINGS, locals())
    processing(target)
    time, sweep = parse_time(t)
    request = PlanRequest(parse_point(start, "start"), parse_point(goal, "goal"), time, compare=False,
                          figure=not no_figure, sweep=sweep)
    res = run_stages(target, cfg, until="plan", out=out, fmt=fmt, force={"plan"}, params={"plan": request},
                     bars=stage_bars(not as_json))
    outcome: PlanOutcome = res.outputs["plan"].result
    if as_json:
        main, base = outcome.main, outcome.baseline
        echo_json({**main.summary(), "frame_time_s": outcome.problem.time,
                   "time_choice": outcome.query.time_choice, "time_sweep": list(outcome.sweep),
                   "baseline": base.summary() if base else None, "outputs": outcome.written})
        return
    for line in plan_lines(outcome):
        click.echo(line)
