"""fipp.mcap written three ways, on the same sessions and the same content (issue 21 item 4):

- ``today``: ``fipp_cli.report.foxglove.write_mcap`` (the ``mcap`` library's Python writer,
  JSON messages, hand-written ``jsonschema`` schemas);
- ``sdk-json``: the Foxglove SDK's writer (``foxglove.open_mcap``, Rust) with generic JSON channels
  carrying today's schemas and messages (what the SDK offers for JSON: no typed JSON schemas);
- ``sdk-typed``: the SDK's typed channels and messages (``foxglove.messages`` / ``foxglove.channels``,
  protobuf-encoded, the SDK's own schemas), built by the same builders with their leaves swapped
  for the SDK's classes (``_sdk_builders``).

The writer alone is timed (the session's report data and reconstruction paths are read once
before), ``--repeats`` times each, interleaved, median wall clock; ratios are to ``today`` in the
same run. Needs ``pip install foxglove-sdk`` (fipp does not depend on it).
Sessions: folders made by ``fipp run`` (e.g. ``fipp run sample_data/single_flow.bag -o /tmp/f/demo``).
Last line: one JSON object, session -> variant -> {write_s, mb, ratio}.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import fipp_cli.report.foxglove as fx
from fipp_cli import __version__, layout
from fipp_cli.config import FippConfig
from fipp_cli.report.metrics import collect, metrics_document, recorded_config
from fipp_cli.session import Session


def _sdk() -> Any:
    import foxglove

    return foxglove


# ------------------------------------------------------------------------ sdk-typed builders
def _sdk_builders() -> dict[str, Callable[..., Any]]:
    """The leaf builders of fipp_cli.report.foxglove rewritten with the SDK's message classes
    (the functions that a switch to the SDK would have; the branch builders above them stay)."""
    from foxglove import messages as m
    from foxglove.messages import Duration, Timestamp

    def color(c: dict[str, float]) -> Any:
        return m.Color(**c)

    def stamp(ns: int) -> Any:
        return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)

    def pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw: float = 0.0) -> Any:
        return m.Pose(
            position=m.Vector3(x=float(x), y=float(y), z=float(z)),
            orientation=m.Quaternion(x=0.0, y=0.0, z=float(np.sin(yaw / 2)), w=float(np.cos(yaw / 2))),
        )

    def entity(ns: int, frame_id: str, eid: str, **prims: Any) -> Any:
        meta = [m.KeyValuePair(key=kv["key"], value=kv["value"]) for kv in prims.pop("metadata", [])]
        return m.SceneEntity(
            timestamp=stamp(ns), frame_id=frame_id, id=eid, lifetime=Duration(0, 0), metadata=meta, **prims
        )

    def line(points: np.ndarray, c: dict[str, float], thickness: float, z: float = 0.1) -> Any:
        return m.LinePrimitive(
            type=m.LinePrimitiveLineType.LineStrip,
            pose=pose(),
            thickness=thickness,
            points=[m.Point3(x=float(x), y=float(y), z=z) for x, y in points],
            color=color(c),
        )

    def sphere(x: float, y: float, z: float, size: float, c: dict[str, float]) -> Any:
        return m.SpherePrimitive(pose=pose(x, y, z), size=m.Vector3(x=size, y=size, z=size), color=color(c))

    def text(x: float, y: float, s: str, c: dict[str, float]) -> Any:
        return m.TextPrimitive(
            pose=pose(x, y, 0.6), billboard=True, font_size=14.0, scale_invariant=True, color=color(c), text=s
        )

    def grid(g: Any, ns: int, frame_id: str, fields: dict[str, np.ndarray]) -> Any:
        arrays = list(fields.values())
        u8 = arrays[0].dtype == np.uint8
        dtype = np.uint8 if u8 else np.dtype("<f4")
        size = np.dtype(dtype).itemsize
        kind = m.PackedElementFieldNumericType.Uint8 if u8 else m.PackedElementFieldNumericType.Float32
        packed = np.stack([np.asarray(a, dtype=dtype) for a in arrays], axis=-1)
        return m.Grid(
            timestamp=stamp(ns),
            frame_id=frame_id,
            pose=m.Pose(position=m.Vector3(x=g.x0, y=g.y0, z=0.0), orientation=m.Quaternion(x=0, y=0, z=0, w=1)),
            column_count=g.nx,
            cell_size=m.Vector2(x=g.resolution, y=g.resolution),
            row_stride=g.nx * size * len(arrays),
            cell_stride=size * len(arrays),
            fields=[m.PackedElementField(name=n, offset=i * size, type=kind) for i, n in enumerate(fields)],
            data=np.ascontiguousarray(packed).tobytes(),
        )

    def arrows(field: Any, k: int, ns: int, frame_id: str, cfg: FippConfig) -> Any:
        g = field.grid
        step = max(1, int(np.ceil(max(g.nx, g.ny) / cfg.report.mcap_arrows_per_axis)))
        sl = (slice(step // 2, None, step), slice(step // 2, None, step))
        xs, ys = g.mesh()
        u, v, kn = field.u[k][sl], field.v[k][sl], field.known[k][sl]
        sp = np.hypot(u, v)
        ok = kn & (sp >= cfg.report.mcap_min_arrow_speed_mps)
        d = min(0.08, g.resolution * step * 0.25)
        blue = m.Color(r=0.1, g=0.3, b=0.9, a=0.9)
        arr = [
            m.ArrowPrimitive(pose=pose(x, y, 0.05, float(np.arctan2(vv, uu))), shaft_length=0.7 * float(s),
                             shaft_diameter=d, head_length=0.3 * float(s), head_diameter=2.5 * d, color=blue)
            for x, y, uu, vv, s in zip(xs[sl][ok], ys[sl][ok], u[ok], v[ok], sp[ok], strict=False)
        ]
        return {"deletions": [], "entities": [entity(ns, frame_id, "flow_arrows", arrows=arr)]}

    return {"_stamp": stamp, "_pose": pose, "_entity": entity, "_line": line, "_sphere": sphere, "_text": text,
            "grid_message": grid, "arrows_message": arrows}




@contextlib.contextmanager
def _patched(repl: dict[str, Callable[..., Any]]) -> Iterator[None]:
    old = {k: getattr(fx, k) for k in repl}
    for k, v in repl.items():
        setattr(fx, k, v)
    try:
        yield
    finally:
        for k, v in old.items():
            setattr(fx, k, v)


# ------------------------------------------------------------------------ SDK writers
def _sdk_write(data: Any, cfg: FippConfig, dest: Path, doc: dict[str, Any], paths: Any, typed: bool) -> None:
    """write_mcap's loop on the SDK's writer (one Context per file, so channels do not leak)."""
    foxglove = _sdk()
    from foxglove import channels as c
    from foxglove import messages as m
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    offset_ns = fx.clock_offset_ns(fx._earliest_ns(data))
    grids = {"/fipp/flow", "/fipp/flow_mean", "/fipp/obstacles"}
    ctx = foxglove.Context()
    opts = MCAPWriteOptions(compression=MCAPCompression.Zstd, profile="", compression_threads=0)
    with _patched(_sdk_builders() if typed else {}):
        items = sorted(fx._items(data, cfg, paths, offset_ns), key=lambda it: (it[0], it[1], it[2]))
        with foxglove.open_mcap(dest, allow_overwrite=True, context=ctx, writer_options=opts) as w:
            chans: dict[str, Any] = {}
            for ns, _, topic, build in items:
                if topic not in chans:
                    if typed:
                        chans[topic] = (c.GridChannel if topic in grids else c.SceneUpdateChannel)(topic, context=ctx)
                    else:
                        schema = fx.GRID_SCHEMA if topic in grids else fx.SCENE_UPDATE_SCHEMA
                        sch = foxglove.Schema(name=schema["title"], encoding="jsonschema",
                                              data=json.dumps(schema).encode())
                        chans[topic] = foxglove.Channel(topic, schema=sch, message_encoding="json", context=ctx)
                msg = build()
                if typed and topic not in grids:
                    msg = m.SceneUpdate(deletions=[], entities=msg["entities"])
                elif not typed:
                    msg = json.dumps(msg, separators=(",", ":"), allow_nan=False).encode()
                chans[topic].log(msg, log_time=ns)
            w.write_metadata("fipp", {"fipp_version": __version__, "session": str(data.session.path),
                                      "time_offset_s": f"{offset_ns // 1_000_000_000}"})
            t0 = items[0][0] if items else 0
            w.attach(log_time=t0, create_time=t0, name=layout.METRICS, media_type="application/json",
                     data=json.dumps(doc, indent=1, allow_nan=False).encode())


def _variants() -> dict[str, Callable[..., None]]:
    return {
        "today": lambda data, cfg, dest, doc, paths: fx.write_mcap(data, cfg, dest, doc, paths),
        "sdk-json": lambda data, cfg, dest, doc, paths: _sdk_write(data, cfg, dest, doc, paths, typed=False),
        "sdk-typed": lambda data, cfg, dest, doc, paths: _sdk_write(data, cfg, dest, doc, paths, typed=True),
    }


def _message_count(path: Path) -> int:
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        st = make_reader(fh).get_summary().statistics  # type: ignore[union-attr]
    return int(st.message_count) if st else -1


def _decoded(path: Path, typed: bool) -> list[tuple[str, int, Any]]:
    """(topic, log time, message as plain data) of every message; timestamps and durations as ns."""
    from mcap.reader import make_reader

    def plain(x: Any) -> Any:
        if isinstance(x, dict):
            if set(x) == {"sec", "nsec"}:
                return int(x["sec"]) * 1_000_000_000 + int(x["nsec"])
            return {k: plain(v) for k, v in x.items()}
        if isinstance(x, list):
            return [plain(v) for v in x]
        return round(x, 5) if isinstance(x, float) else x

    out = []
    with open(path, "rb") as fh:
        if not typed:
            for _, ch, msg in make_reader(fh).iter_messages(log_time_order=True):
                out.append((ch.topic, msg.log_time, plain(json.loads(msg.data))))
            return out
        from google.protobuf.message import Message
        from mcap_protobuf.decoder import DecoderFactory

        def _repeated(f: Any) -> bool:
            return bool(f.is_repeated) if hasattr(f, "is_repeated") else bool(f.label == f.LABEL_REPEATED)

        def pb(m: Message) -> Any:  # Timestamp/Duration as {sec, nsec}, every field present
            d: dict[str, Any] = {}
            for f in m.DESCRIPTOR.fields:
                v = getattr(m, f.name)
                if f.message_type is not None and f.message_type.full_name in ("google.protobuf.Timestamp",
                                                                                "google.protobuf.Duration"):
                    d[f.name] = {"sec": v.seconds, "nsec": v.nanos}
                elif f.message_type is not None:
                    d[f.name] = [pb(x) for x in v] if _repeated(f) else pb(v)
                elif f.type == f.TYPE_BYTES:
                    d[f.name] = base64.b64encode(v).decode("ascii")
                else:
                    d[f.name] = list(v) if _repeated(f) else v
            return d

        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, ch, msg, dec in reader.iter_decoded_messages(log_time_order=True):
            out.append((ch.topic, msg.log_time, plain(pb(dec))))
    return out


def same_content(today: Path, typed: Path) -> bool:
    """Whether the typed SDK file holds today's messages (needs protobuf and mcap-protobuf-support)."""
    return _decoded(today, False) == _decoded(typed, True)


