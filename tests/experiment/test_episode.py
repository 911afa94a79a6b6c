"""The closed loop: paired set-ups, the robot's limits, causality, the incremental field."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from fipp_cli.config import FippConfig, config_from_dict
from fipp_cli.errors import BadInputError
from fipp_cli.experiment.episode import EpisodeSpec, flow_grid, run_episode, setup_for
from fipp_cli.experiment.world import IncrementalField
from fipp_cli.flow.extract import compute_field
from fipp_cli.sim import crowd as crowd_mod
from fipp_cli.tracks import Tracks


def test_same_start_goal_and_people_for_every_planner_of_a_seed(tiny: FippConfig) -> None:
    runs = [run_episode(tiny, EpisodeSpec("double-flow", p, 3)) for p in ("fipp", "tr", "shortest")]
    assert len({(r.start, r.goal, r.people) for r in runs}) == 1
    for r in runs:
        assert np.allclose(r.robot_xy[0], r.start)
        # the crowd starts identically (it diverges later, as it reacts to each robot)
        first = r.ped_step == 0
        assert np.array_equal(r.ped_xy[first], runs[0].ped_xy[runs[0].ped_step == 0])
    other = setup_for(tiny, "double-flow", 4)
    assert (other.start, other.goal) != (runs[0].start, runs[0].goal)


def test_start_and_goal_are_far_enough_apart_and_inside(tiny: FippConfig) -> None:
    e = tiny.experiment
    for seed in range(20):
        s = setup_for(tiny, "chaotic", seed)
        assert np.hypot(s.start[0] - s.goal[0], s.start[1] - s.goal[1]) >= e.min_start_goal_m
        for x, y in (s.start, s.goal):
            assert s.area.x0 + e.wall_margin_m <= x <= s.area.x1 - e.wall_margin_m
            assert s.area.y0 + e.wall_margin_m <= y <= s.area.y1 - e.wall_margin_m


@pytest.mark.parametrize("planner", ["fipp", "tr", "fipp-time"])
def test_robot_respects_its_speed_limit(tiny: FippConfig, planner: str) -> None:
    cfg = config_from_dict({"experiment": {"max_speed_mps": 0.6}}, tiny)
    r = run_episode(cfg, EpisodeSpec("double-flow", planner, 1))
    step = np.hypot(*np.diff(r.robot_xy, axis=0).T)
    assert step.max() <= 0.6 * cfg.experiment.step_s + 1e-9
    assert step.max() > 0.5 * 0.6 * cfg.experiment.step_s  # it does move
    assert len(r.planning_ms) == r.cycles > 0


def test_planner_sees_only_the_past_and_only_tracks(tiny: FippConfig, monkeypatch: pytest.MonkeyPatch) -> None:
    spec = EpisodeSpec("double-flow", "fipp", 0)
    ref = run_episode(tiny, spec, keep_observations=True)
    # the planner gets tracker output, not the ground truth: positions carry the detector's noise
    for obs in ref.observations[1:]:
        k = int(round(obs.time / tiny.experiment.step_s))
        truth = ref.ped_xy[ref.ped_step == k]
        assert obs.field.time == obs.time
        if len(obs.track_xy) and len(truth):
            d = np.hypot(*(obs.track_xy[:, None, :] - truth[None]).transpose(2, 0, 1)).min(axis=1)
            assert d.min() > 1e-6
    # change the world after 3 s: nothing the planner saw before 3 s may change
    real_step = crowd_mod.SocialForceCrowd.step

    def step(self: crowd_mod.SocialForceCrowd, t: float, dt: float, robot_xy: np.ndarray) -> None:
        real_step(self, t, dt, robot_xy)
        if t >= 3.0:
            self.pos = self.pos + np.array([0.0, 0.3]) * dt

    monkeypatch.setattr(crowd_mod.SocialForceCrowd, "step", step)
    alt = run_episode(tiny, spec, keep_observations=True)
    for a, b in zip(ref.observations, alt.observations, strict=False):
        if a.time <= 3.0:
            assert np.array_equal(a.track_xy, b.track_xy) and np.array_equal(a.field.u, b.field.u)
    late = [(a, b) for a, b in zip(ref.observations, alt.observations, strict=False) if a.time > 4.0]
    assert late and any(not np.array_equal(a.track_xy, b.track_xy) for a, b in late)


def test_incremental_field_equals_compute_field_at_each_frame() -> None:
    rng = np.random.default_rng(0)
    rows = []
    for k in range(12):
        for pid in range(6):
            rows.append((0.1 * k, k, pid, -5 + pid + 0.12 * k, 0.5 * pid - 1 + 0.05 * k, 1.2, 0.5 + 0.1 * pid))
    tab = pd.DataFrame(rows, columns=["t", "frame", "id", "x", "y", "vx", "vy"])
    tab[["x", "y"]] += rng.normal(0, 0.01, (len(tab), 2))
    cfg = dataclasses.replace(FippConfig().extract, velocities="tracks", fill_gaps_s=0.0, resolution_m=0.25)
    from fipp_cli.sim.scenarios import Area

    grid = flow_grid(Area(-8, -5, 8, 5), 0.25)
    inc = IncrementalField(grid, cfg)
    ref = compute_field(Tracks(tab, "map", "message"), grid, cfg)
    for k, t in enumerate(np.unique(tab["t"])):
        f = tab[tab["t"] == t]
        inc.update(float(t), f[["x", "y"]].to_numpy(), f[["vx", "vy"]].to_numpy())
        snap = inc.snapshot()
        assert np.allclose(snap.u, ref.u[k]) and np.allclose(snap.v, ref.v[k])
        assert np.array_equal(snap.known, ref.known[k])


def test_start_outside_the_area_is_refused(tiny: FippConfig) -> None:
    cfg = config_from_dict({"experiment": {"start": [40.0, 0.0], "goal": [0.0, 0.0]}}, tiny)
    with pytest.raises(BadInputError, match="start"):
        setup_for(cfg, "chaotic", 0)


def test_incremental_map_of_dynamics_equals_the_batch_map_of_the_same_rows() -> None:
    from fipp_cli.flow.dynamics import build_dynamics, dynamics_grid
    from fipp_cli.sim.scenarios import Area

    cfg = FippConfig().extract
    grid = flow_grid(Area(-8, -5, 8, 5), 0.25)
    inc = IncrementalField(grid, cfg)
    rows = [(0.4 * k, pid, -6 + 1.1 * 0.4 * k + pid, -2.0 + pid, 1.1, 0.0) for k in range(10) for pid in range(3)]
    tab = pd.DataFrame(rows, columns=["t", "id", "x", "y", "vx", "vy"])
    for t, f in tab.groupby("t"):
        inc.update(float(t), f[["x", "y"]].to_numpy(), f[["vx", "vy"]].to_numpy())
    snap = inc.snapshot()
    assert snap.dynamics is not None
    ref = build_dynamics(Tracks(tab, "map", "message"), dynamics_grid(grid, cfg), cfg)
    assert np.allclose(snap.dynamics.weight, ref.weight) and np.allclose(snap.dynamics.vx, ref.vx)
    decayed = np.exp(-(tab["t"].max() - tab["t"].to_numpy()) / cfg.dynamics_tau_s).sum()  # 30 moving rows
    assert np.isclose(snap.dynamics.weight.sum(), decayed)


def test_time_forecast_dynamics_fills_what_the_field_does_not_know_with_the_usual_motion() -> None:
    from fipp_cli.experiment.planners import GridController
    from fipp_cli.experiment.world import Observation
    from fipp_cli.sim.scenarios import Area

    area = Area(-8, -5, 8, 5)
    cfg = FippConfig()
    grid = flow_grid(area, cfg.experiment.flow_resolution_m)
    inc = IncrementalField(grid, cfg.extract)
    # a lane at y = 0 walked +x for 20 s, then nobody for 15 s (past the field's 10 s memory)
    for k in range(50):
        t = 0.4 * k
        xs = np.array([-6.0 + (1.2 * t) % 12.0])
        inc.update(t, np.stack([xs, np.zeros(1)], axis=1), np.array([[1.2, 0.0]]))
    inc.update(35.0, np.zeros((0, 2)), np.zeros((0, 2)))
    snap = inc.snapshot()
    assert not snap.known.any()
    obs = Observation(35.0, np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2)), snap)
    iy, ix, _ = grid.index(np.array([0.0]), np.array([0.0]))
    for unknown, want_later in (("zero", 0.0), ("dynamics", 1.2)):
        c = dataclasses.replace(cfg, experiment=dataclasses.replace(cfg.experiment, time_unknown=unknown))
        U, _, _ = GridController("fipp-time", c, grid, (area.x0, area.y0, area.x1, area.y1))._frames(obs)
        assert U[0, iy[0], ix[0]] == 0.0  # now: nothing is known
        assert np.isclose(U[1:, iy[0], ix[0]], want_later, atol=0.05).all()


def test_time_forecast_dynamics_bends_predicted_people_toward_the_usual_motion() -> None:
    from fipp_cli.experiment.planners import GridController
    from fipp_cli.experiment.world import Observation
    from fipp_cli.sim.scenarios import Area

    area = Area(-10, -8, 10, 8)
    cfg = FippConfig()
    grid = flow_grid(area, cfg.experiment.flow_resolution_m)
    inc = IncrementalField(grid, cfg.extract)
    lane = np.stack([np.linspace(-9.0, 9.0, 37), np.zeros(37)], axis=1)  # people walked +x along y = 0 ...
    for k in range(20):
        inc.update(0.4 * k, lane, np.tile([1.2, 0.0], (len(lane), 1)))
    inc.update(30.0, np.zeros((0, 2)), np.zeros((0, 2)))  # ... long enough ago for the field to forget
    me, my_v = np.array([[-8.0, 0.0]]), np.array([[1.0, 0.5]])  # someone now, heading 27 deg off the lane
    inc.update(30.4, me, my_v)
    obs = Observation(30.4, np.array([1]), me, my_v, inc.snapshot())
    peak_y = {}
    for forecast in ("field", "dynamics"):
        c = dataclasses.replace(cfg, experiment=dataclasses.replace(cfg.experiment, time_forecast=forecast))
        _, _, S = GridController("fipp-time", c, grid, (area.x0, area.y0, area.x1, area.y1))._frames(obs)
        iy, _ = np.unravel_index(np.argmax(S[-1]), S[-1].shape)
        peak_y[forecast] = grid.y0 + (iy + 0.5) * grid.resolution
    assert np.isclose(peak_y["field"], 0.5 * 8.0, atol=0.3)  # constant velocity where the field knows nothing
    assert peak_y["dynamics"] < peak_y["field"] - 1.0  # pulled toward the lane's heading
