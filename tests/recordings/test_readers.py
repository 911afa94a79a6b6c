"""Every container is read through the registry with the same topics, counts and content."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from fipp_cli.errors import BadInputError, UsageError
from fipp_cli.recordings.registry import FORMAT_NAMES, detect_format, open_recording
from fipp_cli.recordings.writers import RecordingWriter
from tests.recfactory import T0, make_recording

CONTAINERS = ["bag", "ros2", "ros2-sqlite3", "mcap", "mcap-ros1"]
EXPECT_FORMAT = {"bag": "rosbag1", "ros2": "rosbag2", "ros2-sqlite3": "rosbag2", "mcap": "mcap", "mcap-ros1": "mcap"}


@pytest.mark.parametrize("fmt", CONTAINERS)
def test_every_container_yields_topics_and_messages(tmp_path: Path, fmt: str) -> None:
    rec = tmp_path / "rec"
    make_recording(rec, fmt, frames=5)
    with open_recording(rec) as r:
        assert r.format == EXPECT_FORMAT[fmt]
        topics = {t.name: t for t in r.topics()}
        assert topics["/tracks"].msgtype == "hdl_people_tracking/msg/TrackArray"
        assert topics["/tracks"].count == 5
        assert topics["/velodyne_points"].msgtype == "sensor_msgs/msg/PointCloud2"
        assert r.start_ns == T0
        assert r.end_ns == T0 + 400_000_000
        msgs = list(r.messages(["/tracks"]))
    assert [m.log_ns for m in msgs] == sorted(m.log_ns for m in msgs)
    assert msgs[2].msg.tracks[0].pos.x == pytest.approx(2.0 - 0.5 * 0.2)


def test_bare_db3_is_read_without_metadata(tmp_path: Path) -> None:
    make_recording(tmp_path / "bag", "ros2-sqlite3", frames=3)
    db3 = next((tmp_path / "bag").glob("*.db3"))
    bare = tmp_path / "bare.db3"
    shutil.copy(db3, bare)
    assert detect_format(bare).name == "rosbag2"
    with open_recording(bare) as r:
        assert r.storage == "sqlite3"
        assert len(list(r.messages(["/tracks"]))) == 3


@pytest.mark.parametrize("compression", ["lz4", "bz2"])
def test_compressed_ros1_bags(tmp_path: Path, compression: str) -> None:
    path = tmp_path / "c.bag"
    with RecordingWriter(path, "bag", bag_compression=compression) as w:  # type: ignore[arg-type]
        for k in range(3):
            msg = w.types["std_msgs/msg/String"](data=f"m{k}")
            w.write("/s", "std_msgs/msg/String", T0 + k, msg)
    assert (b"lz4" if compression == "lz4" else b"bz2") in path.read_bytes()
    with open_recording(path) as r:
        assert [m.msg.data for m in r.messages(["/s"])] == ["m0", "m1", "m2"]


def test_ros1_mcap_is_decoded_from_schema_text(tmp_path: Path) -> None:
    path = tmp_path / "r1.mcap"
    make_recording(path, "mcap-ros1", frames=2)
    with open_recording(path) as r:
        assert r.encoding == "ros1"
        m = next(iter(r.messages(["/tracks"])))
        assert m.msg.header.frame_id == "velodyne"


def test_missing_file_and_folder_without_metadata(tmp_path: Path) -> None:
    with pytest.raises(BadInputError, match="no such file"):
        detect_format(tmp_path / "nope.bag")
    (tmp_path / "folder").mkdir()
    with pytest.raises(BadInputError, match=r"metadata\.yaml"):
        detect_format(tmp_path / "folder")


def test_unknown_content_asks_for_format(tmp_path: Path) -> None:
    p = tmp_path / "x.bin"
    p.write_bytes(b"\x00\x01garbage" * 10)
    with pytest.raises(BadInputError, match="--format"):
        detect_format(p)
    with pytest.raises(UsageError, match="unknown format"):
        detect_format(p, "zip")


@pytest.mark.parametrize("fmt", ["bag", "mcap", "mcap-ros1"])
def test_truncated_recording_is_bad_input(tmp_path: Path, fmt: str) -> None:
    path = tmp_path / f"t.{fmt}"
    make_recording(path, fmt, frames=10)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(BadInputError) as err:
        with open_recording(path) as r:
            for _ in r.messages([t.name for t in r.topics()]):
                pass
    assert str(path) in str(err.value)


def test_corrupt_ros2_metadata_is_bad_input(tmp_path: Path) -> None:
    make_recording(tmp_path / "b", "ros2", frames=2)
    (tmp_path / "b" / "metadata.yaml").write_text("rosbag2_bagfile_information: [not: valid")
    with pytest.raises(BadInputError, match="cannot read recording"):
        with open_recording(tmp_path / "b"):
            pass


def test_format_override_is_honoured(tmp_path: Path) -> None:
    path = tmp_path / "tracks.dat"
    path.write_text("0 1 1.0 2.0\n10 1 1.5 2.0\n")
    assert detect_format(path).name == "eth-ucy"
    assert detect_format(path, "hermes").name == "hermes"
    assert set(FORMAT_NAMES) >= {"rosbag1", "rosbag2", "mcap", "eth-ucy", "hermes", "thor", "csv"}


def test_pointcloud_topic_content_roundtrips(tmp_path: Path) -> None:
    from fipp_cli.recordings.pointcloud import cloud_xyz

    path = tmp_path / "p.mcap"
    make_recording(path, "mcap", frames=1)
    with open_recording(path) as r:
        m = next(iter(r.messages(["/velodyne_points"])))
    xyz, inten = cloud_xyz(m.msg)
    assert xyz.shape[1] == 3 and len(xyz) > 1000
    assert inten is not None and np.all(inten == 1.0)
