"""``fipp.mcap``: the results as Foxglove channels, to open beside (or over) the original recording.

Written with the plain ``mcap`` writer, JSON-encoded messages with their jsonschema schemas
(``foxglove.Grid`` and ``foxglove.SceneUpdate``), so the mcap library alone (and
``json``) reads it back. Every message is in the session's fixed frame and stamped on the
recording's clock (log time = publish time = the stamp), zstd-compressed chunks. MCAP times are
unsigned: a session with times before 0 (a table relative to an event, or before 1970) is shifted
by whole seconds so that its earliest is not negative, and the metadata's ``time_offset_s`` says
by how much (0 otherwise).

| topic | schema | what | when |
|---|---|---|---|
| ``/fipp/flow`` | foxglove.Grid | fields ``speed``, ``u``, ``v`` (float32 m/s, NaN where unknown) | every flow frame |
| ``/fipp/flow_mean`` | foxglove.Grid | the time-averaged field, same fields | once, at the first frame |
| ``/fipp/flow_arrows`` | foxglove.SceneUpdate | flow arrows (length = speed x 1 s), decimated | every flow frame |
| ``/fipp/obstacles`` | foxglove.Grid | field ``obstacle`` (uint8 1/0), static obstacles of visibility.npz | once |
| ``/fipp/tracked_paths`` | foxglove.SceneUpdate | one line per validated track, as tracked | once, at the start |
| ``/fipp/predicted_paths`` | foxglove.SceneUpdate | the same tracks moved through the field (reconstruction) | once, at the start |
| ``/fipp/people`` | foxglove.SceneUpdate | tracked (blue) and predicted (red) positions | every track stamp (at most 10 Hz) |
| ``/fipp/plan`` | foxglove.SceneUpdate | planned path and every baseline, start, goal, labels | once, at the start |

Metadata record ``fipp``: version, session, fixed frame, flow model, plan frame time, time offset.
Attachment ``metrics.json``: the report's numbers.

The schemas below are hand-written subsets of Foxglove's; tests/report/test_foxglove_schemas.py
checks them and every message against Foxglove's published ones. Not the Foxglove SDK: its typed
messages are protobuf (not readable with mcap + json) for a 2x faster, 25 % smaller write; see
docs/report.md (benchmarks/bench_foxglove.py).
"""

from __future__ import annotations

import base64
import json
from collections.abc import Callable, Iterator
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer

from .. import __version__, layout
from ..config import FippConfig
from ..errors import FippError
from ..flow.field import FlowField
from ..flow.grid import Grid
from ..session import atomic_path
from .metrics import ReportData

MCAP_FILE = layout.MCAP
PROFILE = ""  # not a ROS profile: foxglove JSON schemas
MAX_PEOPLE_RATE_HZ = 10.0

