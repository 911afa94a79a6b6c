"""Configuration: one frozen dataclass per stage, defaults in code, YAML layered on top.

``load_config(path)`` starts from the defaults, overlays ``configs/default.yaml``-style
YAML (only the keys given), validates names and types, and returns a frozen
``FippConfig``. ``FippConfig.to_dict()`` is what every output records as its
effective configuration.

A config file is UTF-8 text (a UTF-8 byte-order mark is accepted), at most 1 MiB, read
with :class:`ConfigLoader`: safe YAML (no tags that build objects), no duplicate keys, and
plain scalars typed by YAML 1.2's core schema restricted to decimal numbers, so that no
spelling means one number to PyYAML's YAML 1.1 and another to a YAML 1.2 tool:

- integers: ``0`` or ``[-+]?[1-9][0-9]*`` (``+1``, ``-3``, ``1000``);
- floats: a decimal point or an exponent, ``[-+]?(.[0-9]+|[0-9]+.[0-9]*)([eE][-+]?[0-9]+)?``
  or ``[-+]?[0-9]+[eE][-+]?[0-9]+`` (``.5``, ``1.``, ``+1.0``, ``1e3``, ``2.5E-3``), and
  ``.inf``/``.nan`` (then refused: no setting is infinite);
- booleans ``true``/``false`` (also ``True``, ``TRUE``, ...), null ``null``/``~``/empty;
- everything else is a string, so a number setting given one is refused: ``1:30`` (YAML 1.1:
  90), ``0x10`` (16), ``0o17`` and ``017`` (15; YAML 1.2: 15 and 17), ``1_000`` (1000),
  ``0b11``, ``yes``/``no``/``on``/``off`` (1.1 booleans) and dates.

Errors in settings are :class:`SettingError`: they name the dotted setting, so that the
command line can name the option a value came from (``--resolution 0: must be > 0``).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import stat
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
    "ConfigLoader",
    "DetectConfig",
    "ExperimentConfig",
    "ExtractConfig",
    "FippConfig",
    "IngestConfig",
    "PlanConfig",
    "ReportConfig",
    "SettingError",
    "SimulateConfig",
    "ValidateConfig",
    "load_config",
    "load_config_lines",
    "read_config_file",
    "replace_path",
]

T = TypeVar("T")
MAX_INT_SETTING = 2**53  # integers beyond this are no count, size or seed fipp can use
MAX_CONFIG_BYTES = 1 << 20  # a config file is a page of settings; more is not one (and /dev/zero never ends)


class SettingError(BadInputError):
    """A setting's value cannot be used; ``setting`` is its dotted key (``extract.resolution_m``).

    ``detail`` is the cause without the setting's name (``must be > 0``), so that the CLI can
    say which option or file line the value came from; ``str()`` alone names the setting.
    """

    def __init__(self, setting: str, detail: str, path: str | Path | None = None, value: Any = None,
                 message: str | None = None) -> None:
        super().__init__(message if message is not None else f"{setting}: {detail}", path)
        self.setting = setting
        self.detail = detail
        self.value = value


#: the plain scalars read as numbers (module docstring); every other spelling is a string
INT_SCALAR = re.compile(r"^[-+]?(?:0|[1-9][0-9]*)$")
FLOAT_SCALAR = re.compile(r"^(?:[-+]?(?:\.[0-9]+|[0-9]+\.[0-9]*)(?:[eE][-+]?[0-9]+)?|[-+]?[0-9]+[eE][-+]?[0-9]+"
                          r"|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$")
#: what YAML 1.1 (PyYAML's safe_load) would have read as a number: named in the refusal
_YAML11_NUMBER = re.compile(r"^[-+]?(?:0[0-7_]+|0x[0-9a-fA-F_]+|0o[0-7_]+|0b[01_]+|[0-9][0-9_]*(?::[0-5]?[0-9])+"
                            r"(?:\.[0-9_]*)?|[0-9][0-9_]*(?:\.[0-9_]*)?(?:[eE][-+][0-9]+)?)$")


class ConfigLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` with the YAML 1.2 core schema's plain scalars and duplicate keys refused.

    PyYAML implements YAML 1.1, where ``1:30`` is the integer 90, ``017`` is 15 and ``yes`` is
    true, and a repeated key silently keeps its last value; each of these gave a silently
    wrong configuration. Only plain scalars are typed here; explicit tags stay safe ones.
    """

    def construct_yaml_int(self, node: yaml.Node) -> int:
        """Decimal integers only: ``!!int "1:30"`` or ``!!int 0x10`` is refused, not 90 or 16."""
        text = str(self.construct_scalar(node))  # type: ignore[arg-type]
        if not INT_SCALAR.match(text):
            raise yaml.constructor.ConstructorError(None, None, f"{text!r} is not a decimal integer",
                                                    node.start_mark)
        return int(text)

    def construct_yaml_float(self, node: yaml.Node) -> float:
        """Decimal numbers only (``!!float 3`` is 3.0; ``!!float 1:30.5`` is refused)."""
        text = str(self.construct_scalar(node))  # type: ignore[arg-type]
        if not (FLOAT_SCALAR.match(text) or INT_SCALAR.match(text)):
            raise yaml.constructor.ConstructorError(None, None, f"{text!r} is not a decimal number",
                                                    node.start_mark)
        low = text.lower()
        return float(low.replace(".inf", "inf").replace(".nan", "nan"))

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        """A mapping whose keys are all different: a repeated key is refused, naming both lines."""
        self.flatten_mapping(node)
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:  # an unhashable key: SafeLoader refuses it below
                continue
            if first is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first given at line {first + 1})", key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


