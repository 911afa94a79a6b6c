"""Frames you can trust: with tf, the fixed frame is its root and the tracks' frame must connect
to it; without any tf the tracks stay in their own frame, and stderr says so (issue #15, item 2)."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from fipp_cli.recordings.base import Message
from tests.robustness.classes import assert_refused, assert_warned, fipp
from tests.robustness.derive import MOVING, rewrite


def _static_child(name: str):
    def edit(m: Message):
        if m.topic == "/tf_static":
            m.msg.transforms[0].child_frame_id = name
        return (m,)
    return edit


def _drop(topic: str):
    return lambda m: None if m.topic == topic else (m,)


def _cycle(m: Message):
    if m.topic == "/tf_static":
        back = copy.deepcopy(m.msg.transforms[0])
        back.header.frame_id, back.child_frame_id = "velodyne", "map"
        m.msg.transforms = [m.msg.transforms[0], back]
    return (m,)


def _tf_value(field: str, value: float, every: int = 1):
    def edit(m: Message):
        if m.topic == "/tf" and (m.log_ns // 100_000_000) % every == 0:
            tr = m.msg.transforms[0].transform
            if field == "quat":
                tr.rotation.x = tr.rotation.y = tr.rotation.z = tr.rotation.w = value
            else:
                setattr(tr.translation, field, value)
        return (m,)
    return edit


def _second_parent(m: Message):
    if m.topic == "/tf_static":
        other = copy.deepcopy(m.msg.transforms[0])
        other.header.frame_id = "odom"
        m.msg.transforms = [m.msg.transforms[0], other]
    return (m,)


CASES = {
    "missing /tf_static": (_drop("/tf_static"), ("frame 'velodyne'", "missing link", "1700000000.000 s")),
    "one flipped bit in a frame id": (_static_child("velodynE"), ("frame 'velodyne'", "missing link")),
    "a cycle": (_cycle, ("cycle",)),
    "a frame with two parents": (_second_parent, ("two parents",)),
    "NaN translation": (_tf_value("x", float("nan"), every=7), ("/tf", "'map' -> 'base_link'", "non-finite")),
    "zero quaternion": (_tf_value("quat", 0.0), ("/tf", "'map' -> 'base_link'", "norm 0")),
    "infinite translation": (_tf_value("y", float("inf"), every=5), ("non-finite",)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_untrustworthy_tf_is_refused_naming_the_link(tmp_path: Path, case: str) -> None:
    edit, words = CASES[case]
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", edit, until_s=2)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_refused(r, rec, *words)
    assert not (tmp_path / "s").exists()


def test_without_any_tf_the_sensor_frame_is_used_and_stderr_says_so(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", lambda m: None if m.topic.startswith("/tf") else (m,),
                  until_s=2)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert_warned(r, str(rec), "no tf", "'velodyne'")
    assert "in 'velodyne'" in r.stdout


def test_a_fixed_frame_that_tracks_do_not_reach_is_refused(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", _drop("/tf_static"), until_s=2)
    r = fipp("ingest", rec, "-o", tmp_path / "s", "--fixed-frame", "map")
    assert_refused(r, rec, "no transform from frame 'velodyne' to 'map'")


def test_intact_moving_recording_is_placed_in_map(tmp_path: Path) -> None:
    rec = rewrite(MOVING, tmp_path / "rec.mcap", "mcap", until_s=2)
    r = fipp("ingest", rec, "-o", tmp_path / "s")
    assert r.exit_code == 0, r.stderr
    assert "in 'map'" in r.stdout and not r.stderr.strip()
