"""``report.html``: one self-contained page (figures embedded as base64 PNG, inline CSS, no
script, no network), readable on a laptop screen; and ``index.html`` over several sessions."""

from __future__ import annotations

import base64
import html
import os
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .. import __version__, layout
from ..session import write_bytes_atomic
from .content import Section, Table, build_sections, fmt, verdict
from .metrics import ReportData

CSS = """
:root { --fg:#1d2330; --muted:#5b6475; --line:#dde1e8; --bg:#ffffff; --band:#f5f7fa; --pass:#1a7f37; --fail:#c62828; }
* { box-sizing: border-box; }
body { margin:0; font:15px/1.5 -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif; color:var(--fg); background:var(--bg); }
header { background:#22304a; color:#fff; padding:18px 28px; }
header h1 { margin:0; font-size:22px; font-weight:600; }
header p { margin:4px 0 0; color:#c8d1e0; font-size:13px; }
nav { position:sticky; top:0; background:var(--band); border-bottom:1px solid var(--line); padding:6px 28px; font-size:14px; z-index:1; }
nav a { color:#22304a; margin-right:18px; text-decoration:none; }
main { max-width:1180px; margin:0 auto; padding:8px 28px 40px; }
section { border-bottom:1px solid var(--line); padding:10px 0 22px; }
h2 { font-size:19px; margin:18px 0 8px; }
.badge { display:inline-block; margin-left:10px; padding:1px 9px; border-radius:10px; font-size:13px; color:#fff; vertical-align:middle; }
.badge.pass { background:var(--pass); } .badge.fail { background:var(--fail); } .badge.none { background:var(--muted); }
table { border-collapse:collapse; margin:10px 0 14px; font-size:13.5px; }
caption { caption-side:top; text-align:left; color:var(--muted); font-size:13px; padding-bottom:4px; }
th, td { border:1px solid var(--line); padding:4px 9px; text-align:left; vertical-align:top; }
th { background:var(--band); font-weight:600; }
td.num { text-align:right; font-variant-numeric:tabular-nums; white-space:nowrap; }
tr:nth-child(even) td { background:#fbfcfd; }
.figs { display:flex; flex-wrap:wrap; gap:18px; }
figure { margin:8px 0; flex:0 1 calc(50% - 9px); min-width:380px; }
figure img { width:100%; height:auto; border:1px solid var(--line); }
figure.wide { flex-basis:100%; max-width:1000px; }
figcaption { color:var(--muted); font-size:13px; margin-top:4px; }
details { margin:10px 0; } summary { cursor:pointer; color:#22304a; }
pre { background:var(--band); border:1px solid var(--line); padding:10px; font-size:12.5px; overflow:auto; max-height:520px; }
.wrap { overflow-x:auto; }
footer { color:var(--muted); font-size:12px; text-align:center; padding:14px; }
"""

_NUMERIC = re.compile(r"-?\d[\d.,]*( ?(m|s|ms|m/s|MB|deg))?")
WIDE_FIGURES = {layout.REPORT_RECORDING_PNG, layout.REPORT_FLOW_FRAMES_PNG, layout.PLAN_COMPARE_PNG, layout.PLAN_PNG}


def _cell(text: str, tag: str = "td") -> str:
    cls = ' class="num"' if tag == "td" and _NUMERIC.fullmatch(text) else ""
    return f"<{tag}{cls}>{html.escape(text)}</{tag}>"


def _table(t: Table) -> str:
    head = "" if not any(t.header) else "<tr>" + "".join(_cell(h, "th") for h in t.header) + "</tr>"
    rows = "".join("<tr>" + "".join(_cell(c) for c in r) + "</tr>" for r in t.rows)
    cap = f"<caption>{html.escape(t.caption)}</caption>" if t.caption else ""
    return f'<div class="wrap"><table>{cap}{head}{rows}</table></div>'


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{data}">'


def _section(s: Section, folder: Path) -> str:
    badge = f'<span class="badge {s.badge[1]}">{html.escape(s.badge[0])}</span>' if s.badge else ""
    parts = [f'<section id="{s.anchor}"><h2>{html.escape(s.title)}{badge}</h2>']
    parts += [f"<p>{html.escape(p)}</p>" for p in s.paragraphs]
    parts += [_table(t) for t in s.tables]
    if s.figures:
        figs = []
        for f in s.figures:
            wide = " wide" if f.name in WIDE_FIGURES else ""
            figs.append(
                f'<figure class="fig{wide}">{_img(folder / f.name, f.caption)}'
                f"<figcaption>{html.escape(f.caption)} <code>{html.escape(f.name)}</code></figcaption></figure>"
            )
        parts.append('<div class="figs">' + "".join(figs) + "</div>")
    if s.pre is not None:
        parts.append(f"<details><summary>{html.escape(s.pre_title)}</summary><pre>{html.escape(s.pre)}</pre></details>")
    parts.append("</section>")
    return "\n".join(parts)


