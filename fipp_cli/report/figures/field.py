"""Flow-field figures: speed map with arrows, for one frame or for the time average.

``draw_field(ax, field, frame=None)`` draws onto any axes (other stages draw paths on
top); ``field_figures(field, out_dir)`` writes ``flow_frame.png`` and ``flow_mean.png``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from ... import layout
from ...flow.field import FlowField
from ...session import atomic_path

MAX_ARROWS = 40  # per axis


def _frame_arrays(field: FlowField, frame: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    if frame is None:
        u, v, known = field.mean()
        return u, v, known, "time-averaged"
    k = int(frame) % max(len(field.times), 1)
    t = field.times[k] - field.times[0] if len(field.times) else 0.0
    return field.u[k], field.v[k], field.known[k], f"frame {k} (t = {t:.1f} s)"


def draw_field(ax: Any, field: FlowField, frame: int | None = None, arrows: bool = True,
               colorbar: bool = True) -> Any:
    """Draw the speed (m/s, grey where unknown) and flow arrows of frame ``frame``
    (an index into ``field.times``; None = the time average over known frames) on ``ax``.
    Returns the image artist."""
    g = field.grid
    if len(field.times) == 0:
        ax.set_title("empty flow field")
        return None
    u, v, known, label = _frame_arrays(field, frame)
    speed = np.where(known, np.hypot(u, v), np.nan)
    cmap = plt.get_cmap("viridis").with_extremes(bad="#dddddd")
    vmax = float(np.nanpercentile(speed, 99)) if np.isfinite(speed).any() else 1.0
    im = ax.imshow(np.ma.masked_invalid(speed), origin="lower", extent=g.extent, cmap=cmap,
                   vmin=0.0, vmax=max(vmax, 1e-3), interpolation="nearest")
    if arrows:
        step = max(1, int(np.ceil(max(g.nx, g.ny) / MAX_ARROWS)))
        xs, ys = g.mesh()
        sl = (slice(step // 2, None, step), slice(step // 2, None, step))
        su, sv = u[sl], v[sl]
        s = np.hypot(su, sv)
        m = known[sl] & (s > 1e-3)
        if m.any():
            # an arrow of the 75th-percentile speed spans one arrow spacing
            vref = max(float(np.percentile(s[m], 75)), 1e-3)
            ax.quiver(xs[sl][m], ys[sl][m], su[m], sv[m], color="white", angles="xy",
                      scale_units="xy", scale=vref / (step * g.resolution), width=0.003, headwidth=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"flow ({field.model}), {label}")
    if colorbar:
        ax.figure.colorbar(im, ax=ax, label="speed (m/s)", shrink=0.8)
    return im


def _save(fig: Any, dest: Path) -> Path:
    with atomic_path(dest) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return dest


def field_figures(field: FlowField, out_dir: str | Path, frame: int | None = None) -> list[Path]:
    """Write ``flow_frame.png`` (frame ``frame``; default the one with most moving cells)
    and ``flow_mean.png`` (time average) into ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    if frame is None and len(field.times):
        frame = int(np.argmax(field.moving_counts()))
    paths = []
    for name, fr in ((layout.FLOW_FRAME_PNG, frame), (layout.FLOW_MEAN_PNG, None)):
        fig, ax = plt.subplots(figsize=(7, 6))
        draw_field(ax, field, fr)
        paths.append(_save(fig, out_dir / name))
    return paths
