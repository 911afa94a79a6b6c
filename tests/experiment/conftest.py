"""Tiny experiments: few people, short episodes, so the whole folder runs in seconds."""

from __future__ import annotations

import pytest

from fipp_cli.config import FippConfig, config_from_dict

TINY = {
    "experiment": {
        "people": 8,
        "warmup_s": 1.0,
        "time_limit_s": 8.0,
        "min_start_goal_m": 5.0,
        "seeds": 2,
        "scenarios": ["double-flow"],
        "planners": ["fipp", "tr"],
        "bootstrap_resamples": 200,
        "workers": 1,
    }
}


@pytest.fixture
def tiny() -> FippConfig:
    return config_from_dict(TINY)
