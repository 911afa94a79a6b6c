"""Configuration: one frozen dataclass per stage, defaults in code, YAML layered on top.

``load_config(path)`` starts from the defaults, overlays ``configs/default.yaml``-style
YAML (only the keys given), validates names and types, and returns a frozen
``FippConfig``. ``FippConfig.to_dict()`` is what every output records as its
effective configuration.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml

from ..errors import BadInputError
from .detect import DetectConfig
from .experiment import ExperimentConfig
from .extract import ExtractConfig
from .ingest import IngestConfig
from .plan import PlanConfig
from .report import ReportConfig
from .simulate import SimulateConfig
from .validate import ValidateConfig

__all__ = [
    "DetectConfig",
    "ExperimentConfig",
    "ExtractConfig",
    "FippConfig",
    "IngestConfig",
    "PlanConfig",
    "ReportConfig",
    "SimulateConfig",
    "ValidateConfig",
    "load_config",
    "replace_path",
]

T = TypeVar("T")
MAX_INT_SETTING = 2**53  # integers beyond this are no count, size or seed fipp can use


@dataclasses.dataclass(frozen=True)
class FippConfig:
    """The whole effective configuration, one section per stage."""

    ingest: IngestConfig = dataclasses.field(default_factory=IngestConfig)
    detect: DetectConfig = dataclasses.field(default_factory=DetectConfig)
    extract: ExtractConfig = dataclasses.field(default_factory=ExtractConfig)
    validate: ValidateConfig = dataclasses.field(default_factory=ValidateConfig)
    plan: PlanConfig = dataclasses.field(default_factory=PlanConfig)
    simulate: SimulateConfig = dataclasses.field(default_factory=SimulateConfig)
    report: ReportConfig = dataclasses.field(default_factory=ReportConfig)
    experiment: ExperimentConfig = dataclasses.field(default_factory=ExperimentConfig)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able dict (tuples become lists)."""
        result: dict[str, Any] = json.loads(json.dumps(dataclasses.asdict(self)))
        return result


def _coerce(value: Any, annotation: Any, where: str) -> Any:
    """Check ``value`` against a field annotation; convert lists to tuples, ints to floats."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _coerce(value, arg, where)
            except BadInputError as exc:
                errors.append(exc)
        raise errors[0] if errors else BadInputError(f"{where}: bad value {value!r}")
    if origin is typing.Literal:
        if value not in args:
            raise BadInputError(f"{where}: {value!r} is not one of {', '.join(map(repr, args))}")
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise BadInputError(f"{where}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise BadInputError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=False)))
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise BadInputError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):  # no setting means anything by NaN or infinity
            raise BadInputError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise BadInputError(f"{where}: expected an integer, got {value!r}")
        if abs(value) > MAX_INT_SETTING:
            raise BadInputError(f"{where}: expected an integer of at most {MAX_INT_SETTING}, got {value!r}")
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise BadInputError(f"{where}: expected true or false, got {value!r}")
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise BadInputError(f"{where}: expected a string, got {value!r}")
        return value
    if isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
        return _build(annotation, value, where)
    raise BadInputError(f"{where}: unsupported setting type {annotation!r}")  # pragma: no cover


def _build(cls: type[T], data: Any, where: str, base: T | None = None) -> T:
    """Overlay the mapping ``data`` on ``base`` (or the class defaults)."""
    if not isinstance(data, Mapping):
        raise BadInputError(f"{where}: expected a mapping, got {data!r}")
    base = cls() if base is None else base
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names)
    if unknown:
        raise BadInputError(
            f"{where}: unknown setting(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}"
        )
    changes = {}
    for key, value in data.items():
        current = getattr(base, key)
        if dataclasses.is_dataclass(current) and isinstance(value, Mapping):
            changes[key] = _build(type(current), value, f"{where}.{key}", current)
        else:
            changes[key] = _coerce(value, hints[key], f"{where}.{key}")
    result = dataclasses.replace(base, **changes)  # type: ignore[type-var]
    validate = getattr(result, "validate", None)
    if callable(validate):
        try:
            validate()
        except ValueError as exc:
            raise BadInputError(f"{where}: {exc}") from None
    return result


def config_from_dict(data: Mapping[str, Any] | None, base: FippConfig | None = None) -> FippConfig:
    """Overlay a (possibly partial) nested mapping on ``base`` or the defaults."""
    return _build(FippConfig, data or {}, "config", base)


def load_config(path: str | Path | None = None, base: FippConfig | None = None) -> FippConfig:
    """Defaults, then the YAML file at ``path`` (if any) on top. Safe YAML only."""
    if path is None:
        return base or FippConfig()
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise BadInputError(f"cannot read config: {exc.strerror}", path) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise BadInputError(f"not valid YAML: {_yaml_cause(exc)}", path) from None
    except RecursionError:
        raise BadInputError("not valid YAML: nested too deeply", path) from None
    try:
        return config_from_dict(data or {}, base)
    except BadInputError as exc:
        raise BadInputError(exc.message, path) from None


def _yaml_cause(exc: yaml.YAMLError) -> str:
    """One line: what is wrong and where (``yaml``'s own text spans four lines)."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or getattr(exc, "context", None) or type(exc).__name__
    where = f" at line {mark.line + 1} column {mark.column + 1}" if mark is not None else ""
    return f"{problem}{where}"


def replace_path(cfg: FippConfig, dotted: str, value: Any) -> FippConfig:
    """Return ``cfg`` with one setting (``"extract.resolution_m"``) changed, validated."""
    node: dict[str, Any] = {}
    cur = node
    parts = dotted.split(".")
    for part in parts[:-1]:
        cur = cur.setdefault(part, {})
    cur[parts[-1]] = value
    return config_from_dict(node, cfg)
