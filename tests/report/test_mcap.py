"""fipp.mcap is readable by the mcap library alone and holds the results in the fixed frame and clock."""

from __future__ import annotations

import base64
import json
from collections import Counter, defaultdict

import numpy as np
import pytest
from mcap.reader import make_reader

from fipp_cli.flow.field import FlowField
from fipp_cli.pipeline import RunResult


def _read(path):
    with open(path, "rb") as fh:
        reader = make_reader(fh)  # no decoder factories: plain mcap
        summary = reader.get_summary()
        msgs = defaultdict(list)
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            json.loads(schema.data)
            msgs[channel.topic].append((schema.name, message.log_time, message.publish_time, json.loads(message.data)))
        fh.seek(0)
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a.data for a in reader.iter_attachments()}
    return summary, msgs, meta, attachments


def test_channels_schemas_frame_and_clock(sample_run: RunResult) -> None:
    s = sample_run.session
    _summary, msgs, meta, attachments = _read(s.file("fipp.mcap"))
    info = s.info
    frame = info.fixed_frame
    t0, t1 = info.time.start_s, info.time.end_s
    want = {"/fipp/flow": "foxglove.Grid", "/fipp/flow_mean": "foxglove.Grid", "/fipp/obstacles": "foxglove.Grid",
            "/fipp/flow_arrows": "foxglove.SceneUpdate", "/fipp/tracked_paths": "foxglove.SceneUpdate",
            "/fipp/predicted_paths": "foxglove.SceneUpdate", "/fipp/people": "foxglove.SceneUpdate",
            "/fipp/plan": "foxglove.SceneUpdate"}
    assert {t: m[0][0] for t, m in msgs.items()} == want
    for topic, items in msgs.items():
        for _, log_time, pub_time, d in items:
            assert log_time == pub_time
            assert int(t0 * 1e9) - 1000 <= log_time <= int(t1 * 1e9) + 1000, topic
            frames = [d["frame_id"]] if "frame_id" in d else [e["frame_id"] for e in d["entities"]]
            assert set(frames) <= {frame}, topic
            if "timestamp" in d:
                assert d["timestamp"]["sec"] * 10**9 + d["timestamp"]["nsec"] == log_time
    assert meta["fipp"]["fixed_frame"] == frame
    doc = json.loads(s.file("metrics.json").read_text())
    assert json.loads(attachments["metrics.json"])["metrics"] == doc["metrics"]


