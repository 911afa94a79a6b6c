"""The experiment's report: ``report.html`` (self-contained) and ``report.md`` in the style of
``fipp report`` (same sections, tables and CSS), with ``experiment_bars.png`` (violations and
efficiency per scenario and planner, 95 % intervals) and ``experiment_paths.png`` (the
first seed's robot paths of every planner, per scenario, over that episode's pedestrians)."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..config import FippConfig
from ..report.content import Figure, Section, Table, fmt
from ..report.html import CSS, _img, _table
from ..report.markdown import _table as _md_table
from ..session import atomic_path, write_bytes_atomic
from .episode import EpisodeResult

BARS_PNG = "experiment_bars.png"
PATHS_PNG = "experiment_paths.png"
COLORS = {"fipp": "#d62728", "fipp-lao": "#9467bd", "fipp-time": "#e377c2", "tr": "#ff7f0e", "shortest": "#333333",
          "orca": "#1f77b4", "sf": "#2ca02c"}


def bars_figure(doc: dict[str, Any], dest: Path) -> None:
    """Two panels: mean violations and mean efficiency per scenario and planner, with 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scen = list(doc["scenarios"])
    planners = list(next(iter(doc["scenarios"].values())))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    width = 0.8 / len(planners)
    for ax, key, ci, label in ((axes[0], "violations_mean", "violations_ci95", "social violations per episode"),
                               (axes[1], "efficiency_mps_mean", "efficiency_ci95", "efficiency (m/s)")):
        for j, pl in enumerate(planners):
            x = np.arange(len(scen)) + (j - (len(planners) - 1) / 2) * width
            m = np.array([doc["scenarios"][s][pl][key] or 0.0 for s in scen], dtype=float)
            lo = np.array([doc["scenarios"][s][pl][ci][0] for s in scen], dtype=float)
            hi = np.array([doc["scenarios"][s][pl][ci][1] for s in scen], dtype=float)
            err = np.nan_to_num(np.stack([m - lo, hi - m]).clip(0))
            ax.bar(x, m, width, yerr=err, capsize=3, label=pl, color=COLORS.get(pl, None))
        ax.set_xticks(np.arange(len(scen)))
        ax.set_xticklabels(scen)
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=9)
    fig.suptitle(f"{doc['seeds'][1] - doc['seeds'][0] + 1} seeds, violation = a pedestrian within "
                 f"{doc['violation_distance_m']:g} m of the robot (95 % bootstrap intervals)", fontsize=10)
    fig.tight_layout()
    with atomic_path(dest) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def paths_figure(cfg: FippConfig, episodes: list[EpisodeResult], dest: Path,
                 area: list[float] | None = None) -> None:
    """One panel per scenario: the first seed's robot path of each planner over its pedestrians
    (``area`` x0, y0, x1, y1: the limits of a replay; default the simulated area)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = cfg.experiment
    scen = list(e.scenarios)
    cols = min(2, len(scen))
    rows = int(np.ceil(len(scen) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(7 * cols, 4.8 * rows), squeeze=False)
    c = cfg.simulate.crowd
    for ax, sc in zip(axes.ravel(), scen, strict=False):
        eps = [r for r in episodes if r.spec.scenario == sc and r.spec.seed == e.first_seed]
        if not eps:
            continue
        ref = eps[0]
        order = np.lexsort((ref.ped_step, ref.ped_id))
        pid, pxy = ref.ped_id[order], ref.ped_xy[order]
        cut = np.flatnonzero(np.diff(pid)) + 1
        for seg in np.split(pxy, cut):
            ax.plot(seg[:, 0], seg[:, 1], color="0.75", lw=0.5, zorder=1)
        for r in eps:
            ax.plot(r.robot_xy[:, 0], r.robot_xy[:, 1], lw=2, color=COLORS.get(r.spec.planner), label=r.spec.planner,
                    zorder=3)
        ax.plot(*ref.start, "o", color="#d62728", ms=8, zorder=4)
        ax.plot(*ref.goal, "*", color="#2ca02c", ms=12, zorder=4)
        if area is not None:
            ax.set_xlim(area[0], area[2])
            ax.set_ylim(area[1], area[3])
        else:
            ax.set_xlim(-c.area_length_m / 2, c.area_length_m / 2)
            ax.set_ylim(-c.area_width_m / 2, c.area_width_m / 2)
        ax.set_aspect("equal")
        ax.set_title(f"{sc}, seed {e.first_seed} ({ref.people} people; grey: pedestrians of the {ref.spec.planner} "
                     "episode)", fontsize=9)
        ax.legend(fontsize=8, loc="upper right")
    for ax in axes.ravel()[len(scen):]:
        ax.axis("off")
    fig.tight_layout()
    with atomic_path(dest) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)


def _ci(v: list[float] | None, digits: int = 2) -> str:
    return "n/a" if v is None or not np.all(np.isfinite(v)) else f"[{v[0]:.{digits}f}, {v[1]:.{digits}f}]"


def _sensing_sentence(cfg: FippConfig) -> str:
    e = cfg.experiment
    if not e.occlusion:
        return "No occlusion model: the sensor sees through people (experiment.occlusion off)."
    return (f"The sensor sees only the people in view: a person hidden behind others or walls (less than "
            f"{e.occlusion_min_visible:g} of their angular width in view) is not detected.")


def _mean_ci(a: dict[str, Any], key: str, digits: int) -> list[str]:
    return [fmt(a.get(f"{key}_mean"), digits=digits), _ci(a.get(f"{key}_ci95"), digits)]


def social_sections(doc: dict[str, Any]) -> list[Section]:
    """The social-navigation metrics per scenario and planner, and their paired differences."""
    rows = []
    for sc, by in doc["scenarios"].items():
        for pl, a in by.items():
            q = a.get("min_distance_m_quantiles") or {}
            rows.append([sc, pl, *_mean_ci(a, "time_to_goal_s", 1), *_mean_ci(a, "path_irregularity_radpm", 3),
                         *_mean_ci(a, "intimate_time_s", 2), *_mean_ci(a, "personal_time_s", 2),
                         *_mean_ci(a, "jerk_mps3", 1),
                         " / ".join(fmt(q.get(k), digits=2) for k in ("p10", "p25", "p50", "p75", "p90"))])
    header = ["scenario", "planner", "time to goal s", "95 % CI", "path irregularity rad/m", "95 % CI",
              "intimate s (< 0.45 m)", "95 % CI", "personal s (0.45-1.2 m)", "95 % CI", "jerk m/s^3", "95 % CI",
              "min distance m p10 / p25 / p50 / p75 / p90"]
    social = Section("Social-navigation metrics", "social", [
        "Time to goal over the episodes that reached it; path irregularity = total heading change per metre of "
        "path; time with the nearest pedestrian's centre in the intimate (< 0.45 m) and personal (0.45 to 1.2 m) "
        "zones of the robot's centre, per episode; jerk = mean norm of the third difference of the robot's "
        "positions at the step rate; the per-episode minimum distance as quantiles over the episodes."],
        [Table(header, rows)])
    drows = []
    for sc, by in doc["paired_differences"].items():
        for name, d in by.items():
            drows.append([sc, name.replace("_minus_", " - "), fmt(d.get("time_to_goal_pairs")),
                          fmt(d.get("time_to_goal_s_diff_mean"), digits=1), _ci(d.get("time_to_goal_s_diff_ci95"), 1),
                          fmt(d.get("path_irregularity_radpm_diff_mean"), digits=3),
                          _ci(d.get("path_irregularity_radpm_diff_ci95"), 3),
                          fmt(d.get("intimate_time_s_diff_mean"), digits=2), _ci(d.get("intimate_time_s_diff_ci95")),
                          fmt(d.get("personal_time_s_diff_mean"), digits=2), _ci(d.get("personal_time_s_diff_ci95")),
                          fmt(d.get("jerk_mps3_diff_mean"), digits=1), _ci(d.get("jerk_mps3_diff_ci95"), 1)])
    diff = Section("Social-navigation metrics, FIPP minus TR, paired by seed", "social-paired",
                   ["Negative values favour FIPP (time to goal over the seeds both reached)."],
                   [Table(["scenario", "difference", "pairs (both reached)", "time to goal s", "95 % CI",
                           "path irregularity rad/m", "95 % CI", "intimate s", "95 % CI", "personal s", "95 % CI",
                           "jerk m/s^3", "95 % CI"], drows)])
    return [social, diff]


def sections(cfg: FippConfig, doc: dict[str, Any]) -> list[Section]:
    """The report's content (every number from ``doc``, i.e. experiment.json)."""
    e = cfg.experiment
    react = ("Pedestrians react to the robot as to another person (social force)." if e.reactive else
             "Pedestrians do not react to the robot (--non-reactive).")
    rp = doc.get("replay")
    if rp:
        intro = Section("Set-up", "setup", [
            f"Replay of the recording {rp['recording']} ({rp['people']} people, {rp['frames']} frames): "
            f"{len(e.planners)} planners x {e.seeds} queries (seeds {doc['seeds'][0]}..{doc['seeds'][1]}), each a "
            "departure time with people present and a start and goal where people walked, the same for every "
            "planner (paired). The recorded pedestrians cannot react to the robot (they were recorded without "
            "it): the numbers answer 'would this planner have kept more distance from these people than TR?'. "
            "Planners see the recorded tracks up to the current time only (of the people in view from the robot "
            "when occlusion is on) and the flow field extracted from them "
            f"so far, and replan every {e.replan_s:g} s; the robot (radius {e.robot_radius_m:g} m, at most "
            f"{e.max_speed_mps:g} m/s) has {e.time_limit_s:g} s or until the recording ends. A violation is one "
            f"entry of a pedestrian's centre into {doc['violation_distance_m']:g} m of the robot's centre.",
            _sensing_sentence(cfg),
            f"Wall time {doc.get('wall_s', 0):.1f} s with {doc.get('workers', 1)} worker process(es)."])
    else:
        intro = Section("Set-up", "setup", [
            f"{len(e.scenarios)} scenarios x {len(e.planners)} planners x {e.seeds} seeds "
            f"({doc['seeds'][0]}..{doc['seeds'][1]}); per seed one start and goal and one crowd size for every planner "
            f"(paired). {react} Planners see only the simulated tracker's tracks and the flow field extracted from "
            f"them so far, and replan every {e.replan_s:g} s; the robot (radius {e.robot_radius_m:g} m, at most "
            f"{e.max_speed_mps:g} m/s) has {e.time_limit_s:g} s. A violation is one entry of a pedestrian's centre "
            f"into {doc['violation_distance_m']:g} m of the robot's centre.",
            _sensing_sentence(cfg),
            f"Wall time {doc.get('wall_s', 0):.1f} s with {doc.get('workers', 1)} worker process(es)."])
    header = ["scenario", "planner", "episodes", "violations", "95 % CI", "violation time s", "min distance m",
              "success", "time to goal s", "path m", "efficiency m/s", "95 % CI", "planning ms"]
    rows = []
    for sc, by in doc["scenarios"].items():
        for pl, a in by.items():
            rows.append([sc, pl, fmt(a["episodes"]), fmt(a["violations_mean"], digits=2), _ci(a["violations_ci95"]),
                         fmt(a["violation_time_s_mean"], digits=2), fmt(a["min_distance_m_mean"], digits=2),
                         fmt(a["success_rate"], digits=2), fmt(a["time_to_goal_s_mean"], digits=1),
                         fmt(a["path_length_m_mean"], digits=1), fmt(a["efficiency_mps_mean"], digits=3),
                         _ci(a["efficiency_ci95"], 3), fmt(a["planning_ms_mean"], digits=1)])
    results = Section("Results", "results", ["Means over the seeds with 95 % bootstrap intervals of the mean."],
                      [Table(header, rows)], [Figure(BARS_PNG, "Violations and efficiency per scenario and planner")])
    drows = []
    for sc, by in doc["paired_differences"].items():
        for name, d in by.items():
            drows.append([sc, name.replace("_minus_", " - "), fmt(d["pairs"]),
                          fmt(d["violations_diff_mean"], digits=2), _ci(d["violations_diff_ci95"]),
                          fmt(d["efficiency_mps_diff_mean"], digits=3), _ci(d["efficiency_mps_diff_ci95"], 3),
                          fmt(d.get("min_distance_m_diff_mean"), digits=2), _ci(d.get("min_distance_m_diff_ci95")),
                          fmt(d["time_to_goal_s_diff_mean"], digits=1)])
    diff = Section("FIPP minus TR, paired by seed", "paired",
                   ["Negative violations and positive efficiency favour FIPP."],
                   [Table(["scenario", "difference", "pairs", "violations", "95 % CI", "efficiency m/s", "95 % CI",
                           "min distance m", "95 % CI", "time to goal s (both reached)"], drows)])
    paths = Section("Paths", "paths", [], [], [Figure(PATHS_PNG, "First seed of each scenario: every planner's path")])
    return [intro, results, diff, *social_sections(doc), paths]


