"""Options and helpers every command shares."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import click

from ..config import FippConfig, config_from_dict, load_config
from ..errors import UsageError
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


#: A command's declarative table: option parameter name -> dotted setting, or (setting, converter).
OptionTable = Mapping[str, "str | tuple[str, Callable[[Any], Any]]"]


def configure(config_path: str | None, table: OptionTable, values: Mapping[str, Any],
              base: FippConfig | None = None) -> FippConfig:
    """Defaults (or ``base``), the --config file, then every option of ``table`` that was given (not None)."""
    changes: dict[str, Any] = {}
    for option, target in table.items():
        value = values.get(option)
        if value is None or value == ():
            continue
        setting, convert = (target, None) if isinstance(target, str) else target
        if convert is not None:
            value = convert(value)
            if value is None:  # e.g. a flag that was not given
                continue
        node = changes
        *parents, leaf = setting.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    cfg = base if base is not None and config_path is None else load(config_path)
    return config_from_dict(changes, cfg) if changes else cfg


def default(setting: str) -> Any:
    """The default of a dotted setting, from the configuration dataclasses (for --help texts)."""
    node: Any = FippConfig()
    for part in setting.split("."):
        node = getattr(node, part)
    if isinstance(node, tuple):
        return ", ".join(f"{v:g}" if isinstance(v, float) else str(v) for v in node)
    return f"{node:g}" if isinstance(node, float) else node


def parse_point(text: str, name: str) -> tuple[float, float]:
    """``X,Y`` in metres, as given to --start and --goal."""
    try:
        x, y = (float(p) for p in text.split(","))
    except ValueError:
        raise UsageError(f"--{name} must be X,Y in metres (for example 3.5,-2), got {text!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise UsageError(f"--{name} must be finite, got {text!r}")
    return x, y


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
        bar = state["bar"]
        if bar is None:
            bar = state["bar"] = click.progressbar(length=max(total, 1), label=label, file=sys.stderr)
            bar.__enter__()
        bar.update(done - state["done"])
        state["done"] = done

    try:
        yield update
    finally:
        if state["bar"] is not None:
            state["bar"].__exit__(None, None, None)


def stage_bars(enabled: bool = True, prefix: str = "") -> Callable[[str], Any]:
    """Progress bars per stage for ``run_stages`` (drawn on stderr, only on a terminal)."""

    def bars(stage: str) -> Any:
        return progress_bar(f"{prefix}{stage}", enabled=enabled)

    return bars
