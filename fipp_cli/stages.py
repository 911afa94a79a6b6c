"""The stage registry: every stage of the job, what it reads, which settings it depends on.

A stage is one module with a ``compute(ctx: StageContext) -> StageOutput`` function and one
entry in :data:`STAGES`. The runner (``fipp_cli.pipeline.runner``) hashes what the entry
declares (the files it reads, the settings it depends on, the request parameters of the
command that asked) and skips the stage when the hashes equal those of its last record in
``session.json`` and every output it wrote still hashes as recorded. See
``docs/development.md`` ("Adding a stage").
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from . import layout
from .errors import UsageError

if TYPE_CHECKING:  # pragma: no cover
    from .config import FippConfig
    from .session import Session

Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class StageOutput:
    """What a stage's compute returns: the files it wrote, the summary recorded for it, and a
    typed result for the command that asked (not recorded)."""

    outputs: tuple[str, ...]
    summary: dict[str, Any] = field(default_factory=dict)
    result: Any = None


@dataclass
class StageContext:
    """What a stage's compute gets: the session, the configuration, its request parameters,
    a progress callback and objects shared between the stages of one run (the flow field:
    ``flow.stage.shared_field``)."""

    session: Session
    cfg: FippConfig
    params: Any = None
    progress: Progress = lambda done, total: None
    source: Path | None = None  # the recording (ingest only)
    fmt: str | None = None  # its --format override (ingest only)
    shared: dict[str, Any] = field(default_factory=dict)


class Compute(Protocol):
    def __call__(self, ctx: StageContext) -> StageOutput: ...


@dataclass(frozen=True)
class Stage:
    """One stage of the job.

    ``reads``: session files hashed as its inputs (an absent one hashes as null);
    ``upstream``: stages that must be current before it runs; ``settings``: configuration
    sections or dotted keys it depends on (``"*"``: all of it); ``hash_upstream``: its inputs
    also include the upstream stages' records (the report shows their errors too);
    ``may_fail``: under ``fipp run`` a FippError of this stage is recorded and the job goes on.
    """

    name: str
    module: str
    upstream: tuple[str, ...] = ()
    reads: tuple[str, ...] = ()
    settings: tuple[str, ...] = ()
    hash_upstream: bool = False
    may_fail: bool = False

    def compute(self) -> Compute:
        """The stage's compute function (its module is imported on first use)."""
        fn: Compute = importlib.import_module(self.module).compute
        return fn


#: Every stage, in the order they run.
STAGES: tuple[Stage, ...] = (
    Stage("ingest", "fipp_cli.ingest.stage",
          settings=("ingest", "detect.cloud", "detect.laser", "detect.tracking", "detect.model_path")),
    Stage("extract", "fipp_cli.flow.stage", upstream=("ingest",), reads=(layout.TRACKS, layout.VISIBILITY),
          settings=("extract",)),
    Stage("validate", "fipp_cli.validate.stage", upstream=("ingest", "extract"),
          reads=(layout.TRACKS, layout.VISIBILITY, layout.FLOW),
          settings=("validate", "extract"),  # leave-one-out and forecasts rebuild fields with the extract settings
          may_fail=True),
    Stage("plan", "fipp_cli.plan.stage", upstream=("ingest", "extract"),
          reads=(layout.TRACKS, layout.VISIBILITY, layout.FLOW),
          settings=("plan", "report.compare_planners", "report.query_min_speed_mps", "report.query_margin_m",
                    "report.query_min_length_m", "extract.dynamics_resolution_m", "extract.dynamics_bins",
                    "extract.dynamics_tau_s", "extract.dynamics_min_speed_mps", "extract.dynamics_prior_weight"),
          may_fail=True),
    Stage("score", "fipp_cli.detect.stage", upstream=("ingest",), reads=(layout.TRACKS, layout.POSES),
          settings=("detect.score_gate_m", "detect.cloud.max_range_m", "ingest.tf_tolerance_s"), may_fail=True),
    Stage("report", "fipp_cli.report.stage", upstream=("ingest", "extract", "validate", "plan", "score"),
          settings=("*",),  # the report shows the whole effective configuration
          hash_upstream=True),
)
STAGE_NAMES: tuple[str, ...] = tuple(s.name for s in STAGES)


def stage(name: str) -> Stage:
    """The registry entry of ``name``."""
    for s in STAGES:
        if s.name == name:
            return s
    raise UsageError(f"no stage {name!r}; stages: {', '.join(STAGE_NAMES)}")


def plan_until(target: str) -> tuple[Stage, ...]:
    """``target`` and every stage it needs, in run order."""
    need = {target}
    for s in reversed(STAGES):
        if s.name in need:
            need.update(s.upstream)
    stage(target)
    return tuple(s for s in STAGES if s.name in need)


def digest(*parts: Any) -> str:
    """Stable 16-hex-digit hash of JSON-able parts (dataclasses as dicts, paths as text)."""
    blob = json.dumps(parts, sort_keys=True, default=_jsonable).encode()
    return hashlib.sha256(blob).hexdigest()[:16]


def _jsonable(obj: Any) -> Any:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    return str(obj)


def settings_hash(config: Mapping[str, Any], settings: tuple[str, ...]) -> str:
    """Hash of the settings a stage depends on, from ``FippConfig.to_dict()``."""
    parts: list[Any] = []
    for name in settings:
        if name == "*":
            parts.append(config)
            continue
        node: Any = config
        for key in name.split("."):
            node = node[key]
        parts.append({name: node})
    return digest(parts)
