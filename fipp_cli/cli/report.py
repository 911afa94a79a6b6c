"""``fipp report SESSION``: report.html, report.md, metrics.json and fipp.mcap of a session."""

from __future__ import annotations

import click

from ..errors import BadInputError
from .common import OptionTable, config_option, configure, echo_json, json_option, processing, stage_bars
from .render import report_lines

#: option -> setting
SETTINGS: OptionTable = {"no_mcap": ("report.mcap", lambda flag: False if flag else None)}


@click.command("report")
@click.argument("session_dir", metavar="SESSION", type=click.Path(file_okay=False))
@click.option("--no-mcap", is_flag=True, help="Do not write fipp.mcap.")
@config_option
@json_option
def command(session_dir: str, no_mcap: bool, config_path: str | None, as_json: bool) -> None:
    """Write the report of SESSION from whatever its stages wrote.

    \b
    report.html  one self-contained page (figures embedded, no network): the recording
                 (topics, duration, people tracked), the flow field (time-averaged and a
                 few frames), every validation protocol (table and figures), the plan
                 against its baselines, the effective configuration and versions
    report.md    the same as Markdown, figures linked
    metrics.json every number of the report under stable keys (for `fipp compare`)
    fipp.mcap    Foxglove channels in the recording's fixed frame and clock: the flow
                 field (foxglove.Grid and arrows), tracked and reconstructed paths,
                 people, planned paths (foxglove.SceneUpdate), JSON-encoded

    The effective configuration shown (and used for the report's own settings) is --config,
    else the one the session's latest stage recorded. Stages that did not run are reported
    as missing. See docs/report.md.
    """
    from ..pipeline import run_stages
    from ..report.metrics import recorded_config
    from ..report.stage import ReportRequest
    from ..session import Session

    session = Session(session_dir)
    if not session.exists():
        raise BadInputError("not a fipp session (no session.json); run 'fipp run' or 'fipp ingest' first", session_dir)
    if config_path:
        recorded, source = None, f"--config {config_path}"
    else:
        recorded, source = recorded_config(session)
        source = f"as recorded in {source}" if source != "defaults" else "the defaults (no stage recorded one)"
    cfg = configure(config_path, SETTINGS, locals(), base=recorded)
    processing(session_dir)
    res = run_stages(session, cfg, until="report", upstream=False, force={"report"},
                     params={"report": ReportRequest(source)}, bars=stage_bars(not as_json))
    out = {k: str(v) for k, v in res.outputs["report"].result.items()}
    if as_json:
        echo_json({"session": str(session.path), "outputs": out})
        return
    for line in report_lines(out):
        click.echo(line)
