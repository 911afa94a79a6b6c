"""Cloud messages beyond the dense float32 PointCloud2: Livox ``CustomMsg`` (livox_ros_driver and
livox_ros_driver2), the legacy ``sensor_msgs/PointCloud``, organised clouds padded with NaN and
PointCloud2 layouts in float64 or with per-point time fields; each written with rosbags from its
real definition into a ROS1 bag, a ROS2 bag and an MCAP (both encodings), read back through fipp's
readers; damaged Livox messages; and people detected by ``fipp ingest --tracker clouds`` in a
recording of Livox clouds."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from rosbags.typesys import get_types_from_msg

from fipp_cli.cli.main import cli
from fipp_cli.config import config_from_dict
from fipp_cli.detect.recording import _decode_cloud, _Fault
from fipp_cli.errors import BadInputError
from fipp_cli.ingest.scan import Stencil, scan_kernel
from fipp_cli.ingest.topics import choose_cloud
from fipp_cli.recordings.base import TopicInfo
from fipp_cli.recordings.cloudmsgs import (
    FAST_DECODERS,
    LegacyCloud,
    LivoxCloud,
    decode_legacy_cloud,
    decode_livox,
    encode_legacy_cloud,
    encode_livox,
    fast_decoder,
)
from fipp_cli.recordings.messages import POINTCLOUD_TYPES, registered, typestore_for
from fipp_cli.recordings.pointcloud import CloudLayoutError, cloud_points, cloud_xyz, point_times
from fipp_cli.recordings.registry import open_recording
from fipp_cli.recordings.writers import RecordingWriter
from fipp_cli.session import Session
from fipp_cli.sim.simulate import _tf, sensed_frames

T0 = 1_700_000_000_000_000_000
LIVOX = ("livox_ros_driver/msg/CustomMsg", "livox_ros_driver2/msg/CustomMsg")
LEGACY = "sensor_msgs/msg/PointCloud"
FORMATS = ("bag", "ros2", "mcap", "mcap-ros1")
_PF = {"f4": 7, "f8": 8, "u4": 6, "u2": 4, "u1": 2, "i4": 5}


class RawWriter(RecordingWriter):
    """Writes messages given as bytes as they are (large clouds without one object per point)."""

    def serialize(self, msg: Any, msgtype: str) -> bytes:
        return msg if isinstance(msg, bytes) else super().serialize(msg, msgtype)


def _points(n: int, seed: int) -> np.ndarray:
    """Livox-like points: float32 coordinates, uint8 reflectivity, offset times (ns) in a 100 ms scan."""
    rng = np.random.default_rng(seed)
    arr = np.zeros(n, dtype=[("offset_time", "<u4"), ("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                             ("reflectivity", "u1"), ("tag", "u1"), ("line", "u1")])
    arr["x"], arr["y"], arr["z"] = (rng.normal(0, 10, n) for _ in range(3))
    arr["offset_time"] = np.sort(rng.integers(0, 100_000_000, n))
    arr["reflectivity"] = rng.integers(0, 256, n)
    arr["tag"] = rng.integers(0, 4, n)
    arr["line"] = rng.integers(0, 4, n)
    return arr


def _livox_msg(T: Any, pkg: str, header: Any, arr: np.ndarray, timebase: int, point_num: int | None = None) -> Any:
    CP = T[f"{pkg}/msg/CustomPoint"]
    pts = [CP(offset_time=int(a["offset_time"]), x=float(a["x"]), y=float(a["y"]), z=float(a["z"]),
              reflectivity=int(a["reflectivity"]), tag=int(a["tag"]), line=int(a["line"])) for a in arr]
    return T[f"{pkg}/msg/CustomMsg"](header=header, timebase=timebase,
                                     point_num=len(arr) if point_num is None else point_num, lidar_id=3,
                                     rsvd=np.zeros(3, np.uint8), points=pts)


def _legacy_msg(T: Any, header: Any, xyz: np.ndarray, channels: dict[str, np.ndarray]) -> Any:
    P32, CF = T["geometry_msgs/msg/Point32"], T["sensor_msgs/msg/ChannelFloat32"]
    return T[LEGACY](header=header, points=[P32(x=float(a), y=float(b), z=float(c)) for a, b, c in xyz],
                     channels=[CF(name=k, values=np.asarray(v, np.float32)) for k, v in channels.items()])


def _cloud2(T: Any, header: Any, arr: np.ndarray, height: int = 1) -> Any:
    """A PointCloud2 of the structured array ``arr`` as it is (fields, offsets, types), ``height`` rows."""
    PF = T["sensor_msgs/msg/PointField"]
    fields = [PF(name=n, offset=int(arr.dtype.fields[n][1]), datatype=_PF[arr.dtype.fields[n][0].str[1:]], count=1)
              for n in arr.dtype.names]
    step = arr.dtype.itemsize
    width = len(arr) // height
    return T["sensor_msgs/msg/PointCloud2"](header=header, height=height, width=width, fields=fields,
                                            is_bigendian=False, point_step=step, row_step=step * width,
                                            data=arr.view(np.uint8).copy(), is_dense=False)


def _header(T: Any, dialect: str, ns: int, frame: str, seq: int = 0) -> Any:
    stamp = T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
    H = T["std_msgs/msg/Header"]
    return H(seq=seq, stamp=stamp, frame_id=frame) if dialect == "ros1" else H(stamp=stamp, frame_id=frame)


def _serialize(dialect: str, msg: Any, msgtype: str) -> bytes:
    st = typestore_for(dialect)  # type: ignore[arg-type]
    return bytes(st.serialize_ros1(msg, msgtype) if dialect == "ros1" else st.serialize_cdr(msg, msgtype))


def _rosbags_decode(dialect: str, raw: bytes, msgtype: str) -> Any:
    st = typestore_for(dialect)  # type: ignore[arg-type]
    return st.deserialize_ros1(raw, msgtype) if dialect == "ros1" else st.deserialize_cdr(raw, msgtype)


# --------------------------------------------------------------------------- the decoders themselves

@pytest.mark.parametrize("dialect", ["ros1", "ros2"])
@pytest.mark.parametrize("msgtype", LIVOX)
@pytest.mark.parametrize("frame", ["l", "livox_frame"])  # CDR: different padding before timebase
def test_livox_decoder_reads_what_rosbags_reads(dialect: str, msgtype: str, frame: str) -> None:
    T = typestore_for(dialect).types  # type: ignore[arg-type]
    arr = _points(57, 1)
    raw = _serialize(dialect, _livox_msg(T, msgtype.split("/")[0], _header(T, dialect, T0 + 5, frame, 9), arr,
                                         T0 + 1234), msgtype)
    ref, got = _rosbags_decode(dialect, raw, msgtype), decode_livox(raw, dialect == "ros1")
    assert got.fault is None
    assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id) == \
        (ref.header.stamp.sec, ref.header.stamp.nanosec, ref.header.frame_id)
    assert (got.timebase, got.point_num, got.lidar_id) == (ref.timebase, ref.point_num, ref.lidar_id)
    for name in arr.dtype.names:  # every field of every point, exactly
        assert np.array_equal(got.points[name], np.array([getattr(p, name) for p in ref.points],
                                                         dtype=arr.dtype[name])), name
    slow, fast = cloud_points(ref), cloud_points(got)  # rosbags' objects (salvage, other layouts) read alike
    assert slow.dtype.names == fast.dtype.names and all(np.array_equal(slow[k], fast[k]) for k in fast.dtype.names)
    assert encode_livox(T0 + 5, frame, arr, dialect == "ros1", timebase=T0 + 1234, lidar_id=3,
                        seq=9 if dialect == "ros1" else 0) == raw  # the benchmark's writer writes the same bytes


@pytest.mark.parametrize("dialect", ["ros1", "ros2"])
@pytest.mark.parametrize("channels", [{}, {"intensity": [1.5, 2.5, 3.5]}, {"rgb": [1, 2, 3], "intensities": [7, 8, 9]}])
def test_legacy_pointcloud_decoder_reads_what_rosbags_reads(dialect: str, channels: dict[str, list[float]]) -> None:
    T = typestore_for(dialect).types  # type: ignore[arg-type]
    xyz = np.random.default_rng(2).normal(0, 5, (3, 3)).astype(np.float32)
    raw = _serialize(dialect, _legacy_msg(T, _header(T, dialect, T0, "abc", 4), xyz, channels), LEGACY)
    ref, got = _rosbags_decode(dialect, raw, LEGACY), decode_legacy_cloud(raw, dialect == "ros1")
    assert got.fault is None and got.header.frame_id == ref.header.frame_id == "abc"
    ref_xyz = np.array([(p.x, p.y, p.z) for p in ref.points], dtype=np.float32)
    assert np.array_equal(np.c_[got.points["x"], got.points["y"], got.points["z"]], ref_xyz)
    assert [n for n, _ in got.channels] == [c.name for c in ref.channels]
    for (_, v), c in zip(got.channels, ref.channels, strict=True):
        assert np.array_equal(v, c.values)
    arr = cloud_points(got)
    slow = cloud_points(ref)
    assert slow.dtype.names == arr.dtype.names and all(np.array_equal(slow[k], arr[k]) for k in arr.dtype.names)
    wanted = {"intensity" if k == "intensities" else k for k in channels}
    assert set(arr.dtype.names) == {"x", "y", "z"} | wanted
    if channels:
        key = "intensity" if "intensity" in channels else "intensities"
        assert np.array_equal(cloud_xyz(got)[1], np.asarray(channels[key], np.float32))
    else:
        assert cloud_xyz(got)[1] is None
    assert encode_legacy_cloud(T0, "abc", xyz, dialect == "ros1", channels,
                               seq=4 if dialect == "ros1" else 0) == raw


def test_the_fast_decoders_are_the_deserialize_hook_and_topic_choice_takes_the_new_types() -> None:
    assert set(FAST_DECODERS) == {*LIVOX, LEGACY} and set(FAST_DECODERS) <= set(POINTCLOUD_TYPES)
    for msgtype in (*LIVOX, LEGACY):
        topics = [TopicInfo("/scan_thing", "sensor_msgs/msg/LaserScan", 50), TopicInfo("/lidar", msgtype, 10)]
        assert choose_cloud(topics, None).topic == "/lidar"
        assert choose_cloud(topics, "/lidar").topic == "/lidar"


def test_an_older_livox_layout_is_left_to_rosbags() -> None:
    """The first livox_ros_driver messages had ``timestep`` and points without ``offset_time`` and ``tag``:
    their recordings carry that definition, which the fast decoder does not read."""
    old = ("Header header\nuint64 timebase\nuint32 timestep\nuint32 point_num\nuint8 lidar_id\nuint8[3] rsvd\n"
           "CustomPoint[] points\n")
    types = dict(get_types_from_msg(old, "livox_ros_driver/msg/CustomMsg"))
    types.update(get_types_from_msg("float32 x\nfloat32 y\nfloat32 z\nuint8 reflectivity\nuint8 line\n",
                                    "livox_ros_driver/msg/CustomPoint"))
    store = typestore_for("ros1")
    assert fast_decoder(store.fielddefs, LIVOX[0]) is FAST_DECODERS[LIVOX[0]]
    for name in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time"):
        types[name] = store.fielddefs[name]
    old_store = registered(types)
    assert fast_decoder(old_store.fielddefs, LIVOX[0]) is None
    T = old_store.types
    pts = [T["livox_ros_driver/msg/CustomPoint"](x=1.5, y=-2.0, z=0.25, reflectivity=7, line=1)]
    msg = T[LIVOX[0]](header=_header(T, "ros1", T0, "livox"), timebase=T0, timestep=10, point_num=1, lidar_id=0,
                      rsvd=np.zeros(3, np.uint8), points=pts)
    back = old_store.deserialize_ros1(old_store.serialize_ros1(msg, LIVOX[0]), LIVOX[0])
    xyz, inten = cloud_xyz(back)  # rosbags decodes it from that definition; fipp reads its objects
    assert xyz.tolist() == [[1.5, -2.0, 0.25]] and inten.tolist() == [7.0]


# --------------------------------------------------------------------------- damaged messages

@pytest.mark.parametrize("dialect", ["ros1", "ros2"])
def test_a_damaged_livox_message_is_a_cloud_layout_error_with_its_reason(dialect: str) -> None:
    T = typestore_for(dialect).types  # type: ignore[arg-type]
    arr = _points(10, 3)
    r1 = dialect == "ros1"
    raw = _serialize(dialect, _livox_msg(T, "livox_ros_driver2", _header(T, dialect, T0, "l"), arr, T0, point_num=12),
                     LIVOX[1])
    bad = decode_livox(raw, r1)
    assert isinstance(bad, LivoxCloud) and bad.header.frame_id == "l"  # the header still reads
    with pytest.raises(CloudLayoutError) as err:
        cloud_points(bad)
    assert err.value.reason == "Livox point_num disagrees with its points"
    assert "point_num 12, 10 points" in str(err.value)
    with pytest.raises(BadInputError, match="point_num 12"):
        cloud_xyz(bad, "rec.bag")
    good = encode_livox(T0, "l", arr, r1)
    cases = {"Livox points reach beyond the message": good[:-7],
             "bytes after the last Livox point": good + b"\0" * 8}
    for reason, payload in cases.items():
        with pytest.raises(CloudLayoutError) as err:
            cloud_points(decode_livox(payload, r1))
        assert err.value.reason == reason
    with pytest.raises(_Fault, match="reach beyond"):  # the detector counts it by reason
        _decode_cloud(decode_livox(good[:-7], r1))
    with pytest.raises(ValueError):  # not even the header: the reader refuses the message as damaged
        decode_livox(good[:10], r1)


def test_a_pointcloud_whose_channel_disagrees_with_its_points_is_refused() -> None:
    raw = encode_legacy_cloud(T0, "m", np.zeros((4, 3)), True, {"intensity": np.ones(3)})
    with pytest.raises(CloudLayoutError, match="3 values, 4 points") as err:
        cloud_points(decode_legacy_cloud(raw, True))
    assert err.value.reason == "a PointCloud channel holds another number of values than points"
    with pytest.raises(CloudLayoutError, match="reach beyond"):
        cloud_points(decode_legacy_cloud(raw[:-5], True))


# --------------------------------------------------------------------------- through every reader

def _layouts(T: Any, dialect: str, ns: int, k: int) -> dict[str, tuple[str, Any, np.ndarray, np.ndarray | None]]:
    """Per layout: (message type, message, finite points (n, 3) float64 expected, intensity expected)."""
    out: dict[str, tuple[str, Any, np.ndarray, np.ndarray | None]] = {}
    arr = _points(300, 10 + k)
    xyz = np.c_[arr["x"], arr["y"], arr["z"]].astype(np.float64)
    for msgtype in LIVOX:
        msg = _livox_msg(T, msgtype.split("/")[0], _header(T, dialect, ns, "livox"), arr, ns)
        out[msgtype] = (msgtype, msg, xyz, arr["reflectivity"].astype(np.float32))
    inten = np.linspace(0, 1, len(arr), dtype=np.float32)
    out[LEGACY] = (LEGACY, _legacy_msg(T, _header(T, dialect, ns, "base"), xyz.astype(np.float32),
                                       {"intensity": inten, "range": np.ones(len(arr))}), xyz, inten)
    # organised (Ouster-like: 8 rings x 40 columns) with NaN where no return, uint32 ns times "t"
    org = np.zeros(320, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("_pad", "<f4"), ("intensity", "<f4"),
                               ("t", "<u4"), ("ring", "<u2"), ("_pad2", "<u2")])
    rng = np.random.default_rng(k)
    for c in "xyz":
        org[c] = rng.normal(0, 8, len(org))
    org["intensity"] = rng.uniform(0, 100, len(org)).astype(np.float32)
    org["t"] = np.tile(np.arange(40, dtype=np.uint32) * 2_500_000, 8)
    hole = rng.random(len(org)) < 0.3
    for c in "xyz":
        org[c][hole] = np.nan
    fin = np.c_[org["x"], org["y"], org["z"]][~hole].astype(np.float64)
    out["organised"] = ("sensor_msgs/msg/PointCloud2", _cloud2(T, _header(T, dialect, ns, "os_sensor"), org, 8),
                        fin, org["intensity"][~hole])
    # float64 coordinates with Hesai's float64 absolute "timestamp"
    f8 = np.zeros(200, dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("intensity", "<f4"), ("ring", "<u2"),
                              ("timestamp", "<f8")])
    for c in "xyz":
        f8[c] = rng.normal(0, 8, len(f8))
    f8["timestamp"] = ns / 1e9 + np.linspace(0, 0.1, len(f8))
    out["float64"] = ("sensor_msgs/msg/PointCloud2", _cloud2(T, _header(T, dialect, ns, "hesai"), f8),
                      np.c_[f8["x"], f8["y"], f8["z"]], f8["intensity"])
    # Velodyne: float32 coordinates and a float32 "time" relative to the stamp
    vel = np.zeros(150, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4"), ("ring", "<u2"),
                               ("time", "<f4")])
    for c in "xyz":
        vel[c] = rng.normal(0, 8, len(vel))
    vel["time"] = np.linspace(-0.1, 0.0, len(vel), dtype=np.float32)
    out["velodyne"] = ("sensor_msgs/msg/PointCloud2", _cloud2(T, _header(T, dialect, ns, "velodyne"), vel),
                       np.c_[vel["x"], vel["y"], vel["z"]].astype(np.float64), vel["intensity"])
    return out


@pytest.fixture(scope="module", params=FORMATS)
def written(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """Three messages of every layout on its own topic, in one recording of each container."""
    fmt = request.param
    path = tmp_path_factory.mktemp("layouts") / ("rec" if fmt == "ros2" else f"rec.{'bag' if fmt == 'bag' else 'mcap'}")
    expected: dict[str, list] = {}
    with RecordingWriter(path, fmt) as w:
        for k in range(3):
            ns = T0 + k * 100_000_000
            for name, (msgtype, msg, xyz, inten) in _layouts(w.types, w.dialect, ns, k).items():
                w.write(f"/{name.replace('/', '_')}", msgtype, ns, msg)
                expected.setdefault(f"/{name.replace('/', '_')}", []).append((msgtype, ns, xyz, inten))
    return path, expected


def test_every_layout_reads_back_exactly_from_every_container(written: tuple[Path, dict]) -> None:
    """Coordinates exactly (float32 and float64 as stored: well within 1e-6 m), counts, intensity;
    organised clouds lose exactly their NaN points."""
    path, expected = written
    with open_recording(path) as r:
        types = {t.name: t.msgtype for t in r.topics()}
        for topic, want in expected.items():
            assert types[topic] == want[0][0]
            got = list(r.messages([topic]))
            assert len(got) == len(want) == 3
            for m, (msgtype, ns, xyz, inten) in zip(got, want, strict=True):
                fast = {LIVOX[0]: LivoxCloud, LIVOX[1]: LivoxCloud, LEGACY: LegacyCloud}.get(msgtype)
                assert fast is None or type(m.msg) is fast  # read from its bytes, not by rosbags
                assert m.msg.header.stamp.sec * 1_000_000_000 + m.msg.header.stamp.nanosec == ns
                pts, it = cloud_xyz(m.msg)
                assert pts.shape == xyz.shape
                np.testing.assert_allclose(pts, xyz, rtol=0, atol=1e-6)
                assert np.array_equal(pts, xyz)  # what was stored comes back exactly
                assert it is not None and np.array_equal(it, inten)
                assert np.array_equal(_decode_cloud(m.msg), xyz)  # the detector's decoding drops NaN too


def test_per_point_times_of_each_layout(written: tuple[Path, dict]) -> None:
    path, _ = written
    with open_recording(path) as r:
        livox = next(iter(r.messages(["/livox_ros_driver2_msg_CustomMsg"])))
        arr = cloud_points(livox.msg)
        np.testing.assert_allclose(point_times(livox.msg, arr), arr["offset_time"] * 1e-9, atol=1e-12)
        org = next(iter(r.messages(["/organised"])))
        t = point_times(org.msg, cloud_points(org.msg))
        np.testing.assert_allclose(t[:40], np.arange(40) * 2.5e-3, atol=1e-12)
        f8 = next(iter(r.messages(["/float64"])))
        np.testing.assert_allclose(point_times(f8.msg, cloud_points(f8.msg)), np.linspace(0, 0.1, 200), atol=1e-6)
        vel = next(iter(r.messages(["/velodyne"])))
        np.testing.assert_allclose(point_times(vel.msg, cloud_points(vel.msg)), np.linspace(-0.1, 0, 150), atol=1e-7)
        leg = next(iter(r.messages([f"/{LEGACY.replace('/', '_')}"])))
        assert point_times(leg.msg, cloud_points(leg.msg)) is None


def test_nan_padding_does_not_change_the_visibility_of_a_scan() -> None:
    """The visibility kernel skips non-finite points: an organised cloud reduces as its finite points do."""
    rng = np.random.default_rng(5)
    pts = rng.uniform(-8, 8, (2000, 3)).astype(np.float32)
    pad = pts.copy()
    pad[::3] = np.nan
    st = Stencil(0.25, 10.0, 360)
    R, t = np.eye(3), np.zeros(3)

    def reduce(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        reach, hits = np.zeros(360), np.zeros(st.nbytes, np.uint8)
        scan_kernel(p[:, 0], p[:, 1], p[:, 2], R, t, 0.25, 10.0, 360, st.rc, 0.3, 2.0, reach, np.empty((len(p), 3)),
                    hits)
        return reach, hits

    keep = np.isfinite(pad).all(axis=1)
    a, b = reduce(pad), reduce(np.ascontiguousarray(pad[keep]))
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


# --------------------------------------------------------------------------- end to end

def _livox_scene(path: Path, fmt: str) -> list:
    """A static Livox in a small simulated crowd (fipp simulate's clouds, in the sensor's frame) as
    livox_ros_driver2 CustomMsg, placed by one static transform; the 5th cloud is damaged
    (point_num off by one). Returns the frames (their true people)."""
    cfg = config_from_dict({"simulate": {"format": "mcap", "duration_s": 4.0, "seed": 3, "crowd": {"pedestrians": 6},
                                         "robot": {"motion": "static"},
                                         "lidar": {"max_range_m": 10.0, "cloud_rate_hz": 5.0},
                                         "tracker": {"output": False}}}).simulate
    frames, _ = sensed_frames(cfg)
    x, y, z, yaw = frames[0].sensor_pose
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    with RawWriter(path, fmt) as w:  # type: ignore[arg-type]
        w.write("/tf_static", "tf2_msgs/msg/TFMessage", T0, _tf(w, T0, "map", "livox_frame", (x, y, z), yaw))
        for k, f in enumerate(frames):
            local = (f.points.astype(np.float64) - np.array([x, y, z])) @ R  # map -> sensor
            arr = np.zeros(len(local), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("reflectivity", "u1")])
            arr["x"], arr["y"], arr["z"] = local.T
            arr["reflectivity"] = 100
            ns = T0 + int(round(f.t * 1e9))
            raw = encode_livox(ns, "livox_frame", arr, w.dialect == "ros1", seq=k,
                               point_num=len(arr) + 1 if k == 4 else None)
            w.write("/livox/lidar", "livox_ros_driver2/msg/CustomMsg", ns, raw)
    return frames


def test_ingest_detects_the_people_of_a_livox_recording(tmp_path: Path) -> None:
    rec = tmp_path / "livox.bag"
    frames = _livox_scene(rec, "bag")
    out = tmp_path / "s"
    res = CliRunner().invoke(cli, ["ingest", str(rec), "-o", str(out), "--tracker", "clouds", "--json"])
    assert res.exit_code == 0, res.output
    assert "/livox/lidar: 1 of 20 clouds dropped: Livox point_num disagrees with its points" in res.stderr, res.stderr
    assert (out / "visibility.npz").is_file()  # the visibility map is made of the same clouds
    info = Session(out).info
    assert info.tracks.topic == "/livox/lidar" and info.detection is not None
    assert info.detection["kind"] == "clouds" and info.detection["scans"] == len(frames) - 1
    tracks = Session(out).read_tracks().table
    x, y, _, _ = frames[0].sensor_pose
    seen = [p for p in frames[-1].xy if np.hypot(p[0] - x, p[1] - y) < 7.0]  # well within the 10 m range
    assert len(seen) >= 2
    last = tracks[tracks["t"] == tracks["t"].max()]
    for p in seen:  # every person in range is tracked at the last scan, within 0.3 m
        assert np.hypot(last["x"] - p[0], last["y"] - p[1]).min() < 0.3, (p, last)
    assert json.loads(res.stdout)  # the command's JSON summary


def test_a_big_endian_cdr_pointcloud_reads_in_native_order() -> None:
    """CDR's encapsulation byte 0 (big-endian): numbers swapped, the same points and channel."""
    import struct

    xyz = np.array([[1.5, 2, 3], [4, 5, -6.25]], np.float32)
    inten = np.array([7, 8], np.float32)
    raw = bytearray(b"\x00\x00\x00\x00" + struct.pack(">iII", 5, 6, 2) + b"a\0" + b"\0\0")
    raw += struct.pack(">I", 2) + xyz.astype(">f4").tobytes() + struct.pack(">I", 1)
    raw += struct.pack(">I", 10) + b"intensity\0" + b"\0\0" + struct.pack(">I", 2) + inten.astype(">f4").tobytes()
    msg = decode_legacy_cloud(bytes(raw), False)
    assert msg.fault is None and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 6)
    pts, it = cloud_xyz(msg)
    assert np.array_equal(pts, xyz.astype(np.float64)) and np.array_equal(it, inten)