def write_report(cfg: FippConfig, out: Path, doc: dict[str, Any], episodes: list[EpisodeResult]) -> dict[str, str]:
    """Draw the figures and write report.html and report.md into ``out``."""
    bars_figure(doc, out / BARS_PNG)
    paths_figure(cfg, episodes, out / PATHS_PNG, (doc.get("replay") or {}).get("area"))
    secs = sections(cfg, doc)
    title = "fipp experiment"
    nav = "".join(f'<a href="#{s.anchor}">{html.escape(s.title)}</a>' for s in secs)
    body = []
    md = [f"# {title}", ""]
    for s in secs:
        body.append(f'<section id="{s.anchor}"><h2>{html.escape(s.title)}</h2>')
        body += [f"<p>{html.escape(p)}</p>" for p in s.paragraphs]
        body += [_table(t) for t in s.tables]
        body += [f'<figure class="fig wide">{_img(out / f.name, f.caption)}<figcaption>{html.escape(f.caption)} '
                 f"<code>{f.name}</code></figcaption></figure>" for f in s.figures]
        body.append("</section>")
        md += [f"## {s.title}", ""]
        for p in s.paragraphs:
            md += [p, ""]
        for t in s.tables:
            md += _md_table(t)
        for f in s.figures:
            md += [f"![{f.caption}]({f.name})", ""]
    page = (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{title}</title>'
            f"<style>{CSS}</style></head><body><header><h1>{title}</h1><p>{html.escape(str(out))} &middot; fipp "
            f"{__version__}</p></header><nav>{nav}</nav><main>{''.join(body)}</main>"
            f"<footer>Numbers: experiment.json; every step: episodes/*.parquet; Foxglove: experiment.mcap.</footer>"
            "</body></html>\n")
    write_bytes_atomic(out / "report.html", page.encode("utf-8"))
    write_bytes_atomic(out / "report.md", "\n".join(md).encode("utf-8"))
    return {"html": str(out / "report.html"), "markdown": str(out / "report.md"), "bars": str(out / BARS_PNG),
            "paths": str(out / PATHS_PNG)}