ConfigLoader.yaml_implicit_resolvers = {}  # none of YAML 1.1's: only the four below
ConfigLoader.add_implicit_resolver("tag:yaml.org,2002:null", re.compile(r"^(?:~|null|Null|NULL|)$"),
                                   ["~", "n", "N", ""])
ConfigLoader.add_implicit_resolver("tag:yaml.org,2002:bool", re.compile(r"^(?:true|True|TRUE|false|False|FALSE)$"),
                                   list("tTfF"))
ConfigLoader.add_implicit_resolver("tag:yaml.org,2002:int", INT_SCALAR, list("-+0123456789"))
ConfigLoader.add_implicit_resolver("tag:yaml.org,2002:float", FLOAT_SCALAR, list("-+.0123456789"))
ConfigLoader.add_constructor("tag:yaml.org,2002:int", ConfigLoader.construct_yaml_int)
ConfigLoader.add_constructor("tag:yaml.org,2002:float", ConfigLoader.construct_yaml_float)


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


def _key(where: str) -> str:
    """The dotted setting of a place (``extract.radius_m[1]`` -> ``extract.radius_m``)."""
    return where.split("[", 1)[0]


def _refuse(where: str, detail: str, value: Any = None) -> SettingError:
    return SettingError(_key(where), detail, value=value, message=f"{where or 'the configuration'}: {detail}")


def _not_decimal(value: Any) -> str:
    """Why a string that YAML 1.1 reads as a number is not one here (``1:30``, ``0x10``, ``1_000``)."""
    if isinstance(value, str) and _YAML11_NUMBER.match(value):
        return " (fipp reads decimal numbers only: no sexagesimal, hex, octal, binary or '_'; docs/robustness.md)"
    return ""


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
        raise errors[0] if errors else _refuse(where, f"bad value {value!r}", value)
    if origin is typing.Literal:
        if value not in args:
            raise _refuse(where, f"{value!r} is not one of {', '.join(map(repr, args))}", value)
        return value
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise _refuse(where, f"expected a list, got {value!r}", value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{where}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise _refuse(where, f"expected {len(args)} values, got {len(value)}", value)
        return tuple(_coerce(v, a, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=False)))
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _refuse(where, f"expected a number, got {value!r}{_not_decimal(value)}", value)
        if not math.isfinite(float(value)):  # no setting means anything by NaN or infinity
            raise _refuse(where, f"expected a finite number, got {value!r}", value)
        return float(value)
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise _refuse(where, f"expected an integer, got {value!r}{_not_decimal(value)}", value)
        if abs(value) > MAX_INT_SETTING:
            raise _refuse(where, f"expected an integer of at most {MAX_INT_SETTING}, got {value!r}", value)
        return value
    if annotation is bool:
        if not isinstance(value, bool):
            raise _refuse(where, f"expected true or false, got {value!r}", value)
        return value
    if annotation is str:
        if not isinstance(value, str):
            raise _refuse(where, f"expected a string, got {value!r}", value)
        return value
    if isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
        return _build(annotation, value, where)
    raise _refuse(where, f"unsupported setting type {annotation!r}")  # pragma: no cover


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _invalid(where: str, cause: str, names: set[str], changed: Mapping[str, Any]) -> SettingError:
    """A section's ``validate()`` refusal, attributed to the setting it names (a changed one first).

    ``radius_m must be > 0`` becomes setting ``extract.radius_m``, detail ``must be > 0``.
    """
    named = [w for w in re.findall(r"[a-z][a-z0-9_]*", cause) if w in names]
    given = [w for w in named if w in changed]
    if not (given or named):
        return SettingError(where, cause, message=f"{where or 'the configuration'}: {cause}")
    leaf = (given or named)[0]
    detail = cause[len(leaf):].lstrip(" :") if cause.startswith(leaf + " ") else cause
    setting = _join(where, leaf)
    message = f"{where}.{cause}" if where and cause.startswith(leaf + " ") else f"{setting}: {detail}"
    return SettingError(setting, detail, value=changed.get(leaf), message=message)


