"""Sensor messages at the door (issue #19): LaserScan and PointCloud2 stamps, LaserScan geometry,
PointCloud2 layouts, big-endian and odd datatypes. Damaged messages are dropped with a count per
topic and reason (refused past ``ingest.max_dropped_share``), never decoded as if consistent.

Every damaged input is made here in ``tmp_path``: a small 2D-laser recording of the leg world of
``tests/detect/world.py`` (two people, no tf), and cuts of ``sample_data/raw_lidar.mcap`` (raw
clouds, moving sensor with tf) and of a ``tests/recfactory.py`` recording (tracks + clouds).
"""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace as NS

import numpy as np
import pandas as pd
import pytest

from fipp_cli.detect.laser import scan_fault
from fipp_cli.recordings.base import Message
from fipp_cli.recordings.pointcloud import CloudLayoutError, cloud_points, cloud_xyz
from fipp_cli.recordings.writers import RecordingWriter
from fipp_cli.session import Session
from tests.detect.world import LegSpec, leg_world
from tests.recfactory import make_recording
from tests.robustness.classes import assert_refused, assert_warned, fipp, warning_lines
from tests.robustness.derive import ROOT, SAMPLES, rewrite

RAW = SAMPLES / "raw_lidar.mcap"  # 30 clouds on /velodyne_points, /tf map -> base_link, no tracker output
CLOUDS = "/velodyne_points"
T0 = 1_700_000_000_000_000_000
SCANS = 60  # scans of the laser recording (4 s at 15 Hz)
REAL_LASER = ROOT.parent / "shared" / "data" / "laser"


# ---- inputs ---------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def laser_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two people walking past a static 2D laser (frame ``laser``, no tf), 60 scans of 720 beams."""
    path = tmp_path_factory.mktemp("laser") / "laser.bag"
    spec = LegSpec(people=2, seconds=SCANS / 15.0, rate_hz=15.0, resolution_deg=0.5, room=10.0, seed=4)
    scans, _ = leg_world(spec)
    with RecordingWriter(path, "bag") as w:
        T = w.types
        for k, s in enumerate(scans):
            ns = T0 + int(round(s.t * 1e9))
            w.write("/scan", "sensor_msgs/msg/LaserScan", ns, T["sensor_msgs/msg/LaserScan"](
                header=w.header(ns, "laser", k), angle_min=float(s.angle_min),
                angle_max=float(s.angle_min + s.angle_increment * (len(s.ranges) - 1)),
                angle_increment=float(s.angle_increment), time_increment=0.0, scan_time=1.0 / spec.rate_hz,
                range_min=float(s.range_min), range_max=float(s.range_max),
                ranges=np.asarray(s.ranges, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32)))
    return path


