"""Options and helpers every command shares."""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from typing import Any, Callable, Iterator

import click

from ..config import FippConfig, load_config
from ..recordings.registry import FORMAT_NAMES

json_option = click.option("--json", "as_json", is_flag=True, help="Print one JSON object on stdout (for scripts).")
config_option = click.option(
    "--config",
    "config_path",
    type=click.Path(dir_okay=False),
    default=None,
    help="YAML file layered over the defaults (see configs/default.yaml).",
)

format_option = click.option(
    "--format", "fmt", type=click.Choice(FORMAT_NAMES), default=None,
    help="Input format of a recording or table (default: sniffed from its content).",
)
dt_option = click.option(
    "--dt", "dt", type=float, default=None,
    help="Seconds between consecutive frame numbers of a table without timestamps "
         "(ETH/UCY, e.g. 0.4); HERMES defaults to 1/16.",
)


def load(config_path: str | None) -> FippConfig:
    """Defaults plus the --config file."""
    return load_config(config_path)


def echo_json(obj: Any) -> None:
    """One JSON object on stdout."""
    click.echo(json.dumps(obj, allow_nan=False, default=str))


@contextmanager
def progress_bar(label: str, enabled: bool = True) -> Iterator[Callable[[int, int], None]]:
    """A progress callback ``(done, total)`` drawing a bar on stderr (only on a terminal)."""
    if not enabled or not sys.stderr.isatty():
        yield lambda done, total: None
        return
    state: dict[str, Any] = {"bar": None, "done": 0}

    def update(done: int, total: int) -> None:
        if state["bar"] is None:
            state["bar"] = click.progressbar(length=max(total, 1), label=label, file=sys.stderr)
            state["bar"].__enter__()
        state["bar"].update(done - state["done"])
        state["done"] = done

    try:
        yield update
    finally:
        if state["bar"] is not None:
            state["bar"].__exit__(None, None, None)
