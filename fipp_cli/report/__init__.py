"""Reports: figures, HTML/Markdown/JSON reports, Foxglove MCAP, regression comparison.

``write_report(session, cfg)`` writes, into the session folder, ``report.html`` (self-contained),
``report.md``, ``metrics.json`` (every number, stable keys) and ``fipp.mcap`` (Foxglove
channels), plus the report's own figures. See docs/report.md.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

    from ..config import FippConfig
    from ..flow.field import FlowField
    from ..session import Session

from .. import layout
from ..layout import REPORT_HTML, REPORT_MD

__all__ = ["REPORT_HTML", "REPORT_MD", "write_report"]


def write_report(
    session: Session,
    cfg: FippConfig,
    field: FlowField | None = None,
    progress: Callable[[int, int], None] | None = None,
    config_source: str = "this run",
    paths: Any = None,
) -> dict[str, Path]:
    """Write the report files of ``session``; return ``{role: path}`` of every file written.

    Reads what the stages left in the session (whatever subset exists); draws the figures the
    stages did not (flow figures when missing, the recording overview, a few flow frames).
    ``paths``: the reconstruction paths of the validate stage of this run (``fipp.mcap`` shows
    them; without, they are integrated again here).
    """
    from ..session import write_json_atomic
    from .figures.field import field_figures
    from .figures.overview import FRAMES_PNG, RECORDING_PNG, flow_frames_figure, recording_figure
    from .foxglove import MCAP_FILE, reconstruction_paths, write_mcap
    from .html import write_html
    from .markdown import write_markdown
    from .metrics import METRICS_FILE, collect, metrics_document

    steps = 6
    tick = progress or (lambda done, total: None)
    tick(0, steps)
    data = collect(session, cfg, field, config_source)
    written: dict[str, Path] = {}
    figures: dict[str, str] = {}
    if data.tracks is not None and len(data.tracks):
        recording_figure(data.tracks, data.poses, data.info.fixed_frame, session.file(RECORDING_PNG))
        figures["recording"] = RECORDING_PNG
        written["figure_recording"] = session.file(RECORDING_PNG)
        written.update(_people_figures(session, data.tracks, data.info.fixed_frame, figures))
    tick(1, steps)
    if data.field is not None and len(data.field.times):
        if not (session.file(layout.FLOW_MEAN_PNG).is_file() and session.file(layout.FLOW_FRAME_PNG).is_file()):
            field_figures(data.field, session.path)
        figures["flow_mean"] = layout.FLOW_MEAN_PNG
        figures["flow_frame"] = layout.FLOW_FRAME_PNG
        flow_frames_figure(data.field, cfg.report.flow_frames, session.file(FRAMES_PNG))
        figures["flow_frames"] = FRAMES_PNG
        written["figure_flow_frames"] = session.file(FRAMES_PNG)
    tick(2, steps)
    if data.plans:
        from_compare = "inputs" in data.plans and session.recorded(layout.PLAN_COMPARE_PNG)
        name = layout.PLAN_COMPARE_PNG if from_compare else layout.PLAN_PNG
        if session.recorded(name):
            figures["plan"] = name
    doc = metrics_document(data)
    write_json_atomic(session.file(METRICS_FILE), doc)
    written["metrics"] = session.file(METRICS_FILE)
    tick(3, steps)
    written["html"] = write_html(data, figures, session.file(REPORT_HTML))
    written["markdown"] = write_markdown(data, figures, session.file(REPORT_MD))
    tick(4, steps)
    if cfg.report.mcap:
        if paths is None:
            paths = reconstruction_paths(data, cfg)
        written["mcap"] = write_mcap(data, cfg, session.file(MCAP_FILE), doc, paths)
    tick(6, steps)
    return written


__all__ = ["REPORT_HTML", "REPORT_MD", "write_report"]


def _people_figures(session: Session, tracks: pd.DataFrame, frame: str, figures: dict[str, str]) -> dict[str, Path]:
    """The detection figures of a session whose people fipp detected (none otherwise)."""
    import numpy as np
    import pandas as pd

    from .figures.detection import detection_figure, track_count_figure

    det_path, snap_path = session.file(layout.DETECTIONS), session.file(layout.DETECTION_FRAME)
    if not det_path.is_file():
        return {}
    detections = pd.read_parquet(det_path)
    written = {"figure_track_count": track_count_figure(tracks, detections, session.file(layout.TRACK_COUNT_PNG))}
    figures["track_count"] = layout.TRACK_COUNT_PNG
    if snap_path.is_file():
        with np.load(snap_path, allow_pickle=False) as z:
            snapshot = {k: z[k] for k in ("t", "points", "sensor_pose")}
        written["figure_detection"] = detection_figure(snapshot, detections, tracks, frame,
                                                       session.file(layout.DETECTION_PNG))
        figures["detection"] = layout.DETECTION_PNG
    return written
