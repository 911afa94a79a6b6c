"""Inputs and outputs of people detection: one scan in, one table of detections out."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from .background import StaticMask

#: columns of the detection table (``detections.parquet``), in this order
DETECTION_COLUMNS: tuple[str, ...] = ("t", "x", "y", "n_points", "size", "height", "score", "is_person")
_DTYPES = {
    "t": "float64",
    "x": "float64",
    "y": "float64",
    "n_points": "int64",
    "size": "float64",
    "height": "float64",
    "score": "float64",
    "is_person": "bool",
}


@dataclass(frozen=True)
class CloudScan:
    """One 3D LiDAR sweep already transformed into the fixed frame.

    ``t`` stamp (s, recording clock); ``points`` (n, 3+) float32/float64 x, y, z in the
    fixed frame (extra columns are ignored); ``sensor_pose`` (x, y, z, yaw) of the sensor
    in the fixed frame (m, rad), used for ranges, the free space of the background map and
    the centroid correction.
    """

    t: float
    points: np.ndarray
    sensor_pose: tuple[float, float, float, float]


@dataclass(frozen=True)
class LaserScan2D:
    """One ``sensor_msgs/LaserScan`` with the pose of its frame in the fixed frame.

    Beam ``i`` points at ``angle_min + i * angle_increment`` (rad, sensor frame);
    ``ranges`` (m) outside ``[range_min, range_max]``, inf or NaN mean no return.
    ``sensor_pose`` is (x, y, yaw) in the fixed frame (m, rad).
    """

    t: float
    angle_min: float
    angle_increment: float
    ranges: np.ndarray
    range_min: float
    range_max: float
    sensor_pose: tuple[float, float, float]


@dataclass
class DetectStats:
    """What detection used and what it dropped (with counts, never silently)."""

    scans: int = 0
    scans_dropped: int = 0  # non-finite stamp or pose, or not a valid array
    empty_scans: int = 0  # no usable point after dropping non-finite ones
    points_dropped_nonfinite: int = 0
    beams_dropped_nonfinite: int = 0  # NaN / inf ranges of 2D scans
    clusters: int = 0
    people: int = 0

    def to_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class DetectionTable:
    """Detections of every scan (``table``, columns ``DETECTION_COLUMNS``), the stamps
    of every scan used (``scan_times``, also those with no detection), ``stats`` and the model."""

    table: pd.DataFrame
    scan_times: np.ndarray
    stats: DetectStats = field(default_factory=DetectStats)
    model: dict[str, Any] | None = None  # the learned classifier used (``DetectorModel.describe()``), None: rules
    legs: pd.DataFrame | None = None  # 2D with ``laser.people_from: leg_tracks``: every leg (``detect/legs.py``)
    static: StaticMask | None = None  # the detector's map of static (rules) or occupied (model) cells

    def people(self) -> pd.DataFrame:
        """The rows classified as people."""
        return self.table[self.table["is_person"].to_numpy()]

    def __len__(self) -> int:
        return len(self.table)


def empty_detections() -> pd.DataFrame:
    return pd.DataFrame({c: pd.Series([], dtype=d) for c, d in _DTYPES.items()})


def detections_frame(t: float, x: np.ndarray, y: np.ndarray, n: np.ndarray, size: np.ndarray, height: np.ndarray,
                     score: np.ndarray, is_person: np.ndarray) -> pd.DataFrame:
    """One scan's detections as a typed frame."""
    return pd.DataFrame(
        {
            "t": np.full(len(x), t, dtype=np.float64),
            "x": np.asarray(x, np.float64),
            "y": np.asarray(y, np.float64),
            "n_points": np.asarray(n, np.int64),
            "size": np.asarray(size, np.float64),
            "height": np.asarray(height, np.float64),
            "score": np.asarray(score, np.float64),
            "is_person": np.asarray(is_person, bool),
        }
    )


def concat_detections(parts: list[pd.DataFrame]) -> pd.DataFrame:
    parts = [p for p in parts if len(p)]
    if not parts:
        return empty_detections()
    return pd.concat(parts, ignore_index=True).astype(_DTYPES)