def _build(cls: type[T], data: Any, where: str, base: T | None = None) -> T:
    """Overlay the mapping ``data`` on ``base`` (or the class defaults)."""
    if not isinstance(data, Mapping):
        raise _refuse(where, f"expected a mapping, got {data!r}", data)
    base = cls() if base is None else base
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(data) - names, key=str)
    if unknown:
        raise SettingError(_join(where, str(unknown[0])),
                           f"unknown setting(s) {', '.join(map(str, unknown))}; known: {', '.join(sorted(names))}",
                           message=f"{where or 'the configuration'}: unknown setting(s) "
                                   f"{', '.join(map(str, unknown))}; known: {', '.join(sorted(names))}")
    changes = {}
    for key, value in data.items():
        current = getattr(base, key)
        if dataclasses.is_dataclass(current) and isinstance(value, Mapping):
            changes[key] = _build(type(current), value, _join(where, key), current)
        else:
            changes[key] = _coerce(value, hints[key], _join(where, key))
    result = dataclasses.replace(base, **changes)  # type: ignore[type-var]
    validate = getattr(result, "validate", None)
    if callable(validate):
        try:
            validate()
        except ValueError as exc:
            raise _invalid(where, str(exc), names, data) from None
    return result


def config_from_dict(data: Mapping[str, Any] | None, base: FippConfig | None = None) -> FippConfig:
    """Overlay a (possibly partial) nested mapping on ``base`` or the defaults."""
    return _build(FippConfig, data or {}, "", base)


def read_config_file(path: str | Path) -> tuple[Any, dict[str, int]]:
    """The YAML document of a config file, and the line (1-based) of every dotted key in it.

    Refuses, naming the file: what is not a regular file or FIFO, more than 1 MiB, text that is
    not UTF-8 (UTF-16 and UTF-32 are named; a UTF-8 byte-order mark is dropped), and YAML
    that :class:`ConfigLoader` refuses (with its line and column).
    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
        if not (stat.S_ISREG(mode) or stat.S_ISFIFO(mode)):
            raise BadInputError("not a regular file (a config is a YAML text file)", path)
        with path.open("rb") as f:
            raw = f.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise BadInputError(f"cannot read config: {exc.strerror or exc}", path) from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise BadInputError(f"more than {MAX_CONFIG_BYTES // 1024} KiB: not a config file", path)
    text = _decode(raw, path)
    loader = ConfigLoader(text)
    try:
        node = loader.get_single_node()
        data = loader.construct_document(node) if node is not None else None
    except yaml.YAMLError as exc:
        raise BadInputError(f"not valid YAML: {_yaml_cause(exc)}", path) from None
    except RecursionError:
        raise BadInputError("not valid YAML: nested too deeply", path) from None
    finally:
        loader.dispose()
    lines: dict[str, int] = {}
    if node is not None:
        _key_lines(node, "", lines, 0)
    return data, lines


def _decode(raw: bytes, path: Path) -> str:
    """UTF-8 text (without its byte-order mark), else a refusal saying what the bytes are."""
    for bom, name in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
                      (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16")):
        if raw.startswith(bom):
            raise BadInputError(f"{name} text (byte-order mark {bom.hex()}); a config must be UTF-8 text", path)
    raw = raw.removeprefix(b"\xef\xbb\xbf")
    if b"\x00" in raw:
        raise BadInputError(f"binary data (a NUL byte at offset {raw.index(0)}); a config must be UTF-8 text", path)
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        raise BadInputError(f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at line {line}, offset {exc.start}); "
                            "a config must be UTF-8 text", path) from None


def _key_lines(node: yaml.Node, where: str, lines: dict[str, int], depth: int) -> None:
    """Record ``dotted key -> line`` for the mappings of a composed document (aliases once)."""
    if not isinstance(node, yaml.MappingNode) or depth > 16:
        return
    for key_node, value_node in node.value:
        if isinstance(key_node, yaml.ScalarNode):
            dotted = _join(where, str(key_node.value))
            lines.setdefault(dotted, key_node.start_mark.line + 1)
            _key_lines(value_node, dotted, lines, depth + 1)


def load_config(path: str | Path | None = None, base: FippConfig | None = None) -> FippConfig:
    """Defaults, then the YAML file at ``path`` (if any) on top. Safe YAML only."""
    return load_config_lines(path, base)[0]


def load_config_lines(path: str | Path | None = None,
                      base: FippConfig | None = None) -> tuple[FippConfig, dict[str, int]]:
    """:func:`load_config`, plus the line of every key the file set (the CLI names them)."""
    if path is None:
        return base or FippConfig(), {}
    data, lines = read_config_file(path)
    try:
        return config_from_dict(data or {}, base), lines
    except SettingError as exc:
        line = lines.get(exc.setting)
        at = f"line {line}: " if line is not None else ""
        raise SettingError(exc.setting, exc.detail, path, exc.value, f"{at}{exc.message}") from None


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
