"""Report figures: the recording at a glance and the flow field over time.

``recording_figure`` draws every track (and the sensor's path) in the fixed frame and the
number of people tracked over time; ``flow_frames_figure`` draws a few flow frames evenly
spread over the recording with ``field.draw_field``.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from ... import layout
from ...flow.field import FlowField
from ...session import atomic_path
from .field import draw_field

RECORDING_PNG = layout.REPORT_RECORDING_PNG
FRAMES_PNG = layout.REPORT_FLOW_FRAMES_PNG


def _save(fig: Figure, dest: Path) -> Path:
    try:
        with atomic_path(dest) as tmp:
            fig.savefig(tmp, format="png", dpi=100, bbox_inches="tight")
    finally:
        plt.close(fig)
    return dest


def frame_indices(n_frames: int, count: int) -> list[int]:
    """``count`` frame indices evenly spread over ``n_frames`` (first and last included)."""
    if n_frames <= 0:
        return []
    return sorted({int(round(x)) for x in np.linspace(0, n_frames - 1, min(count, n_frames))})


def flow_frames_figure(field: FlowField, count: int, dest: str | Path) -> Path:
    """Write ``count`` flow frames (speed and arrows) evenly spread over the recording."""
    ks = frame_indices(len(field.times), count) or [0]
    cols = 2 if len(ks) > 1 else 1
    rows = int(np.ceil(len(ks) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(6.2 * cols, 5.0 * rows), squeeze=False)
    for ax, k in zip(axes.ravel(), ks, strict=False):
        draw_field(ax, field, k)
    for ax in axes.ravel()[len(ks):]:
        ax.axis("off")
    fig.tight_layout()
    return _save(fig, Path(dest))


def recording_figure(tracks: pd.DataFrame, poses: pd.DataFrame | None, frame: str, dest: str | Path,
                     max_tracks: int = 400) -> Path:
    """Write the tracks (one colour each) and sensor path in ``frame``, and people per frame over time."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [1.25, 1]})
    t0 = float(tracks["t"].min()) if len(tracks) else 0.0
    ids = np.unique(tracks["id"].to_numpy())
    keep = (
        set(ids[np.unique(np.linspace(0, len(ids) - 1, min(len(ids), max_tracks)).round().astype(int))])
        if len(ids)
        else set()
    )
    cmap = plt.get_cmap("tab20")
    for i, (tid, g) in enumerate(tracks.groupby("id", sort=True)):
        if tid in keep:
            ax.plot(g["x"].to_numpy(), g["y"].to_numpy(), lw=0.8, color=cmap(i % 20), alpha=0.8)
    if poses is not None and len(poses):
        ax.plot(poses["x"].to_numpy(), poses["y"].to_numpy(), "k-", lw=2, label="sensor")
        ax.plot(poses["x"].iloc[0], poses["y"].iloc[0], "ks", ms=6)
        ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    ax.set_xlabel(f"x (m, {frame or 'fixed frame'})")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{len(ids)} tracks" + (f" ({len(keep)} drawn)" if len(keep) < len(ids) else ""))
    per = tracks.groupby("t").size()
    ax2.plot(per.index.to_numpy() - t0, per.to_numpy(), color="tab:blue")
    ax2.set_xlabel("time since start (s)")
    ax2.set_ylabel("people tracked")
    ax2.set_ylim(bottom=0)
    ax2.grid(alpha=0.3)
    ax2.set_title("people tracked per frame")
    fig.tight_layout()
    return _save(fig, Path(dest))
