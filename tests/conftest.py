"""Shared fixtures."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

# Property tests draw new examples on every run, which is how they find bugs (a subnormal speed
# overflowing a division was found this way). CI must give the same verdict on the same commit, so
# there the examples are derived from the test (derandomize); `FIPP_HYPOTHESIS=explore` locally
# draws fresh ones.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile("ci" if os.environ.get("FIPP_HYPOTHESIS", "ci") == "ci" else "explore")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return ROOT
