"""The declared schema of ``session.json`` and the typed visibility map.

``SessionInfo.from_json`` checks a parsed ``session.json`` against the schema and names the
first key that does not fit (``stages.extract.outputs: expected an object``), so an older
or foreign file is a clear error (exit 2), never a ``KeyError`` deep in a stage.
``SessionInfo.to_json`` writes it back. Schema 1 (fipp 0.1.0 before the stage registry,
with top-level ``extract``, ``validate`` and ``report`` sections) is read and upgraded;
anything else must carry ``schema_version`` 2.

Each stage has one :class:`StageRecord` under ``stages``: the hashes of what it read and of
the settings it depends on, the hashes of the files it wrote, its run time, the error when
it could not run, its own ``summary`` (the numbers the report shows) and ``summary_hash``
(``summary_digest`` of the summary, for ingest with the session sections it wrote), so that an
edited number is caught as an edited file is; a NaN or infinite number in a summary is refused
naming its key (fipp writes an undefined number as null).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, get_args

import numpy as np
from numpy.typing import NDArray

from . import layout
from .errors import BadInputError
from .grid import Grid
from .tracks import VelocitySource

SCHEMA_VERSION = 2


class SchemaError(BadInputError):
    """A session file does not match its declared schema (exit 2)."""


class _Node:
    """A JSON object with its dotted path, for checked reads with precise error messages."""

    def __init__(self, obj: Any, where: str, path: str) -> None:
        if not isinstance(obj, Mapping):
            raise SchemaError(f"{where or 'top level'}: expected an object, got {_kind(obj)}", path)
        self.obj = obj
        self.where = where
        self.path = path

    def _at(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def _fail(self, key: str, expected: str, value: Any) -> SchemaError:
        return SchemaError(f"{self._at(key)}: expected {expected}, got {_kind(value)}", self.path)

    def has(self, key: str) -> bool:
        return key in self.obj

    def raw(self, key: str, default: Any = None) -> Any:
        return self.obj.get(key, default)

    def _get(self, key: str, optional: bool) -> Any:
        if key not in self.obj:
            if optional:
                return None
            raise SchemaError(f"{self._at(key)}: missing", self.path)
        return self.obj[key]

    def text(self, key: str, optional: bool = False) -> str | None:
        value = self._get(key, optional)
        if value is None and optional:
            return None
        if not isinstance(value, str):
            raise self._fail(key, "a string", value)
        return value

    def req_str(self, key: str) -> str:
        value = self.text(key)
        assert value is not None
        return value

    def number(self, key: str, optional: bool = False) -> float | None:
        value = self._get(key, optional)
        if value is None and optional:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise self._fail(key, "a finite number", value)
        return float(value)

    def req_num(self, key: str) -> float:
        value = self.number(key)
        assert value is not None
        return value

    def integer(self, key: str, optional: bool = False) -> int | None:
        value = self._get(key, optional)
        if value is None and optional:
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise self._fail(key, "an integer", value)
        return value

    def req_int(self, key: str) -> int:
        value = self.integer(key)
        assert value is not None
        return value

    def flag(self, key: str) -> bool:
        value = self._get(key, False)
        if not isinstance(value, bool):
            raise self._fail(key, "true or false", value)
        return value

    def node(self, key: str) -> _Node:
        return _Node(self._get(key, False), self._at(key), self.path)

    def opt_node(self, key: str) -> _Node | None:
        value = self._get(key, True)
        return None if value is None else _Node(value, self._at(key), self.path)

    def obj_dict(self, key: str) -> dict[str, Any]:
        """A JSON object kept as is (its own schema belongs to whoever wrote it)."""
        value = self._get(key, True)
        if value is None:
            return {}
        if not isinstance(value, Mapping):
            raise self._fail(key, "an object", value)
        return dict(value)

    def items(self, key: str) -> list[Any]:
        value = self._get(key, True)
        if value is None:
            return []
        if not isinstance(value, list):
            raise self._fail(key, "a list", value)
        return value


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"{str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value[:40]!r}"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, Mapping):
        return "an object"
    return type(value).__name__


@dataclass(frozen=True)
class SourceInfo:
    """The ingested recording or table: where it was, its format and the hash of its bytes."""

    path: str
    format: str
    storage: str
    encoding: str
    size_bytes: int
    sha256_16: str

    @classmethod
    def from_node(cls, n: _Node) -> SourceInfo:
        return cls(n.req_str("path"), n.req_str("format"), n.req_str("storage"), n.req_str("encoding"),
                   n.req_int("size_bytes"), n.req_str("sha256_16"))


@dataclass(frozen=True)
class TimeSpan:
    """The recording's time span in seconds on its own clock, and which stamps were used."""

    start_s: float
    end_s: float
    duration_s: float
    source: str

    @classmethod
    def from_node(cls, n: _Node) -> TimeSpan:
        return cls(n.req_num("start_s"), n.req_num("end_s"), n.req_num("duration_s"), n.req_str("source"))


