"""Every file name of a session folder, defined once.

A session folder holds what the stages wrote (all atomically: a temporary file in the same
folder, then rename):

- ``session.json`` (:data:`SESSION`): what was ingested, from where, in which frame, with which
  configuration, and one record per stage (``fipp_cli.schema.SessionInfo``);
- ``tracks.parquet`` (:data:`TRACKS`): the track table (``fipp_cli.tracks``; on disk the ``id``
  column is named ``track_id``: ``t`` s, ``frame``, ``track_id``, ``x``, ``y`` m, ``vx``, ``vy`` m/s);
- ``poses.parquet`` (:data:`POSES`): sensor pose per point-cloud frame (``t, x, y, yaw``), when
  clouds exist;
- ``visibility.npz`` (:data:`VISIBILITY`), when clouds exist: read as
  ``fipp_cli.schema.VisibilityMap`` (observed cells per frame, static obstacles);
- ``flow.npz`` (:data:`FLOW`, extract), ``validation.parquet`` (validate), ``plan.*`` and
  ``plan_compare.*`` (plan), ``metrics.json``, ``report.html``, ``report.md``, ``fipp.mcap``
  (report), and the figures below.
"""

from __future__ import annotations

SESSION = "session.json"
TRACKS = "tracks.parquet"
POSES = "poses.parquet"
VISIBILITY = "visibility.npz"

FLOW = "flow.npz"
FLOW_FRAME_PNG = "flow_frame.png"
FLOW_MEAN_PNG = "flow_mean.png"

VALIDATION = "validation.parquet"
VALIDATION_PATHS_PNG = "validation_paths.png"
VALIDATION_ERRORS_PNG = "validation_errors.png"
VALIDATION_HORIZON_PNG = "validation_horizon.png"
VALIDATION_CLIFF_PNG = "validation_cliff.png"
VALIDATION_WORST_PNG = "validation_worst.png"

PLAN_CSV = "plan.csv"
PLAN_JSON = "plan.json"
PLAN_PNG = "plan.png"
PLAN_COMPARE_JSON = "plan_compare.json"
PLAN_COMPARE_PNG = "plan_compare.png"

METRICS = "metrics.json"
REPORT_HTML = "report.html"
REPORT_MD = "report.md"
MCAP = "fipp.mcap"
REPORT_RECORDING_PNG = "report_recording.png"
REPORT_FLOW_FRAMES_PNG = "report_flow_frames.png"

#: Prefix of every temporary file or folder fipp writes before renaming it into place.
TMP_PREFIX = ".fipp-tmp-"
PLAN_POLICY = "plan_policy.npz"
INDEX_HTML = "index.html"
DETECTIONS = "detections.parquet"
TRACK_SCORES = "track_scores.json"
DETECTION_FRAME = "detection_frame.npz"
DETECTION_PNG = "report_detection.png"
TRACK_COUNT_PNG = "report_track_count.png"
