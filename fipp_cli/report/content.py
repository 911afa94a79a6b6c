"""The report's content as plain sections (text, tables, figures), rendered by ``html`` and ``markdown``.

Every number shown comes from ``ReportData.metrics`` or the stage summaries it was computed
from, so ``metrics.json`` holds every number of the report.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from typing import Any, TypeVar

import yaml

from .. import layout
from ..stages import STAGES, settings_hash
from .metrics import ReportData, horizon_of_key

T = TypeVar("T")


def verdict(passed: object, if_pass: T, if_fail: T, otherwise: T) -> T:
    """One of three renderings of a validation verdict (True, False, anything else)."""
    return if_pass if passed is True else if_fail if passed is False else otherwise


@dataclass
class Table:
    """A table: header and rows of already formatted cells."""

    header: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass
class Figure:
    """A PNG in the session folder and what it shows."""

    name: str
    caption: str


@dataclass
class Section:
    """One section: a title, paragraphs, tables, figures, and an optional preformatted block."""

    title: str
    anchor: str
    paragraphs: list[str] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    pre: str | None = None
    pre_title: str = ""
    badge: tuple[str, str] | None = None  # (text, "pass" | "fail" | "none")


def fmt(v: Any, unit: str = "", digits: int = 3) -> str:
    """A number for a table: fixed digits, thousands kept, ``n/a`` for missing."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v}{unit}"
    return f"{float(v):.{digits}f}{unit}"


