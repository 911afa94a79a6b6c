"""Cross-check against a published CLiFF-map (a map of dynamics built independently).

A CLiFF-map CSV (as shipped by the CLiFF-LHMP authors) has one row per mixture component
of a cell: ``x, y, motion_angle, speed, cov(4), weight, motion_ratio, observation_ratio``
(m, rad, m/s). The cell's dominant direction is the angle of its heaviest component; we
compare it with the direction of our field's time-averaged velocity at the cell centre.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..errors import BadInputError
from ..flow.field import FlowField
from ..tracks import Tracks

CLIFF_COLUMNS: tuple[str, ...] = (
    "x", "y", "motion_angle", "speed", "c00", "c01", "c10", "c11", "weight", "motion_ratio", "observation_ratio",
)


def read_cliff(path: str | Path) -> pd.DataFrame:
    """Read a CLiFF-map CSV (no header, 11 numeric columns) into a DataFrame."""
    path = Path(path)
    try:
        df = pd.read_csv(path, header=None, dtype=float)
    except FileNotFoundError:
        raise BadInputError("no such file", path) from None
    except (ValueError, pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise BadInputError(f"not a CLiFF-map CSV: {str(exc).splitlines()[0]}", path) from None
    if df.shape[1] != len(CLIFF_COLUMNS):
        raise BadInputError(f"CLiFF-map CSV needs {len(CLIFF_COLUMNS)} columns, found {df.shape[1]}", path)
    df.columns = list(CLIFF_COLUMNS)
    if not np.isfinite(df[["x", "y", "motion_angle", "weight"]].to_numpy()).all():
        raise BadInputError("CLiFF-map CSV holds NaN or inf", path)
    return df


def dominant_directions(cliff: pd.DataFrame) -> pd.DataFrame:
    """One row per cell: ``x, y, angle`` (rad), ``speed`` (m/s), ``weight`` of the heaviest component."""
    idx = cliff.groupby(["x", "y"])["weight"].idxmax()
    dom = cliff.loc[idx, ["x", "y", "motion_angle", "speed", "weight", "motion_ratio"]]
    return dom.rename(columns={"motion_angle": "angle"}).reset_index(drop=True)


@dataclass(frozen=True)
class CliffComparison:
    """Per-cell angle between CLiFF's dominant direction and our mean flow direction."""

    cells: pd.DataFrame  # x, y, cliff_angle, ours_angle, ours_speed, angle_deg, compared
    min_speed_mps: float

    @property
    def compared(self) -> int:
        return int(self.cells["compared"].sum())

    def summary(self) -> dict[str, Any]:
        a = self.cells.loc[self.cells["compared"], "angle_deg"].to_numpy()
        out: dict[str, Any] = {
            "cliff_cells": int(len(self.cells)),
            "cells_compared": int(a.size),
            "min_speed_mps": self.min_speed_mps,
        }
        if a.size:
            out.update(
                mean_angle_deg=float(a.mean()),
                median_angle_deg=float(np.median(a)),
                within_30_deg=float((a <= 30).mean()),
                within_90_deg=float((a <= 90).mean()),
                opposite_150_deg=float((a >= 150).mean()),
                axial_mean_deg=float(np.minimum(a, 180 - a).mean()),
            )
            near = self.cells.loc[self.cells["compared"], "nearest_component_deg"].to_numpy()
            out.update(nearest_component_mean_deg=float(np.nanmean(near)),
                       nearest_component_median_deg=float(np.nanmedian(near)))
        return out


