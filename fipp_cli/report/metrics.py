"""Everything a report says, gathered once from a session: ``ReportData`` and ``metrics.json``.

``metrics.json`` holds every number of the report under stable, dotted key names (flat, so
``fipp compare`` and ``--tolerance KEY=VAL`` can name them)::

    {"schema": "fipp-metrics/1", "session": ..., "recording": ..., "labels": {...},
     "metrics": {"recording.duration_s": 19.93, "validate.reconstruction.mean_error_m": 1.39, ...},
     "config": {...effective configuration...}, "versions": {...}}

Key families (docs/report.md lists them all): ``recording.*`` (what was read), ``flow.*`` (the
field), ``validate.*`` (every protocol; ``validate.forecast.<horizon>.*`` per horizon, e.g. ``4_8s`` for 4.8 s),
``plan.query.*`` and ``plan.<planner>.*`` (the planner and its baselines on one query),
``plan.<planner>_vs_shortest.*`` (differences to the flow-unaware baseline) and
``run.<stage>.seconds`` (how long each stage last took).
"""

from __future__ import annotations

import dataclasses
import json
import platform
import sys
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import __version__, layout
from ..config import FippConfig
from ..errors import BadInputError
from ..flow.field import FlowField
from ..schema import SessionInfo
from ..session import Session

SCHEMA = "fipp-metrics/1"
METRICS_FILE = layout.METRICS
PLAN_KEYS = ("cost", "length_m", "flow_cost", "fipp_cost", "counterflow_m", "min_pedestrian_distance_m",
             "path_points", "expanded", "planning_ms")
DELTA_KEYS = ("length_m", "flow_cost", "fipp_cost", "counterflow_m", "min_pedestrian_distance_m")
ERROR_KEYS = ("tracks", "mean_error_m", "median_error_m", "p90_error_m")
FORECAST_KEYS = ("cases", "flow_ade_m", "cvm_ade_m", "blend_ade_m", "flow_fde_m", "cvm_fde_m", "blend_fde_m",
                 "flow_beats_cvm", "blend_beats_cvm")
VERSION_PACKAGES = ("numpy", "scipy", "pandas", "pyarrow", "numba", "matplotlib", "mcap", "rosbags", "open3d",
                    "click", "pyyaml")


@dataclass
class ReportData:
    """What the report shows, read from the session's files (nothing recomputed but summaries)."""

    session: Session
    info: SessionInfo
    config: dict[str, Any]
    field: FlowField | None
    tracks: pd.DataFrame | None
    poses: pd.DataFrame | None
    validate: dict[str, Any] | None
    plans: dict[str, Any] | None  # plan_compare.json, or plan.json recast in its shape
    versions: dict[str, str]
    metrics: dict[str, Any] = dataclasses.field(default_factory=dict)
    labels: dict[str, str] = dataclasses.field(default_factory=dict)
    config_source: str = "this run"
    stage_errors: dict[str, str] = dataclasses.field(default_factory=dict)  # stages fipp run could not run, and why

    @property
    def name(self) -> str:
        src = self.info.source.path
        return Path(src).name if src else self.session.path.name

    @property
    def start_s(self) -> float:
        return self.info.time.start_s


def versions() -> dict[str, str]:
    """Versions of fipp, Python and the libraries that shape the numbers."""
    out = {"fipp": __version__, "python": platform.python_version(), "platform": sys.platform}
    for pkg in VERSION_PACKAGES:
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    return out


def _read_json(path: Path) -> dict[str, Any] | None:
    if not path.is_file() or not Session(path.parent).recorded(path.name):
        return None
    try:
        result: Any = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError) as exc:  # JSONDecodeError, UnicodeDecodeError are ValueErrors
        raise BadInputError(f"cannot read: {type(exc).__name__}: {exc}"[:300], path) from None
    if not isinstance(result, dict):
        raise BadInputError(f"expected a JSON object, got {type(result).__name__}", path)
    return result


