"""Figures of people detected in raw sensor data: one scan's points with its detections and tracks
(bird's-eye view, fixed frame), and the number of tracks over time."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from .overview import _save


def detection_figure(snapshot: dict[str, np.ndarray], detections: pd.DataFrame, tracks: pd.DataFrame,
                     frame: str, dest: str | Path) -> Path:
    """The scan of ``snapshot`` (points, grey by height), its detections (people red, other clusters
    grey) and the tracks at its stamp (blue, with ids and velocity arrows)."""
    t = float(snapshot["t"])
    pts = np.asarray(snapshot["points"], dtype=np.float64)
    pose = np.asarray(snapshot["sensor_pose"], dtype=np.float64)
    fig, ax = plt.subplots(figsize=(8, 7))
    if len(pts):
        ax.scatter(pts[:, 0], pts[:, 1], s=0.3, c=np.clip(pts[:, 2] - pose[2], -2, 1), cmap="Greys_r", alpha=0.5,
                   linewidths=0, rasterized=True)
    det = detections[np.abs(detections["t"].to_numpy(np.float64) - t) <= 1e-6]
    others = det[~det["is_person"].to_numpy(bool)]
    people = det[det["is_person"].to_numpy(bool)]
    ax.scatter(others["x"], others["y"], s=30, facecolors="none", edgecolors="tab:gray", label="other clusters")
    ax.scatter(people["x"], people["y"], s=50, marker="x", color="tab:red", label="person detections")
    now = tracks[np.abs(tracks["t"].to_numpy(np.float64) - t) <= 1e-6]
    ax.scatter(now["x"], now["y"], s=160, facecolors="none", edgecolors="tab:blue", linewidths=1.5, label="tracks")
    ax.quiver(now["x"], now["y"], now["vx"], now["vy"], color="tab:blue", angles="xy", scale_units="xy", scale=1.0,
              width=0.003)
    for _, row in now.iterrows():
        ax.annotate(str(int(row["id"])), (row["x"], row["y"]), xytext=(5, 5), textcoords="offset points", fontsize=8,
                    color="tab:blue")
    ax.plot([pose[0]], [pose[1]], marker="^", color="black", markersize=9, label="sensor")
    ax.set_aspect("equal")
    ax.set_xlabel(f"x in '{frame}' (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Detections and tracks of the scan at t = {t - float(tracks['t'].min()):.1f} s "
                 f"({len(people)} people detected, {len(now)} tracked)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=5, fontsize=8, frameon=False)
    return _save(fig, Path(dest))


def track_count_figure(tracks: pd.DataFrame, detections: pd.DataFrame | None, dest: str | Path) -> Path:
    """People tracked per scan over time (and person detections per scan, when known)."""
    fig, ax = plt.subplots(figsize=(8, 3.2))
    t0 = float(tracks["t"].min()) if len(tracks) else 0.0
    per = tracks.groupby("t").size()
    ax.step(per.index.to_numpy() - t0, per.to_numpy(), where="post", color="tab:blue", label="tracks")
    if detections is not None and len(detections):
        people = detections[detections["is_person"].to_numpy(bool)].groupby("t").size()
        ax.step(people.index.to_numpy() - t0, people.to_numpy(), where="post", color="tab:red", alpha=0.6,
                label="person detections")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("people per scan")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, Path(dest))
