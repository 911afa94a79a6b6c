"""Recordings fipp simulate writes: every container readable without fipp, deterministic,
tracks consistent with the ground truth through tf, and the committed sample reproducible."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shlex
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from fipp_cli.config.simulate import CrowdConfig, LidarConfig, SimulateConfig
from fipp_cli.sim.simulate import simulate
from tests.approx import POSITION_ATOL_M, SENSOR_ATOL_M, messages_differ

ROOT = Path(__file__).resolve().parents[2]
TOPICS = {"/velodyne_points", "/hdl_people_tracking_nodelet/tracks", "/tf", "/tf_static",
          "/fipp/ground_truth", "/fipp/config"}


def small(**kw) -> SimulateConfig:
    base = SimulateConfig(duration_s=1.0, crowd=CrowdConfig(pedestrians=25), lidar=LidarConfig(azimuth_step_deg=1.0))
    return dataclasses.replace(base, **kw)


def read_any(path: Path) -> dict[str, list]:
    """Every message decoded by rosbags' AnyReader alone."""
    out: dict[str, list] = {}
    with AnyReader([path]) as r:
        for c, _, raw in r.messages():
            out.setdefault(c.topic, []).append(r.deserialize(raw, c.msgtype))
    return out


def read_mcap(path: Path) -> dict[str, list]:
    """Every message read by the mcap library and decoded with a typestore built only from
    the schema text stored in the file (no fipp code)."""
    out: dict[str, list] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        store = None
        for schema, channel, message in reader.iter_messages():
            name = schema.name if "/msg/" in schema.name else schema.name.replace("/", "/msg/")
            if store is None:
                store = get_typestore(Stores.EMPTY)
            blocks = schema.data.decode().split("\n" + "=" * 80 + "\n")
            types = dict(get_types_from_msg(blocks[0], name))
            for b in blocks[1:]:
                head, _, body = b.partition("\n")
                sub = head.removeprefix("MSG: ").strip()
                sub = sub if "/msg/" in sub else sub.replace("/", "/msg/")
                types.update(get_types_from_msg(body, sub))
            store.register(types)
            if channel.message_encoding == "cdr":
                msg = store.deserialize_cdr(message.data, name)
            else:
                assert channel.message_encoding == "ros1"
                msg = store.deserialize_ros1(message.data, name)
            out.setdefault(channel.topic, []).append(msg)
    return out


def check_content(msgs: dict[str, list], frames: int) -> None:
    assert set(msgs) == TOPICS
    assert len(msgs["/velodyne_points"]) == len(msgs["/tf"]) == len(msgs["/fipp/ground_truth"]) == frames
    cloud = msgs["/velodyne_points"][0]
    assert cloud.header.frame_id == "velodyne"
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "intensity"]
    assert cloud.width > 1000 and cloud.point_step == 16
    gt = msgs["/fipp/ground_truth"][0]
    assert gt.header.frame_id == "map" and len(gt.tracks) == 25
    tf = msgs["/tf_static"][0].transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("base_link", "velodyne")
    assert msgs["/tf"][0].transforms[0].child_frame_id == "base_link"
    tracks = msgs["/hdl_people_tracking_nodelet/tracks"][-1]
    assert tracks.header.frame_id == "velodyne" and 5 < len(tracks.tracks) <= 25
    assert json.loads(msgs["/fipp/config"][0].data)["simulate"]["crowd"]["pedestrians"] == 25


@pytest.mark.parametrize("fmt", ["bag", "ros2", "mcap", "mcap-ros1", "ros2-sqlite3"])
def test_every_container_is_readable_without_fipp(tmp_path: Path, fmt: str) -> None:
    name = {"bag": "r.bag", "mcap": "r.mcap", "mcap-ros1": "r.mcap"}.get(fmt, "r_ros2")
    out = tmp_path / name
    res = simulate(small(format=fmt), out)
    assert res.frames == 10 and res.messages["/velodyne_points"] == 10
    if fmt in ("bag", "ros2", "ros2-sqlite3", "mcap"):
        check_content(read_any(out), 10)
    if fmt in ("mcap", "mcap-ros1"):
        check_content(read_mcap(out), 10)
    if fmt == "ros2":
        (inner,) = out.glob("*.mcap")
        check_content(read_mcap(inner), 10)
    assert not list(tmp_path.glob(".fipp-tmp-*"))


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_same_seed_same_recording_other_seed_other(tmp_path: Path) -> None:
    cfg = small(robot=dataclasses.replace(SimulateConfig().robot, motion="moving"))
    a, b, c = tmp_path / "a.bag", tmp_path / "b.bag", tmp_path / "c.bag"
    simulate(cfg, a)
    simulate(cfg, b)
    simulate(dataclasses.replace(cfg, seed=1), c)
    assert _digest(a) == _digest(b)
    assert _digest(a) != _digest(c)


def _yaw(q) -> float:
    return 2 * np.arctan2(q.z, q.w)


