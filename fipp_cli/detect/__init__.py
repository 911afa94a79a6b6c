"""People from raw LiDAR, offline: detect pedestrians in 3D point clouds or 2D laser
scans, track them, score tracks against ground truth.

Public API (all pure functions of typed inputs; they raise ``FippError`` kinds and never
print; ``docs/detection.md`` explains every step and setting with measured numbers)::

    detect_clouds(scans, cfg=DetectConfig(), progress=None) -> DetectionTable
        scans: Callable[[], Iterable[CloudScan]]   # two passes, memory flat (preferred)
             | Iterable[CloudScan]                 # read once, keeps reduced scans
    detect_scans(scans, cfg=DetectConfig(), progress=None) -> DetectionTable
        scans: Callable[[], Iterable[LaserScan2D]] | Iterable[LaserScan2D]
    track(detections: DetectionTable | pandas.DataFrame, cfg=DetectConfig()) -> pandas.DataFrame
        # columns t, frame, id, x, y, vx, vy (fipp_cli.tracks.TRACK_COLUMNS)
    score_tracks(tracks, truth, gate_m=0.5) -> TrackScores
        # MOTA, MOTP (m), IDF1, ID switches, false positives, misses (motmetrics)

    # streaming pieces for a pipeline stage that drives the passes itself
    build_background(scans: Iterable[CloudScan], cfg) -> StaticMask          # pass 1
    iter_detect_clouds(scans: Iterable[CloudScan], static, cfg) -> Iterator[DataFrame]  # pass 2

Inputs: ``CloudScan(t, points (n, 3) fixed frame, sensor_pose (x, y, z, yaw))`` and
``LaserScan2D(t, angle_min, angle_increment, ranges, range_min, range_max, sensor_pose
(x, y, yaw))``. Output of detection: ``DetectionTable.table`` with ``DETECTION_COLUMNS``
= ``t, x, y, n_points, size, height, score, is_person`` (one row per reported cluster or
person; this is ``detections.parquet``), ``scan_times`` (every scan used) and ``stats``
(scans and points dropped, with counts). Settings: ``fipp_cli.config.detect.DetectConfig``
(sections ``cloud``, ``laser``, ``tracking``).

Static person-sized objects (bins, pillars): removed by the background test (cells
occupied in most scans that observed them); the tracker's ``min_travel_m`` drops what a
short recording's background could not learn.

Learned classifiers (the default of both paths; ``classifier: rules`` keeps the thresholds):
``laser_features`` / ``cloud_features`` compute the features, ``model.DetectorModel`` (trees as
plain arrays, no pickle; the packaged ones in ``models/``) scores them, ``train`` /
``train_clouds`` fit new ones from labelled recordings (``fipp train-detector``), ``labels``
reads leg labels, ``sanity`` says when tracks look like clutter, ``legs.track_scans`` tracks 2D
detections (``legs`` pairs leg tracks instead, an option).
"""

from .background import BackgroundGrid, StaticMask
from .clouds import build_background, detect_clouds, iter_detect_clouds
from .laser import detect_scans
from .score import TrackScores, score_tracks
from .track import track
from .types import DETECTION_COLUMNS, CloudScan, DetectionTable, DetectStats, LaserScan2D

__all__ = [
    "DETECTION_COLUMNS",
    "BackgroundGrid",
    "CloudScan",
    "DetectStats",
    "DetectionTable",
    "LaserScan2D",
    "StaticMask",
    "TrackScores",
    "build_background",
    "detect_clouds",
    "detect_scans",
    "iter_detect_clouds",
    "score_tracks",
    "track",
]
