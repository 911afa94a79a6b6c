"""tf teleports (issue #19, item 2): a link that jumps faster than ``ingest.max_link_speed_mps``,
or a ``/tf_static`` link that changes, is refused naming the link and the time; real motion is not."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pytest

from fipp_cli.errors import TransformError
from fipp_cli.flow.field import FlowField
from fipp_cli.ingest.frames import TfBuffer
from fipp_cli.recordings.base import Message
from fipp_cli.session import Session
from tests.recfactory import T0, make_recording
from tests.robustness.classes import assert_refused, fipp
from tests.robustness.derive import MOVING, rewrite

S = 1_000_000_000


def _jump_base_link(dx: float, at_s: float = 1.0):
    """map -> base_link moved by ``dx`` m from ``at_s`` s after the start on (a 50 m jump: 500 m/s at 10 Hz)."""
    state: dict[str, int] = {}

    def edit(m: Message):
        state.setdefault("start", m.log_ns)
        if m.topic == "/tf" and m.log_ns - state["start"] >= at_s * S:
            m.msg.transforms[0].transform.translation.x += dx
        return (m,)
    return edit


def _sensor_on_tf(shift_m: float, at_s: float = 1.0):
    """base_link -> velodyne published on /tf (not /tf_static) with every message, shifted by
    ``shift_m`` from ``at_s`` on."""
    state: dict[str, object] = {}

    def edit(m: Message):
        state.setdefault("start", m.log_ns)
        if m.topic == "/tf_static":
            state["mount"] = copy.deepcopy(m.msg.transforms[0])
            return None
        if m.topic == "/tf" and "mount" in state:
            mount = copy.deepcopy(state["mount"])
            mount.header.stamp = copy.deepcopy(m.msg.transforms[0].header.stamp)
            if m.log_ns - int(state["start"]) >= at_s * S:  # type: ignore[call-overload]
                mount.transform.translation.x += shift_m
            m.msg.transforms = [m.msg.transforms[0], mount]
        return (m,)
    return edit


def _static_republished(shift_m: float, at_s: float = 1.0):
    """/tf_static republished at ``at_s`` with the sensor mount shifted by ``shift_m``."""
    state: dict[str, object] = {}

    def edit(m: Message):
        state.setdefault("start", m.log_ns)
        if m.topic == "/tf_static":
            state["static"] = copy.deepcopy(m)
        if m.topic == "/tf" and "static" in state and not state.get("done") \
                and m.log_ns - int(state["start"]) >= at_s * S:  # type: ignore[call-overload]
            again = copy.deepcopy(state["static"])
            assert isinstance(again, Message)
            tr = again.msg.transforms[0]
            tr.header.stamp = copy.deepcopy(m.msg.transforms[0].header.stamp)
            tr.transform.translation.x += shift_m
            state["done"] = True
            return (m, Message(again.topic, again.msgtype, m.log_ns, again.msg))
        return (m,)
    return edit


def test_map_to_base_link_jump_of_50_m_in_one_message_is_refused_naming_link_speed_and_time(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _jump_base_link(50.0), until_s=2)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    line = assert_refused(r, rec, "transform 'map' -> 'base_link' moves", "m/s", "ingest.max_link_speed_mps = 50",
                          "teleport")
    # 50 m (plus the robot's own 0.06 m) in 0.1 s: about 500 m/s, at the second second of the recording
    speed = float(line.split(" s (")[1].split(" m/s")[0])
    assert speed == pytest.approx(500.0, rel=0.01)
    assert "moves 50.0" in line
    assert not (tmp_path / "s").exists()


def test_sensor_frame_shifted_by_100_m_on_tf_is_refused_naming_the_sensor_link(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _sensor_on_tf(100.0), until_s=2)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    line = assert_refused(r, rec, "transform 'base_link' -> 'velodyne' moves 100", "ingest.max_link_speed_mps")
    assert float(line.split(" s (")[1].split(" m/s")[0]) == pytest.approx(1000.0, rel=0.01)


def test_the_same_sensor_link_on_tf_without_a_shift_is_accepted(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _sensor_on_tf(0.0), until_s=2)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert r.exit_code == 0, r.stderr
    assert "in 'map'" in r.stdout


def test_static_link_republished_100_m_away_is_refused_as_a_moving_static_link(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _static_republished(100.0), until_s=2)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_refused(r, rec, "static transform 'base_link' -> 'velodyne' changes", "by 100 m", "does not move")


def test_static_link_republished_unchanged_is_accepted(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _static_republished(0.0), until_s=2)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert r.exit_code == 0, r.stderr


def test_a_raised_max_link_speed_accepts_the_jump(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _jump_base_link(50.0), until_s=2)
    cfg = tmp_path / "fast.yaml"
    cfg.write_text("ingest:\n  max_link_speed_mps: 1000.0\n")
    r = fipp("ingest", rec, "-o", tmp_path / "s", "--config", cfg)
    assert r.exit_code == 0, r.stderr


def test_a_robot_driving_at_20_mps_is_not_a_teleport(tmp_path: Path) -> None:
    rec = tmp_path / "fast.mcap"
    truth = make_recording(rec, "mcap", robot_speed=20.0, clouds=False)
    r = fipp("ingest", rec, "-o", tmp_path / "s", "--json")
    assert r.exit_code == 0, r.stderr
    tt = Session(tmp_path / "s").read_tracks().table
    first = tt[tt["t"] == tt["t"].min()].sort_values("id")
    np.testing.assert_allclose(first[["x", "y"]].to_numpy(), truth.people_xy[0], atol=1e-6)


def test_millisecond_stamp_jitter_with_centimetre_noise_is_not_a_teleport() -> None:
    """1 kHz tf of a robot at 1 m/s with 1 cm of noise: 10 m/s between two stamps 1 ms apart, 1.2 m/s over 0.1 s."""
    rng = np.random.default_rng(3)
    buf = TfBuffer(0.5, 50.0)
    q = NS(x=0.0, y=0.0, z=0.0, w=1.0)
    ts = np.arange(2000) * 1_000_000
    xs = ts * 1e-9 + rng.normal(0.0, 0.01, len(ts))
    for t, x in zip(ts, xs, strict=True):
        buf.add("map", "base_link", T0 + int(t), NS(x=x, y=0.0, z=0.0), q, False)
    buf.finalize()
    buf.add("map", "base_link", T0 + 2 * S, NS(x=60.0, y=0.0, z=0.0), q, False)  # then a 58 m jump in 1 ms
    with pytest.raises(TransformError, match=r"'map' -> 'base_link' moves 5\d\.\d+ m between 1700000001\.9\d\d and "
                                             r"1700000002\.000 s"):
        buf.finalize()


def _shift_map(dx: float, dy: float):
    def edit(m: Message):
        if m.topic == "/tf":
            tr = m.msg.transforms[0].transform.translation
            tr.x += dx
            tr.y += dy
        return (m,)
    return edit


def test_recording_at_utm_scale_gives_the_same_tracks_visibility_flow_and_validation(tmp_path: Path) -> None:
    """The moving-robot recording with map -> base_link shifted by (1e6, 5e6) m (UTM-scale; refused as
    beyond 1000 km before): tracks and poses the same minus the shift within 1e-6 m, the same visibility
    and obstacles, the flow within 1e-5 m/s and the reconstruction error within 1e-6 m."""
    dx, dy = 1e6, 5e6
    res = {}
    for name, edit in (("near", _shift_map(0.0, 0.0)), ("utm", _shift_map(dx, dy))):
        rec = rewrite(MOVING, tmp_path / f"{name}.mcap", "mcap", edit, until_s=3)
        s = tmp_path / name
        assert fipp("ingest", rec, "-o", s).exit_code == 0
        assert fipp("extract", s, "--no-figures").exit_code == 0
        r = fipp("validate", s, "--protocol", "reconstruction", "--no-figures", "--json")
        assert r.exit_code == 0, r.stderr
        res[name] = (Session(s), json.loads(r.stdout))
    (a, va), (b, vb) = res["near"], res["utm"]
    ta, tb = a.read_tracks().table, b.read_tracks().table
    assert len(ta) == len(tb) > 100
    np.testing.assert_allclose(tb["x"] - dx, ta["x"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(tb["y"] - dy, ta["y"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(tb[["vx", "vy"]], ta[["vx", "vy"]], atol=1e-6, rtol=0)
    pa, pb = a.read_poses(), b.read_poses()
    assert pa is not None and pb is not None
    np.testing.assert_allclose(pb["x"] - dx, pa["x"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(pb["y"] - dy, pa["y"], atol=1e-6, rtol=0)
    wa, wb = a.read_visibility(), b.read_visibility()
    assert wa is not None and wb is not None
    assert wb.grid.x0 - dx == pytest.approx(wa.grid.x0, abs=1e-6) and wb.grid.shape == wa.grid.shape
    np.testing.assert_array_equal(wb.obstacles, wa.obstacles)
    fa, fb = (FlowField.load(x.path / "flow.npz") for x in (a, b))
    assert fb.grid.shape == fa.grid.shape and fb.grid.x0 - dx == pytest.approx(fa.grid.x0, abs=1e-6)
    for k in range(len(fa.times)):
        np.testing.assert_allclose(np.asarray(fb.u[k]), np.asarray(fa.u[k]), atol=1e-5, rtol=0)
        np.testing.assert_allclose(np.asarray(fb.v[k]), np.asarray(fa.v[k]), atol=1e-5, rtol=0)
    assert vb["tracks"] == va["tracks"] > 0
    assert vb["mean_error_m"] == pytest.approx(va["mean_error_m"], abs=1e-6)


def test_translation_beyond_20000_km_is_still_refused(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _shift_map(0.0, 3e7), until_s=1)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_refused(r, rec, "'map' -> 'base_link'", "moves by more than 2e+07 m")


def test_static_link_republished_with_its_old_stamp_and_a_moved_sensor_is_refused(tmp_path: Path) -> None:
    """Two values of one link at one stamp: keeping the first silently would hide the moved sensor."""
    state: dict[str, object] = {"n": 0}

    def edit(m: Message):
        if m.topic == "/tf_static":
            state["static"] = copy.deepcopy(m.msg)
        if m.topic == "/tf":
            state["n"] = int(state["n"]) + 1  # type: ignore[call-overload]
            if state["n"] == 8 and "static" in state:
                again = copy.deepcopy(state["static"])
                again.transforms[0].transform.translation.x += 5.0  # type: ignore[attr-defined]
                return (m, Message("/tf_static", m.msgtype, m.log_ns, again))
        return (m,)

    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", edit, until_s=2)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_refused(r, rec, "transform 'base_link' -> 'velodyne' has two values at 1700000000.000 s", "5 m",
                   "which one holds cannot be known")


def test_repeated_identical_transforms_are_accepted() -> None:
    buf = TfBuffer(0.5, 50.0)
    q = NS(x=0.0, y=0.0, z=0.0, w=1.0)
    for _ in range(3):
        buf.add("base_link", "velodyne", T0, NS(x=0.0, y=0.0, z=0.5), q, True)
    buf.finalize()
    _, p = buf.lookup("base_link", "velodyne", np.array([T0]))
    np.testing.assert_allclose(p[0], [0.0, 0.0, 0.5])
