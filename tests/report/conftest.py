"""A real session through the whole job (sample_data/single_flow.bag), shared by the report tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from fipp_cli.config import FippConfig, config_from_dict
from fipp_cli.pipeline import RunResult, run

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "sample_data" / "single_flow.bag"
#: fast settings: leave-one-out on 3 tracks, one forecast horizon
FAST = {"validate": {"loo_max_tracks": 3, "horizons_s": [4.8]}}


def fast_config(**sections: dict) -> FippConfig:
    data = {k: dict(v) for k, v in FAST.items()}
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    return config_from_dict(data)


@pytest.fixture(scope="session")
def sample_run(tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    """single_flow.bag ingested, extracted, validated, planned (automatic query) and reported."""
    return run(SAMPLE, tmp_path_factory.mktemp("report") / "single_flow", fast_config())
