"""Fixtures shared by the robustness modules: a small session to damage, copied for each test."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from tests.robustness.classes import fipp
from tests.robustness.derive import EXTRACT, ZARA


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A session of zara01_head (ingest and a coarse kernel field), made once per module."""
    s = tmp_path_factory.mktemp("base") / "s"
    assert fipp("ingest", ZARA, "-o", s, "--dt", "0.4").exit_code == 0
    r = fipp("extract", s, *EXTRACT)
    assert r.exit_code == 0, r.stderr
    return s


@pytest.fixture
def session(base: Path, tmp_path: Path) -> Path:
    """A copy of ``base`` that the test may damage."""
    return Path(shutil.copytree(base, tmp_path / "s"))