@pytest.fixture(scope="module")
def laser_tracks(laser_bag: Path, tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    """The tracks of the undamaged laser recording: two people."""
    out = tmp_path_factory.mktemp("ls") / "s"
    r = fipp("ingest", laser_bag, "-o", out)
    assert r.exit_code == 0, r.stderr
    tracks = Session(out).read_tracks().table
    assert tracks["id"].nunique() == 2
    return tracks


@pytest.fixture(scope="module")
def raw_session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("raw") / "s"
    r = fipp("ingest", RAW, "-o", out)
    assert r.exit_code == 0 and not warning_lines(r), r.stderr
    return out


def _every(topic: str, pick, change):
    """An edit changing the messages of ``topic`` whose index ``pick(i)`` holds."""
    seen = [0]

    def edit(m: Message):
        if m.topic == topic:
            if pick(seen[0]):
                change(m.msg, seen[0])
            seen[0] += 1
        return (m,)
    return edit


def _set_stamp(msg, ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _same_people(tracks: pd.DataFrame, reference: pd.DataFrame, tol_m: float = 0.1, spare: int = 0) -> None:
    """As many tracks as the reference, each track's mean position within ``tol_m`` of one of the
    reference's, but for at most ``spare`` tracks (a short track may start a scan later)."""
    assert tracks["id"].nunique() == reference["id"].nunique(), tracks["id"].nunique()
    mean = tracks.groupby("id")[["x", "y"]].mean().to_numpy()
    ref = reference.groupby("id")[["x", "y"]].mean().to_numpy()
    d = np.hypot(mean[:, None, 0] - ref[None, :, 0], mean[:, None, 1] - ref[None, :, 1]).min(axis=1)
    assert (d >= tol_m).sum() <= spare, d


def _tracks(out: Path) -> pd.DataFrame:
    return Session(out).read_tracks().table


def _config(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "cfg.yaml"
    p.write_text(text)
    return p


# ---- 1. stamps ------------------------------------------------------------------------------------

def test_a_scan_stamped_zero_is_dropped_with_a_count_and_both_people_stay_tracked(
        tmp_path: Path, laser_bag: Path, laser_tracks: pd.DataFrame) -> None:
    rec = rewrite(laser_bag, tmp_path / "zero.bag", "bag", _every("/scan", lambda i: i == 30,
                                                                  lambda m, i: _set_stamp(m, 0)))
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    line = assert_warned(r, str(rec), "/scan: 1 of 60 messages have a header stamp off their log time",
                         "ingest.max_stamp_jitter_s", "dropped")
    assert "worst 1.7e+09 s" in line
    _same_people(_tracks(tmp_path / "s"), laser_tracks)
    info = Session(tmp_path / "s").info
    assert info.detection is not None and info.detection["scans"] == SCANS - 1


def _swap_pairs(m, i: int) -> None:
    """Scan 2k+1 takes the stamp 0.1 s before its own: one step back per pair (a reordering driver)."""
    _set_stamp(m, _stamp(m) - 100_000_000)


def test_scan_stamps_running_backwards_are_sorted_with_a_warning_and_give_the_same_people(
        tmp_path: Path, laser_bag: Path, laser_tracks: pd.DataFrame) -> None:
    rec = rewrite(laser_bag, tmp_path / "back.bag", "bag", _every("/scan", lambda i: i % 10 == 5, _swap_pairs))
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_warned(r, str(rec), "/scan: header stamps run backwards 6 time(s)", "sorted by stamp",
                  "ingest.backward_stamps: sort")
    tracks = _tracks(tmp_path / "s")
    _same_people(tracks, laser_tracks)
    assert (tracks.groupby("id")["t"].diff().dropna() > 0).all()  # each track in time order


def test_scan_stamps_running_backwards_are_refused_when_the_setting_says_refuse(
        tmp_path: Path, laser_bag: Path) -> None:
    rec = rewrite(laser_bag, tmp_path / "back.bag", "bag", _every("/scan", lambda i: i % 10 == 5, _swap_pairs))
    cfg = _config(tmp_path, "ingest:\n  backward_stamps: refuse\n")
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s", "--config", cfg), rec,
                   "/scan: header stamps run backwards 6 time(s)", "refused (ingest.backward_stamps: refuse)")
    assert not (tmp_path / "s").exists()


def test_scans_whose_stamps_are_all_unset_are_refused_naming_time_source_log(
        tmp_path: Path, laser_bag: Path, laser_tracks: pd.DataFrame) -> None:
    rec = rewrite(laser_bag, tmp_path / "unset.bag", "bag", _every("/scan", lambda i: True,
                                                                   lambda m, i: _set_stamp(m, 0)))
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), rec,
                   "/scan: 59 of 60 scans dropped: a header stamp repeating an earlier scan's",
                   "ingest.max_dropped_share = 0.1", "--time-source log")
    r = fipp("ingest", rec, "-o", tmp_path / "s", "--time-source", "log")  # the log times are right
    assert r.exit_code == 0 and not warning_lines(r)[1:], r.stderr  # (the one line: no tf)
    _same_people(_tracks(tmp_path / "s"), laser_tracks)


def test_many_scans_off_their_log_time_are_refused_naming_the_setting(tmp_path: Path, laser_bag: Path) -> None:
    rec = rewrite(laser_bag, tmp_path / "off.bag", "bag",
                  _every("/scan", lambda i: i % 4 == 0, lambda m, i: _set_stamp(m, _stamp(m) + 30 * 10**9)))
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), rec,
                   "/scan: 15 of 60 messages have a header stamp off their log time", "ingest.max_dropped_share")