def _plans_of(session: Session) -> dict[str, Any] | None:
    """plan_compare.json (``fipp run``), else plan.json (``fipp plan``) in the same shape."""
    doc = _read_json(session.file(layout.PLAN_COMPARE_JSON))
    single = _read_json(session.file(layout.PLAN_JSON))
    if doc is not None and single is not None:
        # a later `fipp plan` on another query replaces the comparison: trust the newer one
        if (
            session.file(layout.PLAN_JSON).stat().st_mtime
            > session.file(layout.PLAN_COMPARE_JSON).stat().st_mtime + 1e-3
        ):
            doc = None
    if doc is not None:
        return doc
    if single is None:
        return None
    plans = [{"role": "main", **single["summary"]}]
    base = (single.get("comparison") or {}).get("baseline")
    if base:
        plans.append({"role": "baseline", **base})
    paths: dict[str, Any] = {}
    csv = session.file(layout.PLAN_CSV)
    if session.recorded(layout.PLAN_CSV):
        try:
            xy = pd.read_csv(csv)
            paths[single["summary"]["planner"]] = np.round(xy[["x", "y"]].to_numpy(dtype=float), 4).tolist()
        except (OSError, ValueError, KeyError, pd.errors.ParserError) as exc:
            raise BadInputError(f"cannot read the planned path: {type(exc).__name__}: {exc}"[:300], csv) from None
    q = single.get("query") or {}
    return {
        "query": {
            "start": q.get("start"),
            "goal": q.get("goal"),
            "time_s": q.get("time_s"),
            "frame": q.get("frame"),
            "source": "given",
        },
        "main": single["summary"]["planner"],
        "plans": plans,
        "paths": paths,
        "failed": {},
        "config": single.get("config"),
    }


def recorded_config(session: Session) -> tuple[FippConfig, str]:
    """The configuration the session's outputs were made with: the one recorded by the most
    downstream stage (plan_compare.json, plan.json, the validation, flow.npz, session.json),
    layered on today's defaults; the defaults when none can be read. Returns (config, source)."""
    from ..config import config_from_dict

    session.require()
    info = session.info
    candidates: list[tuple[str, Any]] = []
    for name in (layout.PLAN_COMPARE_JSON, layout.PLAN_JSON):
        doc = _read_json(session.file(name)) if session.file(name).is_file() else None
        candidates.append((name, (doc or {}).get("config")))
    candidates.append(("session.json (validate)", info.summary("validate").get("config")))
    if session.recorded(layout.FLOW):
        try:
            with np.load(session.file(layout.FLOW), allow_pickle=False) as z:
                meta = json.loads(str(z["meta_json"])) if "meta_json" in z.files else {}
        except Exception:  # a damaged flow.npz: its configuration is simply not a candidate
            meta = {}
        if not isinstance(meta, dict):
            meta = {}
        candidates.append((layout.FLOW, meta.get("config")))
    candidates.append((layout.SESSION, info.config))
    for source, data in candidates:
        if isinstance(data, dict) and data:
            try:
                return config_from_dict(data), source
            except BadInputError:
                continue  # made by another fipp version: try the next record
    return FippConfig(), "defaults"


def collect(
    session: Session, cfg: FippConfig, field: FlowField | None = None, config_source: str = "this run"
) -> ReportData:
    """Read what the stages wrote into ``session`` and compute the report's metrics."""
    session.require()
    info = session.info
    if field is None and session.recorded(layout.FLOW):
        field = FlowField.load(session.file(layout.FLOW))
    tracks = session.read_tracks().table if session.recorded(layout.TRACKS) else None
    stage_errors = {n: r.error for n, r in info.stages.items() if r.error is not None}
    data = ReportData(
        session=session,
        info=info,
        config=cfg.to_dict(),
        field=field,
        tracks=tracks,
        poses=session.read_poses(),
        validate=info.summary("validate") or None,
        plans=None if "plan" in stage_errors else _plans_of(session),
        versions=versions(),
        config_source=config_source,
        stage_errors=stage_errors,
    )
    data.metrics, data.labels = compute_metrics(data)
    return data


def horizon_key(h: Any) -> str:
    """The key of a forecast horizon: 4.8 s -> ``4_8s`` (no dot inside a key part)."""
    return f"{float(h):g}".replace(".", "_") + "s"


def horizon_of_key(key: str) -> float:
    """Inverse of :func:`horizon_key`."""
    return float(key.rstrip("s").replace("_", "."))


def _num(x: Any) -> float | int | bool | None:
    if x is None or isinstance(x, bool):
        return x
    if isinstance(x, (int, np.integer)):
        return int(x)
    v = float(x)
    return round(v, 6) if np.isfinite(v) else None


#: Metrics and labels of one key family, in the order they are shown.
_Part = tuple[dict[str, Any], dict[str, str]]


def compute_metrics(data: ReportData) -> tuple[dict[str, Any], dict[str, str]]:
    """The flat metric dict (stable dotted keys) and text labels (model, planners, frame)."""
    parts = (
        _recording_part(data),
        _track_statistics_part(data.tracks),
        _flow_part(data.field),
        _validation_part(data.validate),
        _plan_part(data.plans, data.start_s),
        _stage_times_part(data.info),
        _people_part(data.info),
    )
    metrics: dict[str, Any] = {}
    labels: dict[str, str] = {}
    for part_metrics, part_labels in parts:
        metrics.update(part_metrics)
        labels.update(part_labels)
    return metrics, labels


