"""The three classes a damaged or hostile input may fall into, as assertions on a CLI run.

- refused: exit 2 (1 for a failed check), exactly one stderr line ``fipp: error: <file>: <cause>``;
- salvaged: exit 0 and a ``fipp: warning:`` line saying what was recovered;
- unaffected: exit 0 and the same result as the undamaged input.

Never only "no traceback": each test names the class and what the line must say.
"""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner, Result

from fipp_cli.cli.main import cli


def fipp(*args: str | Path) -> Result:
    return CliRunner().invoke(cli, [str(a) for a in args])


def error_lines(r: Result) -> list[str]:
    return [ln for ln in r.stderr.splitlines() if ln.startswith("fipp: error:")]


def warning_lines(r: Result) -> list[str]:
    return [ln for ln in r.stderr.splitlines() if ln.startswith("fipp: warning:")]


def assert_refused(r: Result, names: str | Path | None, *causes: str, code: int = 2) -> str:
    """Exit ``code``, one stderr line (besides warnings) naming ``names`` and every cause."""
    lines = [ln for ln in r.stderr.splitlines() if not ln.startswith("fipp: warning:")]
    assert r.exit_code == code, (r.exit_code, r.stderr, r.exception)
    assert len(lines) == 1, r.stderr
    line = lines[0]
    assert line.startswith("fipp: error: "), line
    assert "internal error" not in line and "Traceback" not in r.stderr
    if names is not None:
        assert str(names) in line, line
    for cause in causes:
        assert cause in line, (cause, line)
    return line


def assert_warned(r: Result, *words: str) -> str:
    """Exit 0 and one warning line holding every word."""
    assert r.exit_code == 0, (r.exit_code, r.stderr, r.exception)
    hits = [ln for ln in warning_lines(r) if all(w in ln for w in words)]
    assert hits, r.stderr
    assert not error_lines(r)
    return hits[0]