# ------------------------------------------------------------------------------- schemas
_NUM = {"type": "number"}
_VEC3 = {"type": "object", "title": "foxglove.Vector3", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}
_QUAT = {"type": "object", "title": "foxglove.Quaternion", "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}}
_POSE = {"type": "object", "title": "foxglove.Pose", "properties": {"position": _VEC3, "orientation": _QUAT}}
_TIME = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}
_DURATION = {
    "type": "object",
    "title": "duration",
    "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
}
_COLOR = {"type": "object", "title": "foxglove.Color", "properties": {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM}}
_NUMERIC_TYPE = {
    "title": "foxglove.NumericType",
    "oneOf": [
        {"title": t, "const": i}
        for i, t in enumerate(["UNKNOWN", "UINT8", "INT8", "UINT16", "INT16", "UINT32", "INT32", "FLOAT32", "FLOAT64"])
    ],
}
GRID_SCHEMA: dict[str, Any] = {
    "title": "foxglove.Grid",
    "description": "A 2D grid of data",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "pose": _POSE,
        "column_count": {"type": "integer", "minimum": 0},
        "cell_size": {"type": "object", "title": "foxglove.Vector2", "properties": {"x": _NUM, "y": _NUM}},
        "row_stride": {"type": "integer", "minimum": 0},
        "cell_stride": {"type": "integer", "minimum": 0},
        "fields": {
            "type": "array",
            "items": {
                "type": "object",
                "title": "foxglove.PackedElementField",
                "properties": {
                    "name": {"type": "string"},
                    "offset": {"type": "integer", "minimum": 0},
                    "type": _NUMERIC_TYPE,
                },
            },
        },
        "data": {"type": "string", "contentEncoding": "base64"},
    },
}
_ARROW = {
    "type": "object",
    "title": "foxglove.ArrowPrimitive",
    "properties": {
        "pose": _POSE,
        "shaft_length": _NUM,
        "shaft_diameter": _NUM,
        "head_length": _NUM,
        "head_diameter": _NUM,
        "color": _COLOR,
    },
}
_SPHERE = {
    "type": "object",
    "title": "foxglove.SpherePrimitive",
    "properties": {"pose": _POSE, "size": _VEC3, "color": _COLOR},
}
_LINE = {
    "type": "object",
    "title": "foxglove.LinePrimitive",
    "properties": {
        "type": {
            "title": "foxglove.LineType",
            "oneOf": [
                {"title": "LINE_STRIP", "const": 0},
                {"title": "LINE_LOOP", "const": 1},
                {"title": "LINE_LIST", "const": 2},
            ],
        },
        "pose": _POSE,
        "thickness": _NUM,
        "scale_invariant": {"type": "boolean"},
        "points": {
            "type": "array",
            "items": {"type": "object", "title": "foxglove.Point3", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}},
        },
        "color": _COLOR,
        "colors": {"type": "array", "items": _COLOR},
        "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}},
    },
}
_TEXT = {
    "type": "object",
    "title": "foxglove.TextPrimitive",
    "properties": {
        "pose": _POSE,
        "billboard": {"type": "boolean"},
        "font_size": _NUM,
        "scale_invariant": {"type": "boolean"},
        "color": _COLOR,
        "text": {"type": "string"},
    },
}
_ENTITY = {
    "type": "object",
    "title": "foxglove.SceneEntity",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _DURATION,
        "frame_locked": {"type": "boolean"},
        "metadata": {
            "type": "array",
            "items": {
                "type": "object",
                "title": "foxglove.KeyValuePair",
                "properties": {"key": {"type": "string"}, "value": {"type": "string"}},
            },
        },
        "arrows": {"type": "array", "items": _ARROW},
        "cubes": {"type": "array", "items": {"type": "object"}},
        "spheres": {"type": "array", "items": _SPHERE},
        "cylinders": {"type": "array", "items": {"type": "object"}},
        "lines": {"type": "array", "items": _LINE},
        "triangles": {"type": "array", "items": {"type": "object"}},
        "texts": {"type": "array", "items": _TEXT},
        "models": {"type": "array", "items": {"type": "object"}},
    },
}
SCENE_UPDATE_SCHEMA: dict[str, Any] = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": {
            "type": "array",
            "items": {
                "type": "object",
                "title": "foxglove.SceneEntityDeletion",
                "properties": {
                    "timestamp": _TIME,
                    "type": {
                        "title": "foxglove.SceneEntityDeletionType",
                        "oneOf": [{"title": "MATCHING_ID", "const": 0}, {"title": "ALL", "const": 1}],
                    },
                    "id": {"type": "string"},
                },
            },
        },
        "entities": {"type": "array", "items": _ENTITY},
    },
}
FLOAT32, UINT8 = 7, 1

BLUE = {"r": 0.12, "g": 0.47, "b": 0.71, "a": 1.0}
RED = {"r": 0.84, "g": 0.15, "b": 0.16, "a": 1.0}
PLAN_COLORS = {
    "astar": {"r": 0.84, "g": 0.15, "b": 0.16, "a": 1.0},
    "lao": {"r": 0.58, "g": 0.4, "b": 0.74, "a": 1.0},
    "shortest": {"r": 0.1, "g": 0.1, "b": 0.1, "a": 1.0},
    "rollout": {"r": 1.0, "g": 0.5, "b": 0.05, "a": 1.0},
}
_IDENTITY = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


# ------------------------------------------------------------------------------- messages
def _ns(t: float) -> int:
    return int(round(float(t) * 1e9))