def _utc(t: Any) -> str:
    if t is None:
        return "n/a"
    try:
        return _dt.datetime.fromtimestamp(float(t), _dt.timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")[:-3] + " UTC"
    except (OverflowError, OSError, ValueError):
        return f"{float(t):.3f} s"


def build_sections(data: ReportData, figures: dict[str, str]) -> list[Section]:
    """Sections in report order. ``figures`` maps a role to a PNG name that exists in the session."""
    out = [_summary(data), _doubts(data), _recording(data, figures), _people(data, figures), _flow(data, figures),
           _validation(data), _planning(data, figures), _configuration(data)]
    return [s for s in out if s is not None]


def _doubts(data: ReportData) -> Section | None:
    """Right after the summary, when the tracks fipp detected look like clutter (``detect/sanity.py``): each
    doubt with its numbers, so that nobody takes noise for a crowd."""
    doubts = (data.info.detection or {}).get("doubts")
    lines = list(doubts.get("warnings") or []) if isinstance(doubts, dict) else []
    if not lines:
        return None
    m = data.metrics
    s = Section("Tracks look like clutter", "doubts", badge=(f"{len(lines)} doubt{'s' if len(lines) > 1 else ''}",
                                                             "fail"))
    s.paragraphs.append("The people below were detected by fipp, and their tracks do not look like people walking. "
                        "Everything computed from them (flow, validation, plans) may describe clutter, not a crowd. "
                        "See docs/detection.md, When tracks look wrong.")
    s.paragraphs += lines
    cols = [("tracks", "tracks", "", 0), ("median duration", "median_duration_s", " s", 1),
            ("short (< 1 s)", "short_share", "", 2), ("standing", "still_share", "", 2),
            ("in occupied cells", "occupied_share", "", 2), ("count jumps", "jump_share", "", 2),
            ("tracks >= 1 s per minute", "long_tracks_per_min", "", 1),
            ("scene overlap after 1 s", "scene_overlap", "", 2)]
    s.tables.append(Table([c[0] for c in cols], [[fmt(m.get(f"detect.doubts.{k}"), u, d) for _, k, u, d in cols]],
                          "The numbers of the checks (shares of tracks, of track positions, of seconds)"))
    return s


def _people(data: ReportData, figures: dict[str, str]) -> Section | None:
    """Where the people came from when fipp detected them, and how good the tracks are."""
    m, det, score = data.metrics, data.info.detection, data.info.summary("score")
    if not det and not score:
        return None
    s = Section("People", "people")
    if det and det.get("kind") == "detections":
        s.paragraphs.append(
            f"The people come from the detections recorded on {det.get('topic')} ({det.get('type')}), which carry "
            "no identities: fipp linked them into tracks with its own tracker (Kalman filter, RTS smoother, "
            f"re-linking; detect.tracking): {fmt(m.get('detect.person_detections'))} person detections in "
            f"{fmt(m.get('detect.scans'))} messages, {fmt(m.get('detect.tracks'))} tracks. See docs/ingest.md.")
    elif det:
        s.paragraphs.append(
            f"The recording holds no tracker output, so fipp detected people in {det.get('topic')} "
            f"({'3D point clouds' if det.get('kind') == 'clouds' else '2D laser scans'}) and tracked them offline: "
            f"{fmt(m.get('detect.person_detections'))} person detections in {fmt(m.get('detect.scans'))} scans, "
            f"{fmt(m.get('detect.tracks'))} tracks (velocities from the smoothed filter). See docs/detection.md.")
        model = det.get("model")
        if model:
            s.paragraphs.append(
                f"Classifier: {model.get('name')} ({str(model.get('kind', '')).replace('_', ' ')}, "
                f"{model.get('trees')} trees, feature set {model.get('feature_set')}, threshold "
                f"{fmt(model.get('threshold'), '', 3)}; {model.get('file')}).")
        else:
            s.paragraphs.append("Classifier: the rules (detect.*.classifier: rules).")
        if m.get("detect.damaged_messages"):
            s.paragraphs.append(f"{fmt(m['detect.damaged_messages'])} damaged sensor messages were skipped.")
    if score.get("scored"):
        s.tables.append(Table(["MOTA", "MOTP", "IDF1", "ID switches", "false positives", "misses", "precision",
                               "recall"],
                              [[fmt(m.get("tracking.mota")), fmt(m.get("tracking.motp_m"), " m"),
                                fmt(m.get("tracking.idf1")), fmt(m.get("tracking.id_switches")),
                                fmt(m.get("tracking.false_positives")), fmt(m.get("tracking.misses")),
                                fmt(m.get("tracking.precision")), fmt(m.get("tracking.recall"))]],
                              f"Tracks against {score.get('truth')} ({fmt(m.get('tracking.truth_people'))} people "
                              f"{score.get('counted', '')}; gate {fmt(m.get('tracking.gate_m'), ' m', 2)}; "
                              "CLEAR-MOT and IDF1 by motmetrics)"))
    elif score:
        s.paragraphs.append(f"Tracks not scored: {score.get('why', 'no ground truth')}.")
    if "detection" in figures:
        s.figures.append(Figure(figures["detection"], "One scan seen from above: its points (grey), the clusters told "
                                                      "to be people (red crosses) and the tracks then (blue)."))
    if "track_count" in figures:
        s.figures.append(Figure(figures["track_count"], "People tracked and detected per scan."))
    return s


def _summary(data: ReportData) -> Section:
    m = data.metrics
    s = Section("Summary", "summary")
    passed = m.get("validate.passed")
    if "validate.passed" in m:
        s.badge = verdict(passed, ("validation PASS", "pass"), ("validation FAIL", "fail"), ("validation n/a", "none"))
    bits = [
        f"{fmt(m.get('recording.duration_s'), ' s', 1)} of recording, {fmt(m.get('recording.people'))} people tracked"
    ]
    if m.get("detect.tracks") is not None:
        sensor = "point clouds" if data.labels.get("detect.kind") == "clouds" else "2D scans"
        bits.append(f"people detected in the {sensor} (no tracker output)")
        if m.get("detect.doubts"):
            n = m["detect.doubts"]
            bits.append(f"the detected tracks look like clutter ({n} doubt{'s' if n > 1 else ''}, see below)")
    if m.get("tracking.mota") is not None:
        bits.append(f"tracks against the ground truth: MOTA {fmt(m['tracking.mota'])}, "
                    f"IDF1 {fmt(m.get('tracking.idf1'))}")
    if "flow.frames" in m:
        bits.append(
            f"flow field ({data.labels.get('flow.model', '')}) on {m['flow.grid_nx']} x {m['flow.grid_ny']} cells "
            f"of {fmt(m['flow.resolution_m'], ' m', 2)}, {m['flow.frames']} frames"
        )
    if m.get("validate.reconstruction.mean_error_m") is not None:
        bits.append(
            f"reconstruction error {fmt(m['validate.reconstruction.mean_error_m'], ' m')} (threshold "
            f"{fmt(m.get('validate.threshold_m'), ' m', 2)})"
        )
    main = data.labels.get("plan.main")
    if main and f"plan.{main}.length_m" in m:
        txt = (
            f"{main} path {fmt(m[f'plan.{main}.length_m'], ' m', 2)}, "
            f"flow cost {fmt(m.get(f'plan.{main}.flow_cost'), '', 2)}"
        )
        if f"plan.{main}_vs_shortest.delta_flow_cost" in m:
            dc, dl = m[f"plan.{main}_vs_shortest.delta_flow_cost"], m.get(f"plan.{main}_vs_shortest.delta_length_m")
            txt += (
                f" (flow cost {'+' if (dc or 0) > 0 else ''}{fmt(dc, '', 2)} and length "
                f"{'+' if (dl or 0) > 0 else ''}{fmt(dl, ' m', 2)} compared with the flow-unaware shortest path)"
            )
        bits.append(txt)
    s.paragraphs.append("; ".join(bits) + ".")
    return s


def _recording(data: ReportData, figures: dict[str, str]) -> Section:
    info, m = data.info, data.metrics
    src, tr, cl = info.source, info.tracks, info.cloud
    s = Section("Recording", "recording")
    rows = [
        ["source", src.path],
        ["format", f"{src.format} ({src.storage}, {src.encoding})"],
        ["size", fmt(m.get("recording.size_mb"), " MB", 2)],
        ["fixed frame", info.fixed_frame],
        ["start / end", f"{_utc(m.get('recording.start_s'))} / {_utc(m.get('recording.end_s'))}"],
        ["duration", fmt(m.get("recording.duration_s"), " s", 2)],
        [
            "people tracked",
            f"{fmt(m.get('recording.people'))} ({fmt(m.get('recording.track_rows'))} positions in "
            f"{fmt(m.get('recording.track_frames'))} frames)",
        ],
        [
            "people per frame",
            f"mean {fmt(m.get('recording.people_per_frame_mean'), '', 1)}, max "
            f"{fmt(m.get('recording.people_per_frame_max'))}",
        ],
        ["mean walking speed", fmt(m.get("recording.mean_speed_mps"), " m/s", 2)],
        ["track topic", f"{tr.topic or 'table'} (velocities: {tr.velocity_source})"],
        ["point clouds", f"{cl.topic}: {fmt(m.get('recording.cloud_frames'))} frames" if cl else "none"],
        ["transforms", info.tf_source],
    ]
    s.tables.append(Table(["", ""], rows))
    topics = info.topics
    if topics:
        s.tables.append(
            Table(
                ["topic", "type", "messages"],
                [[t.name, t.type, fmt(m.get(f"recording.topic_messages.{t.name}"))] for t in topics],
                f"{len(topics)} topics in the recording",
            )
        )
    if "recording" in figures:
        s.figures.append(
            Figure(
                figures["recording"],
                "Every track in the fixed frame (the sensor's path in black) "
                "and the number of people tracked per frame.",
            )
        )
    return s


def _flow(data: ReportData, figures: dict[str, str]) -> Section | None:
    m = data.metrics
    s = Section("Flow field", "flow")
    if "flow.frames" not in m:
        s.paragraphs.append("No flow field: run `fipp extract` (or `fipp run`).")
        return s
    s.tables.append(
        Table(
            ["", ""],
            [
                ["model", data.labels.get("flow.model", "n/a")],
                ["grid", f"{m['flow.grid_nx']} x {m['flow.grid_ny']} cells of {fmt(m['flow.resolution_m'], ' m', 2)}"],
                ["frames", fmt(m["flow.frames"])],
                ["cells known (mean over frames)", fmt(m.get("flow.known_share"), "", 3)],
                ["cells ever known", fmt(m.get("flow.known_ever_share"), "", 3)],
                [
                    "time-averaged speed, mean / p90",
                    f"{fmt(m.get('flow.mean_speed_mps'), ' m/s')} / {fmt(m.get('flow.p90_speed_mps'), ' m/s')}",
                ],
                ["mean flow direction", fmt(m.get("flow.mean_direction_deg"), " deg", 1)],
                ["coherence (|mean velocity| / mean speed)", fmt(m.get("flow.coherence"), "", 3)],
            ],
        )
    )
    capped = data.info.summary("extract").get("capped")
    if isinstance(capped, dict):  # the model diverged: extract capped it (and warned); docs/flow-model.md
        s.paragraphs.append(
            f"The {data.labels.get('flow.model', 'flow')} model diverged in {fmt(capped.get('frames'))} frames "
            f"(first at {fmt(capped.get('first_t'), ' s', 2)}, up to {fmt(capped.get('peak_mps'), ' m/s', 1)}): "
            f"those cells were capped at {fmt(capped.get('bound_mps'), ' m/s', 0)}, keeping their direction. "
            "This field is no crowd velocity; see docs/flow-model.md.")
    for role, cap in (
        (
            "flow_mean",
            "Time-averaged flow: speed (colour) and direction (arrows) over the frames "
            "where each cell was known; grey where never known.",
        ),
        ("flow_frame", "The frame with the most known cells."),
        ("flow_frames", "Flow frames evenly spread over the recording."),
    ):
        if role in figures:
            s.figures.append(Figure(figures[role], cap))
    return s


def _validation(data: ReportData) -> Section:
    m, val = data.metrics, data.validate
    s = Section("Validation", "validation")
    if "validate" in data.stage_errors:
        s.badge = ("could not run", "fail")
        s.paragraphs.append(f"Validation could not run: {data.stage_errors['validate']}")
        return s
    if not val:
        s.paragraphs.append("Not validated: run `fipp validate` (or `fipp run`).")
        return s
    passed = m.get("validate.passed")
    s.badge = verdict(passed, ("PASS", "pass"), ("FAIL", "fail"), ("n/a", "none"))
    s.paragraphs.append(
        f"Model {data.labels.get('validate.model', '')}. The paper's check (reconstruction: every track of at least "
        f"{fmt(data.config.get('validate', {}).get('min_duration_s'), ' s', 1)} moved through the field from its first "
        f"position) passes when the mean error is at most {fmt(m.get('validate.threshold_m'), ' m', 2)}. "
        "Leave-one-out uses a field built without that pedestrian; forecast predicts each pedestrian from origins "
        "t0 with a field built only from data up to t0, against the constant-velocity model (CVM) and a blend."
    )
    s.tables.append(_protocol_table(m))
    forecast = _forecast_table(m)
    if forecast is not None:
        s.tables.append(forecast)
    worst = _worst_table(val)
    if worst is not None:
        s.tables.append(worst)
    for name in val.get("figures") or []:
        if data.session.recorded(name):
            s.figures.append(Figure(name, _VALIDATION_CAPTIONS.get(name, name)))
    return s


_VALIDATION_CAPTIONS = {
    layout.VALIDATION_PATHS_PNG: "Tracked (blue) and reconstructed (red) paths over the time-averaged field.",
    layout.VALIDATION_ERRORS_PNG: "Per-track mean errors: reconstruction and leave-one-out, with the threshold.",
    layout.VALIDATION_HORIZON_PNG: "Mean forecast error against lead time: flow, CVM and blend.",
    layout.VALIDATION_CLIFF_PNG: "CLiFF-map dominant directions against the mean flow.",
    layout.VALIDATION_WORST_PNG: "The worst reconstructions and where each left its track.",
}


def _protocol_table(m: dict[str, Any]) -> Table:
    """Reconstruction and leave-one-out: one row each that was run."""
    rows = []
    for proto, label in (("reconstruction", "reconstruction (in-sample)"), ("loo", "leave-one-out")):
        if f"validate.{proto}.tracks" in m:
            rows.append(
                [
                    label,
                    fmt(m[f"validate.{proto}.tracks"]),
                    fmt(m.get(f"validate.{proto}.mean_error_m"), " m"),
                    fmt(m.get(f"validate.{proto}.median_error_m"), " m"),
                    fmt(m.get(f"validate.{proto}.p90_error_m"), " m"),
                    fmt(m.get(f"validate.{proto}.mean_final_error_m"), " m") if proto == "reconstruction" else "n/a",
                ]
            )
    return Table(
        ["protocol", "tracks", "mean error", "median", "p90", "mean final error"],
        rows,
        "Per-track mean distance between the moved and the tracked pedestrian",
    )


def _forecast_table(m: dict[str, Any]) -> Table | None:
    """The forecast protocol: one row per horizon (None when it was not run)."""
    hs = sorted({k.split(".")[2] for k in m if k.startswith("validate.forecast.")}, key=horizon_of_key)
    if not hs:
        return None
    frows = []
    for h in hs:

        def g(k: str, h: str = h) -> Any:
            return m.get(f"validate.forecast.{h}.{k}")

        frows.append(
            [
                f"{horizon_of_key(h):g} s",
                fmt(g("cases")),
                fmt(g("flow_ade_m"), " m"),
                fmt(g("cvm_ade_m"), " m"),
                fmt(g("blend_ade_m"), " m"),
                fmt(g("flow_fde_m"), " m"),
                fmt(g("cvm_fde_m"), " m"),
                fmt(g("blend_fde_m"), " m"),
                fmt(g("flow_beats_cvm")),
                fmt(g("blend_beats_cvm")),
            ]
        )
    return Table(
        [
            "horizon",
            "cases",
            "ADE flow",
            "ADE CVM",
            "ADE blend",
            "FDE flow",
            "FDE CVM",
            "FDE blend",
            "flow beats CVM",
            "blend beats CVM",
        ],
        frows,
        f"Forecast from {fmt(m.get('validate.forecast_origins'))} origins: average and final "
        "displacement errors, all predictors on the same cases",
    )


def _worst_table(val: dict[str, Any]) -> Table | None:
    """The worst reconstructions and what their tracks show (None when validate listed none)."""
    worst = [w for w in (val.get("worst_tracks") or []) if isinstance(w, dict)]
    if not worst:
        return None
    return Table(
        ["track", "mean error", "final error", "left the track at", "where (x, y)", "largest gap",
         "fastest step", "nearest other", "cause"],
        [[fmt(w.get("id")), fmt(w.get("error_m"), " m"), fmt(w.get("final_error_m"), " m"),
          fmt(w.get("left_at_s"), " s", 1),
          "n/a" if w.get("left_x_m") is None
          else f"{fmt(w.get('left_x_m'), '', 1)}, {fmt(w.get('left_y_m'), '', 1)}",
          fmt(w.get("largest_gap_s"), " s", 1), fmt(w.get("fastest_step_mps"), " m/s", 1),
          fmt(w.get("nearest_other_m"), " m", 2), str(w.get("cause", ""))] for w in worst],
        "The worst reconstructions: where and when each left its track, and what the track shows there",
    )


def _planning(data: ReportData, figures: dict[str, str]) -> Section:
    m, pl = data.metrics, data.plans
    s = Section("Planning", "planning")
    if "plan" in data.stage_errors:
        s.badge = ("could not run", "fail")
        s.paragraphs.append(f"Planning could not run: {data.stage_errors['plan']}")
        return s
    if not pl:
        s.paragraphs.append("No plan: run `fipp plan` (or `fipp run`).")
        return s
    s.paragraphs.append(_query_text(data, pl.get("query") or {}))
    plans = pl.get("plans") or []
    s.tables.append(_plans_table(m, plans))
    deltas = _delta_table(m, plans)
    if deltas is not None:
        s.tables.append(deltas)
    for name, why in (pl.get("failed") or {}).items():
        s.paragraphs.append(f"{name}: no path ({why}).")
    if "plan" in figures:
        s.figures.append(
            Figure(
                figures["plan"],
                "Planned paths over the flow frame they were planned on "
                "(static obstacles grey, inflated by the robot radius lighter).",
            )
        )
    return s


def _query_text(data: ReportData, q: dict[str, Any]) -> str:
    """The plan query ``q`` in words: where from and to, on which frame, and (automatic) the flow it crosses."""
    m = data.metrics
    how = "given" if q.get("source") != "auto" else "automatic: crossing the dominant flow"
    auto = q.get("auto") or {}
    txt = (
        f"Query ({how}) from ({fmt(m.get('plan.query.start_x'), '', 2)}, {fmt(m.get('plan.query.start_y'), '', 2)}) m "
        f"to ({fmt(m.get('plan.query.goal_x'), '', 2)}, {fmt(m.get('plan.query.goal_y'), '', 2)}) m on the flow "
        f"frame {fmt(m.get('plan.query.frame'))} at {fmt(m.get('plan.query.time_offset_s'), ' s', 1)} after the start."
    )
    if auto:
        txt += (
            f" The dominant flow points at {fmt(m.get('plan.query.flow_direction_deg'), ' deg', 1)} through "
            f"({fmt(m.get('plan.query.flow_centroid_x'), '', 2)}, {fmt(m.get('plan.query.flow_centroid_y'), '', 2)}) m "
            f"({fmt(m.get('plan.query.flow_cells'))} cells at least "
            f"{fmt(data.config.get('report', {}).get('query_min_speed_mps'), ' m/s', 2)})."
        )
    return txt


def _plans_table(m: dict[str, Any], plans: list[dict[str, Any]]) -> Table:
    """Every planner on the query, measured alike."""
    rows = []
    for p in plans:
        n = p["planner"]
        rows.append(
            [
                p.get("role", ""),
                n,
                str(p.get("cost_model", "")),
                fmt(m.get(f"plan.{n}.length_m"), " m", 2),
                fmt(m.get(f"plan.{n}.flow_cost"), "", 2),
                fmt(m.get(f"plan.{n}.fipp_cost"), "", 2),
                fmt(m.get(f"plan.{n}.counterflow_m"), " m", 2),
                fmt(m.get(f"plan.{n}.min_pedestrian_distance_m"), " m", 2),
                fmt(m.get(f"plan.{n}.expanded")),
                fmt(m.get(f"plan.{n}.planning_ms"), " ms", 1),
            ]
        )
    return Table(
        [
            "role",
            "planner",
            "objective",
            "length",
            "flow cost",
            "fipp cost",
            "against the flow",
            "nearest pedestrian",
            "expanded",
            "planning time",
        ],
        rows,
        "Every planner on the same query and flow frame, measured alike",
    )


def _delta_table(m: dict[str, Any], plans: list[dict[str, Any]]) -> Table | None:
    """Each planner minus the flow-unaware shortest path (None when no planner was compared)."""
    drows = []
    for p in plans:
        n = p["planner"]
        if f"plan.{n}_vs_shortest.delta_flow_cost" in m:

            def d(k: str, n: str = n) -> Any:
                return m.get(f"plan.{n}_vs_shortest.delta_{k}")

            drows.append(
                [
                    n,
                    fmt(d("length_m"), " m", 2),
                    fmt(d("flow_cost"), "", 2),
                    fmt(d("fipp_cost"), "", 2),
                    fmt(d("counterflow_m"), " m", 2),
                    fmt(d("min_pedestrian_distance_m"), " m", 2),
                ]
            )
    if not drows:
        return None
    return Table(
        ["planner", "length", "flow cost", "fipp cost", "against the flow", "nearest pedestrian"],
        drows,
        "Minus the flow-unaware shortest path (negative flow cost: less against the flow; "
        "positive nearest pedestrian: more clearance)",
    )


def _configuration(data: ReportData) -> Section:
    s = Section("Configuration and versions", "configuration")
    s.paragraphs.append(f"Effective configuration: {data.config_source}.")
    rows = []
    for st in STAGES:
        r = data.info.stage(st.name)
        if r is not None:
            same = r.config_hash == settings_hash(data.config, st.settings)
            rows.append(
                [
                    st.name,
                    r.inputs_hash,
                    r.config_hash,
                    "yes" if same else "no",
                    fmt(data.metrics.get(f"run.{st.name}.seconds"), " s", 2),
                ]
            )
    if rows:
        s.tables.append(
            Table(
                ["stage", "inputs hash", "settings hash", "with the settings below", "last run took"],
                rows,
                "What each stage was last computed from (fipp run skips a stage when both hashes are unchanged)",
            )
        )
    s.tables.append(Table(["package", "version"], [[k, v] for k, v in data.versions.items()], "Versions"))
    s.pre_title = "Effective configuration (YAML, as --config accepts it)"
    s.pre = yaml.safe_dump(data.config, sort_keys=False, default_flow_style=None, width=100)
    return s
