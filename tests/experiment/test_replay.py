"""``fipp experiment --recording``: the planners among recorded pedestrians (a small table and a
sample recording), causal observations, paired queries, the outputs, and too few people."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.config import config_from_dict
from fipp_cli.experiment.episode import EpisodeSpec
from fipp_cli.experiment.occlusion import Occlusion
from fipp_cli.experiment.replay import draw_queries, recorded_from_table, run_replay_episode
from tests.cliutil import assert_one_line_error

SHORT = "experiment:\n  time_limit_s: 20.0\n  bootstrap_resamples: 200\n  workers: 1\n"


@pytest.fixture(scope="module")
def zara(tmp_path_factory: pytest.TempPathFactory, repo_root: Path) -> tuple[Path, dict]:
    tmp = tmp_path_factory.mktemp("replay")
    cfg = tmp / "c.yaml"
    cfg.write_text(SHORT)
    out = tmp / "out"
    res = CliRunner().invoke(cli, ["experiment", "--recording", str(repo_root / "tests/data/zara01_head.txt"),
                                   "--dt", "0.4", "-o", str(out), "--queries", "2", "--planner", "fipp,tr",
                                   "--config", str(cfg), "--json"])
    assert res.exit_code == 0, res.output
    return out, json.loads(res.output)


def test_replay_writes_the_experiment_outputs_for_the_recording(zara: tuple[Path, dict]) -> None:
    out, printed = zara
    doc = json.loads((out / "experiment.json").read_text())
    assert list(doc["scenarios"]) == ["zara01_head"] and set(doc["scenarios"]["zara01_head"]) == {"fipp", "tr"}
    assert doc["replay"]["people_react"] is False and doc["reactive"] is False
    assert len(doc["replay"]["queries"]) == 2
    assert "fipp_minus_tr" in doc["paired_differences"]["zara01_head"]
    assert "min_distance_m_diff_ci95" in doc["paired_differences"]["zara01_head"]["fipp_minus_tr"]
    assert printed["scenarios"] == doc["scenarios"]
    # every planner gets the same query of a seed (paired)
    by_seed: dict[int, set] = {}
    for r in doc["episodes"]:
        by_seed.setdefault(r["seed"], set()).add((tuple(r["start"]), tuple(r["goal"])))
    assert all(len(v) == 1 for v in by_seed.values())
    # the metrics are recomputable from the episode tables (the recorded people, interpolated)
    for r in doc["episodes"]:
        tab = pd.read_parquet(out / "episodes" / f"zara01_head_{r['planner']}_{r['seed']}.parquet")
        rob = tab[tab["agent"] == "robot"].set_index("t")[["x", "y"]]
        ped = tab[tab["agent"] != "robot"].merge(rob, left_on="t", right_index=True, suffixes=("", "_r"))
        d = np.hypot(ped["x"] - ped["x_r"], ped["y"] - ped["y_r"])
        assert d.min() == pytest.approx(r["min_distance_m"], abs=1e-6)
    text = (out / "report.md").read_text()
    assert "cannot react" in text and "zara01_head" in text
    assert (out / "experiment.mcap").stat().st_size > 1000 and (out / "experiment_paths.png").is_file()


def test_observations_are_causal(repo_root: Path) -> None:
    tab = pd.read_csv(repo_root / "tests/data/zara01_head.txt", sep=r"\s+", header=None, names=["f", "id", "x", "y"])
    tab["t"] = tab["f"] / 10 * 0.4
    rec = recorded_from_table(tab, "zara", "zara01_head.txt")
    cfg = config_from_dict({"experiment": {"time_limit_s": 6.0, "seeds": 1, "bootstrap_resamples": 200,
                                           "time_forecast": "dynamics", "occlusion": False}})  # every person seen
    (q,) = draw_queries(rec, cfg)
    assert draw_queries(rec, cfg) == [q]  # seeded
    plain = run_replay_episode(cfg, rec, EpisodeSpec("zara", "fipp", 0), q, keep_observations=True)
    assert plain.observations and all(o.field.dynamics is None for o in plain.observations)  # fipp reads no map
    res = run_replay_episode(cfg, rec, EpisodeSpec("zara", "fipp-time", 0), q, keep_observations=True)
    assert res.observations
    for obs in res.observations:
        assert obs.field.time <= obs.time + 1e-9
        j = int(np.searchsorted(rec.times, obs.time + 1e-9, side="right")) - 1  # last frame at or before now
        assert rec.times[j] <= obs.time + 1e-9
        ok = rec.present[j]
        assert np.array_equal(np.sort(obs.track_ids), np.sort(rec.ids[ok]))
        assert np.allclose(obs.track_xy, rec.xy[j][ok])
        # the map of dynamics remembers every recorded row up to now (decayed), before the warm-up too
        m = obs.field.dynamics
        assert m is not None and m.time_s <= obs.time + 1e-9
        rows = int(rec.present[: j + 1].sum())
        assert 0.95 * rows <= float(m.weight.sum() + m.still.sum()) <= rows + 1e-6
        if j > 0:  # backward differences: this frame and the one before, never the next
            both = ok & rec.present[j - 1]
            v = (rec.xy[j] - rec.xy[j - 1]) / (rec.times[j] - rec.times[j - 1])
            assert np.allclose(obs.track_v[both[ok]], v[both])


def test_with_occlusion_the_planner_sees_the_recorded_people_in_view_only(repo_root: Path) -> None:
    tab = pd.read_csv(repo_root / "tests/data/zara01_head.txt", sep=r"\s+", header=None, names=["f", "id", "x", "y"])
    tab["t"] = tab["f"] / 10 * 0.4
    rec = recorded_from_table(tab, "zara", "zara01_head.txt")
    cfg = config_from_dict({"experiment": {"time_limit_s": 6.0, "seeds": 1, "bootstrap_resamples": 200}})
    assert cfg.experiment.occlusion
    (q,) = draw_queries(rec, cfg)
    res = run_replay_episode(cfg, rec, EpisodeSpec("zara", "fipp", 0), q, keep_observations=True)
    occ = Occlusion(cfg.simulate.crowd.body_radius_m, resolution_rad=float(np.deg2rad(0.2)))
    dt, hidden = cfg.experiment.step_s, 0
    for obs in res.observations:
        j = int(np.searchsorted(rec.times, obs.time + 1e-9, side="right")) - 1
        ok = rec.present[j]
        # the frame was fed at the first step at or after its time (warm-up frames at the start), seen from there
        fed_at = max(0, int(np.ceil((rec.times[j] - q.t0) / dt - 1e-6)))
        vis = occ.visible(res.robot_xy[fed_at], rec.xy[j][ok])
        assert np.array_equal(np.sort(obs.track_ids), np.sort(rec.ids[ok][vis]))
        assert np.allclose(obs.track_xy, rec.xy[j][ok][vis])
        hidden += int((~vis).sum())
    assert hidden > 0  # someone was behind someone else in this crowd


def test_too_few_people_is_a_one_line_error(tmp_path: Path, repo_root: Path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text("experiment:\n  replay_min_people: 50\n")
    r = CliRunner().invoke(cli, ["experiment", "--recording", str(repo_root / "tests/data/zara01_head.txt"), "--dt",
                                 "0.4", "-o", str(tmp_path / "out"), "--config", str(cfg)])
    assert_one_line_error(r, 2, "tracks.parquet", "at most 10 people at once", "replay_min_people = 50")


def test_replay_of_a_sample_recording(tmp_path: Path, repo_root: Path) -> None:
    cfg = tmp_path / "c.yaml"
    cfg.write_text(SHORT + "  min_start_goal_m: 5.0\n")  # the sample is 20 s long
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["experiment", "--recording", str(repo_root / "sample_data/replay_zara01_ros2"), "-o",
                                 str(out), "--queries", "1", "--planner", "fipp-time,tr", "--no-mcap",
                                 "--config", str(cfg)])
    assert r.exit_code == 0, r.output
    doc = json.loads((out / "experiment.json").read_text())
    assert list(doc["scenarios"]) == ["replay_zara01_ros2"] and len(doc["episodes"]) == 2
    assert "fipp-time - tr" in r.output


def test_replay_of_a_session_uses_it_as_is(zara: tuple[Path, dict], tmp_path: Path) -> None:
    out, _ = zara
    session = out / "zara01_head.fipp"
    cfg = tmp_path / "c.yaml"
    cfg.write_text(SHORT)
    r = CliRunner().invoke(cli, ["experiment", "--recording", str(session), "-o", str(tmp_path / "o2"), "--queries",
                                 "1", "--planner", "fipp,tr", "--no-mcap", "--config", str(cfg)])
    assert r.exit_code == 0, r.output
    doc = json.loads((tmp_path / "o2" / "experiment.json").read_text())
    assert doc["replay"]["session"] == str(session) and not (tmp_path / "o2" / "zara01_head.fipp").exists()


def test_recording_without_tracks_is_a_one_line_error(tmp_path: Path) -> None:
    # a simulated recording whose tracker saw nobody (detection range 1 cm): the track topic holds no one
    blind = tmp_path / "blind.yaml"
    blind.write_text("simulate:\n  tracker:\n    detection_range_m: 0.01\n")
    rec = tmp_path / "nobody.mcap"
    r = CliRunner().invoke(cli, ["simulate", "-o", str(rec), "--format", "mcap", "--pedestrians", "1", "--duration",
                                 "0.5", "--lidar", "none", "--config", str(blind)])
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(cli, ["experiment", "--recording", str(rec), "-o", str(tmp_path / "out"), "--queries", "1",
                                 "--no-mcap"])
    assert_one_line_error(r, 2, "nobody.mcap", "tracks", "no usable position")


def test_a_session_without_tracks_is_refused_in_one_line(zara: tuple[Path, dict], tmp_path: Path) -> None:
    import shutil

    from fipp_cli.errors import BadInputError
    from fipp_cli.experiment.replay import load_recorded

    session = tmp_path / "untracked.fipp"
    shutil.copytree(zara[0] / "zara01_head.fipp", session)
    (session / "tracks.parquet").unlink()
    with pytest.raises(BadInputError, match="--recording needs tracked people") as err:
        load_recorded(str(session), "untracked")
    assert err.value.path is not None and err.value.path.endswith("tracks.parquet")
