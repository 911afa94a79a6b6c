"""``report.md``: the report as Markdown, figures linked (the PNGs beside it in the session)."""

from __future__ import annotations

from pathlib import Path

from ..session import write_bytes_atomic
from .content import Table, build_sections
from .metrics import ReportData


def _esc(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _table(t: Table) -> list[str]:
    header = t.header if any(t.header) else ["item", "value"]
    out = [f"*{t.caption}*", ""] if t.caption else []
    out.append("| " + " | ".join(_esc(h) for h in header) + " |")
    out.append("|" + "|".join("---" for _ in header) + "|")
    out += ["| " + " | ".join(_esc(c) for c in r) + " |" for r in t.rows]
    return [*out, ""]


def render_markdown(data: ReportData, figures: dict[str, str]) -> str:
    """The report as Markdown text."""
    lines = [f"# fipp report: {data.name}", "", f"Session `{data.session.path}`.", ""]
    for s in build_sections(data, figures):
        badge = f" ({s.badge[0]})" if s.badge else ""
        lines += [f"## {s.title}{badge}", ""]
        for p in s.paragraphs:
            lines += [p, ""]
        for t in s.tables:
            lines += _table(t)
        for f in s.figures:
            lines += [f"![{f.caption}]({f.name})", "", f"*{f.caption}*", ""]
        if s.pre is not None:
            lines += [f"<details><summary>{s.pre_title}</summary>", "", "```yaml", s.pre.rstrip(), "```", "",
                      "</details>", ""]
    return "\n".join(lines)


def write_markdown(data: ReportData, figures: dict[str, str], dest: str | Path) -> Path:
    """Write ``report.md`` atomically."""
    dest = Path(dest)
    write_bytes_atomic(dest, render_markdown(data, figures).encode("utf-8"))
    return dest
