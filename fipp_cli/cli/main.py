"""``fipp``: the command group, and the one place errors become exit codes.

Exit codes: 0 ok; 1 a check failed (validation threshold, regression gate);
2 bad usage or bad input (unreadable file, missing topic or transform, bad option);
3 an internal error (a bug: rerun with ``--debug`` for the traceback and report it);
130 interrupted.
"""

from __future__ import annotations

import sys
import traceback
from typing import Any

import click

from .. import __version__
from ..errors import FippError

EXIT_OK = 0
EXIT_CHECK_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 3


class FippGroup(click.Group):
    """Runs a command and turns every failure into one stderr line and an exit code."""

    def invoke(self, ctx: click.Context) -> Any:
        debug = bool(ctx.params.get("debug"))
        try:
            return super().invoke(ctx)
        except FippError as exc:
            if debug:
                traceback.print_exc()
            click.echo(f"fipp: error: {exc}", err=True)
            ctx.exit(exc.exit_code)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except KeyboardInterrupt:
            click.echo("fipp: interrupted", err=True)
            ctx.exit(130)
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


@click.group(cls=FippGroup, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.option("--debug", is_flag=True, help="Show the full traceback on errors.")
@click.version_option(__version__, prog_name="fipp")
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """fipp: crowd flow fields and flow-informed path planning from robot recordings.

    A typical run: `fipp ingest` a recording into a session folder, `fipp extract`
    its flow field, `fipp validate` the field against the tracks, `fipp plan` a path.

    Exit codes: 0 ok, 1 a check failed, 2 bad usage or bad input, 3 internal error.
    """
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug


def _register() -> None:
    """The explicit list of commands (one module each)."""
    from . import compare, extract, info, ingest, plan, report, run, simulate, validate

    for mod in (compare, extract, info, ingest, plan, report, run, simulate, validate):
        cli.add_command(mod.command)


_register()


def main() -> None:
    """Console-script entry point."""
    cli(prog_name="fipp")


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
