"""One error hierarchy for fipp; the CLI maps each kind to an exit code in one place.

Exit codes: 0 ok, 1 a check failed, 2 bad usage or bad input.
"""

from __future__ import annotations

from pathlib import Path


class FippError(Exception):
    """Base class of every error fipp raises on purpose.

    ``path`` names the file the error is about, so the one-line message can say it.
    """

    exit_code: int = 2

    def __init__(self, message: str, path: str | Path | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.path = None if path is None else str(path)

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message


class BadInputError(FippError):
    """A recording, table, session or config file cannot be used as given (exit 2)."""

    exit_code = 2


class UsageError(FippError):
    """Options contradict each other or name something that does not exist (exit 2)."""

    exit_code = 2


class TransformError(BadInputError):
    """A frame transform needed to place data in the fixed frame is missing (exit 2)."""


class CheckFailedError(FippError):
    """A quality check (validation threshold, regression gate) did not pass (exit 1)."""

    exit_code = 1


def cause_of(exc: BaseException) -> str:
    """``Kind: text`` of an exception a library raised on bad input (its kind alone when it says nothing)."""
    text = " ".join(str(a) for a in exc.args if str(a)) or str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
