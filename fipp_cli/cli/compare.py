"""``fipp compare METRICS.json BASELINE.json`` (or two folders): the regression gate."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from ..errors import CheckFailedError, UsageError
from .common import OutputPath, echo_json, json_option

if TYPE_CHECKING:
    from ..report.compare import Comparison, Rule


@click.command("compare")
@click.argument("metrics", type=click.Path())
@click.argument("baseline", type=click.Path())
@click.option("--tolerance", "tolerances", multiple=True, metavar="KEY=VAL",
              help="Tolerance of a metric or of an fnmatch pattern of keys: VAL absolute (0.05), relative (5%) or "
                   "'ignore'. Repeat; the first matching one applies, before the defaults.")
@click.option("--all", "show_all", is_flag=True, help="Also list the metrics that did not change.")
@click.option("--junit", "junit", type=OutputPath("file"), default=None, metavar="FILE",
              help="Also write the result as JUnit XML (one test case per metric), for CI systems to display; "
                   "written whether the gate passes or fails.")
@json_option
def command(metrics: str, baseline: str, tolerances: tuple[str, ...], show_all: bool, junit: str | None,
            as_json: bool) -> None:
    """Compare METRICS.json (from `fipp run`/`fipp report`) with BASELINE.json, or every
    session of a `fipp run -o OUT` folder with its baseline in a folder of baselines.

    Each metric has a direction (lower is better: errors, flow costs; higher is better:
    clearance to pedestrians, the validation verdict; match: counts, grid, query; info:
    timings) and a default tolerance, allowed = max(abs, rel x |baseline|); see
    docs/report.md. Prints what changed. Exit 1 when a metric is worse than the baseline
    beyond its tolerance, or a baseline metric is missing or undefined; exit 2 when a file
    cannot be read.

    With two folders, OUT/<name>/metrics.json is compared with BASELINES/<recording>.json
    (the layout of tests/regression/baselines/); a session without a baseline or a baseline
    without a session fails.

    Example: fipp compare out/demo/metrics.json tests/regression/baselines/single_flow.bag.json
    --tolerance validate.loo.mean_error_m=0.1 --tolerance 'plan.*=10%'

    Example: fipp compare out baselines --junit fipp-junit.xml
    """
    from ..report.compare import parse_tolerance

    rules = [parse_tolerance(t) for t in tolerances]
    cur_dir, base_dir = Path(metrics).is_dir(), Path(baseline).is_dir()
    if cur_dir != base_dir:
        folder, file = (metrics, baseline) if cur_dir else (baseline, metrics)
        raise UsageError(f"compare two metrics files or two folders, not a folder ({folder}) and a file ({file})")
    if cur_dir:
        _compare_folders(metrics, baseline, rules, show_all, junit, as_json)
    else:
        _compare_files(metrics, baseline, rules, show_all, junit, as_json)


def _compare_files(metrics: str, baseline: str, rules: list[Rule], show_all: bool, junit: str | None,
                   as_json: bool) -> None:
    from ..report.compare import compare_files
    from ..report.junit import comparison_suite, write_junit

    res = compare_files(metrics, baseline, rules)
    if junit is not None:
        name = Path(baseline).name.removesuffix(".json")
        write_junit(junit, [comparison_suite(res, name)])
    if as_json:
        doc = res.to_dict()
        if show_all:
            doc["all"] = [c.to_dict() for c in res.changes]
        echo_json(doc)
    else:
        _echo_comparison(res, show_all)
    if not res.passed:
        keys = ", ".join(c.key for c in res.worse[:5]) + (" ..." if len(res.worse) > 5 else "")
        raise CheckFailedError(f"{len(res.worse)} metric(s) worse than the baseline {baseline}: {keys}", metrics)


def _echo_comparison(res: Comparison, show_all: bool) -> None:
    from ..report.compare import format_comparison

    for line in format_comparison(res):
        click.echo(line)
    if show_all:
        for c in res.changes:
            if c.status == "ok":
                click.echo(f"  {c.key} = {c.current} (unchanged)")


def _compare_folders(current: str, baselines: str, rules: list[Rule], show_all: bool, junit: str | None,
                     as_json: bool) -> None:
    from ..report.compare import compare_folders
    from ..report.junit import comparison_suite, problem_suite, write_junit

    batch = compare_folders(current, baselines, rules)
    if junit is not None:
        write_junit(junit, [comparison_suite(s.comparison, s.name) if s.comparison is not None
                            else problem_suite(s.name, "session", s.kind, s.problem or "")
                            for s in batch.sessions])
    if as_json:
        doc = batch.to_dict()
        if show_all:
            for entry, s in zip(doc["sessions"], batch.sessions, strict=True):
                if s.comparison is not None:
                    entry["all"] = [c.to_dict() for c in s.comparison.changes]
        echo_json(doc)
    else:
        for s in batch.sessions:
            if s.comparison is not None:
                click.echo(f"== {s.name}: {s.comparison.current_path} vs {s.comparison.baseline_path} "
                           f"({'passed' if s.passed else 'FAILED'})")
                _echo_comparison(s.comparison, show_all)
            else:
                click.echo(f"== {s.name}: FAILED: {s.problem}")
        n = len(batch.sessions)
        click.echo(f"{n} session(s): {n - len(batch.failed)} passed, {len(batch.failed)} failed")
    if not batch.passed:
        names = ", ".join(s.name for s in batch.failed[:5]) + (" ..." if len(batch.failed) > 5 else "")
        raise CheckFailedError(f"{len(batch.failed)} of {len(batch.sessions)} session(s) worse than their "
                               f"baselines in {baselines} or without one: {names}", current)