def test_flow_grids_decode_to_the_field(sample_run: RunResult) -> None:
    s = sample_run.session
    field = FlowField.load(s.file("flow.npz"))
    _, msgs, _, _ = _read(s.file("fipp.mcap"))
    grids = msgs["/fipp/flow"]
    assert len(grids) == len(field.times)
    assert [m[1] for m in grids] == [int(round(t * 1e9)) for t in field.times]
    g = field.grid
    for k in (0, len(grids) // 2, len(grids) - 1):
        d = grids[k][3]
        assert d["column_count"] == g.nx and d["cell_size"] == {"x": g.resolution, "y": g.resolution}
        assert (d["pose"]["position"]["x"], d["pose"]["position"]["y"]) == (g.x0, g.y0)
        assert [f["name"] for f in d["fields"]] == ["speed", "u", "v"] and {f["type"] for f in d["fields"]} == {7}
        raw = base64.b64decode(d["data"])
        assert len(raw) == d["row_stride"] * g.ny and d["row_stride"] == d["cell_stride"] * g.nx
        a = np.frombuffer(raw, "<f4").reshape(g.ny, g.nx, 3)
        known = field.known[k]
        assert np.array_equal(np.isfinite(a[..., 0]), known)
        np.testing.assert_allclose(a[..., 1][known], field.u[k][known], rtol=1e-6)
        np.testing.assert_allclose(a[..., 0][known], np.hypot(field.u[k], field.v[k])[known], rtol=1e-5)
    arrows = msgs["/fipp/flow_arrows"]
    assert len(arrows) == len(field.times)
    assert any(e["arrows"] for m in arrows for e in m[3]["entities"])


def test_paths_people_and_plan(sample_run: RunResult) -> None:
    s = sample_run.session
    _, msgs, _, _ = _read(s.file("fipp.mcap"))
    tracked = msgs["/fipp/tracked_paths"][0][3]["entities"]
    predicted = msgs["/fipp/predicted_paths"][0][3]["entities"]
    n_validated = s.info.summary("validate")["tracks"]
    assert len(tracked) == len(predicted) == n_validated
    assert all(len(e["lines"][0]["points"]) >= 2 for e in tracked)
    people = msgs["/fipp/people"]
    assert len(people) >= 100 and any(len(m[3]["entities"][0]["spheres"]) > 10 for m in people)
    plan_doc = json.loads(s.file("plan_compare.json").read_text())
    ents = {e["id"]: e for e in msgs["/fipp/plan"][0][3]["entities"]}
    for name, xy in plan_doc["paths"].items():
        pts = [(p["x"], p["y"]) for p in ents[f"plan/{name}"]["lines"][0]["points"]]
        np.testing.assert_allclose(pts, xy)
    spheres = ents["plan/query"]["spheres"]
    assert [spheres[0]["pose"]["position"]["x"], spheres[0]["pose"]["position"]["y"]] == plan_doc["query"]["start"]
    assert Counter(m[0] for m in msgs["/fipp/plan"]) == Counter({"foxglove.SceneUpdate": 1})


def test_messages_follow_their_schemas(sample_run: RunResult) -> None:
    jsonschema = __import__("pytest").importorskip("jsonschema")
    with open(sample_run.session.file("fipp.mcap"), "rb") as fh:
        reader = make_reader(fh)
        seen: Counter = Counter()
        for schema, channel, message in reader.iter_messages():
            seen[channel.topic] += 1
            if seen[channel.topic] > 3:
                continue
            doc = json.loads(message.data)
            jsonschema.validate(doc, json.loads(schema.data))
            if schema.name == "foxglove.SceneUpdate":
                for e in doc["entities"]:
                    assert {"arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"} <= set(
                        e
                    )
                    assert e["lifetime"] == {"sec": 0, "nsec": 0}
    assert len(seen) == 8


def test_predicted_paths_are_the_validate_stages_and_equal_a_fresh_reconstruction(sample_run: RunResult) -> None:
    """The report takes the run's reconstruction paths from its validate stage instead of integrating
    them again; the recording's visibility does not change them, so both give the same lines."""
    from fipp_cli.report.foxglove import reconstruction_paths
    from fipp_cli.report.metrics import collect

    from .conftest import fast_config

    s = sample_run.session
    cfg = fast_config()
    fresh = reconstruction_paths(collect(s, cfg, FlowField.load(s.file("flow.npz")), "test"), cfg)
    _, msgs, _, _ = _read(s.file("fipp.mcap"))
    lines = {e["id"]: e["lines"][0]["points"] for e in msgs["/fipp/predicted_paths"][0][3]["entities"]}
    assert len(lines) == len(fresh.ids) > 5
    for tid, p in zip(fresh.ids, fresh.predicted, strict=True):
        pts = np.array([(q["x"], q["y"]) for q in lines[f"predicted/{int(tid)}"]])
        np.testing.assert_allclose(pts, p[np.isfinite(p).all(axis=1)], rtol=0, atol=1e-9)


def test_message_json_gives_json_dumps_values_and_refuses_nan() -> None:
    from fipp_cli.flow.grid import Grid
    from fipp_cli.report.foxglove import grid_message, message_json

    rng = np.random.default_rng(0)
    g = Grid(-3.5, 2.25, 0.15, 80, 60)
    u = rng.normal(size=(60, 80)).astype(np.float32)
    grid = grid_message(g, 123_456_789, "map", {"u": u, "v": -u})
    assert len(grid["data"]) > 4096
    # a grid's base64 and ordinary numbers: json.dumps's very bytes
    for msg in (grid, {"a": [1.5, "x/y"], "data": "short"}, {"entities": [], "deletions": []}):
        assert message_json(msg) == json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
    # exponents, escapes, text that is not ASCII, a null: the same values (1e-05 is written 0.00001)
    other = {"x": [1e-05, 2.5e-17, 1.0e21, -0.0, 0.1 + 0.2, 2**63 - 1], "t": "a \"quoted\" \\ path\n",
             "frame_id": "Bahnhofshalle Zürich", "v": [None, 1]}
    back = json.loads(message_json(other))
    assert back == other and str(back["x"][3]) == "-0.0"
    letters = {"data": "QUJDnullRA==", "x": [1.0]}  # "null" inside a string is no null: orjson's bytes
    assert message_json(letters) == json.dumps(letters, separators=(",", ":")).encode()
    for nan in ({"x": float("nan")}, {"x": [float("nan")]}, {"x": [1.0, float("nan")]}):
        with pytest.raises(ValueError, match="not JSON compliant"):  # refused, not written as null
            message_json(nan)
    with pytest.raises(ValueError, match="not JSON compliant"):  # a NaN is refused, not written as null
        message_json({"x": float("nan")})