@dataclass(frozen=True)
class TracksInfo:
    """Where the tracks came from (topic and why it was chosen) and how many there are."""

    topic: str | None
    type: str | None
    why: str
    messages: int | None
    rows: int
    people: int
    frames: int
    source_frame: str | None
    transformed: bool
    velocity_source: VelocitySource

    @classmethod
    def from_node(cls, n: _Node) -> TracksInfo:
        return cls(n.text("topic", True), n.text("type", True), n.req_str("why"), n.integer("messages", True),
                   n.req_int("rows"), n.req_int("people"), n.req_int("frames"), n.text("source_frame", True),
                   n.flag("transformed"), _velocity_source(n))


def _velocity_source(n: _Node) -> VelocitySource:
    value = n.req_str("velocity_source")
    for known in get_args(VelocitySource):
        if value == known:
            return known  # type: ignore[no-any-return]
    raise SchemaError(f"{n.where}.velocity_source: expected one of {', '.join(get_args(VelocitySource))}, "
                      f"got {value!r}", n.path)


@dataclass(frozen=True)
class CloudInfo:
    """The point-cloud topic the visibility map was built from."""

    topic: str
    frames: int
    frame_id: str
    grid_shape: tuple[int, int]
    resolution_m: float
    static_obstacle_cells: int

    @classmethod
    def from_node(cls, n: _Node) -> CloudInfo:
        shape = n.items("grid_shape")
        if len(shape) != 2 or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in shape):
            raise SchemaError(f"{n.where}.grid_shape: expected two positive integers", n.path)
        return cls(n.req_str("topic"), n.req_int("frames"), n.req_str("frame_id"), (shape[0], shape[1]),
                   n.req_num("resolution_m"), n.req_int("static_obstacle_cells"))


@dataclass(frozen=True)
class TopicInfo:
    """One topic of the recording: name, message type, message count."""

    name: str
    type: str
    count: int

    @classmethod
    def from_node(cls, n: _Node) -> TopicInfo:
        return cls(n.req_str("name"), n.req_str("type"), n.req_int("count"))


@dataclass(frozen=True)
class StageRecord:
    """What one stage did last: input and settings hashes, output hashes, time, error, summary.

    A stage is current when its inputs and settings hash as recorded, it has outputs and
    every one of them still hashes as recorded (``fipp_cli.pipeline.registry``).
    """

    inputs_hash: str
    config_hash: str
    outputs: dict[str, str | None] = field(default_factory=dict)
    seconds: float | None = None
    error: str | None = None
    summary: dict[str, Any] = field(default_factory=dict)
    #: ``summary_digest`` of the summary (for ingest, also of the session sections it wrote); None in a
    #: record written before summaries were hashed (the runner treats it as stale)
    summary_hash: str | None = None

    @classmethod
    def from_node(cls, n: _Node) -> StageRecord:
        outs = n.obj_dict("outputs")
        for name, digest in outs.items():
            if digest is not None and not isinstance(digest, str):
                raise SchemaError(f"{n.where}.outputs.{name}: expected a hash string or null, got {_kind(digest)}",
                                  n.path)
        summary = n.obj_dict("summary")
        _check_finite(summary, f"{n.where}.summary", n.path)
        return cls(n.req_str("inputs_hash"), n.req_str("config_hash"), outs, n.number("seconds", True),
                   n.text("error", True), summary, n.text("summary_hash", True))

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"inputs_hash": self.inputs_hash, "config_hash": self.config_hash,
                               "outputs": dict(self.outputs)}
        if self.seconds is not None:
            out["seconds"] = round(self.seconds, 3)
        if self.error is not None:
            out["error"] = self.error
        if self.summary:
            out["summary"] = self.summary
        if self.summary_hash is not None:
            out["summary_hash"] = self.summary_hash
        return out


