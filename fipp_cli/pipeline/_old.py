"""Glue between stages: open a session or ingest a recording into one; load or compute
the flow field, recomputing only when its inputs or settings changed; and ``run``, the
whole job (ingest, extract, validate, plan, report) skipping every stage whose inputs and
settings did not change (hashes recorded in ``session.json["stages"]``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .config import FippConfig
from .config.report import stage_config_hash
from .errors import BadInputError, FippError, UsageError
from .session import SESSION_FILE, TRACKS_FILE, VISIBILITY_FILE, Session, file_hash, write_json_atomic

Progress = Callable[[int, int], None]
FLOW_FILE = "flow.npz"


def default_session_dir(recording: str | Path) -> Path:
    """Where a session for a recording goes when no -o is given: ``./<name>.fipp``."""
    p = Path(recording)
    name = p.name.rstrip("/") or "session"
    return Path.cwd() / f"{Path(name).stem}.fipp"


def open_or_ingest(target: str | Path, out: str | Path | None, cfg: FippConfig, fmt: str | None = None,
                   progress: Progress | None = None) -> Session:
    """``target`` is a session folder (opened as is) or a recording/table (ingested into ``out``).

    A recording is re-ingested only when ``out`` holds no session made from the same
    input bytes with the same ingest settings.
    """
    target = Path(target)
    if target.is_dir() and (target / SESSION_FILE).is_file():
        if out is not None and Path(out).resolve() != target.resolve():
            raise BadInputError("is a session already; -o only applies when the input is a recording", target)
        return Session(target).require()
    if not target.exists():
        raise BadInputError("no such file or folder", target)
    out_dir = Path(out) if out is not None else default_session_dir(target)
    existing = Session(out_dir)
    if existing.exists():
        stage = existing.info.get("stages", {}).get("ingest", {})
        if stage.get("inputs_hash") == file_hash(target) and stage.get("config_hash") == cfg.section_hash("ingest"):
            return existing
    from .ingest import ingest_recording

    return ingest_recording(target, out_dir, cfg, fmt, progress)


def flow_is_current(session: Session, cfg: FippConfig) -> bool:
    """True when flow.npz exists and was made from the current tracks with these settings."""
    if not session.file(FLOW_FILE).is_file():
        return False
    rec = session.info.get("extract") or {}
    vis = session.file(VISIBILITY_FILE)
    return (
        rec.get("config_hash") == cfg.section_hash("extract")
        and rec.get("tracks_hash") == file_hash(session.file(TRACKS_FILE))
        and rec.get("visibility_hash") == (file_hash(vis) if vis.is_file() else None)
    )


def ensure_flow(session: Session, cfg: FippConfig, progress: Progress | None = None):
    """The session's flow field: loaded when current, else extracted and saved."""
    from .flow.extract import extract, write_flow
    from .flow.field import FlowField

    if flow_is_current(session, cfg):
        return FlowField.load(session.file(FLOW_FILE))
    field = extract(session, cfg, progress)
    write_flow(session, field)
    return field


# ------------------------------------------------------------------------------------ fipp run
#: The stages of ``run`` in order; each is skipped when its inputs and settings did not change.
STAGES: tuple[str, ...] = ("ingest", "extract", "validate", "plan", "report")
#: What each stage depends on (a change upstream reruns everything downstream of it).
STAGE_INPUTS: dict[str, tuple[str, ...]] = {
    "ingest": (),
    "extract": ("ingest",),
    "validate": ("ingest", "extract"),
    "plan": ("ingest", "extract"),
    "report": ("ingest", "extract", "validate", "plan"),
}
PLAN_COMPARE_FILE = "plan_compare.json"
PLAN_COMPARE_PNG = "plan_compare.png"
StageBars = Callable[[str], "contextlib.AbstractContextManager[Progress]"]
StageEvents = Callable[[str, str, dict], None]


@dataclass(frozen=True)
class Query:
    """A planning query: start and goal (m, fixed frame), the flow frame time, and how it was chosen."""

    start: tuple[float, float]
    goal: tuple[float, float]
    time: float | None
    source: str  # "given" or "auto"
    detail: dict[str, Any] = dataclasses.field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {"start": list(self.start), "goal": list(self.goal), "time_s": self.time, "source": self.source,
                **({"auto": self.detail} if self.detail else {})}


@dataclass(frozen=True)
class StageRun:
    """What ``run`` did for one stage: ``ran`` or ``skipped`` (unchanged), seconds, output files."""

    name: str
    status: str
    seconds: float
    outputs: tuple[str, ...] = ()


