"""``fipp``: the command group, and the one place errors become exit codes.

Exit codes: 0 ok; 1 a check failed (validation threshold, regression gate);
2 bad usage or bad input (unreadable file, missing topic or transform, bad option);
3 an internal error (a bug: rerun with ``--debug`` for the traceback and report it);
130 interrupted.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import traceback
import warnings
from collections.abc import Iterator
from typing import Any

import click

from .. import __version__, notices
from ..config import SettingError
from ..errors import FippError
from . import common

EXIT_OK = 0
EXIT_CHECK_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3


class FippGroup(click.Group):
    """Runs a command and turns every failure into one stderr line and an exit code."""

    def invoke(self, ctx: click.Context) -> Any:
        debug = bool(ctx.params.get("debug"))
        common.reset_origins()
        notices.set_input(None)
        try:
            with _one_line_warnings(), _terminate_as_interrupt():
                return self._invoke(ctx, debug)
        finally:
            notices.set_input(None)

    def _invoke(self, ctx: click.Context, debug: bool) -> Any:
        try:
            return super().invoke(ctx)
        except FippError as exc:
            if debug:
                traceback.print_exc()
            text = common.origins().explain(exc) if isinstance(exc, SettingError) else str(exc)
            click.echo(f"fipp: error: {_one_line(text)}", err=True)
            ctx.exit(exc.exit_code)
        except click.UsageError as exc:  # click's usage + hint + error, as one line
            name = exc.ctx.command_path if exc.ctx is not None and exc.ctx is not ctx else \
                " ".join(p for p in (ctx.command_path, ctx.invoked_subcommand) if p)
            click.echo(f"fipp: error: {_one_line(exc.format_message())} (see '{name} --help')", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except Terminated:
            click.echo("fipp: terminated", err=True)
            ctx.exit(143)
        except KeyboardInterrupt:
            click.echo("fipp: interrupted", err=True)
            ctx.exit(130)
        except MemoryError:
            if debug:
                traceback.print_exc()
            text = notices.format_notice("out of memory: the input is larger than this machine holds; lower its "
                                         "size or the guards in the configuration (docs/robustness.md)",
                                         notices.current_input())
            click.echo(f"fipp: error: {text}", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        except OSError as exc:
            if debug:
                traceback.print_exc()
            where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
            click.echo(f"fipp: error: {where}{exc.strerror or exc}", err=True)
            ctx.exit(EXIT_BAD_INPUT)
        except Exception as exc:
            if debug:
                traceback.print_exc()
            click.echo(
                f"fipp: internal error: {type(exc).__name__}: {exc} (rerun with --debug and report it)",
                err=True,
            )
            ctx.exit(EXIT_INTERNAL)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that every temporary file is removed on the way out."""


def _one_line(text: str) -> str:
    return " ".join(part.strip() for part in text.splitlines() if part.strip()) or "(no message)"


@contextlib.contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM unwinds like Ctrl-C (temporary files and folders removed), exit 143."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Terminated()

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # pragma: no cover - not the main interpreter
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def _one_line_warnings() -> Iterator[None]:
    """fipp's own warnings and any Python warning as one ``fipp: warning:`` line on stderr.

    A Python warning names the input being processed (``notices.current_input``) and the
    module that gave it, so that the user knows which file it is about and where to report it.
    """

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: Any = None, line: str | None = None) -> None:
        text = f"{category.__name__}: {_one_line(str(message))} (from {_module_of(filename)}:{lineno})"
        click.echo(f"fipp: warning: {notices.format_notice(text, notices.current_input())}", err=True)

    with warnings.catch_warnings(), notices.sink(lambda text: click.echo(f"fipp: warning: {_one_line(text)}",
                                                                         err=True)):
        warnings.simplefilter("default")
        warnings.showwarning = show
        yield


def _module_of(filename: str) -> str:
    """``fipp_cli/flow/field.py`` or ``numpy/linalg/...``: the file of a warning from its package on."""
    parts = filename.replace("\\", "/").split("/")
    for anchor in ("fipp_cli", "site-packages", "dist-packages"):
        if anchor in parts:
            i = len(parts) - 1 - parts[::-1].index(anchor)
            return "/".join(parts[i + (anchor != "fipp_cli"):])
    return parts[-1]


@click.group(cls=FippGroup, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.option("--debug", is_flag=True, help="Show the full traceback on errors.")
@click.version_option(__version__, prog_name="fipp")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """fipp: crowd flow fields and flow-informed path planning from robot recordings.

    `fipp run RECORDING` does the whole job: `fipp ingest` a recording into a session
    folder (people from its tracker output, or detected in its clouds or scans), `fipp
    extract` its flow field, `fipp validate` the field against the tracks, `fipp plan` a
    path, `fipp score` the tracks against ground truth, `fipp report`. `fipp experiment`
    runs the paper's closed-loop study.

    Exit codes: 0 ok, 1 a check failed, 2 bad usage or bad input, 3 internal error.
    """
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


def _register() -> None:
    """The explicit list of commands (one module each)."""
    from . import (
        compare,
        experiment,
        extract,
        info,
        ingest,
        plan,
        report,
        run,
        score,
        simulate,
        train_detector,
        validate,
    )

    for mod in (compare, experiment, extract, info, ingest, plan, report, run, score, simulate, train_detector,
                validate):
        cli.add_command(mod.command)


_register()


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="fipp")


if __name__ == "__main__":  # pragma: no cover
    main()
