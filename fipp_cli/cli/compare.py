"""``fipp compare METRICS.json BASELINE.json``: the regression gate."""

from __future__ import annotations

import click

from ..errors import CheckFailedError
from .common import echo_json, json_option


@click.command("compare")
@click.argument("metrics", type=click.Path(dir_okay=False))
@click.argument("baseline", type=click.Path(dir_okay=False))
@click.option("--tolerance", "tolerances", multiple=True, metavar="KEY=VAL",
              help="Tolerance of a metric or of an fnmatch pattern of keys: VAL absolute (0.05), relative (5%) or "
                   "'ignore'. Repeat; the first matching one applies, before the defaults.")
@click.option("--all", "show_all", is_flag=True, help="Also list the metrics that did not change.")
@json_option
def command(metrics: str, baseline: str, tolerances: tuple[str, ...], show_all: bool, as_json: bool) -> None:
    """Compare METRICS.json (from `fipp run`/`fipp report`) with BASELINE.json.

    Each metric has a direction (lower is better: errors, flow costs; higher is better:
    clearance to pedestrians, the validation verdict; match: counts, grid, query; info:
    timings) and a default tolerance, allowed = max(abs, rel x |baseline|); see
    docs/report.md. Prints what changed. Exit 1 when a metric is worse than the baseline
    beyond its tolerance, or a baseline metric is missing or undefined; exit 2 when a file
    cannot be read.

    Example: fipp compare out/demo/metrics.json tests/regression/baselines/single_flow.bag.json
    --tolerance validate.loo.mean_error_m=0.1 --tolerance 'plan.*=10%'
    """
    from ..report.compare import compare_files, format_comparison, parse_tolerance

    rules = [parse_tolerance(t) for t in tolerances]
    res = compare_files(metrics, baseline, rules)
    if as_json:
        doc = res.to_dict()
        if show_all:
            doc["all"] = [c.to_dict() for c in res.changes]
        echo_json(doc)
    else:
        for line in format_comparison(res):
            click.echo(line)
        if show_all:
            for c in res.changes:
                if c.status == "ok":
                    click.echo(f"  {c.key} = {c.current} (unchanged)")
    if not res.passed:
        keys = ", ".join(c.key for c in res.worse[:5]) + (" ..." if len(res.worse) > 5 else "")
        raise CheckFailedError(f"{len(res.worse)} metric(s) worse than the baseline {baseline}: {keys}", metrics)
