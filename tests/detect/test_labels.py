"""Leg labels (leg_tracker's PoseArray topics, CSV t,x,y): reading, zero stamps matched to scans in
order, pairing legs into people, ids across labelled scans, labels matched to scans."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fipp_cli.detect.labels import (
    LegLabels,
    label_scan_indices,
    labels_from_csv,
    people_from_legs,
    read_label_topic,
)
from fipp_cli.errors import BadInputError
from fipp_cli.recordings.writers import RecordingWriter

T0 = 1_700_000_000_000_000_000
ATOL_M = 1e-9  # positions computed here from exact inputs (midpoints, copies)


def write_label_bag(path: Path, scan_ns: Sequence[int], legs: Sequence[Sequence[tuple[float, float]]], *,
                    frame: str = "laser", zero_stamps: bool = True, scan_topic: str = "/training_scan",
                    label_topic: str = "/leg_cluster_positions", extra_scans: int = 0,
                    second_scan_topic: bool = False, static_tf: tuple[str, str, float] | None = None) -> None:
    """A ROS1 bag as leg_tracker's extracted bags: a copy of each labelled scan (``scan_ns``) and one
    PoseArray per scan with its legs (header stamp zero unless ``zero_stamps`` is False); ``extra_scans``
    more scans without a label (a count mismatch); ``static_tf`` (parent, child, x offset) a static transform."""
    with RecordingWriter(path, "bag") as w:
        T = w.types
        if static_tf is not None:
            parent, child, dx = static_tf
            tr = T["geometry_msgs/msg/Transform"](translation=T["geometry_msgs/msg/Vector3"](x=dx, y=0.0, z=0.0),
                                                  rotation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1))
            ts = T["geometry_msgs/msg/TransformStamped"](header=w.header(scan_ns[0], parent), child_frame_id=child,
                                                         transform=tr)
            w.write("/tf_static", "tf2_msgs/msg/TFMessage", scan_ns[0], T["tf2_msgs/msg/TFMessage"](transforms=[ts]))
        all_ns = [*scan_ns, *(scan_ns[-1] + (k + 1) * 100_000_000 for k in range(extra_scans))]
        for k, ns in enumerate(all_ns):
            if k < len(legs):
                poses = [T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
                                                     orientation=T["geometry_msgs/msg/Quaternion"](x=0, y=0, z=0, w=1))
                         for x, y in legs[k]]
                msg = T["geometry_msgs/msg/PoseArray"](header=w.header(0 if zero_stamps else ns, frame), poses=poses)
                w.write(label_topic, "geometry_msgs/msg/PoseArray", ns, msg)
            scan = T["sensor_msgs/msg/LaserScan"](
                header=w.header(ns, frame, k), angle_min=-1.0, angle_max=1.0, angle_increment=0.5, time_increment=0.0,
                scan_time=0.1, range_min=0.1, range_max=10.0, ranges=np.full(5, 3.0, dtype=np.float32),
                intensities=np.zeros(0, dtype=np.float32))
            w.write(scan_topic, "sensor_msgs/msg/LaserScan", ns + 1000, scan)
            if second_scan_topic:
                w.write("/other_scan", "sensor_msgs/msg/LaserScan", ns + 2000, scan)


def _ns(k: int, dt_s: float = 0.1) -> int:
    return T0 + int(round(k * dt_s * 1e9))


LEGS = [[(1.0, 0.0), (1.3, 0.0)], [], [(1.1, 0.0), (1.4, 0.0), (3.0, 1.0)]]


def test_zero_stamps_take_the_scans_stamps_in_order(tmp_path: Path) -> None:
    bag = tmp_path / "labels.bag"
    write_label_bag(bag, [_ns(0), _ns(3), _ns(7)], LEGS)
    labels = read_label_topic(bag)
    assert labels.topic == "/leg_cluster_positions" and labels.frame_id == "laser" and labels.source == str(bag)
    np.testing.assert_array_equal(labels.stamps, np.array([_ns(0), _ns(3), _ns(7)]) / 1e9)  # the empty scan too
    assert list(labels.legs.columns) == ["t", "x", "y"] and len(labels.legs) == 5
    np.testing.assert_array_equal(labels.legs["t"].to_numpy(), np.array([_ns(0)] * 2 + [_ns(7)] * 3) / 1e9)
    np.testing.assert_allclose(labels.legs["x"].to_numpy(), [1.0, 1.3, 1.1, 1.4, 3.0], atol=ATOL_M)


def test_set_stamps_are_used_as_they_are(tmp_path: Path) -> None:
    bag = tmp_path / "labels.bag"
    write_label_bag(bag, [_ns(0), _ns(3), _ns(7)], LEGS, zero_stamps=False, second_scan_topic=True)
    labels = read_label_topic(bag)  # two LaserScan topics do not matter when the labels carry stamps
    np.testing.assert_array_equal(labels.stamps, np.array([_ns(0), _ns(3), _ns(7)]) / 1e9)


def test_a_count_mismatch_and_an_ambiguous_scan_topic_are_refused(tmp_path: Path) -> None:
    bag = tmp_path / "more.bag"
    write_label_bag(bag, [_ns(0), _ns(3), _ns(7)], LEGS, extra_scans=1)
    with pytest.raises(BadInputError, match=r"its 3 labels belong to the scans of /training_scan in order, "
                                            r"but /training_scan has 4 scans") as err:
        read_label_topic(bag)
    assert err.value.path == str(bag)
    two = tmp_path / "two.bag"
    write_label_bag(two, [_ns(0), _ns(3), _ns(7)], LEGS, second_scan_topic=True)
    with pytest.raises(BadInputError, match="2 LaserScan topics: /other_scan, /training_scan"):
        read_label_topic(two)
    assert len(read_label_topic(two, scan_topic="/training_scan").stamps) == 3


def test_a_topic_that_is_no_pose_array_is_refused_naming_it_and_its_type(tmp_path: Path) -> None:
    bag = tmp_path / "labels.bag"
    write_label_bag(bag, [_ns(0)], LEGS[:1])
    with pytest.raises(BadInputError) as err:
        read_label_topic(bag, topic="/training_scan")
    assert "/training_scan is a sensor_msgs/msg/LaserScan, not a geometry_msgs/msg/PoseArray" in err.value.message
    assert err.value.path == str(bag)
    with pytest.raises(BadInputError, match="no label topic /nope"):
        read_label_topic(bag, topic="/nope")
    with pytest.raises(BadInputError, match="not a sensor_msgs/msg/LaserScan"):
        read_label_topic(bag, scan_topic="/leg_cluster_positions")


def test_no_or_several_pose_array_topics_need_a_name(tmp_path: Path) -> None:
    bag = tmp_path / "none.bag"
    with RecordingWriter(bag, "bag") as w:
        T = w.types
        scan = T["sensor_msgs/msg/LaserScan"](
            header=w.header(T0, "laser"), angle_min=-1.0, angle_max=1.0, angle_increment=0.5, time_increment=0.0,
            scan_time=0.1, range_min=0.1, range_max=10.0, ranges=np.full(5, 3.0, dtype=np.float32),
            intensities=np.zeros(0, dtype=np.float32))
        w.write("/scan", "sensor_msgs/msg/LaserScan", T0, scan)
    with pytest.raises(BadInputError, match="no geometry_msgs/msg/PoseArray label topic"):
        read_label_topic(bag)


def test_labels_from_csv(tmp_path: Path) -> None:
    csv = tmp_path / "legs.csv"
    csv.write_text("t,x,y\n2.0,1.0,0.0\n1.0,1.0,0.0\n1.0,1.3,0.0\n")
    labels = labels_from_csv(csv)
    assert labels.topic == "" and labels.frame_id == ""
    np.testing.assert_array_equal(labels.stamps, [1.0, 2.0])
    np.testing.assert_array_equal(labels.legs["t"].to_numpy(), [1.0, 1.0, 2.0])  # sorted by stamp
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x\n1.0,2.0\n")
    with pytest.raises(BadInputError, match=r"lacks column\(s\) y"):
        labels_from_csv(bad)
    nan = tmp_path / "nan.csv"
    nan.write_text("t,x,y\n1.0,2.0,\n")
    with pytest.raises(BadInputError, match="line 2"):
        labels_from_csv(nan)


def _labels(rows: list[tuple[float, float, float]], stamps: Sequence[float] | None = None) -> LegLabels:
    legs = pd.DataFrame(rows, columns=["t", "x", "y"]).astype(np.float64)
    st = np.unique(legs["t"].to_numpy() if stamps is None else np.asarray(stamps, dtype=np.float64))
    return LegLabels("mem", "", "", st, legs)


def test_legs_close_together_are_one_person_at_their_midpoint_far_apart_two() -> None:
    people = people_from_legs(_labels([(1.0, 0.0, 0.0), (1.0, 0.3, 0.0),    # 0.3 m apart: one person
                                       (2.0, 0.0, 0.0), (2.0, 2.0, 0.0)]))  # 2 m apart: two people
    one = people[people["t"] == 1.0]
    assert len(one) == 1
    np.testing.assert_allclose(one[["x", "y"]].to_numpy(), [[0.15, 0.0]], atol=ATOL_M)
    two = people[people["t"] == 2.0]
    np.testing.assert_allclose(np.sort(two["x"].to_numpy()), [0.0, 2.0], atol=ATOL_M)
    assert two["id"].nunique() == 2


def test_pairing_is_nearest_first() -> None:
    # a-b 0.5 m, b-c 0.2 m, c-d 0.5 m: greedy nearest pairs b-c, leaving a and d single (0.9 m apart)
    people = people_from_legs(_labels([(1.0, 0.0, 0.0), (1.0, 0.5, 0.0), (1.0, 0.7, 0.0), (1.0, 1.2, 0.0)]))
    np.testing.assert_allclose(np.sort(people["x"].to_numpy()), [0.0, 0.6, 1.2], atol=ATOL_M)


def test_ids_link_across_labelled_scans_and_break_at_gaps_and_empty_scans() -> None:
    rows = []
    for k in range(4):  # two people walking 0.1 m per scan, 3 m apart
        t = 0.1 * k
        rows += [(t, 0.1 * k - 0.1, 0.0), (t, 0.1 * k + 0.1, 0.0), (t, 0.1 * k, 3.0)]
    rows += [(3.0, 0.4, 3.0)]  # after 2.7 s: a new id even at the same place
    people = people_from_legs(_labels(rows))
    first = people[people["t"] < 1.0]
    assert first["id"].nunique() == 2
    assert first.groupby("id")["y"].nunique().eq(1).all()  # each id keeps to its person
    assert people[people["t"] == 3.0]["id"].iloc[0] not in set(first["id"])
    gap = people_from_legs(_labels(rows), link_max_gap_s=5.0)
    assert gap[gap["t"] == 3.0]["id"].iloc[0] in set(gap[gap["y"] == 3.0]["id"].iloc[:1])
    # a scan labelled with nobody between two breaks the link
    legs = [(0.0, 0.0, 0.0), (0.2, 0.0, 0.0)]
    assert people_from_legs(_labels(legs, stamps=[0.0, 0.1, 0.2]))["id"].nunique() == 2
    assert people_from_legs(_labels(legs, stamps=[0.0, 0.2]))["id"].nunique() == 1
    # farther than the gate: a new id
    assert people_from_legs(_labels([(0.0, 0.0, 0.0), (0.1, 1.5, 0.0)]))["id"].nunique() == 2


def test_label_scan_indices() -> None:
    scans = np.array([3.0, 1.0, 2.0])  # any order
    np.testing.assert_array_equal(label_scan_indices(np.array([1.00005, 3.0]), scans), [1, 0])
    with pytest.raises(BadInputError, match=r"1 of 2 labelled scans match no scan within 0.1 ms") as err:
        label_scan_indices(np.array([1.0, 2.5]), scans, source="labels.bag")
    assert err.value.path == "labels.bag"
    with pytest.raises(BadInputError, match="no scan to match"):
        label_scan_indices(np.array([1.0]), np.zeros(0))
    assert len(label_scan_indices(np.zeros(0), scans)) == 0