def _check_finite(obj: Any, where: str, path: str) -> None:
    """Refuse a NaN or infinite number anywhere in ``obj`` (fipp never writes one: an undefined value
    is null), naming its key; iterative, so any depth the JSON parser accepted is fine."""
    stack: list[tuple[Any, str]] = [(obj, where)]
    while stack:
        value, at = stack.pop()
        if isinstance(value, float) and not math.isfinite(value):
            stage = at.split(".")[1] if at.startswith("stages.") else "its"
            raise SchemaError(f"{at}: {value} is no value fipp writes (an undefined number is null): session.json "
                              f"was edited; run the {stage} stage again", path)
        if isinstance(value, Mapping):
            stack.extend((v, f"{at}.{k}") for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((v, f"{at}[{i}]") for i, v in enumerate(value))


def as_json(obj: Any) -> Any:
    """``obj`` as session.json gives it back (numpy scalars and arrays as numbers and lists, paths and
    other objects as text, keys as strings, tuples as lists): what a record holds and its hash covers."""
    import json

    def plain(o: Any) -> Any:  # as session.write_json_atomic writes them
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        return str(o)

    return json.loads(json.dumps(obj, default=plain))


def summary_digest(summary: Mapping[str, Any], sections: Mapping[str, Any] | None = None) -> str:
    """16-hex-digit hash of a stage's summary as session.json holds it (``as_json``) and, for ingest, of
    the session sections it wrote (``SessionInfo.ingest_sections``): what the report and the commands
    echo is covered as the files are, so an edited number is caught (``pipeline/runner.py check_outputs``)."""
    import hashlib
    import json

    blob = json.dumps([summary, sections], sort_keys=True, allow_nan=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SessionInfo:
    """``session.json``: the ingested source, its frame and time span, tracks, clouds, stages."""

    fipp_version: str
    created_utc: str
    source: SourceInfo
    config: dict[str, Any]
    fixed_frame: str
    time: TimeSpan
    tracks: TracksInfo
    tf_source: str
    topics: tuple[TopicInfo, ...] = ()
    cloud: CloudInfo | None = None
    stages: dict[str, StageRecord] = field(default_factory=dict)
    schema_version: int = SCHEMA_VERSION
    detection: dict[str, Any] | None = None  # what the detector made of the sensor topic, when people were detected
    smoothing: dict[str, Any] | None = None  # what cleaning the recorded tracks did (ingest.recorded_tracks)

    def stage(self, name: str) -> StageRecord | None:
        """The record of stage ``name``, or None when it never ran."""
        return self.stages.get(name)

    def summary(self, name: str) -> dict[str, Any]:
        """The summary stage ``name`` recorded (empty when it never ran or failed)."""
        rec = self.stages.get(name)
        return dict(rec.summary) if rec is not None and rec.error is None else {}

    def ingest_sections(self) -> dict[str, Any]:
        """The sections ingest wrote (source, time, tracks, topics, cloud, ...: all but the stage
        records and the schema version), as session.json holds them; hashed into ingest's record."""
        return {k: v for k, v in self.to_json().items() if k not in ("stages", "schema_version")}

    def summary_matches(self, name: str) -> bool | None:
        """Whether stage ``name``'s summary (for ingest, with the session sections) still hashes as its
        record says: None without a record or without a ``summary_hash`` (an older fipp wrote it)."""
        rec = self.stages.get(name)
        if rec is None or rec.summary_hash is None:
            return None
        return summary_digest(rec.summary, self.ingest_sections() if name == "ingest" else None) == rec.summary_hash

    def with_stage(self, name: str, record: StageRecord) -> SessionInfo:
        """A copy with stage ``name``'s record replaced."""
        return dataclasses.replace(self, stages={**self.stages, name: record})

    def to_json(self) -> dict[str, Any]:
        """The JSON object written to ``session.json``."""
        return {
            "schema_version": self.schema_version,
            "fipp_version": self.fipp_version,
            "created_utc": self.created_utc,
            "source": dataclasses.asdict(self.source),
            "config": self.config,
            "fixed_frame": self.fixed_frame,
            "time": dataclasses.asdict(self.time),
            "tracks": dataclasses.asdict(self.tracks),
            "tf_source": self.tf_source,
            "topics": [dataclasses.asdict(t) for t in self.topics],
            "cloud": None if self.cloud is None else {**dataclasses.asdict(self.cloud),
                                                       "grid_shape": list(self.cloud.grid_shape)},
            "stages": {name: rec.to_json() for name, rec in self.stages.items()},
            **({"detection": self.detection} if self.detection is not None else {}),
            **({"smoothing": self.smoothing} if self.smoothing is not None else {}),
        }

    @classmethod
    def from_json(cls, obj: Any, path: str = layout.SESSION) -> SessionInfo:
        """Check ``obj`` (parsed JSON) against the schema; raise SchemaError naming the first misfit."""
        top = _Node(obj, "", path)
        version = top.raw("schema_version")
        if version is None:
            top = _Node(_upgrade_v1(top), "", path)
        elif version != SCHEMA_VERSION:
            raise SchemaError(f"schema_version {version!r} is not one this fipp reads ({SCHEMA_VERSION}); "
                              "ingest the recording again", path)
        stages_node = top.node("stages") if top.has("stages") else None
        stages = {}
        if stages_node is not None:
            for name in stages_node.obj:
                stages[str(name)] = StageRecord.from_node(stages_node.node(str(name)))
        cloud_node = top.opt_node("cloud")
        return cls(
            fipp_version=top.req_str("fipp_version"),
            created_utc=top.req_str("created_utc"),
            source=SourceInfo.from_node(top.node("source")),
            config=top.obj_dict("config"),
            fixed_frame=top.req_str("fixed_frame"),
            time=TimeSpan.from_node(top.node("time")),
            tracks=TracksInfo.from_node(top.node("tracks")),
            tf_source=top.req_str("tf_source"),
            topics=tuple(
                TopicInfo.from_node(_Node(t, f"topics[{i}]", path)) for i, t in enumerate(top.items("topics"))
            ),
            cloud=None if cloud_node is None else CloudInfo.from_node(cloud_node),
            stages=stages,
            detection=top.obj_dict("detection") or None,
            smoothing=top.obj_dict("smoothing") or None,
        )


def _upgrade_v1(top: _Node) -> dict[str, Any]:
    """Schema 1 -> 2: the top-level stage sections move into their stage records' summaries."""
    doc = dict(top.obj)
    stages = doc.get("stages")
    if not isinstance(stages, Mapping):
        raise SchemaError("stages: missing (not a fipp session.json, or written by another tool)", top.path)
    stages = {k: dict(v) if isinstance(v, Mapping) else v for k, v in stages.items()}
    for name in ("extract", "validate", "report"):
        section = doc.pop(name, None)
        rec = stages.get(name)
        if isinstance(section, Mapping) and isinstance(rec, dict):
            rec.setdefault("summary", dict(section))
            rec.pop("passed", None)
    doc["stages"] = stages
    return doc


@dataclass(frozen=True)
class VisibilityMap:
    """``visibility.npz``: which cells the sensor observed per cloud frame, and static obstacles.

    ``observed`` holds one ``np.packbits`` row per frame of the row-major (ny, nx) mask;
    ``obstacle_ratio`` is the share of observing frames in which a cell was hit above the
    ground by something that was not a tracked person; ``obstacles`` is that ratio past the
    ingest threshold (not inflated).
    """

    origin: tuple[float, float]
    resolution: float
    shape: tuple[int, int]
    stamps: NDArray[np.float64]
    observed: NDArray[np.uint8]
    observed_ever: NDArray[np.bool_]
    obstacles: NDArray[np.bool_]
    obstacle_ratio: NDArray[np.float32]

    @property
    def ny(self) -> int:
        return self.shape[0]

    @property
    def grid(self) -> Grid:
        """The map's grid geometry."""
        return Grid(self.origin[0], self.origin[1], self.resolution, self.nx, self.ny)

    @property
    def nx(self) -> int:
        return self.shape[1]

    def observed_at(self, k: int) -> NDArray[np.bool_]:
        """The (ny, nx) observed mask of cloud frame ``k``."""
        bits = np.unpackbits(self.observed[k])[: self.ny * self.nx]
        return bits.reshape(self.shape).astype(bool)

    def to_arrays(self) -> dict[str, NDArray[Any]]:
        """The arrays of ``visibility.npz`` (grid geometry as ``fipp_cli.grid.Grid.to_arrays``)."""
        return {
            "grid_origin": np.array(self.origin, dtype=np.float64),
            "grid_resolution": np.array(self.resolution, dtype=np.float64),
            "grid_shape": np.array(self.shape, dtype=np.int64),
            "stamps": self.stamps,
            "observed": self.observed,
            "observed_ever": self.observed_ever,
            "obstacles": self.obstacles,
            "obstacle_ratio": self.obstacle_ratio,
        }

    @classmethod
    def static(cls, grid: Grid, obstacles: NDArray[np.bool_]) -> VisibilityMap:
        """A map with no cloud frames: every cell observed, ``obstacles`` (on ``grid``) static."""
        obstacles = np.asarray(obstacles, dtype=bool)
        if obstacles.shape != grid.shape:
            raise ValueError(f"obstacles have shape {obstacles.shape}, the grid {grid.shape}")
        return cls(
            (grid.x0, grid.y0),
            grid.resolution,
            grid.shape,
            np.zeros(0),
            np.zeros((0, (grid.nx * grid.ny + 7) // 8), np.uint8),
            np.ones(grid.shape, bool),
            obstacles,
            obstacles.astype(np.float32),
        )

    @classmethod
    def from_arrays(cls, z: Mapping[str, NDArray[Any]], path: str = layout.VISIBILITY) -> VisibilityMap:
        """Check the arrays of a ``visibility.npz``; raise SchemaError naming the first misfit."""
        need = ("grid_origin", "grid_resolution", "grid_shape", "stamps", "observed", "observed_ever", "obstacles")
        missing = [k for k in need if k not in z]
        if missing:
            raise SchemaError(f"missing array(s) {', '.join(missing)}", path)
        origin = np.asarray(z["grid_origin"], dtype=np.float64).reshape(-1)
        res = np.asarray(z["grid_resolution"], dtype=np.float64).reshape(-1)
        shape = np.asarray(z["grid_shape"]).reshape(-1)
        if origin.size != 2 or not np.isfinite(origin).all():
            raise SchemaError("grid_origin: expected two finite numbers", path)
        if res.size != 1 or not np.isfinite(res[0]) or res[0] <= 0:
            raise SchemaError("grid_resolution: expected one positive number", path)
        if shape.size != 2 or shape.dtype.kind not in "iu" or (shape <= 0).any():
            raise SchemaError("grid_shape: expected two positive integers", path)
        ny, nx = int(shape[0]), int(shape[1])
        stamps = np.asarray(z["stamps"], dtype=np.float64).reshape(-1)
        observed = np.asarray(z["observed"])
        row_bytes = (ny * nx + 7) // 8
        if observed.dtype != np.uint8 or observed.ndim != 2 or observed.shape != (len(stamps), row_bytes):
            raise SchemaError(
                f"observed: expected uint8 of shape ({len(stamps)}, {row_bytes}), got "
                f"{observed.dtype} {observed.shape}",
                path,
            )
        grids = {}
        for name in ("observed_ever", "obstacles", "obstacle_ratio"):
            if name not in z:
                continue
            arr = np.asarray(z[name])
            if arr.shape != (ny, nx):
                raise SchemaError(f"{name}: expected shape ({ny}, {nx}), got {arr.shape}", path)
            grids[name] = arr
        ratio = grids.get("obstacle_ratio")
        return cls(
            (float(origin[0]), float(origin[1])),
            float(res[0]),
            (ny, nx),
            stamps,
            observed.astype(np.uint8, copy=False),
            grids["observed_ever"].astype(bool),
            grids["obstacles"].astype(bool),
            np.zeros((ny, nx), np.float32) if ratio is None else ratio.astype(np.float32),
        )
