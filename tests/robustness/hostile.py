"""The fuzz battery's families of issue #19: raw sensor messages, transforms, ROS2 bags, table time
bases, command-line options, truth tables and configs that an independent campaign found fipp
mishandling. Each family builds its cases from the sources of :func:`sources` (made once per
folder, like ``battery.small_sources``) and shares ``battery.Case`` and its classification.

What each family must give (``tests/robustness/test_battery.py`` asserts it; docs/robustness.md):

- ``hostile-scan``, ``hostile-cloud``, ``hostile-tf``, ``overwrite-ros2``: refused, salvaged (a
  warning naming what was dropped) or unaffected (tracks equal to the undamaged input's);
- ``hostile-frames`` (tables whose time base is off), ``hostile-option``, ``hostile-truth``,
  ``hostile-config-text``: refused in one line naming the file or the option.
"""

from __future__ import annotations

import copy
import random
from pathlib import Path
from typing import Any

import numpy as np

from fipp_cli.recordings.base import Message
from fipp_cli.recordings.writers import RecordingWriter
from tests.robustness.classes import fipp
from tests.robustness.derive import ROS2_BAG, SAMPLES, TEST_DATA, overwrite, rewrite

Build = tuple[list[str | Path], Path, Path | None]
T0 = 1_700_000_000_000_000_000


def _scan_bag(path: Path) -> Path:
    """Three seconds of a 2D laser watching three walkers (static sensor, no tf), as a ROS1 bag."""
    from tests.detect.world import LegSpec, leg_world

    scans, _ = leg_world(LegSpec(people=3, seconds=3.0, room=12.0, seed=4))
    with RecordingWriter(path, "bag") as w:
        T = w.types
        for k, s in enumerate(scans):
            ns = T0 + int(round(s.t * 1e9))
            msg = T["sensor_msgs/msg/LaserScan"](
                header=w.header(ns, "laser", k), angle_min=float(s.angle_min),
                angle_max=float(s.angle_min + s.angle_increment * (len(s.ranges) - 1)),
                angle_increment=float(s.angle_increment), time_increment=0.0, scan_time=1.0 / 15.0,
                range_min=float(s.range_min), range_max=float(s.range_max),
                ranges=np.asarray(s.ranges, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))
            w.write("/scan", "sensor_msgs/msg/LaserScan", ns, msg)
    return path


def sources(root: Path) -> dict[str, Path]:
    """A scan bag, a cut of the raw-LiDAR MCAP, a cut of the ROS2 bag (MCAP storage), their sessions."""
    root.mkdir(parents=True, exist_ok=True)
    src = {"scan": root / "scan.bag", "raw": root / "raw.mcap", "ros2": root / "ros2"}
    if not src["scan"].exists():
        _scan_bag(src["scan"])
    if not src["raw"].exists():
        rewrite(SAMPLES / "raw_lidar.mcap", src["raw"], "mcap", until_s=1.5)
    if not src["ros2"].exists():
        rewrite(ROS2_BAG, src["ros2"], "ros2", until_s=2.0)
    for kind in ("scan", "raw", "ros2"):
        ref = root / f"ref_{kind}"
        if not ref.exists():
            r = fipp("ingest", src[kind], "-o", ref)
            assert r.exit_code == 0, r.stderr
        src[f"ref_{kind}"] = ref
    return src


# -- raw sensor messages ------------------------------------------------------------------

SCAN_DAMAGE = ("negative-increment", "doubled-increment", "short-ranges", "long-ranges", "range-min-nan",
               "range-inverted", "stamp-backwards", "stamp-zero")


