"""People from raw LiDAR (placeholder docstring, completed below)."""

from .types import DETECTION_COLUMNS, CloudScan, DetectionTable, DetectStats, LaserScan2D
from .clouds import build_background, detect_clouds, iter_detect_clouds

__all__ = ["DETECTION_COLUMNS", "CloudScan", "DetectionTable", "DetectStats", "LaserScan2D", "build_background",
           "detect_clouds", "iter_detect_clouds"]