def render_html(data: ReportData, figures: dict[str, str]) -> str:
    """The report page as a string (every figure read from the session folder and embedded)."""
    sections = build_sections(data, figures)
    nav = "".join(f'<a href="#{s.anchor}">{html.escape(s.title)}</a>' for s in sections)
    body = "\n".join(_section(s, data.session.path) for s in sections)
    title = f"fipp report: {data.name}"
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{html.escape(title)}</title>
<style>{CSS}</style></head>
<body>
<header><h1>{html.escape(title)}</h1><p>session {html.escape(str(data.session.path))} &middot; fipp {__version__}</p></header>
<nav>{nav}</nav>
<main>
{body}
</main>
<footer>Written by fipp {__version__}. Numbers: metrics.json; Foxglove channels: fipp.mcap.</footer>
</body></html>
"""


def write_html(data: ReportData, figures: dict[str, str], dest: str | Path) -> Path:
    """Write ``report.html`` atomically."""
    dest = Path(dest)
    write_bytes_atomic(dest, render_html(data, figures).encode("utf-8"))
    return dest


def write_index(entries: Sequence[dict[str, Any]], dest: str | Path) -> Path:
    """``index.html`` over several sessions: one row per recording with its key numbers and a link.

    Each entry: ``name``, ``report`` (path of its report.html), ``metrics`` (flat dict), ``labels``,
    and ``error`` (failed as a whole: no report) or ``stage_errors`` (a stage could not run).
    """
    dest = Path(dest)
    rows = []
    for e in entries:
        if e.get("error"):  # a recording that failed as a whole: no report to link
            rows.append(f'<tr><td>{html.escape(e["name"])}</td><td colspan="8"><span class="badge fail">FAILED</span> '
                        f'{html.escape(str(e["error"]))}</td></tr>')
            continue
        m, lab = e.get("metrics") or {}, e.get("labels") or {}
        main = lab.get("plan.main", "")
        link = os.path.relpath(e["report"], dest.parent) if e.get("report") else ""
        passed = m.get("validate.passed")
        badge = verdict(passed, '<span class="badge pass">PASS</span>', '<span class="badge fail">FAIL</span>',
                        '<span class="badge none">n/a</span>')
        failed = "".join(f'<br><span class="badge fail">FAILED</span> {html.escape(str(err))}'
                         for err in e.get("stage_errors") or ())  # the report was written, a stage could not run
        cells = [
            f'<td><a href="{html.escape(link)}">{html.escape(e["name"])}</a>{failed}</td>',
            _cell(fmt(m.get("recording.duration_s"), " s", 1)),
            _cell(fmt(m.get("recording.people"))),
            _cell(fmt(m.get("flow.mean_speed_mps"), " m/s", 2)),
            f"<td>{badge}</td>",
            _cell(fmt(m.get("validate.reconstruction.mean_error_m"), " m")),
            _cell(fmt(m.get("validate.loo.mean_error_m"), " m")),
            _cell(fmt(m.get(f"plan.{main}.length_m"), " m", 2) if main else "n/a"),
            _cell(fmt(m.get(f"plan.{main}_vs_shortest.delta_flow_cost"), "", 2) if main else "n/a"),
        ]
        rows.append("<tr>" + "".join(cells) + "</tr>")
    head = "".join(
        f"<th>{h}</th>"
        for h in (
            "recording",
            "duration",
            "people",
            "mean flow speed",
            "validation",
            "reconstruction error",
            "leave-one-out error",
            "planned length",
            "flow cost vs shortest",
        )
    )
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">
<title>fipp: {len(entries)} recordings</title><style>{CSS}</style></head>
<body><header><h1>fipp: {len(entries)} recordings</h1><p>fipp {__version__}</p></header>
<main><section><div class="wrap"><table><tr>{head}</tr>{"".join(rows)}</table></div></section></main>
<footer>Each row links to its session's report.html.</footer></body></html>
"""
    write_bytes_atomic(dest, page.encode("utf-8"))
    return dest