def test_tracks_through_tf_match_the_ground_truth(tmp_path: Path) -> None:
    cfg = dataclasses.replace(
        small(duration_s=4.0), robot=dataclasses.replace(SimulateConfig().robot, motion="moving"))
    out = tmp_path / "m.bag"
    simulate(cfg, out)
    msgs = read_any(out)
    mount = msgs["/tf_static"][0].transforms[0].transform.translation
    errs, verr, seen = [], [], 0
    tracks = msgs["/hdl_people_tracking_nodelet/tracks"]
    for tf, gt, tr in zip(msgs["/tf"], msgs["/fipp/ground_truth"], tracks, strict=True):
        assert tf.transforms[0].header.stamp == gt.header.stamp == tr.header.stamp
        t = tf.transforms[0].transform
        yaw = _yaw(t.rotation)
        R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
        origin = np.array([t.translation.x, t.translation.y]) + R @ [mount.x, mount.y]
        truth = {g.id: (np.array([g.pos.x, g.pos.y]), np.array([g.vel.x, g.vel.y])) for g in gt.tracks}
        ids = [k.id for k in tr.tracks]
        assert len(ids) == len(set(ids))
        for k in tr.tracks:
            p = R @ [k.pos.x, k.pos.y] + origin
            v = R @ [k.vel.x, k.vel.y]
            near = min(truth.values(), key=lambda pv: np.hypot(*(pv[0] - p)))
            errs.append(np.hypot(*(near[0] - p)))
            if k.age > 1.5:
                verr.append(np.hypot(*(near[1] - v)))
            seen += 1
    errs = np.array(errs)
    assert seen > 200
    # noisy (cluster centroids, detector noise) but centred on the people
    assert 0.02 < np.median(errs) < 0.3 and np.percentile(errs, 95) < 0.6
    assert np.median(verr) < 0.4
    # occlusion: on average not everybody is tracked
    n_tr = np.mean([len(m.tracks) for m in msgs["/hdl_people_tracking_nodelet/tracks"][20:]])
    assert n_tr < 25


def test_cli_json_summary_and_errors(tmp_path: Path) -> None:
    from fipp_cli.cli.main import cli

    runner = CliRunner()

    def run(*args: str):
        return runner.invoke(cli, ["simulate", *args])

    out = tmp_path / "c.mcap"
    res = run("-o", str(out), "--duration", "0.5", "--pedestrians", "25", "--azimuth-step", "2",
              "--cloud-rate", "5", "--json")
    assert res.exit_code == 0, res.output
    summary = json.loads(res.output)
    assert summary["format"] == "mcap" and summary["frames"] == 5 and summary["clouds"] == 3
    assert summary["config"]["crowd"]["pedestrians"] == 25
    cases = [
        (["-o", str(out), "--duration", "0.5"], "exists"),
        (["-o", str(tmp_path / "r.bag"), "--scenario", "replay"], "--trajectories"),
        (["-o", str(tmp_path / "w.bag"), "--format", "ros2"], "does not fit"),
        (["-o", str(tmp_path / "z.bag"), "--scenario", "replay", "--trajectories", str(tmp_path / "nope.txt"),
          "--table-format", "eth-ucy", "--dt", "0.4"], "nope.txt"),
        (["-o", str(tmp_path / "p.bag"), "--pedestrians", "0"], "--pedestrians 0: must be >= 1"),
        (["-o", str(tmp_path / "q.bag"), "--scenario", "replay", "--pedestrians", "30"], "does not apply"),
        (["-o", str(tmp_path / "s.bag"), "--dt", "0.4"], "replay only"),
    ]
    for args, needle in cases:
        bad = run(*args)
        assert bad.exit_code == 2, (args, bad.output)
        lines = [ln for ln in bad.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("fipp: error:") and needle in lines[0], bad.output
    assert not list(tmp_path.glob("*.bag")) and not list(tmp_path.glob(".fipp-tmp-*"))


def _sample_command(name: str) -> list[str]:
    """The exact command sample_data/README.md gives for ``name``."""
    for line in (ROOT / "sample_data" / "README.md").read_text().splitlines():
        if line.strip().startswith("fipp simulate") and f"sample_data/{name} " in line + " ":
            return shlex.split(line.strip())[2:]
    raise AssertionError(f"no command for {name} in sample_data/README.md")


def test_committed_sample_is_reproduced(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    name = "intersection.mcap"
    committed = ROOT / "sample_data" / name
    args = _sample_command(name)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sample_data").mkdir()
    for src in (ROOT / "sample_data").glob("trajectories"):
        (tmp_path / "sample_data" / "trajectories").symlink_to(src)
    from fipp_cli.cli.main import cli

    res = CliRunner().invoke(cli, ["simulate", *args])
    assert res.exit_code == 0, res.output
    fresh = tmp_path / "sample_data" / name
    if _digest(fresh) != _digest(committed):  # same messages even if a library changed its framing
        a, b = read_mcap(fresh), read_mcap(committed)
        assert a.keys() == b.keys()
        cfg_a, cfg_b = (json.loads(x["/fipp/config"][0].data) for x in (a, b))
        assert cfg_a["simulate"] == cfg_b["simulate"]  # the fipp version may differ
        for topic in sorted(set(a) - {"/fipp/config"}):
            # computed floats within a stated tolerance (tests/approx.py): the crowd's integration
            # differs in the last bits between CPUs (1e-14 m after 20 s), the raycast LiDAR and the
            # tracker fed by it by up to millimetres (Embree's SIMD paths)
            sensed = topic in ("/velodyne_points", "/hdl_people_tracking_nodelet/tracks")
            atol = SENSOR_ATOL_M if sensed else POSITION_ATOL_M
            assert len(a[topic]) == len(b[topic]), topic
            for k, (x, y) in enumerate(zip(a[topic], b[topic], strict=True)):
                diff = messages_differ(x, y, atol=atol, cloud_atol=atol, where=f"{topic}[{k}]")
                assert diff is None, diff
