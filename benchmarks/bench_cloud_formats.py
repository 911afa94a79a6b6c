"""Reading each cloud layout fipp reads against the same points as a dense float32 PointCloud2.

Writes the same clouds (``--messages`` of 20k-60k points each, seeded) once per layout and
container (ROS1 bag, ROS2 bag, MCAP; compressed as fipp's writer compresses, ``--no-compress``
for plain chunks), then times, in the same run and on the same machine, reading every message
through fipp's reader and decoding it to finite xyz (``pointcloud.cloud_xyz``, what ingest and
the detector do per cloud). Layouts:

- ``pointcloud2``: x y z intensity float32 (the baseline);
- ``livox`` / ``livox2``: ``livox_ros_driver[2]/CustomMsg`` (19-byte points, 20 in CDR);
- ``pointcloud``: legacy ``sensor_msgs/PointCloud`` with an ``intensity`` channel;
- ``organised``: PointCloud2 of 64 rings with 25 % NaN padding (the same finite points, so more bytes);
- ``float64_time``: PointCloud2 of float64 x y z, float32 intensity, float64 ``timestamp`` (Hesai).

Also times the decoding alone (``messages.deserialize`` + ``cloud_xyz`` of the serialised messages
held in memory, ROS1 and CDR): the share of the decoders, apart from the container's per-byte work
(decompression, CRCs, record parsing), which grows with a layout's bytes (float64, NaN padding).
Prints each layout's time and its ratio to ``pointcloud2`` in the same container (target <= 1.2);
the last line is one JSON object. Usage: python benchmarks/bench_cloud_formats.py [--messages 100]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fipp_cli.recordings.cloudmsgs import encode_legacy_cloud, encode_livox  # noqa: E402
from fipp_cli.recordings.messages import deserialize, typestore_for  # noqa: E402
from fipp_cli.recordings.pointcloud import array_to_cloud, cloud_xyz  # noqa: E402
from fipp_cli.recordings.registry import open_recording  # noqa: E402
from fipp_cli.recordings.writers import RecordingWriter  # noqa: E402

T0 = 1_700_000_000_000_000_000
LAYOUTS = ("pointcloud2", "livox", "livox2", "pointcloud", "organised", "float64_time")
CONTAINERS = ("bag", "ros2", "mcap")
TYPES = {"pointcloud2": "sensor_msgs/msg/PointCloud2", "livox": "livox_ros_driver/msg/CustomMsg",
         "livox2": "livox_ros_driver2/msg/CustomMsg", "pointcloud": "sensor_msgs/msg/PointCloud",
         "organised": "sensor_msgs/msg/PointCloud2", "float64_time": "sensor_msgs/msg/PointCloud2"}


class RawWriter(RecordingWriter):
    """Writes messages given as bytes as they are (encoded by ``cloudmsgs.encode_*``, which the
    tests check against rosbags' own serialisation)."""

    def serialize(self, msg: Any, msgtype: str) -> bytes:
        return msg if isinstance(msg, bytes) else super().serialize(msg, msgtype)


def clouds(messages: int, lo: int, hi: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per message: points (n, 3) float32 and intensity (n,) float32 in 0..255 (integers, so Livox's
    uint8 reflectivity holds the same values)."""
    rng = np.random.default_rng(0)
    out = []
    for _ in range(messages):
        n = int(rng.integers(lo, hi + 1))
        r = rng.uniform(1, 40, n)
        az = rng.uniform(-np.pi, np.pi, n)
        el = rng.uniform(-0.3, 0.3, n)
        xyz = np.c_[r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)].astype(np.float32)
        out.append((xyz, rng.integers(0, 256, n).astype(np.float32)))
    return out


def _cloud2(T: Any, header: Any, arr: np.ndarray, height: int) -> Any:
    PF = T["sensor_msgs/msg/PointField"]
    code = {"f4": 7, "f8": 8}
    fields = [PF(name=n, offset=int(arr.dtype.fields[n][1]), datatype=code[arr.dtype.fields[n][0].str[1:]], count=1)
              for n in arr.dtype.names]
    step, width = arr.dtype.itemsize, len(arr) // height
    return T["sensor_msgs/msg/PointCloud2"](header=header, height=height, width=width, fields=fields,
                                            is_bigendian=False, point_step=step, row_step=step * width,
                                            data=arr.view(np.uint8).reshape(-1), is_dense=False)


def message(w: RecordingWriter, layout: str, k: int, xyz: np.ndarray, inten: np.ndarray) -> Any:
    ns = T0 + k * 100_000_000
    header = w.header(ns, "lidar", k)
    r1 = w.dialect == "ros1"
    n = len(xyz)
    if layout == "pointcloud2":
        return array_to_cloud(w.types, header, xyz, inten)
    if layout in ("livox", "livox2"):
        arr = np.zeros(n, dtype=[("offset_time", "<u4"), ("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                 ("reflectivity", "u1")])
        arr["x"], arr["y"], arr["z"] = xyz.T
        arr["reflectivity"] = inten
        arr["offset_time"] = np.linspace(0, 1e8, n)
        return encode_livox(ns, "lidar", arr, r1, seq=k)
    if layout == "pointcloud":
        return encode_legacy_cloud(ns, "lidar", xyz, r1, {"intensity": inten}, seq=k)
    if layout == "organised":
        rings = 64
        cols = -(-n * 4 // 3 // rings)  # 25 % of the grid is NaN padding (at least)
        grid = np.full(rings * cols, np.nan, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
        slots = np.sort(np.random.default_rng(k).choice(rings * cols, n, replace=False))
        for i, c in enumerate("xyz"):
            grid[c][slots] = xyz[:, i]
        grid["intensity"][slots] = inten
        return _cloud2(w.types, header, grid, rings)
    arr = np.zeros(n, dtype=[("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("intensity", "<f4"), ("timestamp", "<f8")])
    arr["x"], arr["y"], arr["z"] = xyz.T
    arr["intensity"] = inten
    arr["timestamp"] = ns / 1e9 + np.linspace(0, 0.1, n)
    return _cloud2(w.types, header, arr, 1)


def write(path: Path, fmt: str, layout: str, data: list[tuple[np.ndarray, np.ndarray]], compress: bool) -> None:
    with RawWriter(path, fmt, compress=compress) as w:  # type: ignore[arg-type]
        for k, (xyz, inten) in enumerate(data):
            w.write("/cloud", TYPES[layout], T0 + k * 100_000_000, message(w, layout, k, xyz, inten))


def read(path: Path) -> tuple[float, int]:
    """Seconds to read and decode every cloud to finite xyz; the points read."""
    t = time.perf_counter()
    total = 0
    with open_recording(path) as r:
        for m in r.messages(["/cloud"]):
            xyz, _ = cloud_xyz(m.msg)
            total += len(xyz)
    return time.perf_counter() - t, total


def decode_only(data: list[tuple[np.ndarray, np.ndarray]], repeat: int) -> dict[str, dict[str, float]]:
    """Per dialect and layout: seconds to deserialize and decode to finite xyz every message, held in memory."""
    out: dict[str, dict[str, float]] = {}
    for dialect, fmt in (("ros1", "bag"), ("ros2", "mcap")):
        with tempfile.TemporaryDirectory() as d:
            w = RawWriter(Path(d) / "unused", fmt)  # type: ignore[arg-type]  # its message helpers only
            store = typestore_for(dialect)  # type: ignore[arg-type]
            raws = {}
            for layout in LAYOUTS:
                msgs = [message(w, layout, k, xyz, inten) for k, (xyz, inten) in enumerate(data)]
                raws[layout] = [m if isinstance(m, bytes) else w.serialize(m, TYPES[layout]) for m in msgs]
        enc = "ros1" if dialect == "ros1" else "cdr"
        best = dict.fromkeys(LAYOUTS, float("inf"))
        for _ in range(repeat):
            for layout in LAYOUTS:
                t = time.perf_counter()
                for raw in raws[layout]:
                    cloud_xyz(deserialize(store, enc, raw, TYPES[layout]))
                best[layout] = min(best[layout], time.perf_counter() - t)
        out[dialect] = {k: round(v, 4) for k, v in best.items()}
        for layout in LAYOUTS:
            print(f"decode {dialect} {layout:13s} {best[layout]:7.3f} s  {best[layout] / best['pointcloud2']:5.2f}x")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--messages", type=int, default=100)
    ap.add_argument("--min-points", type=int, default=20_000)
    ap.add_argument("--max-points", type=int, default=60_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-compress", action="store_true", help="plain chunks (the decoders' share of the time)")
    a = ap.parse_args()
    data = clouds(a.messages, a.min_points, a.max_points)
    expected = sum(len(x) for x, _ in data)
    print(f"{a.messages} clouds, {expected} points ({a.min_points}-{a.max_points} each), "
          f"{'uncompressed' if a.no_compress else 'compressed'}")
    results: dict[str, dict[str, dict[str, float]]] = {}
    worst = 0.0
    with tempfile.TemporaryDirectory() as d:
        for fmt in CONTAINERS:
            paths = {}
            for layout in LAYOUTS:
                name = "rec" if fmt == "ros2" else ("rec.bag" if fmt == "bag" else "rec.mcap")
                p = Path(d) / f"{fmt}-{layout}" / name
                write(p, fmt, layout, data, not a.no_compress)
                paths[layout] = p
            times = {k: [] for k in LAYOUTS}
            for _ in range(a.repeat):  # interleaved: drifts of the machine hit every layout alike
                for layout in LAYOUTS:
                    s, n = read(paths[layout])
                    if n != expected:
                        raise SystemExit(f"{fmt}/{layout}: read {n} points, wrote {expected}")
                    times[layout].append(s)
            best = {k: min(v) for k, v in times.items()}
            base = best["pointcloud2"]
            results[fmt] = {}
            for layout in LAYOUTS:
                ratio = best[layout] / base
                if layout != "pointcloud2":
                    worst = max(worst, ratio)
                size = sum(f.stat().st_size for f in paths[layout].parent.rglob("*") if f.is_file())
                results[fmt][layout] = {"s": round(best[layout], 4), "ratio": round(ratio, 3),
                                        "mb": round(size / 1e6, 1)}
                print(f"{fmt:5s} {layout:13s} {best[layout]:7.3f} s  {ratio:5.2f}x  {size / 1e6:7.1f} MB")
    decode = decode_only(data, a.repeat)
    worst_decode = max(v[k] / v["pointcloud2"] for v in decode.values() for k in LAYOUTS)
    print(f"worst ratio to PointCloud2: {worst:.2f} read, {worst_decode:.2f} decoding alone (target <= 1.2)")
    print(json.dumps({"worst_ratio": round(worst, 3), "worst_decode_ratio": round(worst_decode, 3),
                      "messages": a.messages, "points": expected, "compressed": not a.no_compress,
                      "results": results, "decode_s": decode}))


if __name__ == "__main__":
    main()