def _damage_scan(msg: Any, kind: str) -> None:
    if kind == "negative-increment":
        msg.angle_increment = -msg.angle_increment
    elif kind == "doubled-increment":
        msg.angle_increment = 2 * msg.angle_increment
    elif kind == "short-ranges":
        msg.ranges = msg.ranges[: len(msg.ranges) // 2]
    elif kind == "long-ranges":
        msg.ranges = np.concatenate([msg.ranges, msg.ranges[:100]])
    elif kind == "range-min-nan":
        msg.range_min = float("nan")
    elif kind == "range-inverted":
        msg.range_min, msg.range_max = msg.range_max, msg.range_min
    elif kind == "stamp-backwards":
        msg.header.stamp.sec -= 2
    elif kind == "stamp-zero":
        msg.header.stamp.sec, msg.header.stamp.nanosec = 0, 0


def hostile_scans(src: dict[str, Path], n: int, rng: random.Random) -> list[Any]:
    from tests.robustness.battery import Case

    cases = []
    for i in range(n):
        kind, every = SCAN_DAMAGE[i % len(SCAN_DAMAGE)], rng.choice((1, 4, 15))

        def build(d: Path, kind: str = kind, every: int = every) -> Build:
            def edit(m: Message) -> tuple[Message, ...]:
                if m.topic == "/scan" and (m.log_ns // 66_666_666) % every == 0:
                    _damage_scan(m.msg, kind)
                return (m,)
            p = rewrite(src["scan"], d / "scan.bag", "bag", edit)
            return ["ingest", p, "-o", d / "s"], p, src["ref_scan"]
        cases.append(Case("hostile-scan", f"{kind}/{every}", build))
    return cases


CLOUD_DAMAGE = ("field-twice", "data-longer", "data-shorter", "big-endian", "x-count-3", "field-beyond-step",
                "row-step-short", "stamp-backwards")


def _damage_cloud(msg: Any, kind: str) -> None:
    if kind == "field-twice":
        msg.fields = [*msg.fields, copy.deepcopy(msg.fields[0])]
    elif kind == "data-longer":
        msg.data = np.concatenate([msg.data, msg.data[: 10 * msg.point_step]])
    elif kind == "data-shorter":
        msg.data = msg.data[: len(msg.data) - 10 * msg.point_step - 3]
    elif kind == "big-endian":  # the same points, written big-endian: must read the same
        dt = np.dtype(">f4")
        floats = [f for f in msg.fields if int(f.datatype) == 7]
        data = np.asarray(msg.data, dtype=np.uint8).copy()
        rec = data.reshape(-1, msg.point_step)
        for f in floats:
            col = rec[:, f.offset: f.offset + 4].copy().view("<f4").astype(dt)
            rec[:, f.offset: f.offset + 4] = col.view(np.uint8).reshape(-1, 4)
        msg.data, msg.is_bigendian = data, True
    elif kind == "x-count-3":
        msg.fields[0].count = 3
    elif kind == "field-beyond-step":
        msg.fields[-1].offset = msg.point_step
    elif kind == "row-step-short":
        msg.row_step = msg.row_step // 2
    elif kind == "stamp-backwards":
        msg.header.stamp.sec -= 2


def hostile_clouds(src: dict[str, Path], n: int, rng: random.Random) -> list[Any]:
    from tests.robustness.battery import Case

    cases = []
    for i in range(n):
        kind, every = CLOUD_DAMAGE[i % len(CLOUD_DAMAGE)], rng.choice((1, 3, 7))

        def build(d: Path, kind: str = kind, every: int = every) -> Build:
            def edit(m: Message) -> tuple[Message, ...]:
                if m.topic == "/velodyne_points" and (m.log_ns // 100_000_000) % every == 0:
                    _damage_cloud(m.msg, kind)
                return (m,)
            p = rewrite(src["raw"], d / "raw.mcap", "mcap", edit)
            return ["ingest", p, "-o", d / "s"], p, src["ref_raw"]
        cases.append(Case("hostile-cloud", f"{kind}/{every}", build))
    return cases


def hostile_tf(src: dict[str, Path], n: int, rng: random.Random) -> list[Any]:
    """The moving robot's ``map -> base_link`` jumping, or its sensor mount moving mid-recording."""
    from tests.robustness.battery import Case

    cases = []
    for i in range(n):
        kind = ("jump", "mount")[i % 2]
        size = rng.choice((5.0, 50.0, 100.0, 1e4))

        def build(d: Path, kind: str = kind, size: float = size) -> Build:
            state = {"n": 0}

            def edit(m: Message) -> tuple[Message, ...]:
                if m.topic == "/tf":
                    state["n"] += 1
                    if kind == "jump" and state["n"] == 8:
                        m.msg.transforms[0].transform.translation.x += size
                    if kind == "mount" and state["n"] == 8:
                        out = Message("/tf_static", "tf2_msgs/msg/TFMessage", m.log_ns, copy.deepcopy(mount[0]))
                        out.msg.transforms[0].transform.translation.x += size
                        return (m, out)
                if m.topic == "/tf_static":
                    mount.append(copy.deepcopy(m.msg))
                return (m,)
            mount: list[Any] = []
            p = rewrite(SAMPLES / "chaotic.mcap", d / "tf.mcap", "mcap", edit, until_s=2.0)
            return ["ingest", p, "-o", d / "s"], p, None
        cases.append(Case("hostile-tf", f"{kind}+{size:g}", build))
    return cases


def overwrites_ros2(src: dict[str, Path], n: int, rng: random.Random) -> list[Any]:
    """Seeded byte runs in the MCAP storage file of a ROS2 bag (its chunks carry CRCs)."""
    from tests.robustness.battery import Case

    (inner,) = src["ros2"].glob("*.mcap")
    size = inner.stat().st_size
    cases = []
    for _ in range(n):
        off, length, seed = rng.randrange(0, size), rng.choice((1, 4, 16)), rng.randrange(1 << 30)

        def build(d: Path, off: int = off, length: int = length, seed: int = seed) -> Build:
            import shutil

            bag = Path(shutil.copytree(src["ros2"], d / "bag"))
            p = overwrite(inner, bag / inner.name, off, length, seed)
            return ["ingest", bag, "-o", d / "s"], p, src["ref_ros2"]
        cases.append(Case("overwrite-ros2", f"ros2@{off}+{length}#{seed}", build))
    return cases


# -- tables, options, truth, configs ------------------------------------------------------

def hostile_frames(n: int, rng: random.Random) -> list[Any]:
    """ETH/UCY frame numbers off the table's step, fractional frames; THOR speeds below zero."""
    from tests.robustness.battery import Case

    zara = [ln.split() for ln in (TEST_DATA / "zara01_head.txt").read_text().splitlines() if ln.strip()]
    thor = (TEST_DATA / "thor1_head.csv").read_text().splitlines()
    cases = []
    for i in range(n):
        kind = ("off-step", "fractional", "many-off-step", "thor-negative-speed")[i % 4]
        row = rng.randrange(1, len(zara) - 1)

        def build(d: Path, kind: str = kind, row: int = row) -> Build:
            if kind == "thor-negative-speed":
                lines = [ln.split(",") for ln in thor]
                for ln in lines[row % len(lines):: 7]:
                    ln[4] = f"-{ln[4]}"
                p = d / "thor.csv"
                p.write_text("\n".join(",".join(ln) for ln in lines) + "\n")
                return ["ingest", p, "-o", d / "s", "--format", "thor"], p, None
            table = [list(r) for r in zara]
            picks = [row] if kind != "many-off-step" else list(range(row % 20, len(table), 9))
            for r in picks:
                frame = float(table[r][0])
                table[r][0] = f"{frame + 0.5:g}" if kind == "fractional" else f"{frame + 1:g}"
            p = d / "zara.txt"
            p.write_text("\n".join(" ".join(r) for r in table) + "\n")
            return ["ingest", p, "-o", d / "s", "--dt", "0.4"], p, None
        cases.append(Case("hostile-frames", f"{kind}@{row}", build))
    return cases


#: (command and options after the input, the option the refusal must name); {s} is a session,
#: {rec} a recording, {d} the case's folder
HOSTILE_OPTIONS: tuple[tuple[tuple[str, ...], str], ...] = (
    (("extract", "{s}", "--resolution", "1e308", "--no-figures"), "--resolution"),
    (("extract", "{s}", "--resolution", "0", "--no-figures"), "--resolution"),
    (("extract", "{s}", "--resolution", "nan", "--no-figures"), "--resolution"),
    (("ingest", "{zara}", "-o", "{d}/s", "--dt", "1e-9"), "--dt"),
    (("ingest", "{zara}", "-o", "{d}/s", "--dt", "1e300"), "--dt"),
    (("plan", "{s}", "--start", "2,2", "--goal", "10,5", "--time", "every:0"), "--time"),
    (("plan", "{s}", "--start", "2,2", "--goal", "10,5", "--time", "every:-1"), "--time"),
    (("plan", "{s}", "--start", "2,2", "--goal", "10,5", "--time", "every:nan"), "--time"),
    (("plan", "{s}", "--start", "2,2", "--goal", "10,5", "--time", "every:1e-9"), "--time"),
    (("ingest", "{rec}", "-o", "/dev/null"), "-o"),
    (("ingest", "{rec}", "-o", "/proc/self/x"), "-o"),
    (("ingest", "{rec}", "-o", "{d}/file/sub"), "-o"),
    (("ingest", "{rec}", "-o", "{d}/s", "--cloud-topic", "/tf", "--tracker", "clouds"), "--cloud-topic"),
    (("ingest", "{rec}", "-o", "{d}/s", "--tracks-topic", "hdl_people_tracking_nodelet/tracks"), "--tracks-topic"),
    (("ingest", "{rec}", "-o", "{d}/s", "--tracks-topic", "/nope"), "--tracks-topic"),
    (("experiment", "-o", "{d}/e", "--people", "100000", "--seeds", "1"), "--people"),
)


def hostile_options(src: dict[str, Path], n: int) -> list[Any]:
    from tests.robustness.battery import Case

    cases = []
    for i in range(max(n, len(HOSTILE_OPTIONS))):
        args, option = HOSTILE_OPTIONS[i % len(HOSTILE_OPTIONS)]

        def build(d: Path, args: tuple[str, ...] = args, option: str = option) -> Build:
            import shutil

            if "{d}/file/sub" in args:
                (d / "file").write_text("a file, not a folder\n")
            s = d / "zs"
            if "{s}" in args:
                shutil.copytree(src["ref_zara"], s)
            subst = {"{s}": str(s), "{rec}": str(src["bag"]), "{zara}": str(TEST_DATA / "zara01_head.txt"),
                     "{d}": str(d)}
            out: list[str | Path] = []
            for a in args:
                for k, v in subst.items():
                    a = a.replace(k, v)
                out.append(a)
            return out, Path(option), None
        cases.append(Case("hostile-option", " ".join(args[:1] + args[2:]), build))
    return cases


TRUTH_TEXTS = (
    "t,id,x,y\n",  # a header alone
    "dup",  # every (t, id) twice
    "t,id,x,y\n1e30,1,0,0\n1e30,2,1,1\n",  # times nowhere near the recording
    "t,id,x,y\n0.0,1,0,0\n0.1,1,0.1,0\n",  # times relative to 0
    "t,id,x,y\n{t},1e30,0,0\n",  # an id beyond int64
    "t,id,x,y\n{t},1,1e308,0\n",  # a position beyond any world
    "t,id,x,y\n{t},1,nan,0\n",
    "\x00\x01\x02binary\xff",
)


def hostile_truth(src: dict[str, Path], n: int) -> list[Any]:
    """``fipp score --truth`` with tables that cannot be scored as given."""
    from tests.robustness.battery import Case

    cases = []
    for i in range(max(n, len(TRUTH_TEXTS))):
        text = TRUTH_TEXTS[i % len(TRUTH_TEXTS)]

        def build(d: Path, text: str = text) -> Build:
            import shutil

            import pandas as pd

            s = Path(shutil.copytree(src["ref_raw"], d / "s"))
            t0 = float(pd.read_parquet(s / "tracks.parquet")["t"].min())
            p = d / "truth.csv"
            if text == "dup":
                rows = pd.read_parquet(s / "tracks.parquet")[["t", "track_id", "x", "y"]]
                rows.columns = ["t", "id", "x", "y"]
                pd.concat([rows, rows]).sort_values(["t", "id"]).to_csv(p, index=False)
            else:
                p.write_bytes(text.replace("{t}", repr(t0)).encode("latin-1"))
            return ["score", s, "--truth", p], p, None
        cases.append(Case("hostile-truth", f"truth#{i % len(TRUTH_TEXTS)}", build))
    return cases


HOSTILE_CONFIG_TEXT: tuple[bytes, ...] = (
    b"extract:\n  resolution_m: 0.5\n  resolution_m: 0.25\n",  # a key twice
    b"extract:\n  resolution_m: 1:30\n",  # YAML 1.1 sexagesimal (90)
    b"extract:\n  extract: 1\nextract:\n  radius_m: 2\n",  # a section twice
    "extract:\n  resolution_m: 0.5\n".encode("utf-16"),
    b"\x00\x9f\x92\x96\xff\xfe binary",
    b"extract:\n  resolution_m: 0b11\n",  # YAML 1.1 binary (3); a string in YAML 1.2
    b"ingest:\n  dt_s: 1_0\n",  # YAML 1.1 underscores (10)
    b"extract:\n  resolution_m: 1:30:00\n",  # YAML 1.1 sexagesimal (5400)
)


def hostile_config_texts(src: dict[str, Path], n: int) -> list[Any]:
    from tests.robustness.battery import Case

    cases = []
    for i in range(max(n, len(HOSTILE_CONFIG_TEXT))):
        data = HOSTILE_CONFIG_TEXT[i % len(HOSTILE_CONFIG_TEXT)]

        def build(d: Path, data: bytes = data) -> Build:
            p = d / "hostile.yaml"
            p.write_bytes(data)
            return ["ingest", src["bag"], "-o", d / "s", "--config", p], p, None
        cases.append(Case("hostile-config-text", f"yaml-text#{i % len(HOSTILE_CONFIG_TEXT)}", build))
    return cases


def all_hostile(src: dict[str, Path], seed: int, scale: int) -> list[Any]:
    """``scale`` cases per family (at least one of each kind), seeded independently of the older families."""
    rng = random.Random(seed * 7919 + 19)
    return (hostile_scans(src, max(scale, len(SCAN_DAMAGE)), rng)
            + hostile_clouds(src, max(scale, len(CLOUD_DAMAGE)), rng)
            + hostile_tf(src, max(4, scale // 2), rng) + overwrites_ros2(src, scale, rng)
            + hostile_frames(max(4, scale // 2), rng) + hostile_options(src, scale)
            + hostile_truth(src, scale) + hostile_config_texts(src, scale))
