"""Text rendering of command results: lists of lines, apart from the commands that print them."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .. import layout

if TYPE_CHECKING:  # pragma: no cover
    from ..pipeline.batch import BatchResult
    from ..plan.stage import PlanOutcome


def _m(v: float | None, unit: str = " m") -> str:
    return "n/a" if v is None else f"{v:.3f}{unit}"


def extract_lines(s: Mapping[str, Any]) -> list[str]:
    """``fipp extract``: where the field went, its model and grid, the figures, the time."""
    ny, nx = s["grid_shape"]
    lines = [f"flow     {s['output']}",
             f"model    {s['model']}, {s['frames']} frames on a {ny} x {nx} grid of {s['resolution_m']} m "
             f"(h = {s['radius_m']} m)"]
    if s["figures"]:
        lines.append(f"figures  {', '.join(Path(p).name for p in s['figures'])}")
    t = s["timings_s"]
    lines.append(f"time     {t.get('extract', 0.0):.2f} s extract (ingest {t.get('ingest', 0.0):.2f} s)")
    return lines


def validate_lines(s: Mapping[str, Any]) -> list[str]:
    """``fipp validate``: every protocol's errors, the verdict, the figures and the output."""
    verdict = {True: "PASS", False: "FAIL", None: "n/a"}[s["passed"]]
    lines = [f"session         {s['session']} (model {s['model']})",
             f"reconstruction  {s['tracks']} tracks: mean {_m(s['mean_error_m'])}, median "
             f"{_m(s['median_error_m'])}, p90 {_m(s['p90_error_m'])}  [{verdict} at {s['threshold_m']:g} m]"]
    if s["loo_tracks"] is not None:
        lines.append(f"leave-one-out   {s['loo_tracks']} tracks: mean {_m(s['loo_mean_error_m'])}, median "
                     f"{_m(s['loo_median_error_m'])}, p90 {_m(s['loo_p90_error_m'])}")
    for h, f in s["forecast"].items():
        lines.append(f"forecast {h:>5} s {f['cases']} cases: ADE flow {_m(f['flow_ade_m'])}, CVM "
                     f"{_m(f['cvm_ade_m'])}, blend {_m(f['blend_ade_m'])}, static {_m(f['static_ade_m'])}; FDE flow "
                     f"{_m(f['flow_fde_m'])}, CVM {_m(f['cvm_fde_m'])}, blend {_m(f['blend_fde_m'])}")
    if "cliff" in s:
        c, ref = s["cliff"], s.get("cliff_tracks_reference", {})
        lines.append(f"CLiFF-map       {c['cells_compared']} of {c['cliff_cells']} cells: mean angle "
                     f"{_m(c.get('mean_angle_deg'), ' deg')}, median {_m(c.get('median_angle_deg'), ' deg')} "
                     f"(nearest component: mean {_m(c.get('nearest_component_mean_deg'), ' deg')}); the tracks "
                     f"themselves: mean {_m(ref.get('mean_angle_deg'), ' deg')}")
    if s.get("figures"):
        lines.append(f"figures         {', '.join(s['figures'])}")
    lines.append(f"output          {Path(s['session']) / s['output']}")
    return lines


def plan_lines(outcome: PlanOutcome) -> list[str]:
    """``fipp plan``: the frame planned on, the path and its baseline, the files written."""
    problem, main = outcome.problem, outcome.main
    g = problem.grid
    lines = [f"plan     {main.planner} ({main.cost_model}) on frame {problem.frame} (t = {problem.time:.2f} s, "
             f"{outcome.relative_time:.1f} s into the field), {g.nx}x{g.ny} cells of {g.resolution:g} m"]
    if main.extra.get("through_time"):
        x = main.extra
        lines.append(f"time     through time: {x['time_frames']} flow frames every {x['time_frame_s']:g} s from this "
                     f"one, arrival after {x['arrival_s']:.1f} s; the metrics below are measured on this frame")
    if outcome.query.time_choice == "most_known_cells":
        lines.append(f"frame    chosen: the one with the most known cells ({int(problem.known.sum())}); "
                     "--time T for another, --time all to compare several")
    for label, p in (("path", main), ("baseline", outcome.baseline)):
        if p is None:
            continue
        m = p.metrics
        dmin = "n/a" if m["min_pedestrian_distance_m"] is None else f"{m['min_pedestrian_distance_m']:.2f} m"
        lines.append(f"{label:8s} {p.planner}: {m['length_m']:.2f} m, flow cost {m['flow_cost']:.2f}, "
                     f"against the flow {m['counterflow_m']:.2f} m, nearest pedestrian {dmin} "
                     f"({m['pedestrian_source']}), {p.planning_ms:.1f} ms, {p.expanded} expanded")
    if outcome.sweep:
        lines.append(f"{'time s':>10s} {'known':>7s} {'people':>6s}  path m (flow cost, against m)   "
                     "flow-unaware A*            same")
        for r in outcome.sweep:
            ppl = "n/a" if r["people"] is None else str(r["people"])
            lines.append(f"{r['time_s']:10.2f} {r['known_cells']:7d} {ppl:>6s}  {r['length_m']:7.2f} "
                         f"({r['flow_cost']:6.2f}, {r['counterflow_m']:5.2f})      {r['baseline_length_m']:7.2f} "
                         f"({r['baseline_flow_cost']:6.2f}, {r['baseline_counterflow_m']:5.2f})  "
                         f"{'yes' if r['same_path'] else 'no'}")
    lines.append(f"wrote    {', '.join(outcome.written.values())}")
    return lines


