"""Social force crowds flow as their scenario says, stay inside the walls and apart."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fipp_cli.config.simulate import CrowdConfig
from fipp_cli.recordings.tables import read_table
from fipp_cli.sim.crowd import ReplayCrowd, SocialForceCrowd
from fipp_cli.sim.scenarios import area_for, groups_for, robot_path_for

DATA = Path(__file__).resolve().parents[1] / "data"


def run(scenario: str, n: int = 40, seconds: float = 20.0):
    cfg = CrowdConfig(pedestrians=n)
    area = area_for(cfg)
    robot = np.array([1.5, -2.0])
    crowd = SocialForceCrowd(cfg, area, groups_for(scenario, area, cfg), np.random.default_rng(0), robot)
    states = []
    for k in range(int(seconds / 0.05)):
        crowd.step(k * 0.05, 0.05, robot)
        if k % 2:
            states.append(crowd.state())
    return cfg, area, crowd, states


@pytest.mark.parametrize("scenario", ["chaotic", "single-flow", "double-flow", "intersection"])
def test_flows_go_where_the_scenario_says(scenario: str) -> None:
    cfg, area, crowd, states = run(scenario)
    late = states[len(states) // 2:]
    vel = np.concatenate([s.vel for s in late])
    pos = np.concatenate([s.pos for s in late])
    grp = np.concatenate([crowd.group for _ in late])
    speed = np.hypot(vel[:, 0], vel[:, 1])
    assert 0.7 < speed.mean() < 1.6
    if scenario == "chaotic":
        assert np.hypot(*vel.mean(0)) < 0.3 * speed.mean()
    elif scenario == "single-flow":
        assert vel[:, 0].mean() > 0.8 and abs(vel[:, 1].mean()) < 0.15
    elif scenario == "double-flow":
        assert vel[grp == 0, 0].mean() > 0.8 and vel[grp == 1, 0].mean() < -0.8
        assert pos[grp == 0, 1].mean() > 2 and pos[grp == 1, 1].mean() < -2
    else:
        assert vel[grp == 0, 0].mean() > 0.8 and abs(vel[grp == 0, 1].mean()) < 0.2
        assert vel[grp == 1, 1].mean() > 0.8 and abs(vel[grp == 1, 0].mean()) < 0.2
    # everyone stays inside the walls, bodies barely overlap
    m = cfg.body_radius_m
    assert (pos[:, 0] >= area.x0 + m - 1e-9).all() and (pos[:, 0] <= area.x1 - m + 1e-9).all()
    assert (pos[:, 1] >= area.y0 + m - 1e-9).all() and (pos[:, 1] <= area.y1 - m + 1e-9).all()
    for s in late[::10]:
        d = np.hypot(*(s.pos[:, None] - s.pos[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert d.min() > 0.35
        assert np.hypot(*(s.pos - [1.5, -2.0]).T).min() > 0.4  # nobody walks through the robot
    # the flow keeps going: leavers are replaced by newcomers with new ids
    assert len(states[-1].ids) == 40
    if scenario != "chaotic":
        assert states[-1].ids.max() >= 40


def test_robot_loop_is_closed_and_smooth() -> None:
    cfg = CrowdConfig()
    area = area_for(cfg)
    path = robot_path_for("single-flow", area, "moving", 0.6)
    t = np.arange(0, 400, 0.1)
    p = path.pose(t)
    step = np.hypot(*np.diff(p[:, :2], axis=0).T)
    assert step == pytest.approx(0.06, abs=1e-5)  # chords of the corner arcs are a hair shorter
    dyaw = np.abs(np.angle(np.exp(1j * np.diff(p[:, 2]))))
    assert dyaw.max() < 0.06 / 1.9  # turning radius about 2 m
    assert (np.abs(p[:, 0]) < area.x1 - 1).all() and (np.abs(p[:, 1]) < area.y1 - 1).all()
    heading = np.arctan2(np.diff(p[:, 1]), np.diff(p[:, 0]))
    assert np.abs(np.angle(np.exp(1j * (heading - p[:-1, 2])))).max() < 0.05


def test_replay_follows_the_table() -> None:
    tracks = read_table(DATA / "zara01_head.txt", "eth-ucy", 0.4)
    times = np.arange(0, 20, 0.1)
    crowd = ReplayCrowd(tracks, 0.0, times, "zara01_head.txt")
    tab = tracks.table
    t0 = tab["t"].min()
    k = 40  # 4.0 s: a table time
    st = crowd.state_at(k)
    rows = tab[np.isclose(tab["t"], t0 + times[k])].set_index("id")
    assert sorted(st.ids.tolist()) == sorted(rows.index.tolist())
    for pid, pos in zip(st.ids, st.pos, strict=False):
        assert pos - crowd.shift == pytest.approx(rows.loc[pid, ["x", "y"]].to_numpy(), abs=1e-9)
    # between table times the positions are interpolated
    mid = crowd.state_at(k + 2)
    assert len(mid.ids) > 0
    x0, y0, x1, y1 = crowd.box
    assert x0 == pytest.approx(-x1) and y0 == pytest.approx(-y1)
