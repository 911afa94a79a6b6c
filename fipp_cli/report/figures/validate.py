"""Validation figures: tracked (blue) vs predicted (red) paths over the field (the paper's
Fig. 3 c/d), per-track error histogram, forecast error against lead time, CLiFF angles."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from ... import layout
from ...flow.field import FlowField
from ...session import atomic_path
from ...validate.cliff import CliffComparison
from ...validate.protocols import ValidationResult

PATHS_PNG = layout.VALIDATION_PATHS_PNG
HIST_PNG = layout.VALIDATION_ERRORS_PNG
HORIZON_PNG = layout.VALIDATION_HORIZON_PNG
CLIFF_PNG = layout.VALIDATION_CLIFF_PNG
WORST_PNG = layout.VALIDATION_WORST_PNG


def _save(fig: Any, dest: Path) -> Path:
    with atomic_path(dest) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return dest


def _draw_background(ax: Any, field: FlowField) -> None:
    try:
        from .field import draw_field
    except ImportError:  # pragma: no cover - the field figure module ships with extract
        u, v, known = field.mean()
        ax.imshow(np.where(known, np.hypot(u, v), np.nan), origin="lower", extent=field.grid.extent, cmap="viridis")
        return
    draw_field(ax, field, None, arrows=True, colorbar=True)


def paths_figure(result: ValidationResult, field: FlowField, dest: Path, n_tracks: int = 40) -> Path:
    """Tracked paths (blue) and reconstructed paths (red) of up to ``n_tracks`` tracks over the mean field."""
    fig, ax = plt.subplots(figsize=(8, 7))
    _draw_background(ax, field)
    p = result.paths
    if p is not None and len(p.ids):
        pick = np.unique(np.linspace(0, len(p.ids) - 1, min(n_tracks, len(p.ids))).round().astype(int))
        for j in pick:
            tr = p.tracked[j]
            pr = p.predicted[j]
            ok = np.isfinite(tr[:, 0])
            okp = np.isfinite(pr[:, 0])
            ax.plot(tr[ok, 0], tr[ok, 1], "-", color="tab:blue", lw=2.4, alpha=0.8)
            ax.plot(pr[okp, 0], pr[okp, 1], "-", color="tab:red", lw=1.0, alpha=0.9)
            ax.plot(tr[ok, 0][:1], tr[ok, 1][:1], "o", color="tab:blue", ms=3)
        ax.plot([], [], "-", color="tab:blue", label="tracked")
        ax.plot([], [], "-", color="tab:red", label="moved through the field")
        ax.legend(loc="upper right", fontsize=8)
    r = result.reconstruction
    mean = f"{r.mean_error_m:.3f} m" if r is not None and r.mean_error_m is not None else "n/a"
    ax.set_title(f"reconstruction ({result.model}): {len(p.ids) if p else 0} tracks, mean error {mean}")
    g = field.grid
    ax.set_xlim(g.extent[0], g.extent[1])
    ax.set_ylim(g.extent[2], g.extent[3])
    return _save(fig, dest)


def error_histogram(result: ValidationResult, dest: Path) -> Path:
    """Histogram of per-track mean errors: reconstruction and leave-one-out, with the threshold."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    rows = result.rows
    vals = {}
    for proto, color in (("reconstruction", "tab:blue"), ("loo", "tab:orange")):
        e = rows.loc[rows["protocol"] == proto, "flow_ade_m"].to_numpy(dtype=float)
        e = e[np.isfinite(e)]
        if e.size:
            vals[proto] = (e, color)
    lo = 1e-3
    if vals:
        hi = max(float(e.max()) for e, _ in vals.values())
        bins = np.logspace(np.log10(lo), np.log10(max(hi, 2 * result.threshold_m) * 1.01), 45)
        for proto, (e, color) in vals.items():
            ax.hist(np.clip(e, lo, bins[-1]), bins=bins.tolist(), alpha=0.55, color=color,
                    label=f"{proto} (n={e.size}, mean {e.mean():.3f} m)")
        ax.set_xscale("log")
    ax.axvline(result.threshold_m, color="k", ls="--", lw=1, label=f"threshold {result.threshold_m:g} m")
    ax.set_xlabel("per-track mean distance to the tracked path (m, log scale; below 1 mm in the first bin)")
    ax.set_ylabel("tracks")
    ax.set_title(f"validation errors ({result.model})")
    ax.legend(fontsize=8)
    return _save(fig, dest)


