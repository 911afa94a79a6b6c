"""The experiment's grid planners on the map-of-dynamics cost (plan.cost: dynamics)."""

from __future__ import annotations

import pytest

from fipp_cli.config import FippConfig, config_from_dict
from fipp_cli.experiment.episode import EpisodeSpec, run_episode


@pytest.mark.parametrize("planner", ["fipp", "fipp-lao", "fipp-time"])
def test_grid_planners_run_on_the_dynamics_cost(tiny: FippConfig, planner: str) -> None:
    cfg = config_from_dict({"plan": {"cost": "dynamics"}}, tiny)
    r = run_episode(cfg, EpisodeSpec("double-flow", planner, 0), keep_observations=True)
    assert r.cycles > 0
    # the incremental field keeps the map of dynamics only for planners that read it: here every grid planner
    assert all(o.field.dynamics is not None for o in r.observations)


def test_the_mean_flow_cost_keeps_no_map(tiny: FippConfig) -> None:
    r = run_episode(tiny, EpisodeSpec("double-flow", "fipp", 0), keep_observations=True)
    assert r.cycles > 0 and all(o.field.dynamics is None for o in r.observations)