def info_lines(info: Mapping[str, Any]) -> list[str]:
    """``fipp info``: the container, the time span, every topic, every people topic and what fipp would use."""
    lines = [f"{info['path']}",
             f"  format    {info['format']} (storage {info['storage']}, encoding {info['encoding']})"]
    span = f"{info['duration_s']:.3f} s"
    if "start_utc" in info:
        span += f"  ({info['start_utc']} .. {info['end_utc']})"
    lines.append(f"  duration  {span}")
    if info["topics"]:
        w = max(len(t["name"]) for t in info["topics"])
        wt = max(len(t["type"]) for t in info["topics"])
        lines.append(f"  {'topic'.ljust(w)}  {'type'.ljust(wt)}  {'count':>7}  {'rate':>8}  frame_id")
        for t in info["topics"]:
            rate = f"{t['rate_hz']:.2f} Hz" if t["rate_hz"] else "-"
            lines.append(f"  {t['name'].ljust(w)}  {t['type'].ljust(wt)}  {t['count']:>7}  {rate:>8}  "
                         f"{t['frame_id'] or '-'}")
    else:
        lines.append(f"  rows      {info['rows']} positions of {info['people']} people in {info['frames']} frames "
                     f"(velocities: {info['velocity_source']})")
    listed = info.get("people_topics") or []
    if listed:
        w = max(len(p["name"]) for p in listed)
        lines.append(f"  people topics ({len(listed)}, in the order fipp prefers them):")
        for p in listed:
            mark = "*" if p["used"] else " "
            lines.append(f"  {mark} {p['name'].ljust(w)}  {p['kind']:<10}  {p['count']:>7}  {p['note']}")
    lines.append(f"  people    {info['tracker']}: {info['people_topic'] or '-'}  ({info['tracker_why']})")
    lines.append(f"  tracks    {info['tracks_topic'] or '-'}  ({info['tracks_why']})")
    lines.append(f"  clouds    {info['cloud_topic'] or '-'}  ({info['cloud_why']})")
    return lines


def ingest_lines(s: Mapping[str, Any]) -> list[str]:
    """``fipp ingest``: the session, where the tracks came from, the clouds."""
    lines = [f"session  {s['session']}",
             f"tracks   {s['people']} people, {s['rows']} positions in '{s['fixed_frame']}' "
             f"from {s['tracks_topic'] or 'table'} (velocities: {s['velocity_source']})"]
    det = s.get("detection")
    if det and det.get("kind") == "detections":
        lines.append(f"tracked  {det['person_detections']} person detections in {det['scans']} messages of "
                     f"{det['topic']} -> {det['tracks']} tracks: {det['source']}")
    elif det:
        lines.append(f"detected {det['person_detections']} person detections in {det['scans']} scans of "
                     f"{det['topic']} -> {det['tracks']} tracks (detections.parquet)")
        model = det.get("model")
        if model:
            lines.append(f"model    {model['name']} ({model['file']}, threshold {model['threshold']:.3f})")
    sm = s.get("smoothing")
    if sm and sm.get("applied"):
        lines.append(f"cleaned  {sm['rejected_rows']} jump rows rejected, {sm['splits']} tracks split at a jump, "
                     f"all RTS-smoothed (mean shift {100 * sm['kept_shift_mean_m']:.1f} cm; values read kept in "
                     "x_raw, y_raw, id_raw; ingest.recorded_tracks: raw to keep them as read)")
    if s["cloud_topic"]:
        lines.append(f"clouds   {s['cloud_frames']} frames from {s['cloud_topic']} -> visibility.npz")
    else:
        lines.append("clouds   none (no visibility map; later stages use the tracks' extent)")
    return lines


