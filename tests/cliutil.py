"""Assertions shared by the command-line tests."""

from __future__ import annotations

from click.testing import Result


def assert_one_line_error(res: Result, exit_code: int, *parts: str) -> None:
    """The command failed with ``exit_code``, printed nothing on stdout, and said why in one
    stderr line holding every one of ``parts`` (the file and the cause)."""
    assert res.exit_code == exit_code, res.output
    assert res.stdout == ""
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("fipp: error: "), res.stderr
    for part in parts:
        assert part in lines[0], f"{part!r} not in {lines[0]!r}"