def _recording_part(data: ReportData) -> _Part:
    """``recording.*``: what was read (name, format, frame, duration, sizes, topics) and the
    stages that could not run (``<stage>.error`` labels)."""
    info = data.info
    labels: dict[str, str] = {"recording.name": data.name}
    for stage, why in data.stage_errors.items():
        labels[f"{stage}.error"] = why
    labels["recording.format"] = info.source.format
    labels["recording.fixed_frame"] = info.fixed_frame
    metrics: dict[str, Any] = {
        "recording.duration_s": _num(info.time.duration_s),
        "recording.people": _num(info.tracks.people),
        "recording.track_rows": _num(info.tracks.rows),
        "recording.track_frames": _num(info.tracks.frames),
        "recording.cloud_frames": _num(info.cloud.frames if info.cloud else 0),
        "recording.topics": len(info.topics),
    }
    metrics["recording.size_mb"] = _num(info.source.size_bytes / 1e6)
    metrics["recording.start_s"] = _num(info.time.start_s)
    metrics["recording.end_s"] = _num(info.time.end_s)
    for topic in info.topics:
        metrics[f"recording.topic_messages.{topic.name}"] = _num(topic.count)
    return metrics, labels


def _track_statistics_part(tracks: pd.DataFrame | None) -> _Part:
    """``recording.people_per_frame_*`` and ``recording.mean_speed_mps`` from the track table."""
    if tracks is None or not len(tracks):
        return {}, {}
    per_frame = tracks.groupby("t").size()
    speed = np.hypot(tracks["vx"].to_numpy(), tracks["vy"].to_numpy())
    return {
        "recording.people_per_frame_mean": _num(per_frame.mean()),
        "recording.people_per_frame_max": _num(per_frame.max()),
        "recording.mean_speed_mps": _num(np.nanmean(speed)),
    }, {}


def _flow_part(flow: FlowField | None) -> _Part:
    """``flow.*``: the field's grid, how much of it is known, its speeds and main direction."""
    if flow is None or not len(flow.times):
        return {}, {}
    grid = flow.grid
    u, v, ever = flow.mean()
    speed = np.hypot(u, v)
    metrics: dict[str, Any] = {
        "flow.frames": len(flow.times),
        "flow.grid_nx": grid.nx,
        "flow.grid_ny": grid.ny,
        "flow.resolution_m": _num(grid.resolution),
        "flow.known_share": _num(flow.known_share()),
        "flow.known_ever_share": _num(ever.mean()),
        "flow.mean_speed_mps": _num(speed[ever].mean()) if ever.any() else None,
        "flow.p90_speed_mps": _num(np.percentile(speed[ever], 90)) if ever.any() else None,
    }
    if ever.any():
        weight = speed[ever]
        mean_u, mean_v = float((u[ever] * weight).sum()), float((v[ever] * weight).sum())
        metrics["flow.mean_direction_deg"] = _num(np.degrees(np.arctan2(mean_v, mean_u)))
        metrics["flow.coherence"] = _num(np.hypot(u[ever].sum(), v[ever].sum()) / max(float(weight.sum()), 1e-12))
    return metrics, {"flow.model": flow.model}


def _validation_part(val: dict[str, Any] | None) -> _Part:
    """``validate.*``: the pass/fail check, reconstruction and leave-one-out errors, and
    the forecast errors per horizon (when those protocols ran)."""
    if not val:
        return {}, {}
    metrics: dict[str, Any] = {
        "validate.passed": val.get("passed"),
        "validate.threshold_m": _num(val.get("threshold_m")),
    }
    for key in ERROR_KEYS:
        metrics[f"validate.reconstruction.{key}"] = _num(val.get(key))
    metrics["validate.reconstruction.mean_final_error_m"] = _num(val.get("mean_final_error_m"))
    if val.get("loo_tracks") is not None:
        for key in ERROR_KEYS:
            metrics[f"validate.loo.{key}"] = _num(val.get("loo_tracks" if key == "tracks" else f"loo_{key}"))
    if "forecast" in (val.get("protocols") or []):
        metrics["validate.forecast_origins"] = _num(val.get("forecast_origins"))
        for horizon, summary in (val.get("forecast") or {}).items():
            for key in FORECAST_KEYS:
                metrics[f"validate.forecast.{horizon_key(horizon)}.{key}"] = _num(summary.get(key))
    return metrics, {"validate.model": str(val.get("model", ""))}


