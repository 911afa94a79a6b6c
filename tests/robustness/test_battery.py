"""The fuzz battery (issue #15, item 6): seeded and bounded; every case must fall into its class.

``scripts/fuzz_campaign.py`` runs the same families at thousands of cases and prints the counts.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.robustness.battery import all_cases, run_case, small_sources
from tests.robustness.derive import ROOT

SEED = 20240615
SCALE = 14  # cases per family and container: about 150 cases, well within two minutes


@pytest.fixture(scope="module")
def sources(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return small_sources(tmp_path_factory.mktemp("battery"))


EXPECTED = {
    "truncate-mcap": {"refused"},
    "truncate-bag": {"refused"},
    "truncate-mcap-salvage": {"refused", "salvaged"},
    "truncate-bag-salvage": {"refused", "salvaged"},
    "overwrite-mcap": {"refused", "salvaged", "unaffected"},  # chunk CRCs
    # a ROS1 bag carries no checksum: damage that still decompresses may move cloud points
    # (docs/robustness.md, "What is left"); tracks are checked below to a velocity margin
    "overwrite-bag": {"refused", "salvaged", "unaffected", "silent-clouds", "silent"},
    "hostile-table": {"refused", "salvaged", "unaffected"},
    "hostile-message": {"refused", "salvaged", "unaffected"},
    "tampered-session": {"refused", "unaffected"},
    "hostile-config": {"refused"},
    # issue #19: raw sensor messages, transforms, ROS2 bags (MCAP storage, CRCs), table time bases,
    # options, truth tables, config texts (refusals must name the file or the option typed)
    "hostile-scan": {"refused", "salvaged", "unaffected"},
    "hostile-cloud": {"refused", "salvaged", "unaffected"},
    "hostile-tf": {"refused", "salvaged"},
    "overwrite-ros2": {"refused", "salvaged", "unaffected"},
    "hostile-frames": {"refused", "salvaged"},
    "hostile-option": {"refused"},
    "hostile-truth": {"refused"},
    "hostile-config-text": {"refused"},
}


def test_every_case_falls_into_its_class(sources: dict[str, Path], tmp_path: Path) -> None:
    cases = all_cases(sources, SEED, SCALE)
    assert {c.family for c in cases} == set(EXPECTED)
    failures = []
    for i, case in enumerate(cases):
        cls, tail = run_case(case, tmp_path / f"c{i}")
        if cls not in EXPECTED[case.family]:
            failures.append(f"{case.family} {case.name}: {cls}: {tail}")
        if cls == "silent" and not _tracks_within(tmp_path / f"c{i}" / "s", sources["ref_bag"], 1e-3):
            failures.append(f"{case.family} {case.name}: tracks changed without a word")
    assert not failures, "\n".join(failures)


def _tracks_within(a: Path, b: Path, tol: float) -> bool:
    """Same rows, positions equal, velocities within ``tol`` m/s."""
    import numpy as np
    import pandas as pd

    ta, tb = pd.read_parquet(a / "tracks.parquet"), pd.read_parquet(b / "tracks.parquet")
    if ta.shape != tb.shape or not np.array_equal(ta[["t", "track_id", "x", "y"]], tb[["t", "track_id", "x", "y"]]):
        return False
    return bool(np.abs(ta[["vx", "vy"]].to_numpy() - tb[["vx", "vy"]].to_numpy()).max() <= tol)


def test_a_run_killed_mid_write_leaves_no_partial_output(tmp_path: Path) -> None:
    """SIGTERM during ``fipp run``: exit 143, no .fipp-tmp-* left, and no file in the session that
    no successful stage record lists (a later report never takes it for a stage's result)."""
    from fipp_cli.session import Session

    out = tmp_path / "s"
    proc = subprocess.Popen([sys.executable, "-m", "fipp_cli.cli.main", "run",
                             str(ROOT / "sample_data" / "single_flow.bag"), "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    # signal once the run is under way (its session folder holds a file), however slow the machine:
    # a fixed sleep sent it, on a loaded machine, before Python had even installed the handler
    deadline = time.monotonic() + 300.0
    while proc.poll() is None and time.monotonic() < deadline:
        if out.is_dir() and any(out.iterdir()):
            break
        time.sleep(0.05)
    time.sleep(1.0)  # into the stage's writing
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the run finished before the signal")
    assert proc.returncode == 143, err.decode()
    assert b"fipp: terminated" in err
    assert not list(tmp_path.rglob(".fipp-tmp-*"))
    if out.exists():
        session = Session(out)
        stray = [f.name for f in out.iterdir() if f.name != "session.json" and not session.recorded(f.name)]
        assert not stray, stray
