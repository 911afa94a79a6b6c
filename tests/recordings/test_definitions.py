"""Stored message definitions: only the types a recording needs are registered, with their dependencies."""

from __future__ import annotations

from rosbags.typesys import get_types_from_msg

from fipp_cli.recordings.messages import registered, with_dependencies


def test_a_schema_missing_its_dependencies_gets_them_from_the_bundled_definitions() -> None:
    own = dict(get_types_from_msg("std_msgs/Header header\ngeometry_msgs/Point[] points\nfloat64 x", "a/msg/B"))
    types = with_dependencies(own, {"a/msg/B", "sensor_msgs/msg/LaserScan"}, "ros2")
    # the file's own definition is kept; what it refers to, transitively, comes from the bundle
    assert types["a/msg/B"] == own["a/msg/B"]
    for name in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time", "geometry_msgs/msg/Point",
                 "sensor_msgs/msg/LaserScan"):
        assert name in types, name
    assert len(types) < 20  # not every bundled type (registering all of ROS2's costs 0.14 s a file)
    store = registered(types)
    T = store.types
    msg = T["a/msg/B"](header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1, nanosec=2),
                                                       frame_id="f"),
                       points=[T["geometry_msgs/msg/Point"](x=1.0, y=2.0, z=3.0)], x=0.5)
    back = store.deserialize_cdr(store.serialize_cdr(msg, "a/msg/B"), "a/msg/B")
    assert back.header.frame_id == "f" and back.points[0].y == 2.0 and back.x == 0.5


def test_a_type_known_nowhere_is_left_out_for_the_reader_to_refuse() -> None:
    own = dict(get_types_from_msg("nowhere_msgs/Thing thing", "a/msg/C"))
    assert set(with_dependencies(own, {"a/msg/C"}, "ros2")) == {"a/msg/C"}