def clock_offset_ns(earliest_ns: int) -> int:
    """Whole seconds (in ns) to add to every time so that the earliest is not negative: MCAP log
    times are unsigned, and a table with times relative to an event (or before 1970) has negative
    ones. 0 for any recording after 1970; the offset is stated in the file's metadata."""
    return 0 if earliest_ns >= 0 else -(earliest_ns // 1_000_000_000) * 1_000_000_000


def _earliest_ns(data: ReportData) -> int:
    """The earliest time any message of the file carries (ns, the recording's clock)."""
    times = [_ns(data.start_s)]
    if data.field is not None and len(data.field.times):
        times.append(_ns(data.field.times[0]))
    if data.tracks is not None and len(data.tracks):
        times.append(_ns(data.tracks["t"].min()))
    return min(times)


def _stamp(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw: float = 0.0) -> dict[str, Any]:
    return {
        "position": {"x": float(x), "y": float(y), "z": float(z)},
        "orientation": {"x": 0.0, "y": 0.0, "z": float(np.sin(yaw / 2)), "w": float(np.cos(yaw / 2))},
    }


def _flow_frame_message(field: FlowField, k: int, ns: int, frame_id: str) -> dict[str, Any]:
    """foxglove.Grid of flow frame ``k``."""
    return grid_message(field.grid, ns, frame_id, _flow_fields(field.u[k], field.v[k], field.known[k]))


def grid_message(grid: Grid, ns: int, frame_id: str, fields: dict[str, np.ndarray]) -> dict[str, Any]:
    """A foxglove.Grid of ``fields`` ((ny, nx) arrays, all float32 or all uint8), row-major from (x0, y0)."""
    arrays = list(fields.values())
    dtype = np.uint8 if arrays[0].dtype == np.uint8 else np.dtype("<f4")
    size = np.dtype(dtype).itemsize
    packed = np.stack([np.asarray(a, dtype=dtype) for a in arrays], axis=-1)  # (ny, nx, F)
    kind = UINT8 if dtype == np.uint8 else FLOAT32
    return {
        "timestamp": _stamp(ns),
        "frame_id": frame_id,
        "pose": {"position": {"x": grid.x0, "y": grid.y0, "z": 0.0}, "orientation": dict(_IDENTITY)},
        "column_count": grid.nx,
        "cell_size": {"x": grid.resolution, "y": grid.resolution},
        "row_stride": grid.nx * size * len(arrays),
        "cell_stride": size * len(arrays),
        "fields": [{"name": n, "offset": i * size, "type": kind} for i, n in enumerate(fields)],
        "data": base64.b64encode(np.ascontiguousarray(packed).tobytes()).decode("ascii"),
    }


def _flow_fields(u: np.ndarray, v: np.ndarray, known: np.ndarray) -> dict[str, np.ndarray]:
    nan = np.float32(np.nan)
    return {
        "speed": np.where(known, np.hypot(u, v), nan).astype(np.float32),
        "u": np.where(known, u, nan).astype(np.float32),
        "v": np.where(known, v, nan).astype(np.float32),
    }


_PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")


def _entity(ns: int, frame_id: str, eid: str, **prims: Any) -> dict[str, Any]:
    """A foxglove.SceneEntity with every primitive list present (empty unless given); lifetime 0
    (until replaced by the next message with the same id)."""
    unknown = set(prims) - set(_PRIMITIVES) - {"metadata"}
    if unknown:
        raise ValueError(f"not a SceneEntity field: {', '.join(sorted(unknown))}")
    return {
        "timestamp": _stamp(ns),
        "frame_id": frame_id,
        "id": eid,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": prims.get("metadata", []),
        **{k: prims.get(k, []) for k in _PRIMITIVES},
    }


def arrows_message(field: FlowField, k: int, ns: int, frame_id: str, cfg: FippConfig) -> dict[str, Any]:
    """SceneUpdate with one arrow per decimated known cell of frame ``k`` (length = speed x 1 s)."""
    g = field.grid
    step = max(1, int(np.ceil(max(g.nx, g.ny) / cfg.report.mcap_arrows_per_axis)))
    sl = (slice(step // 2, None, step), slice(step // 2, None, step))
    xs, ys = g.mesh()
    u, v, kn = field.u[k][sl], field.v[k][sl], field.known[k][sl]
    sp = np.hypot(u, v)
    ok = kn & (sp >= cfg.report.mcap_min_arrow_speed_mps)
    d = min(0.08, g.resolution * step * 0.25)
    half = np.arctan2(v[ok], u[ok]).astype(np.float64) / 2  # the heading's half angle, all arrows at once
    arrows = [
        {
            "pose": {"position": {"x": x, "y": y, "z": 0.05}, "orientation": {"x": 0.0, "y": 0.0, "z": qz, "w": qw}},
            "shaft_length": 0.7 * length,
            "shaft_diameter": d,
            "head_length": 0.3 * length,
            "head_diameter": 2.5 * d,
            "color": {"r": 0.1, "g": 0.3, "b": 0.9, "a": 0.9},
        }
        for x, y, length, qz, qw in zip(xs[sl][ok].tolist(), ys[sl][ok].tolist(), sp[ok].astype(np.float64).tolist(),
                                        np.sin(half).tolist(), np.cos(half).tolist(), strict=True)
    ]
    return {"deletions": [], "entities": [_entity(ns, frame_id, "flow_arrows", arrows=arrows)]}


def _line(points: np.ndarray, color: dict[str, float], thickness: float, z: float = 0.1) -> dict[str, Any]:
    return {
        "type": 0,
        "pose": _pose(),
        "thickness": thickness,
        "scale_invariant": False,
        "points": [{"x": float(x), "y": float(y), "z": z} for x, y in points],
        "color": color,
        "colors": [],
        "indices": [],
    }


def _sphere(x: float, y: float, z: float, size: float, color: dict[str, float]) -> dict[str, Any]:
    return {"pose": _pose(x, y, z), "size": {"x": size, "y": size, "z": size}, "color": color}


def _text(x: float, y: float, text: str, color: dict[str, float]) -> dict[str, Any]:
    return {
        "pose": _pose(x, y, 0.6),
        "billboard": True,
        "font_size": 14.0,
        "scale_invariant": True,
        "color": color,
        "text": text,
    }


def paths_message(
    ids: np.ndarray, paths: np.ndarray, ns: int, frame_id: str, prefix: str, color: dict[str, float]
) -> dict[str, Any]:
    """SceneUpdate with one line entity per path ((n, K, 2), NaN where absent)."""
    ents = []
    for tid, p in zip(ids, paths, strict=False):
        pts = p[np.isfinite(p).all(axis=1)]
        if len(pts) >= 2:
            ents.append(
                _entity(
                    ns,
                    frame_id,
                    f"{prefix}/{int(tid)}",
                    lines=[_line(pts, color, 0.05)],
                    metadata=[{"key": "track_id", "value": str(int(tid))}],
                )
            )
    return {"deletions": [], "entities": ents}


def plan_message(plans: dict[str, Any], ns: int, frame_id: str) -> dict[str, Any]:
    """SceneUpdate: one entity per planner (its path and a label), and the start and goal."""
    ents = []
    summaries = {p["planner"]: p for p in plans.get("plans") or []}
    for name, xy in (plans.get("paths") or {}).items():
        pts = np.asarray(xy, dtype=float)
        if len(pts) < 2:
            continue
        color = PLAN_COLORS.get(name, {"r": 0.17, "g": 0.63, "b": 0.17, "a": 1.0})
        s = summaries.get(name, {})
        label = f"{name}: {s.get('length_m', float('nan')):.1f} m, flow cost {s.get('flow_cost', float('nan')):.1f}"
        mid = pts[len(pts) // 2]
        ents.append(
            _entity(
                ns,
                frame_id,
                f"plan/{name}",
                lines=[_line(pts, color, 0.08, 0.15)],
                texts=[_text(mid[0], mid[1], label, color)],
                metadata=[{"key": k, "value": str(s[k])} for k in sorted(s) if k != "planner"],
            )
        )
    q = plans.get("query") or {}
    if q.get("start") and q.get("goal"):
        ents.append(
            _entity(
                ns,
                frame_id,
                "plan/query",
                spheres=[
                    _sphere(q["start"][0], q["start"][1], 0.3, 0.5, {"r": 0.84, "g": 0.15, "b": 0.16, "a": 1.0}),
                    _sphere(q["goal"][0], q["goal"][1], 0.3, 0.5, {"r": 0.17, "g": 0.63, "b": 0.17, "a": 1.0}),
                ],
                texts=[
                    _text(q["start"][0], q["start"][1], "start", RED),
                    _text(q["goal"][0], q["goal"][1], "goal", {"r": 0.17, "g": 0.63, "b": 0.17, "a": 1}),
                ],
            )
        )
    return {"deletions": [], "entities": ents}


def people_message(tracked: np.ndarray, predicted: np.ndarray | None, ns: int, frame_id: str) -> dict[str, Any]:
    """SceneUpdate: tracked positions (blue) and, when given, predicted ones (red) at one stamp."""
    ents = [_entity(ns, frame_id, "people/tracked", spheres=[_sphere(x, y, 0.9, 0.45, BLUE) for x, y in tracked])]
    if predicted is not None:
        ents.append(
            _entity(
                ns,
                frame_id,
                "people/predicted",
                spheres=[_sphere(x, y, 0.9, 0.35, {**RED, "a": 0.8}) for x, y in predicted],
            )
        )
    return {"deletions": [], "entities": ents}


# ------------------------------------------------------------------------------- writer
Item = tuple[int, int, str, Callable[[], dict[str, Any]]]


def _items(data: ReportData, cfg: FippConfig, paths: Any, offset_ns: int = 0) -> Iterator[Item]:
    """(log time ns, tie-break, topic, message builder) of every message; times are the recording's
    plus ``offset_ns`` (see :func:`clock_offset_ns`)."""
    frame_id = data.info.fixed_frame or "map"
    t_start = _ns(data.start_s) + offset_ns
    f = data.field
    if f is not None and len(f.times):
        t_start = min(t_start, _ns(f.times[0]) + offset_ns)
        for k, t in enumerate(f.times):
            ns = _ns(t) + offset_ns
            yield (
                ns,
                0,
                "/fipp/flow",
                partial(_flow_frame_message, f, k, ns, frame_id),
            )
            yield ns, 1, "/fipp/flow_arrows", partial(arrows_message, f, k, ns, frame_id, cfg)
        u, v, ever = f.mean()
        yield t_start, 0, "/fipp/flow_mean", partial(grid_message, f.grid, t_start, frame_id, _flow_fields(u, v, ever))
    vis = data.session.read_visibility()
    if vis is not None:
        vg = vis.grid
        obst = vis.obstacles.astype(np.uint8)
        yield t_start, 0, "/fipp/obstacles", lambda: grid_message(vg, t_start, frame_id, {"obstacle": obst})
    if paths is not None:
        yield (
            t_start,
            2,
            "/fipp/tracked_paths",
            lambda: paths_message(paths.ids, paths.tracked, t_start, frame_id, "tracked", BLUE),
        )
        yield (
            t_start,
            2,
            "/fipp/predicted_paths",
            lambda: paths_message(paths.ids, paths.predicted, t_start, frame_id, "predicted", RED),
        )
    if data.plans:
        yield t_start, 3, "/fipp/plan", partial(plan_message, data.plans, t_start, frame_id)
    if data.tracks is not None and len(data.tracks):
        yield from _people_items(data, paths, frame_id, offset_ns)


def _people_items(data: ReportData, paths: Any, frame_id: str, offset_ns: int = 0) -> Iterator[Item]:
    tb = data.tracks
    assert tb is not None
    times = np.unique(tb["t"].to_numpy())
    keep, last = [], -np.inf
    for t in times:  # thin to at most MAX_PEOPLE_RATE_HZ
        if t - last >= 1.0 / MAX_PEOPLE_RATE_HZ - 1e-6:
            keep.append(t)
            last = t
    t_col = tb["t"].to_numpy()
    xy = tb[["x", "y"]].to_numpy()
    order = np.argsort(t_col, kind="stable")
    ts = t_col[order]
    for t in keep:
        a, b = np.searchsorted(ts, t, "left"), np.searchsorted(ts, t, "right")
        tracked = xy[order[a:b]]
        pred = None
        if paths is not None:
            k = int(np.searchsorted(paths.times, t))
            if k < len(paths.times) and paths.times[k] == t:
                p = paths.predicted[:, k]
                pred = p[np.isfinite(p).all(axis=1)]
        ns = _ns(t) + offset_ns
        yield (
            ns,
            4,
            "/fipp/people",
            partial(people_message, tracked, pred, ns, frame_id),
        )


def reconstruction_paths(data: ReportData, cfg: FippConfig) -> Any:
    """Tracked and reconstructed paths of the validated tracks (the in-sample protocol, fast),
    with the validate settings the session's validation recorded (else ``cfg``'s)."""
    from ..config import config_from_dict
    from ..tracks import Tracks
    from ..validate import run_validation

    if data.field is None or data.tracks is None or not len(data.field.times) or not len(data.tracks):
        return None
    recorded = ((data.validate or {}).get("config") or {}).get("validate")
    vcfg = cfg.validate
    if recorded:
        try:
            vcfg = config_from_dict({"validate": recorded}, cfg).validate
        except FippError:  # settings of another fipp version: use the current ones
            vcfg = cfg.validate
    tracks = Tracks(data.tracks, data.info.fixed_frame, "message")
    try:
        res = run_validation(tracks, data.field, vcfg, None, ("reconstruction",), source=str(data.session.path))
    except FippError:  # no track long enough to reconstruct: the MCAP simply has no paths
        return None
    return res.paths


def message_json(msg: dict[str, Any]) -> bytes:
    """``msg`` as compact JSON bytes, by orjson: 9x faster than ``json.dumps`` on the arrows of a
    10-minute field, where the encoder was half of fipp.mcap's time. The same values as
    ``json.dumps(msg, separators=(",", ":"))`` (a grid's base64 the same bytes; tested). orjson
    writes a NaN as null: a message holding a null is encoded again by ``json``, which refuses a
    NaN (fipp's messages hold neither)."""
    out: bytes = orjson.dumps(msg)
    if any(null in out for null in _NULLS):
        return json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
    return out


#: a null as a JSON value (after a key, first in or later in an array); a bare "null" may be letters of base64
_NULLS = (b":null", b"[null", b",null")


def write_mcap(
    data: ReportData, cfg: FippConfig, dest: str | Path, metrics_doc: dict[str, Any] | None = None, paths: Any = None
) -> Path:
    """Write ``fipp.mcap`` (see the module docstring) atomically; return its path."""
    dest = Path(dest)
    offset_ns = clock_offset_ns(_earliest_ns(data))
    items = sorted(_items(data, cfg, paths, offset_ns), key=lambda it: (it[0], it[1], it[2]))
    with atomic_path(dest) as tmp, open(tmp, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD, enable_crcs=True, enable_data_crcs=True)
        w.start(profile=PROFILE, library=f"fipp {__version__}")
        schemas = {
            "foxglove.Grid": w.register_schema("foxglove.Grid", "jsonschema", json.dumps(GRID_SCHEMA).encode()),
            "foxglove.SceneUpdate": w.register_schema(
                "foxglove.SceneUpdate", "jsonschema", json.dumps(SCENE_UPDATE_SCHEMA).encode()
            ),
        }
        kinds = {"/fipp/flow": "foxglove.Grid", "/fipp/flow_mean": "foxglove.Grid", "/fipp/obstacles": "foxglove.Grid"}
        channels: dict[str, int] = {}
        seq: dict[str, int] = {}
        for ns, _, topic, build in items:
            if topic not in channels:
                channels[topic] = w.register_channel(topic, "json", schemas[kinds.get(topic, "foxglove.SceneUpdate")])
                seq[topic] = 0
            payload = message_json(build())
            w.add_message(channels[topic], log_time=ns, data=payload, publish_time=ns, sequence=seq[topic])
            seq[topic] += 1
        plan_t = ((data.plans or {}).get("query") or {}).get("time_s")
        w.add_metadata(
            "fipp",
            {
                "fipp_version": __version__,
                "session": str(data.session.path),
                "recording": data.name,
                "fixed_frame": data.info.fixed_frame or "map",
                "flow_model": data.field.model if data.field else "",
                "plan_frame_time_s": "" if plan_t is None else f"{float(plan_t):.6f}",
                # every log time, publish time and stamp is the recording's time plus this (MCAP times are unsigned)
                "time_offset_s": f"{offset_ns // 1_000_000_000}",
            },
        )
        if metrics_doc is not None:
            t0 = items[0][0] if items else 0
            w.add_attachment(
                create_time=t0,
                log_time=t0,
                name=layout.METRICS,
                media_type="application/json",
                data=json.dumps(metrics_doc, indent=1, allow_nan=False).encode(),
            )
        w.finish()  # type: ignore[no-untyped-call]  # mcap's Writer.finish has no annotations
    return dest