def bench(session_dir: Path, repeats: int, check: bool = False) -> dict[str, dict[str, float]]:
    session = Session(session_dir)
    cfg, _ = recorded_config(session)
    data = collect(session, cfg)
    doc = metrics_document(data)
    paths = fx.reconstruction_paths(data, cfg)
    variants = _variants()
    times: dict[str, list[float]] = {k: [] for k in variants}
    out: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            for name, write in variants.items():
                dest = Path(tmp) / f"{name}.mcap"
                t = time.perf_counter()
                write(data, cfg, dest, doc, paths)
                times[name].append(time.perf_counter() - t)
        base = statistics.median(times["today"])
        for name in variants:
            dest = Path(tmp) / f"{name}.mcap"
            med = statistics.median(times[name])
            out[name] = {"write_s": round(med, 4), "mb": round(dest.stat().st_size / 1e6, 4),
                         "ratio": round(med / base, 3), "messages": _message_count(dest)}
        if check:
            same = same_content(Path(tmp) / "today.mcap", Path(tmp) / "sdk-typed.mcap")
            out["sdk-typed"]["same_content"] = float(same)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sessions", nargs="+", type=Path, help="session folders (made by fipp run)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--check", action="store_true",
                    help="also decode both files and compare every message (needs protobuf, mcap-protobuf-support)")
    args = ap.parse_args()
    try:
        _sdk()
    except ImportError:
        sys.exit("bench_foxglove: needs the Foxglove SDK (pip install foxglove-sdk)")
    result = {}
    for s in args.sessions:
        r = bench(s, args.repeats, args.check)
        result[str(s)] = r
        for name, v in r.items():
            print(f"{s.name:>12} {name:>10}: {v['write_s']:.3f} s  {v['mb']:.3f} MB  x{v['ratio']:.2f}  "
                  f"{v['messages']} messages")
    print(json.dumps(result))


if __name__ == "__main__":
    main()