@dataclass(frozen=True)
class RunResult:
    """One recording through the whole job."""

    session: Session
    stages: tuple[StageRun, ...]
    query: dict[str, Any] | None
    validation_passed: bool | None
    report: dict[str, str]
    errors: tuple[tuple[str, FippError], ...] = ()  # stages (validate, plan) that could not run, and why

    def summary(self) -> dict[str, Any]:
        """JSON-able summary (what ``fipp run --json`` prints per recording)."""
        info = self.session.info
        return {
            "session": str(self.session.path),
            "source": (info.get("source") or {}).get("path"),
            "stages": {s.name: {"status": s.status, "seconds": round(s.seconds, 3)} for s in self.stages},
            "validation_passed": self.validation_passed,
            "query": self.query,
            "report": self.report,
            "errors": {name: str(exc) for name, exc in self.errors},
        }


def _digest(*parts: Any) -> str:
    blob = json.dumps(parts, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def _optional_hash(path: Path) -> str | None:
    return file_hash(path) if path.is_file() else None


def _outputs_current(session: Session, record: dict[str, Any]) -> bool:
    outs = record.get("outputs") or {}
    return bool(outs) and all(_optional_hash(session.file(name)) == h for name, h in outs.items())


def stage_record(session: Session, name: str) -> dict[str, Any]:
    """``session.json["stages"][name]`` (empty when the stage never ran through ``run``)."""
    return (session.info.get("stages") or {}).get(name) or {}


def _record_stage(session: Session, name: str, inputs_hash: str, config_hash: str, outputs: list[str],
                  seconds: float, **extra: Any) -> None:
    info = session.info
    stages = dict(info.get("stages") or {})
    stages[name] = {
        "inputs_hash": inputs_hash,
        "config_hash": config_hash,
        "outputs": {n: _optional_hash(session.file(n)) for n in outputs},
        "seconds": round(seconds, 3),
        **extra,
    }
    info["stages"] = stages
    session.write_info(info)


def _is_current(session: Session, name: str, inputs_hash: str, config_hash: str) -> bool:
    rec = stage_record(session, name)
    return (rec.get("inputs_hash") == inputs_hash and rec.get("config_hash") == config_hash
            and _outputs_current(session, rec))


def _ingest_current(target: Path, out_dir: Path, cfg: FippConfig) -> bool:
    existing = Session(out_dir)
    if not existing.exists():
        return False
    stage = stage_record(existing, "ingest")
    return stage.get("inputs_hash") == file_hash(target) and stage.get("config_hash") == cfg.section_hash("ingest")


def auto_query(field: Any, visibility: dict | None, cfg: FippConfig, where: str = "flow field") -> Query:
    """A query crossing the dominant flow of the time-averaged field (docs/report.md).

    The crowd flow is the cells of the time-averaged field at least ``report.query_min_speed_mps``
    fast. Its dominant axis ``d`` is the principal eigenvector of ``sum f f^T / |f|`` over those
    cells (speed-weighted directions; opposing lanes share one axis), pointing along the mean
    flow. Through the speed-weighted centroid ``c``, start and goal lie on the perpendicular
    ``n``: at the 5th and 95th percentiles of the flow cells' offsets along ``n``, widened by
    ``report.query_margin_m``, each pulled back towards ``c`` (one cell at a time) until it is
    on a cell the sensor saw and outside the inflated static obstacles. The plan uses the field
    frame with the most known cells. Raises UsageError when there is no such flow or the
    crossing is shorter than ``report.query_min_length_m``.
    """
    from .plan.planner import obstacles_on_grid

    rc = cfg.report
    g = field.grid
    if len(field.times) == 0:
        raise BadInputError("flow field has no frames", where)
    u, v, known = field.mean()
    speed = np.hypot(u, v)
    moving = known & (speed >= rc.query_min_speed_mps)
    if int(moving.sum()) < 3:
        raise UsageError(
            f"no crowd flow of at least report.query_min_speed_mps = {rc.query_min_speed_mps:g} m/s in the "
            "time-averaged field to cross; give --start X,Y and --goal X,Y", where)
    xs, ys = g.mesh()
    fu, fv, w = u[moving].astype(np.float64), v[moving].astype(np.float64), speed[moving].astype(np.float64)
    tensor = np.array([[np.sum(fu * fu / w), np.sum(fu * fv / w)], [np.sum(fu * fv / w), np.sum(fv * fv / w)]])
    vals, vecs = np.linalg.eigh(tensor)
    d = vecs[:, int(np.argmax(vals))]
    mean_f = np.array([fu.sum(), fv.sum()])
    if float(d @ mean_f) < 0 or (abs(float(d @ mean_f)) < 1e-9 and (d[0] < 0 or (d[0] == 0 and d[1] < 0))):
        d = -d
    n = np.array([-d[1], d[0]])
    pts = np.stack([xs[moving], ys[moving]], axis=1)
    c = (pts * w[:, None]).sum(axis=0) / w.sum()
    off = (pts - c) @ n
    lo = float(np.percentile(off, 5)) - rc.query_margin_m
    hi = float(np.percentile(off, 95)) + rc.query_margin_m
    _, blocked = obstacles_on_grid(g, visibility, cfg.plan.robot_radius_m)
    seen = _seen_on_grid(g, visibility)

    def pull(s: float) -> tuple[float, float]:
        step = g.resolution if s > 0 else -g.resolution
        while abs(s) >= g.resolution:
            x, y = c + s * n
            iy, ix, inside = g.index(np.array([x]), np.array([y]))
            if inside[0] and seen[iy[0], ix[0]] and not blocked[iy[0], ix[0]]:
                return float(x), float(y)
            s -= step
        raise UsageError(f"no free, observed cell on the crossing of the dominant flow through ({c[0]:.2f}, "
                         f"{c[1]:.2f}) m; give --start X,Y and --goal X,Y", where)

    start, goal = pull(lo), pull(hi)
    length = float(np.hypot(goal[0] - start[0], goal[1] - start[1]))
    if length < rc.query_min_length_m:
        raise UsageError(f"the crossing of the dominant flow is only {length:.2f} m long (report.query_min_length_m "
                         f"= {rc.query_min_length_m:g}); give --start X,Y and --goal X,Y", where)
    k = int(np.argmax(field.known.reshape(len(field.times), -1).sum(axis=1)))
    angle = float(np.degrees(np.arctan2(d[1], d[0])))
    detail = {"flow_direction_deg": round(angle, 3), "flow_centroid": [round(float(c[0]), 4), round(float(c[1]), 4)],
              "flow_cells": int(moving.sum()), "frame": k}
    return Query((round(start[0], 4), round(start[1], 4)), (round(goal[0], 4), round(goal[1], 4)),
                 float(field.times[k]), "auto", detail)


def _seen_on_grid(grid: Any, visibility: dict | None) -> np.ndarray:
    """Cells of ``grid`` the sensor ever observed (every cell without a visibility map)."""
    if visibility is None or "observed_ever" not in visibility:
        return np.ones(grid.shape, dtype=bool)
    from .flow.grid import Grid

    vg = Grid.from_arrays(visibility)
    ever = np.asarray(visibility["observed_ever"], dtype=bool)
    xs, ys = grid.mesh()
    iy, ix, inside = vg.index(xs, ys)
    return np.where(inside, ever[np.clip(iy, 0, vg.ny - 1), np.clip(ix, 0, vg.nx - 1)], False)


def _noop_bar(label: str) -> "contextlib.AbstractContextManager[Progress]":
    return contextlib.nullcontext(lambda done, total: None)


def run(target: str | Path, out: str | Path | None, cfg: FippConfig, start: tuple[float, float] | None = None,
        goal: tuple[float, float] | None = None, t: float | None = None, fmt: str | None = None,
        bars: StageBars | None = None, events: StageEvents | None = None) -> RunResult:
    """The whole job on one recording (or session): ingest, extract, validate, plan, report.

    A stage is skipped when the hashes of its inputs (the files it reads) and of its settings
    equal those recorded in ``session.json["stages"]`` by its last run and its outputs are
    unchanged on disk. ``start``/``goal`` give the query (else :func:`auto_query`); ``t`` the
    flow frame time of a given query (default: the last frame, as ``fipp plan``). ``bars(stage)``
    gives a progress context per stage; ``events(stage, "start"|"done", info)`` reports progress.
    A failed validation check does not stop the job (the report shows it); nor does a
    validate or plan stage that cannot run on this input (no track long enough, no flow to
    cross, no path): its error is recorded in session.json, shown in the report and returned
    in ``RunResult.errors``; the stage is retried on the next run.
    """
    if (start is None) != (goal is None):
        raise UsageError("give both --start and --goal, or neither (automatic query)")
    bars = bars or _noop_bar
    events = events or (lambda stage, what, data: None)
    target = Path(target)
    done: list[StageRun] = []

    errors: list[tuple[str, FippError]] = []

    def finish(name: str, status: str, t0: float, outputs: list[str] | tuple[str, ...] = ()) -> None:
        sr = StageRun(name, status, time.perf_counter() - t0, tuple(outputs))
        done.append(sr)
        events(name, "done", {"status": status, "seconds": sr.seconds, "outputs": list(outputs)})

    def fail(name: str, exc: FippError, ins: str, conf: str, t0: float) -> None:
        """A stage that cannot run on this input: recorded (retried next time), reported, returned."""
        errors.append((name, exc))
        _record_stage(session, name, ins, conf, [], time.perf_counter() - t0, error=str(exc))
        events(name, "failed", {"error": str(exc)})
        finish(name, "failed", t0)

    # ingest
    t0 = time.perf_counter()
    events("ingest", "start", {"target": str(target)})
    is_session = target.is_dir() and (target / SESSION_FILE).is_file()
    out_dir = Path(out) if out is not None else (target if is_session else default_session_dir(target))
    skipped = is_session or (target.exists() and _ingest_current(target, out_dir, cfg))
    with bars("ingest") as bar:
        session = open_or_ingest(target, out, cfg, fmt, bar)
    finish("ingest", "skipped" if skipped else "ran", t0, [TRACKS_FILE])

    tracks_hash = file_hash(session.file(TRACKS_FILE))
    vis_hash = _optional_hash(session.file(VISIBILITY_FILE))

    # extract
    from .flow.extract import extract, write_flow
    from .flow.field import FlowField

    t0 = time.perf_counter()
    events("extract", "start", {})
    ins, conf = _digest(tracks_hash, vis_hash), stage_config_hash(cfg.to_dict(), "extract")
    field = None
    outs = [FLOW_FILE, "flow_frame.png", "flow_mean.png"]
    if _is_current(session, "extract", ins, conf):
        finish("extract", "skipped", t0, outs)
    else:
        from .report.figures.field import field_figures

        with bars("extract") as bar:
            field = extract(session, cfg, bar)
        write_flow(session, field)
        field_figures(field, session.path)
        _record_stage(session, "extract", ins, conf, outs, time.perf_counter() - t0)
        finish("extract", "ran", t0, outs)
    flow_hash = file_hash(session.file(FLOW_FILE))

    def get_field() -> Any:
        nonlocal field
        if field is None:
            field = FlowField.load(session.file(FLOW_FILE))
        return field

    # validate
    t0 = time.perf_counter()
    events("validate", "start", {})
    ins, conf = _digest(tracks_hash, vis_hash, flow_hash), stage_config_hash(cfg.to_dict(), "validate")
    rec = stage_record(session, "validate")
    if _is_current(session, "validate", ins, conf):
        finish("validate", "skipped", t0, list(rec.get("outputs") or {}))
    else:
        from .report.figures.validate import validation_figures
        from .validate import validate_session, write_validation

        try:
            with bars("validate") as bar:
                result = validate_session(session, get_field(), cfg, progress=bar)
        except FippError as exc:
            fail("validate", exc, ins, conf, t0)
        else:
            figs = validation_figures(result, get_field(), session.path, None, cfg.validate.figure_tracks)
            write_validation(session, result, None, figs, time.perf_counter() - t0)
            outs = ["validation.parquet", *[p.name for p in figs]]
            _record_stage(session, "validate", ins, conf, outs, time.perf_counter() - t0, passed=result.passed)
            finish("validate", "ran", t0, outs)
    passed = None if errors else (session.info.get("validate") or {}).get("passed")

    # plan
    t0 = time.perf_counter()
    events("plan", "start", {})
    spec: dict[str, Any]
    if start is not None and goal is not None:
        spec = {"start": list(start), "goal": list(goal), "time_s": t}
    else:
        rc = cfg.report
        spec = {"auto": [rc.query_min_speed_mps, rc.query_margin_m, rc.query_min_length_m]}
    ins = _digest(tracks_hash, vis_hash, flow_hash, spec)
    conf = stage_config_hash(cfg.to_dict(), "plan")
    if _is_current(session, "plan", ins, conf):
        rec = stage_record(session, "plan")
        finish("plan", "skipped", t0, list(rec.get("outputs") or {}))
    else:
        try:
            with bars("plan") as bar:
                outs = plan_stage(session, get_field(), cfg, start, goal, t, bar)
        except FippError as exc:
            fail("plan", exc, ins, conf, t0)
        else:
            _record_stage(session, "plan", ins, conf, outs, time.perf_counter() - t0)
            finish("plan", "ran", t0, outs)
    query = None
    if "plan" not in {name for name, _ in errors} and session.file(PLAN_COMPARE_FILE).is_file():
        query = _read_json(session.file(PLAN_COMPARE_FILE)).get("query")

    # report
    t0 = time.perf_counter()
    events("report", "start", {})
    info = session.info
    upstream = {n: {k: (info.get("stages") or {}).get(n, {}).get(k) for k in ("inputs_hash", "config_hash", "outputs", "error")}
                for n in STAGE_INPUTS["report"]}
    ins, conf = _digest(upstream), stage_config_hash(cfg.to_dict(), "report")
    if _is_current(session, "report", ins, conf):
        rec = stage_record(session, "report")
        finish("report", "skipped", t0, list(rec.get("outputs") or {}))
    else:
        from .report import write_report

        with bars("report") as bar:
            written = write_report(session, cfg, field=get_field(), progress=bar,
                                   config_source="the settings of this fipp run")
        outs = [Path(p).name for p in written.values()]
        _record_stage(session, "report", ins, conf, outs, time.perf_counter() - t0)
        finish("report", "ran", t0, outs)
    rec = stage_record(session, "report")
    report = {n: str(session.file(n)) for n in (rec.get("outputs") or {})}
    return RunResult(session, tuple(done), query, passed, report, tuple(errors))


def _read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise BadInputError(f"cannot read: {exc}", path) from None


def plan_stage(session: Session, field: Any, cfg: FippConfig, start: tuple[float, float] | None = None,
               goal: tuple[float, float] | None = None, t: float | None = None,
               progress: Progress | None = None) -> list[str]:
    """Plan the query (given or :func:`auto_query`) with ``plan.planner``, its flow-unaware
    baseline and ``report.compare_planners``; write plan.csv/json/png (as ``fipp plan``) and
    plan_compare.json/png (every planner on the same query). Returns the files written."""
    from .plan.planner import NoPathError, build_problem, plan, plan_with_baseline, write_outputs
    from .plan.rollout import Pedestrians
    from .report.figures.plan import plan_figure

    where = str(session.file(FLOW_FILE))
    vis = session.read_visibility()
    if start is not None and goal is not None:
        query = Query((float(start[0]), float(start[1])), (float(goal[0]), float(goal[1])), t, "given")
    else:
        query = auto_query(field, vis, cfg, where)
    problem = build_problem(field, query.start, query.goal, cfg.plan, query.time, vis, where=where)
    peds = Pedestrians(session.read_tracks()) if session.file(TRACKS_FILE).is_file() else None
    names = [n for n in dict.fromkeys(cfg.report.compare_planners)]
    total = 2 + len(names)
    if progress:
        progress(0, total)
    main, base = plan_with_baseline(problem, cfg.plan, pedestrians=peds)
    if progress:
        progress(2, total)
    inputs = {"session": str(session.path), "flow_hash": file_hash(session.file(FLOW_FILE)), "flow_model": field.model}
    written = write_outputs(session.path, problem, main, base, cfg.to_dict(), inputs, figure=True)
    plans = [main] + ([base] if base is not None else [])
    failed: dict[str, str] = {}
    for i, name in enumerate(names):
        if name not in {p.planner for p in plans}:
            try:
                plans.append(plan(problem, cfg.plan, name, None, peds))
            except NoPathError as exc:
                failed[name] = exc.message
        if progress:
            progress(3 + i, total)
    plan_figure(problem, plans, session.file(PLAN_COMPARE_PNG),
                f"{main.planner} and baselines on the flow frame at t = {problem.time - float(field.times[0]):.1f} s")
    doc = {
        "query": {**query.to_dict(), "frame": problem.frame, "time_s": problem.time},
        "main": main.planner,
        "plans": [{"role": "main" if i == 0 else "baseline", **p.summary()} for i, p in enumerate(plans)],
        "paths": {p.planner: np.round(p.xy, 4).tolist() for p in plans},
        "failed": failed,
        "inputs": inputs,
        "config": cfg.to_dict(),
    }
    write_json_atomic(session.file(PLAN_COMPARE_FILE), doc)
    return [Path(p).name for p in written.values()] + [PLAN_COMPARE_FILE, PLAN_COMPARE_PNG]
