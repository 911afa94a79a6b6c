"""``fipp info`` lists every people topic (tracks, detections, refused), marks the one it would use and
says why; ``--tracks-topic`` of a refused type is a one-line exit 2 saying why."""

from __future__ import annotations

import json
from pathlib import Path

from click.testing import CliRunner
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from fipp_cli.cli.main import cli
from fipp_cli.cli.render import info_lines
from fipp_cli.recordings.messages import bundled_definitions
from fipp_cli.recordings.writers import RecordingWriter
from tests.recfactory import T0, make_recording

#: vision_msgs 3.x (ROS2 Foxy; ROS1 Noetic's layout of the box) Detection2DArray, as published by
#: ros-perception/vision_msgs: written with the recording's own schema, so the reader needs no bundled copy
VISION_2D = {
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": "vision_msgs/ObjectHypothesis hypothesis\n"
                                                "geometry_msgs/PoseWithCovariance pose\n",
    "vision_msgs/msg/BoundingBox2D": "geometry_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n",
    "vision_msgs/msg/Detection2D": "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
                                   "vision_msgs/BoundingBox2D bbox\nstring id\n",
    "vision_msgs/msg/Detection2DArray": "std_msgs/Header header\nvision_msgs/Detection2D[] detections\n",
}


def _with_camera_boxes(path: Path) -> None:
    """A ROS2 MCAP with hdl tracks on /tracks, a ground-truth track topic and image boxes on /camera/detections."""
    make_recording(path, "mcap", tracks_frame="map", clouds=False, frames=4, extra_track_topic=True)
    boxes = path.with_name("boxes.mcap")
    store = get_typestore(Stores.ROS2_HUMBLE)
    types: dict = {}
    for name, text in {**bundled_definitions(), **VISION_2D}.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    with RecordingWriter(boxes, "mcap") as w:
        w.store, w.types = store, store.types
        T = w.types
        for k in range(3):
            ns = T0 + k * 100_000_000
            w.write("/camera/detections", "vision_msgs/msg/Detection2DArray", ns,
                    T["vision_msgs/msg/Detection2DArray"](header=w.header(ns, "camera"), detections=[]))
    _merge(path, boxes)


def _merge(main: Path, extra: Path) -> None:
    """``main`` with the channels of ``extra`` added (both MCAP; schemas and messages copied)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    out = main.with_name("merged.mcap")
    with open(out, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="test")
        for src in (main, extra):
            with open(src, "rb") as f:
                r = make_reader(f)
                schemas: dict[int, int] = {}
                channels: dict[int, int] = {}
                for schema, channel, message in r.iter_messages():
                    if schema is not None and schema.id not in schemas:
                        schemas[schema.id] = w.register_schema(schema.name, schema.encoding, schema.data)
                    if channel.id not in channels:
                        channels[channel.id] = w.register_channel(channel.topic, channel.message_encoding,
                                                                  schemas[schema.id] if schema else 0)
                    w.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        w.finish()
    out.replace(main)
    extra.unlink()


def test_info_lists_every_people_topic_with_its_kind(tmp_path: Path) -> None:
    rec = tmp_path / "rec.mcap"
    _with_camera_boxes(rec)
    res = CliRunner().invoke(cli, ["info", str(rec), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    rows = {p["name"]: p for p in doc["people_topics"]}
    assert [p["name"] for p in doc["people_topics"]] == ["/tracks", "/fipp/ground_truth", "/camera/detections"]
    assert rows["/tracks"]["kind"] == "tracks" and rows["/tracks"]["used"] is True and rows["/tracks"]["count"] == 4
    assert rows["/fipp/ground_truth"]["ground_truth"] is True and rows["/fipp/ground_truth"]["used"] is False
    assert rows["/camera/detections"]["kind"] == "refused" and rows["/camera/detections"]["count"] == 3
    assert "image-plane boxes" in rows["/camera/detections"]["note"]
    assert doc["people_topic"] == "/tracks" and "not used: /camera/detections" in doc["tracks_why"]
    text = CliRunner().invoke(cli, ["info", str(rec)]).stdout
    assert "people topics (3, in the order fipp prefers them):" in text
    marked = [line for line in text.splitlines() if line.startswith("  * ")]
    assert len(marked) == 1 and "/tracks" in marked[0] and "read as tracks (ids kept)" in marked[0]


def test_info_tracks_topic_names_another_and_refuses_image_boxes(tmp_path: Path) -> None:
    rec = tmp_path / "rec.mcap"
    _with_camera_boxes(rec)
    res = CliRunner().invoke(cli, ["info", str(rec), "--tracks-topic", "/fipp/ground_truth", "--json"])
    doc = json.loads(res.stdout)
    assert doc["people_topic"] == "/fipp/ground_truth"
    assert [p["name"] for p in doc["people_topics"] if p["used"]] == ["/fipp/ground_truth"]
    for command in (["info", str(rec)], ["ingest", str(rec), "-o", str(tmp_path / "s")]):
        res = CliRunner().invoke(cli, [*command, "--tracks-topic", "/camera/detections"])
        assert res.exit_code == 2 and res.stdout == ""
        line = res.stderr.strip()
        assert "\n" not in line and str(rec) in line
        assert "--tracks-topic /camera/detections: vision_msgs/Detection2DArray holds image-plane boxes" in line


def test_info_lines_of_a_table_have_no_people_block() -> None:
    info = {"path": "t.csv", "format": "eth-ucy", "storage": "table", "encoding": "text", "duration_s": 1.0,
            "topics": [], "rows": 3, "people": 1, "frames": 3, "velocity_source": "finite_difference",
            "people_topics": [], "tracker": "table", "people_topic": None, "tracker_why": "a table",
            "tracks_topic": None, "tracks_why": "table", "cloud_topic": None, "cloud_why": "none"}
    assert not any("people topics" in line for line in info_lines(info))