def horizon_figure(result: ValidationResult, dest: Path) -> Path:
    """Mean forecast error against lead time for the flow, the CVM and the blend."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    c = result.lead_curve
    if len(c):
        for p, color, label in (("flow", "tab:red", "flow field"), ("cvm", "k", "constant velocity (CVM)"),
                                ("blend", "tab:green", "blend (own velocity, then flow)"),
                                ("static", "tab:grey", "static (stays at p(t0))"),
                                ("dynamics", "tab:purple", "map of dynamics (CLiFF-LHMP style)")):
            if f"{p}_m" in c:
                ax.plot(c["lead_s"], c[f"{p}_m"], "--" if p == "static" else "-", color=color, label=label)
        ax2 = ax.twinx()
        ax2.plot(c["lead_s"], c["cases"], ":", color="grey", lw=1)
        ax2.set_ylabel("cases (dotted)", color="grey")
        ax.legend(fontsize=8, loc="upper left")
    for h in result.forecast:
        ax.axvline(h, color="grey", lw=0.6, ls="--")
    ax.set_xlabel("lead time after t0 (s)")
    ax.set_ylabel("mean displacement error (m)")
    ax.set_title(f"forecast error against horizon ({result.model}, {result.forecast_origins} origins)")
    return _save(fig, dest)


def cliff_figure(cmp: CliffComparison, field: FlowField, dest: Path) -> Path:
    """CLiFF dominant directions (black) vs our mean flow (red) per cell, and the angle histogram."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [1.4, 1]})
    _draw_background(ax, field)
    c = cmp.cells
    m = c["compared"].to_numpy()
    L = 0.35
    ax.quiver(c["x"][m], c["y"][m], L * np.cos(c["cliff_angle"][m]), L * np.sin(c["cliff_angle"][m]),
              color="k", angles="xy", scale_units="xy", scale=1, width=0.003, label="CLiFF dominant")
    ax.quiver(c["x"][m], c["y"][m], L * np.cos(c["ours_angle"][m]), L * np.sin(c["ours_angle"][m]),
              color="tab:red", angles="xy", scale_units="xy", scale=1, width=0.003, label="our mean flow")
    ax.plot(c["x"][~m], c["y"][~m], ".", color="grey", ms=2, label="CLiFF cell not compared")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title("THOR1: CLiFF-map vs flow field directions")
    a = c.loc[m, "angle_deg"].to_numpy()
    near = c.loc[m, "nearest_component_deg"].to_numpy()
    bins = np.arange(0, 181, 10)
    ax2.hist(a, bins=bins, color="tab:purple", alpha=0.6, label="vs CLiFF dominant direction")
    ax2.hist(near[np.isfinite(near)], bins=bins, color="tab:green", alpha=0.5, label="vs nearest CLiFF component")
    ax2.legend(fontsize=8)
    s = cmp.summary()
    if a.size:
        ax2.set_title(f"{a.size} cells: mean {s['mean_angle_deg']:.1f} deg, median {s['median_angle_deg']:.1f} deg")
    ax2.set_xlabel("angle between the directions (deg)")
    ax2.set_ylabel("cells")
    return _save(fig, dest)


def worst_figure(result: ValidationResult, field: FlowField, dest: Path) -> Path:
    """The worst reconstructions: tracked (blue) and moved (red) paths, where each left its
    track (x), labelled with id, error and the cause read from the track."""
    fig, ax = plt.subplots(figsize=(8, 7))
    _draw_background(ax, field)
    p = result.paths
    if p is not None and result.worst:
        where = {int(i): j for j, i in enumerate(p.ids)}
        for w in result.worst:
            j = where.get(int(w["id"]))
            if j is None:
                continue
            tr, pr = p.tracked[j], p.predicted[j]
            ok, okp = np.isfinite(tr[:, 0]), np.isfinite(pr[:, 0])
            ax.plot(tr[ok, 0], tr[ok, 1], "-", color="tab:blue", lw=2.4, alpha=0.8)
            ax.plot(pr[okp, 0], pr[okp, 1], "-", color="tab:red", lw=1.2)
            if w["left_x_m"] is not None:
                ax.plot([w["left_x_m"]], [w["left_y_m"]], "x", color="k", ms=8, mew=2)
                ax.annotate(f"{w['id']}: {w['error_m']:.2f} m, {w['cause']}, t={w['left_at_s']:.1f} s",
                            (w["left_x_m"], w["left_y_m"]), fontsize=7, xytext=(4, 4), textcoords="offset points")
        ax.plot([], [], "-", color="tab:blue", label="tracked")
        ax.plot([], [], "-", color="tab:red", label="moved through the field")
        ax.plot([], [], "x", color="k", label="where it left the track")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"the {len(result.worst)} worst reconstructions ({result.model})")
    g = field.grid
    ax.set_xlim(g.extent[0], g.extent[1])
    ax.set_ylim(g.extent[2], g.extent[3])
    return _save(fig, dest)


def validation_figures(result: ValidationResult, field: FlowField, out_dir: str | Path,
                       cliff: CliffComparison | None = None, n_tracks: int = 40) -> list[Path]:
    """Write the validation PNGs into ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    paths = [paths_figure(result, field, out_dir / PATHS_PNG, n_tracks), error_histogram(result, out_dir / HIST_PNG)]
    if result.worst:
        paths.append(worst_figure(result, field, out_dir / WORST_PNG))
    if "forecast" in result.protocols:
        paths.append(horizon_figure(result, out_dir / HORIZON_PNG))
    if cliff is not None:
        paths.append(cliff_figure(cliff, field, out_dir / CLIFF_PNG))
    return paths