def report_lines(outputs: Mapping[str, str]) -> list[str]:
    """``fipp report``: the page and the other files."""
    return [f"report   {outputs['html']}",
            f"also     {', '.join(Path(p).name for k, p in outputs.items() if k != 'html')}"]


def batch_lines(batch: BatchResult) -> list[str]:
    """``fipp run``: one line per report (with the validation verdict), the MCAP, the index."""
    lines = []
    for r in batch.results:
        verdict = {True: "PASS", False: "FAIL", None: "n/a"}[r.validation_passed]
        lines.append(f"report   {r.report.get(layout.REPORT_HTML, r.session.path)}  (validation {verdict})")
        if not batch.is_batch and layout.MCAP in r.report:
            lines.append(f"foxglove {r.report[layout.MCAP]}  (open with the recording in Foxglove)")
            lines.append(f"metrics  {r.report.get(layout.METRICS, '')}")
    if batch.index is not None:
        lines.append(f"index    {batch.index}")
    return lines


def experiment_lines(doc: Mapping[str, Any], written: Mapping[str, str]) -> list[str]:
    """``fipp experiment``: one line per scenario and planner, FIPP minus TR, the files."""
    lines = [f"{'scenario':13s} {'planner':10s} {'violations (95% CI)':24s} {'efficiency m/s (95% CI)':28s} "
             f"{'success':>7s} {'plan ms':>8s}"]
    for sc, by in doc["scenarios"].items():
        for pl, a in by.items():
            v, vc, e, ec = a["violations_mean"], a["violations_ci95"], a["efficiency_mps_mean"], a["efficiency_ci95"]
            lines.append(f"{sc:13s} {pl:10s} {v:5.2f} [{vc[0]:5.2f}, {vc[1]:5.2f}]      "
                         f"{e:5.3f} [{ec[0]:5.3f}, {ec[1]:5.3f}]      {a['success_rate']:7.2f} "
                         f"{a['planning_ms_mean']:8.1f}")
    for sc, by in doc["paired_differences"].items():
        for name, d in by.items():
            lines.append(f"{sc:13s} {name.replace('_minus_', ' - '):16s} violations {d['violations_diff_mean']:+.2f} "
                         f"[{d['violations_diff_ci95'][0]:+.2f}, {d['violations_diff_ci95'][1]:+.2f}], efficiency "
                         f"{d['efficiency_mps_diff_mean']:+.3f} [{d['efficiency_mps_diff_ci95'][0]:+.3f}, "
                         f"{d['efficiency_mps_diff_ci95'][1]:+.3f}] m/s over {d['pairs']} seeds")
    lines.append(f"time     {doc['wall_s']:.1f} s with {doc['workers']} worker(s)")
    lines.append(f"wrote    {written['json']}, {written.get('html', '')}, {written['episodes']}/"
                 + (f", {written['mcap']}" if "mcap" in written else ""))
    return lines


def score_lines(s: Mapping[str, Any]) -> list[str]:
    """``fipp score``: the scores, what was scored against, the gate."""
    lines = [f"session  {s['session']}"]
    if not s.get("scored"):
        return [*lines, f"score    not scored: {s.get('why', 'no truth')}"]
    lines += [
        f"truth    {s['truth']}: {s['truth_people']} people {s['counted']}, "
        f"{s['truth_objects']} positions in {s['frames']} frames; {s['tracks']} tracks",
        f"MOTA     {_m(s['mota'], '')}   MOTP {_m(s['motp_m'])}   IDF1 {_m(s['idf1'], '')}   (gate {s['gate_m']:g} m)",
        f"errors   {s['id_switches']} ID switches, {s['false_positives']} false positives, {s['misses']} misses; "
        f"precision {_m(s['precision'], '')}, recall {_m(s['recall'], '')}",
    ]
    if s.get("truth_kind") == "labels":
        pairing = s.get("pairing") or {}
        lines.insert(2, f"labels   {s.get('labelled_legs')} legs in {s.get('labelled_scans')} labelled scans "
                        f"({s.get('labelled_scans_empty')} with nobody) of {s.get('scans')}, paired within "
                        f"{pairing.get('pair_max_m', float('nan')):g} m; {s.get('track_rows_left_out')} track "
                        "positions at unlabelled scans left out")
    return lines
