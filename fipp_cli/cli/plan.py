"""``fipp plan SESSION|RECORDING --start X,Y --goal X,Y``."""

from __future__ import annotations

import click

from ..config import FippConfig, config_from_dict
from ..errors import UsageError
from .common import config_option, echo_json, json_option, load, progress_bar


def _point(text: str, name: str) -> tuple[float, float]:
    try:
        x, y = (float(p) for p in text.split(","))
    except ValueError:
        raise UsageError(f"--{name} must be X,Y in metres (for example 3.5,-2), got {text!r}") from None
    return x, y


@click.command("plan")
@click.argument("target", metavar="SESSION|RECORDING", type=click.Path())
@click.option("--start", required=True, metavar="X,Y", help="Robot start in metres, in the session's fixed frame.")
@click.option("--goal", required=True, metavar="X,Y", help="Goal in metres, in the session's fixed frame.")
@click.option("--time", "t", type=float, default=None,
              help="Plan on the flow frame nearest this time (s, recording clock; default: the last frame).")
@click.option("--planner", type=click.Choice(["astar", "lao", "shortest", "rollout"]), default=None,
              help="astar: A* on the flow cost (default); lao: Flow-Informed LAO*, the flow may push the robot "
                   "off a move; shortest: flow-unaware A*; rollout: trajectory-rollout local planner (the paper's TR).")
@click.option("--cost", "cost_model", type=click.Choice(["fipp", "paper"]), default=None,
              help="fipp: step length plus a flow term, admissible heuristic (default); paper: the literal "
                   "c_g + c_r + c_f of the paper. See docs/planning.md.")
@click.option("--connectivity", type=click.Choice(["4", "8", "16"]), default=None, help="Moves per cell (default 8).")
@click.option("-o", "--output", "out", type=click.Path(file_okay=False), default=None,
              help="Session folder to ingest a RECORDING into (default ./<name>.fipp); not for a session.")
@click.option("--no-baseline", is_flag=True, help="Skip the flow-unaware comparison plan.")
@click.option("--no-figure", is_flag=True, help="Do not draw plan.png.")
@config_option
@json_option
def command(target: str, start: str, goal: str, t: float | None, planner: str | None, cost_model: str | None,
            connectivity: str | None, out: str | None, no_baseline: bool, no_figure: bool, config_path: str | None,
            as_json: bool) -> None:
    """Plan a path from --start to --goal on the crowd's flow field.

    SESSION|RECORDING is a session folder or a recording (ingested first, into -o).
    The flow field is loaded from SESSION/flow.npz or extracted when missing or stale.
    The search runs on the field's grid frozen at one frame, with the static obstacles of
    visibility.npz inflated by the robot radius. The default cost makes a move cost its
    length, plus up to (flow_weight x flow speed / flow_ref_speed) times its length when
    it goes against the flow; A* with a distance heuristic stays optimal.

    Writes SESSION/plan.csv (x, y of the path), SESSION/plan.json (metrics, the
    flow-unaware baseline on the same query and the effective configuration) and
    SESSION/plan.png (paths over the field). Metrics: length, flow cost, distance
    travelled against the flow, smallest distance to pedestrians (the recorded tracks
    while the robot follows the path at robot_speed_mps, else the crowd the field
    shows), planning time (numba compilation excluded) and states expanded.

    Errors (exit 2): start or goal outside the grid or in an inflated obstacle, or
    no path.
    """
    from ..pipeline import ensure_flow, open_or_ingest
    from ..plan.planner import build_problem, plan_with_baseline, write_outputs
    from ..plan.rollout import Pedestrians
    from ..session import file_hash

    cfg = load(config_path)
    over: dict = {}
    if planner:
        over["planner"] = planner
    if cost_model:
        over["cost"] = cost_model
    if connectivity:
        over["connectivity"] = int(connectivity)
    if no_baseline:
        over["baseline"] = False
    if over:
        cfg = config_from_dict({"plan": over}, cfg)
    p0, p1 = _point(start, "start"), _point(goal, "goal")
    with progress_bar("plan", enabled=not as_json) as bar:
        session = open_or_ingest(target, out, cfg, None, bar)
        field = ensure_flow(session, cfg, bar)
    flow_path = session.file("flow.npz")
    problem = build_problem(field, p0, p1, cfg.plan, t, session.read_visibility(), where=str(flow_path))
    peds = None
    if session.file("tracks.parquet").is_file():
        peds = Pedestrians(session.read_tracks())
    main, base = plan_with_baseline(problem, cfg.plan, pedestrians=peds)
    inputs = {"session": str(session.path), "flow_hash": file_hash(flow_path) if flow_path.is_file() else None,
              "flow_model": field.model}
    rel = problem.time - float(field.times[0])
    title = f"{main.planner} ({main.cost_model}) and flow-unaware A* on the flow frame at t = {rel:.1f} s"
    written = write_outputs(session.path, problem, main, base, _config(cfg), inputs, figure=not no_figure,
                            title=title if base is not None else title.replace(" and flow-unaware A*", ""))
    summary = main.summary()
    if as_json:
        echo_json({**summary, "frame_time_s": problem.time, "baseline": base.summary() if base else None,
                   "outputs": written})
        return
    click.echo(f"plan     {main.planner} ({main.cost_model}) on frame {problem.frame} (t = {problem.time:.2f} s, "
               f"{rel:.1f} s into the field), "
               f"{problem.grid.nx}x{problem.grid.ny} cells of {problem.grid.resolution:g} m")
    for label, p in (("path", main), ("baseline", base)):
        if p is None:
            continue
        m = p.metrics
        dmin = "n/a" if m["min_pedestrian_distance_m"] is None else f"{m['min_pedestrian_distance_m']:.2f} m"
        click.echo(f"{label:8s} {p.planner}: {m['length_m']:.2f} m, flow cost {m['flow_cost']:.2f}, "
                   f"against the flow {m['counterflow_m']:.2f} m, nearest pedestrian {dmin} ({m['pedestrian_source']}), "
                   f"{p.planning_ms:.1f} ms, {p.expanded} expanded")
    click.echo(f"wrote    {', '.join(written.values())}")


def _config(cfg: FippConfig) -> dict:
    return cfg.to_dict()
