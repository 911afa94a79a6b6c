"""The regression gate: the whole pipeline on every sample recording, compared with its baseline.

Settings: tests/regression/config.yaml (the defaults, with leave-one-out on 8 tracks and one
forecast horizon to keep it fast). A metric worse than its baseline beyond its tolerance
(fipp_cli/report/compare.py, docs/report.md) fails the test. When a change is meant to move
the numbers, rewrite the baselines with ``scripts/update_baselines.sh`` and commit the diff.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fipp_cli.report.compare import compare_files, format_comparison

from .gate import baseline_path, run_sample, sample_recordings

RECORDINGS = sample_recordings()


def test_every_sample_recording_has_a_baseline() -> None:
    assert len(RECORDINGS) >= 6
    missing = [r.name for r in RECORDINGS if not baseline_path(r).is_file()]
    assert not missing, f"no baseline for {', '.join(missing)}: run scripts/update_baselines.sh {' '.join(missing)}"


@pytest.mark.slow
@pytest.mark.parametrize("recording", RECORDINGS, ids=[r.name for r in RECORDINGS])
def test_pipeline_is_not_worse_than_its_baseline(recording: Path, tmp_path: Path) -> None:
    base = baseline_path(recording)
    if not base.is_file():
        pytest.fail(f"no baseline {base.name}: run scripts/update_baselines.sh {recording.name}")
    metrics = run_sample(recording, tmp_path / recording.name)
    res = compare_files(metrics, base)
    report = "\n".join(format_comparison(res))
    assert res.passed, (f"{recording.name} is worse than {base.name}:\n{report}\n"
                        f"If the change is intended: scripts/update_baselines.sh {recording.name}")
    # the gate compares what the report shows: every report file exists
    for name in ("report.html", "report.md", "fipp.mcap"):
        assert (metrics.parent / name).is_file(), name
    assert json.loads(metrics.read_text())["config"]["validate"]["loo_max_tracks"] == 8