def compare_cliff(field: FlowField, cliff: pd.DataFrame, min_speed_mps: float = 0.05) -> CliffComparison:
    """Compare ``field``'s time-averaged direction with each CLiFF cell's dominant direction.

    A cell is compared when our field was ever known there and its mean speed is at
    least ``min_speed_mps``; the angle is in [0, 180] degrees.
    """
    dom = dominant_directions(cliff)
    u, v, known = field.mean()
    mean_field = FlowField(
        field.grid, np.zeros(1), u[None].astype(np.float32), v[None].astype(np.float32), known[None], field.model,
    )
    known_f = FlowField(
        field.grid, np.zeros(1), known[None].astype(np.float32), np.zeros((1, *known.shape), np.float32), known[None],
    )
    x, y = dom["x"].to_numpy(), dom["y"].to_numpy()
    su, sv = mean_field.sample(x, y, 0.0)
    kn, _ = known_f.sample(x, y, 0.0)
    speed = np.hypot(su, sv)
    ours = np.arctan2(sv, su)
    diff = np.abs((ours - dom["angle"].to_numpy() + np.pi) % (2 * np.pi) - np.pi)
    compared = (kn > 0.5) & (speed >= min_speed_mps)
    # the nearest of all the cell's components (a CLiFF cell is a mixture: flows in several directions)
    comp = cliff.merge(pd.DataFrame({"x": x, "y": y, "ours": ours}), on=["x", "y"])
    comp["d"] = np.abs((comp["ours"] - comp["motion_angle"] + np.pi) % (2 * np.pi) - np.pi)
    nearest = comp.groupby(["x", "y"])["d"].min()
    near = nearest.reindex(pd.MultiIndex.from_arrays([x, y])).to_numpy()
    cells = pd.DataFrame({
        "x": x, "y": y, "cliff_angle": dom["angle"].to_numpy(), "cliff_weight": dom["weight"].to_numpy(),
        "ours_angle": ours, "ours_speed": speed, "angle_deg": np.degrees(diff),
        "nearest_component_deg": np.degrees(near), "compared": compared,
    })
    return CliffComparison(cells, float(min_speed_mps))


def track_directions_vs_cliff(tracks: Tracks, cliff: pd.DataFrame, min_speed_mps: float = 0.05) -> CliffComparison:
    """The reference for :func:`compare_cliff`: per CLiFF cell, the direction of the mean
    velocity of the tracked rows inside the cell (0.5 cell-size box) against its dominant
    direction. It bounds what any field built from these tracks can reach."""
    dom = dominant_directions(cliff)
    xs = np.sort(dom["x"].unique())
    size = float(np.median(np.diff(xs))) if len(xs) > 1 else 0.5
    tab = tracks.table
    px, py = tab["x"].to_numpy(), tab["y"].to_numpy()
    vx, vy = tab["vx"].to_numpy(), tab["vy"].to_numpy()
    moving = np.hypot(vx, vy) >= min_speed_mps
    ix = np.floor((px - xs.min()) / size + 0.5).astype(np.int64)
    ys = np.sort(dom["y"].unique())
    iy = np.floor((py - ys.min()) / size + 0.5).astype(np.int64)
    key = pd.DataFrame({"ix": ix[moving], "iy": iy[moving], "vx": vx[moving], "vy": vy[moving]})
    sums = key.groupby(["ix", "iy"])[["vx", "vy"]].sum()
    cix = np.floor((dom["x"].to_numpy() - xs.min()) / size + 0.5).astype(np.int64)
    ciy = np.floor((dom["y"].to_numpy() - ys.min()) / size + 0.5).astype(np.int64)
    got = sums.reindex(pd.MultiIndex.from_arrays([cix, ciy]))
    mvx, mvy = got["vx"].to_numpy(), got["vy"].to_numpy()
    has = np.isfinite(mvx)
    mean_ang = np.arctan2(np.nan_to_num(mvy), np.nan_to_num(mvx))
    diff = np.abs((mean_ang - dom["angle"].to_numpy() + np.pi) % (2 * np.pi) - np.pi)
    comp = cliff.merge(pd.DataFrame({"x": dom["x"], "y": dom["y"], "ours": mean_ang}), on=["x", "y"])
    comp["d"] = np.abs((comp["ours"] - comp["motion_angle"] + np.pi) % (2 * np.pi) - np.pi)
    near = comp.groupby(["x", "y"])["d"].min().reindex(pd.MultiIndex.from_arrays([dom["x"], dom["y"]])).to_numpy()
    cells = pd.DataFrame({
        "x": dom["x"], "y": dom["y"], "cliff_angle": dom["angle"], "cliff_weight": dom["weight"],
        "ours_angle": mean_ang, "ours_speed": np.hypot(np.nan_to_num(mvx), np.nan_to_num(mvy)),
        "angle_deg": np.degrees(diff), "nearest_component_deg": np.degrees(near), "compared": has,
    })
    return CliffComparison(cells, float(min_speed_mps))
