"""Options and helpers every command shares."""

from __future__ import annotations

import json
import math
import os
import stat
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import click

from ..config import FippConfig, SettingError, config_from_dict, load_config, load_config_lines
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

detector_model_option = click.option(
    "--detector-model", "detector_model", type=click.Path(exists=True, dir_okay=False), default=None, metavar="FILE",
    help="A detector model made by 'fipp train-detector' (detect.model_path), used instead of the packaged one of "
         "its kind (2D leg segments or 3D clusters); a damaged one or one of another kind or feature version is "
         "refused (exit 2), never replaced by the packaged model. session.json names the model used.",
)


def model_path(text: str) -> str:
    """--detector-model as an absolute path, so that session.json names the file wherever it is read."""
    return str(Path(text).absolute())


def load(config_path: str | None) -> FippConfig:
    """Defaults plus the --config file."""
    return load_config(config_path)


@dataclass
class Origins:
    """Where this command's settings came from, so that an error names what the user typed.

    ``options``: dotted setting -> the option as given (``--resolution 0``); ``config``: the
    --config file and the line of every key it set. Reset by every command (``cli/main.py``).
    """

    options: dict[str, str] = field(default_factory=dict)
    config: str | None = None
    lines: dict[str, int] = field(default_factory=dict)

    def explain(self, exc: SettingError) -> str:
        """The one-line message of a setting error: the option (or the file's key) that set it, and
        the input being processed when the error names no file (a grid too coarse for a session)."""
        from .. import notices

        path = exc.path or notices.current_input()
        where = f"{path}: " if path else ""
        given = self.options.get(exc.setting)
        if given is not None:
            return f"{where}{given}: {exc.detail} ({exc.setting})"
        line = self.lines.get(exc.setting)
        if self.config is not None and line is not None and exc.path != self.config:
            value = f" = {exc.value!r}" if exc.value is not None else ""
            return f"{where}{exc.setting}{value} (set in {self.config} line {line}): {exc.detail}"
        return f"{where}{exc.message}"


_origins = Origins()


def origins() -> Origins:
    """Where the settings of the running command came from."""
    return _origins


def reset_origins() -> None:
    """Forget the previous command's options (the CLI runs many commands in one test process)."""
    global _origins
    _origins = Origins()


#: A command's declarative table: option parameter name -> dotted setting, or (setting, converter).
OptionTable = Mapping[str, "str | tuple[str, Callable[[Any], Any]]"]


def _option_text(option: str, value: Any) -> str:
    """``--resolution 0.5`` as typed (the flag of the running command's parameter, the value)."""
    flag = f"--{option.replace('_', '-')}"
    ctx = click.get_current_context(silent=True)
    if ctx is not None:
        for param in ctx.command.params:
            if param.name == option and isinstance(param, click.Option):
                flag = max(param.opts, key=len)
                if param.is_flag:
                    return flag
    if isinstance(value, float):
        return f"{flag} {value:g}"
    if isinstance(value, (tuple, list)):
        return f"{flag} {','.join(map(str, value))}"
    return f"{flag} {value}"


def configure(config_path: str | None, table: OptionTable, values: Mapping[str, Any],
              base: FippConfig | None = None) -> FippConfig:
    """Defaults (or ``base``), the --config file, then every option of ``table`` that was given (not None).

    Records which option set which setting (:func:`origins`), so that a refusal names
    ``--resolution 0`` rather than ``extract.resolution_m``.
    """
    changes: dict[str, Any] = {}
    given = _origins.options
    for option, target in table.items():
        value = values.get(option)
        if value is None or value == ():
            continue
        setting, convert = (target, None) if isinstance(target, str) else target
        typed = value
        if convert is not None:
            value = convert(value)
            if value is None:  # e.g. a flag that was not given
                continue
        given[setting] = _option_text(option, typed)
        node = changes
        *parents, leaf = setting.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    if base is not None and config_path is None:
        cfg = base
    else:
        cfg, lines = load_config_lines(config_path)
        if config_path is not None:
            _origins.config, _origins.lines = str(config_path), lines
    return config_from_dict(changes, cfg) if changes else cfg


def processing(path: str | Path | None) -> None:
    """The input the command is working on: named by every warning that names no file."""
    from .. import notices

    notices.set_input(path)


OutputKind = Literal["folder", "file", "new"]


def check_output(text: str, kind: OutputKind, option: str = "-o") -> None:
    """Refuse an output path that cannot be written, before any work, naming ``option`` and ``text``.

    A folder output must be a folder or not exist yet; a file output must not be a folder,
    device or FIFO; a new output (``simulate``: a file or a ROS2 bag folder, refused by the
    command when it exists) must not be a device or FIFO; the nearest existing parent must be a
    folder fipp can create files in (tried with a temporary file, so ``/proc/...`` and read-only
    mounts are caught too).
    """
    path = Path(text)
    said = f"{option} {text}"
    try:
        st = path.stat()
    except FileNotFoundError:
        st = None
    except OSError as exc:  # "file/sub": a parent is a file (ENOTDIR), a loop of links, ...
        raise UsageError(f"{said}: {_parent_problem(path) or exc.strerror}") from None
    if st is not None:
        if kind == "folder" and not stat.S_ISDIR(st.st_mode):
            raise UsageError(f"{said}: exists and is {_kind_of(st.st_mode)}, not a folder")
        if kind == "file" and stat.S_ISDIR(st.st_mode):
            raise UsageError(f"{said}: is a folder; give a file name")
        if kind != "folder" and not (stat.S_ISREG(st.st_mode) or stat.S_ISDIR(st.st_mode)):
            raise UsageError(f"{said}: exists and is {_kind_of(st.st_mode)}, not a file fipp may replace")
    where = path if st is not None and kind == "folder" else _existing_parent(path)
    problem = _parent_problem(path) if st is None else None
    if problem:
        raise UsageError(f"{said}: {problem}")
    try:
        fd, probe = tempfile.mkstemp(prefix=".fipp-tmp-probe.", dir=where)
    except OSError as exc:
        raise UsageError(f"{said}: cannot create files in {where}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(probe)


def _existing_parent(path: Path) -> Path:
    """The nearest ancestor of ``path`` that exists (``.`` for a bare name)."""
    parent = path.absolute().parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    return parent


def _parent_problem(path: Path) -> str | None:
    """Why the parents of ``path`` cannot hold it (one is not a folder), or None."""
    for parent in reversed(path.absolute().parents):
        try:
            st = parent.stat()
        except FileNotFoundError:
            return None  # created on the way
        except OSError as exc:
            return f"{parent}: {exc.strerror}"
        if not stat.S_ISDIR(st.st_mode):
            return f"{parent} is {_kind_of(st.st_mode)}, not a folder"
    return None


def _kind_of(mode: int) -> str:
    for test, name in ((stat.S_ISREG, "a file"), (stat.S_ISDIR, "a folder"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"  # pragma: no cover


if TYPE_CHECKING:  # click >= 8.2 types ParamType by its value and input; 8.1's is not generic
    _PathType = click.ParamType[str, Any]
else:
    _PathType = click.ParamType


class OutputPath(_PathType):
    """``-o``: a folder or file fipp can write, checked when the option is read (:func:`check_output`)."""

    name = "path"

    def __init__(self, kind: OutputKind) -> None:
        self.kind: OutputKind = kind

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> str:
        text = str(os.fspath(value))
        flag = min(param.opts, key=len) if param is not None and param.opts else "-o"
        check_output(text, self.kind, flag)
        return text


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