def _plan_part(plans: dict[str, Any] | None, start_s: float) -> _Part:
    """``plan.query.*``, ``plan.<planner>.*`` and ``plan.<planner>_vs_shortest.*``."""
    if not plans:
        return {}, {}
    query = plans.get("query") or {}
    labels = {"plan.main": str(plans.get("main", "")), "plan.query_source": str(query.get("source", ""))}
    by_planner = {plan["planner"]: plan for plan in plans.get("plans") or []}
    metrics = _query_metrics(query, start_s)
    metrics.update(_planner_metrics(by_planner))
    metrics.update(_versus_shortest_metrics(by_planner))
    for name in plans.get("failed") or {}:
        metrics[f"plan.{name}.failed"] = True
    return metrics, labels


def _query_metrics(query: dict[str, Any], start_s: float) -> dict[str, Any]:
    """``plan.query.*``: start, goal, time (from the recording's start), frame and, for an
    automatic query, the flow it was placed on."""
    metrics: dict[str, Any] = {}
    if query.get("start") and query.get("goal"):
        metrics["plan.query.start_x"], metrics["plan.query.start_y"] = (_num(v) for v in query["start"])
        metrics["plan.query.goal_x"], metrics["plan.query.goal_y"] = (_num(v) for v in query["goal"])
    if query.get("time_s") is not None:
        metrics["plan.query.time_offset_s"] = _num(float(query["time_s"]) - start_s)
    if query.get("frame") is not None:
        metrics["plan.query.frame"] = _num(query["frame"])
    auto = query.get("auto") or {}
    if auto:
        metrics["plan.query.flow_direction_deg"] = _num(auto.get("flow_direction_deg"))
        centroid_x, centroid_y = auto.get("flow_centroid") or (None, None)
        metrics["plan.query.flow_centroid_x"], metrics["plan.query.flow_centroid_y"] = (
            _num(centroid_x),
            _num(centroid_y),
        )
        metrics["plan.query.flow_cells"] = _num(auto.get("flow_cells"))
    return metrics


def _planner_metrics(by_planner: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """``plan.<planner>.<key>`` for every planner and every :data:`PLAN_KEYS` it reported."""
    return {
        f"plan.{name}.{key}": _num(plan[key]) for name, plan in by_planner.items() for key in PLAN_KEYS if key in plan
    }


def _versus_shortest_metrics(by_planner: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """``plan.<planner>_vs_shortest.delta_<key>``: each planner minus the flow-unaware baseline."""
    shortest = by_planner.get("shortest")
    if shortest is None:
        return {}
    metrics: dict[str, Any] = {}
    for name, plan in by_planner.items():
        if name == "shortest":
            continue
        for key in DELTA_KEYS:
            value, baseline = plan.get(key), shortest.get(key)
            metrics[f"plan.{name}_vs_shortest.delta_{key}"] = (
                None if value is None or baseline is None else _num(value - baseline)
            )
    return metrics


def _people_part(info: SessionInfo) -> _Part:
    """``detect.*`` (what the detector made of the sensor topic) and ``tracking.*`` (the tracks'
    scores against ground truth, when the score stage found a truth)."""
    m: dict[str, Any] = {}
    labels: dict[str, str] = {}
    det = info.detection
    if det:
        labels["detect.kind"] = str(det.get("kind", ""))
        for key in ("scans", "detections", "person_detections", "tracks", "damaged_messages"):
            m[f"detect.{key}"] = _num(det.get(key))
        doubts = det.get("doubts")
        if isinstance(doubts, dict):  # sanity.track_doubts: do the tracks look like clutter
            m["detect.doubts"] = len(doubts.get("warnings") or [])
            for key, v in doubts.items():
                if key != "warnings" and not isinstance(v, bool):
                    m[f"detect.doubts.{key}"] = _num(v)
    score = info.summary("score")
    if score.get("scored"):
        for key in ("mota", "motp_m", "idf1", "id_switches", "false_positives", "misses", "precision", "recall",
                    "truth_people", "truth_objects"):
            m[f"tracking.{key}"] = _num(score.get(key))
        m["tracking.gate_m"] = _num(score.get("gate_m"))
    return m, labels


def _stage_times_part(info: SessionInfo) -> _Part:
    """``run.<stage>.seconds``: how long each stage last took (not the report's own time)."""
    metrics: dict[str, Any] = {}
    for stage, rec in info.stages.items():
        if stage != "report" and rec.seconds is not None:
            metrics[f"run.{stage}.seconds"] = _num(rec.seconds)
    return metrics, {}


def metrics_document(data: ReportData) -> dict[str, Any]:
    """The content of ``metrics.json``."""
    return {
        "schema": SCHEMA,
        "session": str(data.session.path),
        "recording": data.name,
        "labels": data.labels,
        "metrics": data.metrics,
        "config": data.config,
        "versions": data.versions,
    }