def test_a_cloud_stamped_zero_on_a_moving_sensor_is_dropped_not_a_tf_error(
        tmp_path: Path, raw_session: Path) -> None:
    rec = rewrite(RAW, tmp_path / "zero.mcap", "mcap", _every(CLOUDS, lambda i: i == 12,
                                                              lambda m, i: _set_stamp(m, 0)))
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    line = assert_warned(r, f"{CLOUDS}: 1 of 30 messages have a header stamp off their log time", "dropped")
    assert len(warning_lines(r)) == 1, r.stderr  # the visibility map and the detector: one line
    assert line.startswith(f"fipp: warning: {rec}: ")
    info = Session(tmp_path / "s").info
    assert info.detection is not None and info.detection["scans"] == 29
    assert info.cloud is not None and info.cloud.frames == 29
    _same_people(_tracks(tmp_path / "s"), _tracks(raw_session), tol_m=0.3, spare=1)


@pytest.fixture(scope="module")
def tracked_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Tracker output and clouds (``tests/recfactory.py``): the clouds only feed the visibility map."""
    path = tmp_path_factory.mktemp("rf") / "rec.bag"
    make_recording(path, "bag", frames=40)
    return path


def test_clouds_of_the_visibility_map_off_their_log_time_are_dropped_with_a_count(
        tmp_path: Path, tracked_bag: Path) -> None:
    rec = rewrite(tracked_bag, tmp_path / "zero.bag", "bag",
                  _every(CLOUDS, lambda i: i in (5, 33), lambda m, i: _set_stamp(m, 0)), skip_topics=())
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_warned(r, str(rec), f"{CLOUDS}: 2 of 40 messages have a header stamp off their log time",
                  "ingest.max_stamp_jitter_s", "dropped")
    vis = Session(tmp_path / "s").read_visibility()
    assert vis is not None and len(vis.stamps) == 38 and vis.stamps.min() > 1.6e9


def test_clouds_of_the_visibility_map_running_backwards_are_sorted_by_stamp_or_refused(
        tmp_path: Path, tracked_bag: Path) -> None:
    rec = rewrite(tracked_bag, tmp_path / "back.bag", "bag",
                  _every(CLOUDS, lambda i: i % 10 == 5, lambda m, i: _set_stamp(m, _stamp(m) - 150_000_000)),
                  skip_topics=())
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_warned(r, str(rec), f"{CLOUDS}: header stamps run backwards 4 time(s) (largest step back 0.05 s)",
                  "sorted by stamp (ingest.backward_stamps: sort)")
    vis = Session(tmp_path / "s").read_visibility()
    assert vis is not None and len(vis.stamps) == 40 and (np.diff(vis.stamps) > 0).all()  # looked up by stamp
    cfg = _config(tmp_path, "ingest:\n  backward_stamps: refuse\n")
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s2", "--config", cfg), rec,
                   f"{CLOUDS}: header stamps run backwards", "refused (ingest.backward_stamps: refuse)")
    # a step back across a batch already reduced (clouds go in 32 at a time) cannot be sorted in: dropped
    rec = rewrite(tracked_bag, tmp_path / "late.bag", "bag",
                  _every(CLOUDS, lambda i: i == 32, lambda m, i: _set_stamp(m, _stamp(m) - 150_000_000)),
                  skip_topics=())
    r = fipp("ingest", rec, "-o", tmp_path / "s3")
    assert_warned(r, f"{CLOUDS}: header stamps run backwards 1 time(s) (largest step back 0.05 s)",
                  "sorted by stamp", "1 that came after later clouds were placed dropped")
    vis = Session(tmp_path / "s3").read_visibility()
    assert vis is not None and len(vis.stamps) == 39 and (np.diff(vis.stamps) > 0).all()


# ---- 2. LaserScan geometry ------------------------------------------------------------------------

def _flip(m, i: int) -> None:
    m.angle_increment = -m.angle_increment


def _double(m, i: int) -> None:
    m.angle_increment = 2 * m.angle_increment


def _short(m, i: int) -> None:
    m.ranges = m.ranges[:-40]


def _nan_min(m, i: int) -> None:
    m.range_min = float("nan")


def _inverted(m, i: int) -> None:
    m.range_min, m.range_max = m.range_max, m.range_min


GEOMETRY = {
    "increment-sign": (_flip, "angle_increment disagrees with angle_min..angle_max and len(ranges)"),
    "increment-doubled": (_double, "angle_increment disagrees with angle_min..angle_max and len(ranges)"),
    "ranges-short": (_short, "angle_increment disagrees with angle_min..angle_max and len(ranges)"),
    "range-min-nan": (_nan_min, "range_min/range_max not finite, negative or inverted"),
    "range-inverted": (_inverted, "range_min/range_max not finite, negative or inverted"),
}


@pytest.mark.parametrize("case", sorted(GEOMETRY))
def test_a_scan_with_inconsistent_geometry_is_dropped_per_message_and_warned_with_its_count(
        tmp_path: Path, laser_bag: Path, laser_tracks: pd.DataFrame, case: str) -> None:
    change, reason = GEOMETRY[case]
    rec = rewrite(laser_bag, tmp_path / "bad.bag", "bag", _every("/scan", lambda i: i in (10, 40), change))
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    line = assert_warned(r, str(rec), f"/scan: 2 of 60 scans dropped: {reason}")
    assert line == f"fipp: warning: {rec}: /scan: 2 of 60 scans dropped: {reason}"
    info = Session(tmp_path / "s").info
    assert info.detection is not None and info.detection["scans"] == SCANS - 2
    assert info.detection["damaged_messages"] == 2 and info.detection["dropped_messages"] == {reason: 2}
    _same_people(_tracks(tmp_path / "s"), laser_tracks)


def test_scans_mostly_inconsistent_are_refused_with_the_reasons_and_the_share(tmp_path: Path, laser_bag: Path) -> None:
    def change(m, i: int) -> None:
        (_double if i % 2 else _nan_min)(m, i)

    rec = rewrite(laser_bag, tmp_path / "bad.bag", "bag", _every("/scan", lambda i: i < 20, change))
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), rec, "/scan: 20 of 60 scans dropped:",
                   "10 range_min/range_max not finite, negative or inverted",
                   "10 angle_increment disagrees", "(33% of its messages unused)", "ingest.max_dropped_share = 0.1")
    assert not (tmp_path / "s").exists()


def test_the_scan_convention_check_accepts_real_and_off_by_one_drivers_and_refuses_the_rest() -> None:
    f32 = np.float32
    # the Hokuyo scans of ../shared/data/laser: 768 beams, float32 angles, 2e-5 increments off
    amin, amax, inc = float(f32(-2.3561945)), float(f32(2.35005856)), float(f32(0.00613592))
    assert scan_fault(amin, amax, inc, 768, 0.03, 11.0) is None
    # pointcloud_to_laserscan: ranges = ceil((max - min) / inc) (one beam short), 360-degree scanners
    assert scan_fault(-math.pi, math.pi, math.pi / 180, math.ceil(2 * math.pi / (math.pi / 180)), 0.1, 30.0) is None
    assert scan_fault(-math.pi, math.pi, 2 * math.pi / 360, 360, 0.1, 30.0) is None
    assert scan_fault(1.0, -1.0, -0.01, 201, 0.0, math.inf) is None  # clockwise: a negative increment agreeing
    assert scan_fault(amin, amax, inc, 766, 0.03, 11.0) is not None  # two beams missing
    assert scan_fault(amin, amax, -inc, 768, 0.03, 11.0) is not None
    assert scan_fault(amin, amax, 0.0, 768, 0.03, 11.0) is not None
    assert scan_fault(amin, math.nan, inc, 768, 0.03, 11.0) is not None
    assert scan_fault(amin, amax, inc, 768, -0.1, 11.0) is not None
    assert scan_fault(amin, amax, inc, 768, 0.03, math.nan) is not None
    assert scan_fault(amin, amax, inc, 768, 5.0, 5.0) is not None
    assert scan_fault(amin, amax, inc, 0, 0.03, 11.0) is None  # an empty scan is empty, not damaged


def _real_scans_checked(folder: Path) -> int:
    """Every LaserScan of the bags in ``folder`` passes ``scan_fault``; how many were checked."""
    from fipp_cli.recordings.registry import open_recording

    checked = 0
    for bag in sorted(folder.glob("*.bag")):
        with open_recording(bag) as reader:
            topics = [t.name for t in reader.topics() if t.msgtype == "sensor_msgs/msg/LaserScan"]
            for m in reader.messages(topics):
                s = m.msg
                assert scan_fault(float(s.angle_min), float(s.angle_max), float(s.angle_increment), len(s.ranges),
                                  float(s.range_min), float(s.range_max)) is None, (bag, m.log_ns)
                checked += 1
    return checked


@pytest.mark.skipif(not REAL_LASER.is_dir(), reason="the shared real laser recordings are not on this machine")
def test_every_real_scan_of_the_shared_laser_recordings_passes_the_check() -> None:
    assert _real_scans_checked(REAL_LASER) > 3000


def test_every_real_scan_of_the_bundled_laser_recordings_passes_the_check() -> None:
    """The same on the cut of them in sample_data/laser (243 + 83 + 226 scans), on every machine."""
    assert _real_scans_checked(Path(__file__).resolve().parents[2] / "sample_data" / "laser") == 552


# ---- 3. PointCloud2 layouts -----------------------------------------------------------------------

def _pf(msg, name: str, offset: int):
    f = msg.fields[0]
    return type(f)(name=name, offset=offset, datatype=f.datatype, count=f.count)


def _twice(m, i: int) -> None:
    m.fields = [*m.fields, _pf(m, "x", 4)]


def _longer(m, i: int) -> None:
    m.data = np.r_[m.data, np.zeros(16, np.uint8)]


def _shorter(m, i: int) -> None:
    m.data = m.data[:-16]


def _row_step(m, i: int) -> None:
    m.row_step = m.row_step // 2


def _beyond(m, i: int) -> None:
    m.fields = [*m.fields[:-1], _pf(m, m.fields[-1].name, m.point_step - 2)]


LAYOUTS = {
    "field-twice": (_twice, "PointField 'x' is declared twice"),
    "data-longer": (_longer, "data holds another number of bytes than height * row_step"),
    "data-shorter": (_shorter, "data holds another number of bytes than height * row_step"),
    "row-step-short": (_row_step, "row_step is less than width * point_step"),
    "field-beyond-step": (_beyond, "PointField 'intensity' (offset 14, 4 bytes) reaches beyond point_step 16"),
}


@pytest.mark.parametrize("case", sorted(LAYOUTS))
def test_a_cloud_whose_layout_does_not_fit_its_data_is_dropped_per_message_with_the_reason(
        tmp_path: Path, raw_session: Path, case: str) -> None:
    change, reason = LAYOUTS[case]
    rec = rewrite(RAW, tmp_path / "bad.mcap", "mcap", _every(CLOUDS, lambda i: i in (7, 21), change))
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    line = assert_warned(r, str(rec), f"{CLOUDS}: 2 of 30 clouds dropped: {reason}")
    assert line == f"fipp: warning: {rec}: {CLOUDS}: 2 of 30 clouds dropped: {reason}"
    assert len([w for w in warning_lines(r) if "clouds dropped" in w]) == 1  # one line per topic
    info = Session(tmp_path / "s").info
    assert info.detection is not None and info.detection["scans"] == 28
    assert info.detection["dropped_messages"] == {reason: 2}
    assert info.cloud is not None and info.cloud.frames == 28  # the visibility map skipped them too
    _same_people(_tracks(tmp_path / "s"), _tracks(raw_session), tol_m=0.3, spare=1)


def test_clouds_mostly_damaged_are_refused_with_the_reason(tmp_path: Path) -> None:
    rec = rewrite(RAW, tmp_path / "bad.mcap", "mcap", _every(CLOUDS, lambda i: i % 3 == 0, _shorter))
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), rec,
                   f"{CLOUDS}: 10 of 30 clouds dropped: data holds another number of bytes than height * row_step",
                   "ingest.max_dropped_share = 0.1")
    assert not (tmp_path / "s").exists()


def test_damaged_clouds_of_the_visibility_map_are_dropped_with_a_count_beside_tracker_output(
        tmp_path: Path, tracked_bag: Path) -> None:
    rec = rewrite(tracked_bag, tmp_path / "bad.bag", "bag", _every(CLOUDS, lambda i: i == 4, _twice), skip_topics=())
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_warned(r, str(rec), f"{CLOUDS}: 1 of 40 clouds dropped: PointField 'x' is declared twice")
    info = Session(tmp_path / "s").info
    assert info.tracks.topic == "/tracks" and info.cloud is not None and info.cloud.frames == 39


# ---- 4. endianness, counts, datatypes -------------------------------------------------------------

def _big_endian(m, i: int) -> None:
    """The same cloud written big-endian (every float32 field's bytes reversed)."""
    rows = np.asarray(m.data, np.uint8).reshape(-1, m.point_step).copy()
    for f in m.fields:
        rows[:, f.offset:f.offset + 4] = rows[:, f.offset:f.offset + 4][:, ::-1]
    m.data, m.is_bigendian = rows.reshape(-1), True


def test_a_big_endian_cloud_gives_the_same_people_and_visibility_as_the_little_endian_one(
        tmp_path: Path, raw_session: Path) -> None:
    rec = rewrite(RAW, tmp_path / "be.mcap", "mcap", _every(CLOUDS, lambda i: True, _big_endian))
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert r.exit_code == 0 and not warning_lines(r), r.stderr
    a, b = Session(tmp_path / "s"), Session(raw_session)
    det_a = pd.read_parquet(tmp_path / "s" / "detections.parquet")
    det_b = pd.read_parquet(raw_session / "detections.parquet")
    assert len(det_a) == len(det_b)
    assert np.allclose(det_a[["t", "x", "y", "size"]].to_numpy(), det_b[["t", "x", "y", "size"]].to_numpy(),
                       atol=1e-6)
    _same_people(a.read_tracks().table, b.read_tracks().table, tol_m=1e-6)
    va, vb = a.read_visibility(), b.read_visibility()
    assert va is not None and vb is not None and va.shape == vb.shape
    assert np.allclose(va.stamps, vb.stamps, atol=1e-9) and np.array_equal(va.observed, vb.observed)
    assert np.array_equal(va.obstacles, vb.obstacles)
    assert np.allclose(va.obstacle_ratio, vb.obstacle_ratio, atol=1e-6)


def test_a_cloud_whose_x_has_count_3_is_refused_per_message_with_the_reason(tmp_path: Path) -> None:
    def count3(m, i: int) -> None:
        m.fields[0].count = 3

    rec = rewrite(RAW, tmp_path / "c3.mcap", "mcap", _every(CLOUDS, lambda i: True, count3))
    assert_refused(fipp("ingest", rec, "-o", tmp_path / "s"), rec,
                   f"{CLOUDS}: 30 of 30 clouds dropped: PointField 'x' has count 3: x, y and z must be one number "
                   "each (count 1)", "ingest.max_dropped_share")


def _cloud(dtype: list[tuple[str, str]], rows: list[tuple[float, ...]], big: bool = False):
    arr = np.array(rows, dtype=np.dtype(dtype))
    codes = {"i1": 1, "u1": 2, "i2": 3, "u2": 4, "i4": 5, "u4": 6, "f4": 7, "f8": 8}
    fields = [NS(name=n, offset=int(arr.dtype.fields[n][1]), datatype=codes[t[1:]], count=1) for n, t in dtype]
    step = arr.dtype.itemsize
    return NS(height=1, width=len(arr), fields=fields, is_bigendian=big, point_step=step, row_step=step * len(arr),
              data=arr.view(np.uint8).reshape(-1), is_dense=True)


@pytest.mark.parametrize("kind", ["<f8", ">f8", "<i2", ">i2", "<u1", "<i4", ">u4", ">f4"])
def test_every_pointfield_datatype_decodes_to_the_same_coordinates(kind: str) -> None:
    rows = [(1.0, -2.0, 3.0), (4.0, 5.0, -6.0)] if kind[1] != "u" else [(1.0, 2.0, 3.0), (4.0, 5.0, 6.0)]
    msg = _cloud([("x", kind), ("y", kind), ("z", kind)], rows, big=kind[0] == ">")
    xyz, _ = cloud_xyz(msg)
    assert np.allclose(xyz, np.array(rows), atol=0.0)
    arr = cloud_points(msg)
    assert all(arr.dtype.fields[k][0].isnative for k in "xyz")  # native before any compiled code


def test_unknown_datatype_and_overlapping_coordinates_are_refused_with_the_reason() -> None:
    msg = _cloud([("x", "<f4"), ("y", "<f4"), ("z", "<f4")], [(1.0, 2.0, 3.0)])
    msg.fields[1].datatype = 9
    with pytest.raises(CloudLayoutError, match="PointField 'y' has unknown datatype 9"):
        cloud_points(msg)
    msg = _cloud([("x", "<f4"), ("y", "<f4"), ("z", "<f4")], [(1.0, 2.0, 3.0)])
    msg.fields[1].offset = 2
    with pytest.raises(CloudLayoutError, match="PointFields 'x' and 'y' overlap"):
        cloud_points(msg)
    msg = _cloud([("a", "<f4")], [(1.0,)])
    with pytest.raises(CloudLayoutError, match="lacks x/y/z"):
        cloud_points(msg)
