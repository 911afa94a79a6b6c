"""``fipp compare``: a metrics.json against a baseline, per metric direction and tolerance.

Each metric key is matched against :data:`RULES` (first match wins; ``--tolerance`` patterns
given on the command line come first). A rule says which direction is worse and how far a
metric may move that way before it counts:

- ``lower``: lower is better; worse when ``current - baseline > allowed``;
- ``higher``: higher is better; worse when ``baseline - current > allowed``;
- ``match``: no better direction, the value should stay put (counts of what was read, the
  grid, the query); worse when ``|current - baseline| > allowed``;
- ``info``: reported when it changed, never worse (timings, which depend on the machine).

``allowed = max(abs, rel * |baseline|)``. Booleans count as 1 (true) and 0 (false). A metric
of the baseline that is missing from the current file, or became undefined (null), is worse
(unless ``info``); a new one is reported as added. docs/report.md has the table.
"""

from __future__ import annotations

import fnmatch
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from ..errors import BadInputError, UsageError

Direction = Literal["lower", "higher", "match", "info"]


@dataclass(frozen=True)
class Rule:
    """Direction and tolerance of the metrics whose key matches ``pattern`` (fnmatch)."""

    pattern: str
    direction: Direction
    abs: float = 0.0
    rel: float = 0.0

    def allowed(self, baseline: float) -> float:
        return max(self.abs, self.rel * abs(baseline))


#: The default rules, first match wins (docs/report.md explains each).
RULES: tuple[Rule, ...] = (
    Rule("*.planning_ms", "info"),
    Rule("*.seconds", "info"),
    Rule("flow.mean_direction_deg", "info"),  # an angle: wraps at +-180, judged by flow.coherence instead
    Rule("plan.query.flow_direction_deg", "info"),  # the same; the query's start and goal are compared
    Rule("recording.size_mb", "info"),  # the container's bytes: re-encoding is not a regression
    Rule("plan.*.path_points", "info"),  # resolution of a path, not its quality
    Rule("validate.passed", "higher"),
    Rule("*_beats_cvm", "higher"),
    Rule("plan.*.failed", "lower"),
    Rule("validate.threshold_m", "match"),
    Rule("validate.*.tracks", "match"),
    Rule("validate.*.cases", "match"),
    Rule("validate.forecast_origins", "match"),
    Rule("validate.*_m", "lower", abs=0.01, rel=0.05),  # every error in metres
    Rule("plan.query.*", "match", abs=0.05),  # the automatic query follows the field: 5 cm
    Rule("plan.*_vs_shortest.delta_min_pedestrian_distance_m", "higher", abs=0.05, rel=0.10),
    Rule("plan.*_vs_shortest.delta_length_m", "info"),  # a trade-off against the flow cost
    Rule("plan.*_vs_shortest.delta_*", "lower", abs=0.1, rel=0.05),  # flow, fipp cost, counter-flow vs shortest
    Rule("plan.*.min_pedestrian_distance_m", "higher", abs=0.05, rel=0.10),
    Rule("plan.shortest.length_m", "lower", abs=0.05, rel=0.01),
    Rule("plan.*.length_m", "match", abs=0.2, rel=0.05),
    Rule("plan.*.counterflow_m", "lower", abs=0.2, rel=0.05),
    Rule("plan.*cost", "lower", abs=0.1, rel=0.05),  # cost, flow_cost, fipp_cost
    Rule("plan.*.expanded", "lower", abs=10, rel=0.25),  # work done by the search
    Rule("tracking.mota", "higher", abs=0.01),  # tracks against ground truth
    Rule("tracking.idf1", "higher", abs=0.01),
    Rule("tracking.precision", "higher", abs=0.01),
    Rule("tracking.recall", "higher", abs=0.01),
    Rule("tracking.motp_m", "lower", abs=0.005, rel=0.05),
    Rule("tracking.id_switches", "lower", abs=1),
    Rule("tracking.false_positives", "lower", abs=2, rel=0.05),
    Rule("tracking.misses", "lower", abs=2, rel=0.05),
    Rule("tracking.*", "match"),  # the truth counted and the gate
    Rule("detect.*", "match", abs=1, rel=0.02),  # what the detector found
    Rule("recording.*", "match", rel=1e-4),  # the same input read the same way
    Rule("flow.frames", "match"),
    Rule("flow.grid_*", "match"),
    Rule("flow.resolution_m", "match"),
    Rule("flow.*", "match", abs=0.01, rel=0.02),  # known shares, speeds, coherence
    Rule("*", "match", rel=0.02),
)


@dataclass(frozen=True)
class Change:
    """One metric compared."""

    key: str
    baseline: Any
    current: Any
    status: str  # ok | worse | better | changed | missing | added | undefined
    direction: str
    allowed: float | None
    delta: float | None

    def to_dict(self) -> dict[str, Any]:
        return {"key": self.key, "baseline": self.baseline, "current": self.current, "status": self.status,
                "direction": self.direction, "allowed": self.allowed, "delta": self.delta}


@dataclass
class Comparison:
    """Every metric of both files, compared."""

    changes: list[Change] = field(default_factory=list)
    current_path: str = ""
    baseline_path: str = ""

    @property
    def worse(self) -> list[Change]:
        return [c for c in self.changes if c.status in ("worse", "missing", "undefined")]

    @property
    def passed(self) -> bool:
        return not self.worse

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for c in self.changes:
            out[c.status] = out.get(c.status, 0) + 1
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "passed": self.passed,
            "current": self.current_path,
            "baseline": self.baseline_path,
            "counts": self.counts(),
            "worse": [c.to_dict() for c in self.worse],
            "changed": [c.to_dict() for c in self.changes if c.status not in ("ok",)],
        }


def parse_tolerance(text: str) -> Rule:
    """``KEY=VAL`` -> a rule: VAL ``0.05`` (absolute), ``5%`` (relative) or ``ignore``.

    KEY is a metric key or an fnmatch pattern (``validate.*_m``); the direction stays the one
    of the default rule that matches (``match`` for unknown keys)."""
    key, sep, val = text.partition("=")
    key, val = key.strip(), val.strip()
    if not sep or not key or not val:
        raise UsageError(
            f"--tolerance wants KEY=VALUE (e.g. validate.loo.mean_error_m=0.05 or 'plan.*=10%'), got {text!r}")
    if val.lower() == "ignore":
        return Rule(key, "info")
    try:
        if val.endswith("%"):
            rel, ab = float(val[:-1]) / 100.0, 0.0
        else:
            rel, ab = 0.0, float(val)
    except ValueError:
        raise UsageError(f"--tolerance {key}: {val!r} is not a number, a percentage or 'ignore'") from None
    if not (math.isfinite(rel) and math.isfinite(ab)) or rel < 0 or ab < 0:
        raise UsageError(f"--tolerance {key}: the tolerance must be a finite number >= 0")
    return Rule(key, "match", abs=ab, rel=rel)  # direction filled in per key by rule_for


def rule_for(key: str, overrides: Iterable[Rule] = ()) -> Rule:
    """The rule that applies to ``key``: a matching override's tolerance with the default direction."""
    default = next(r for r in RULES if fnmatch.fnmatchcase(key, r.pattern))
    for o in overrides:
        if fnmatch.fnmatchcase(key, o.pattern):
            if o.direction == "info":
                return o
            return Rule(o.pattern, default.direction, o.abs, o.rel)
    return default


def read_metrics(path: str | Path) -> dict[str, Any]:
    """The flat metric dict of a metrics.json (its ``metrics`` object, or the whole file when flat)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_bytes().decode("utf-8"), parse_constant=_refuse_constant)
    except OSError as exc:
        raise BadInputError(f"cannot read metrics: {exc.strerror or exc}", path) from None
    except json.JSONDecodeError as exc:
        raise BadInputError(f"not a JSON metrics file: {exc.msg} at line {exc.lineno} column {exc.colno}",
                            path) from None
    except UnicodeDecodeError:
        raise BadInputError("not a JSON metrics file: not UTF-8 text", path) from None
    except ValueError as exc:  # NaN or Infinity: metrics.json writes an undefined metric as null
        raise BadInputError(f"not a metrics file: {exc}", path) from None
    except RecursionError:
        raise BadInputError("not a metrics file: JSON nested too deeply", path) from None
    if isinstance(doc, dict) and isinstance(doc.get("metrics"), dict):
        doc = doc["metrics"]
    if not isinstance(doc, dict):
        raise BadInputError("not a metrics file (expected an object with a 'metrics' object)", path)
    bad = [k for k, v in doc.items() if not (v is None or isinstance(v, (bool, int, float)))]
    if bad:
        raise BadInputError(f"metrics must be numbers, booleans or null; {bad[0]!r} is not", path)
    inf = [k for k, v in doc.items() if isinstance(v, float) and not math.isfinite(v)]
    if inf:  # a literal beyond the double range (1e400) parses as infinity; metrics.json writes none
        raise BadInputError(f"metric {inf[0]!r} is beyond the range of a double (parses as {doc[inf[0]]}), "
                            "not a measurement", path)
    big = [k for k, v in doc.items() if isinstance(v, int) and not isinstance(v, bool) and abs(v) > 2**53]
    if big:
        raise BadInputError(f"metric {big[0]!r} is an integer beyond 2**53, not a measurement", path)
    if doc and all(v is None for v in doc.values()):
        raise BadInputError(f"none of its {len(doc)} metrics is defined (all null): nothing to compare", path)
    return doc


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"{name} is no metric value (metrics.json writes an undefined metric as null)")


def _value(v: Any) -> float | None:
    if v is None:
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def compare_metrics(current: dict[str, Any], baseline: dict[str, Any], overrides: Iterable[Rule] = ()) -> Comparison:
    """Compare two flat metric dicts (see the module docstring)."""
    overrides = list(overrides)
    out = Comparison()
    for key in sorted(set(baseline) | set(current)):
        rule = rule_for(key, overrides)
        b, c = baseline.get(key), current.get(key)
        bv, cv = _value(b), _value(c)
        if key not in current:
            status = "changed" if rule.direction == "info" else "missing"
            out.changes.append(Change(key, b, None, status, rule.direction, None, None))
            continue
        if key not in baseline:
            out.changes.append(Change(key, None, c, "added", rule.direction, None, None))
            continue
        if bv is None or cv is None:
            if bv is None and cv is None:
                status = "ok"
            elif bv is None:
                status = "added"
            else:
                status = "changed" if rule.direction == "info" else "undefined"
            out.changes.append(Change(key, b, c, status, rule.direction, None, None))
            continue
        delta = cv - bv
        allowed = None if rule.direction == "info" else rule.allowed(bv)
        if delta == 0:
            status = "ok"
        elif rule.direction == "info":
            status = "changed"
        elif rule.direction == "match":
            assert allowed is not None
            status = "worse" if abs(delta) > allowed + 1e-12 else "changed"
        else:
            assert allowed is not None
            worse_by = delta if rule.direction == "lower" else -delta
            if worse_by > allowed + 1e-12:
                status = "worse"
            elif worse_by < 0:
                status = "better"
            else:
                status = "changed"
        out.changes.append(Change(key, b, c, status, rule.direction, allowed, round(delta, 9)))
    return out


def compare_files(current: str | Path, baseline: str | Path, overrides: Iterable[Rule] = ()) -> Comparison:
    """Read and compare two metrics files."""
    res = compare_metrics(read_metrics(current), read_metrics(baseline), overrides)
    res.current_path, res.baseline_path = str(current), str(baseline)
    return res


def show(v: Any, none: str = "-") -> str:
    """A metric's value as text (floats to 6 significant digits, ``none`` for a missing one)."""
    if v is None:
        return none
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def format_comparison(res: Comparison) -> list[str]:
    """Text lines: what changed (worse first), then a one-line summary."""
    order = {"worse": 0, "missing": 0, "undefined": 0, "better": 1, "changed": 2, "added": 3}
    rows = sorted((c for c in res.changes if c.status != "ok"), key=lambda c: (order.get(c.status, 9), c.key))
    lines = []
    if rows:
        w = max(len(c.key) for c in rows)
        lines.append(f"{'metric':<{w}}  {'baseline':>12}  {'current':>12}  {'delta':>11}  {'allowed':>9}  status")
        for c in rows:
            lines.append(
                f"{c.key:<{w}}  {show(c.baseline):>12}  {show(c.current):>12}  {show(c.delta):>11}  "
                f"{show(c.allowed):>9}  "
                f"{c.status.upper() if c.status in ('worse', 'missing', 'undefined') else c.status}"
                f" ({c.direction})"
            )
    n = res.counts()
    summary = ", ".join(
        f"{n[k]} {k}" for k in ("worse", "missing", "undefined", "better", "changed", "added", "ok") if k in n
    )
    lines.append(f"{len(res.changes)} metrics: {summary}")
    return lines


# --- a batch of sessions against a folder of baselines --------------------------------------


@dataclass
class SessionComparison:
    """One session of a batch against its baseline; ``problem`` when either side is missing."""

    name: str
    comparison: Comparison | None = None
    problem: str | None = None
    kind: str = ""  # no-baseline | no-session | no-metrics, when problem is set

    @property
    def passed(self) -> bool:
        return self.problem is None and self.comparison is not None and self.comparison.passed

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"name": self.name, "passed": self.passed, "problem": self.problem}
        if self.comparison is not None:
            doc.update(self.comparison.to_dict())
            doc["passed"] = self.passed
        return doc


@dataclass
class BatchComparison:
    """Every session of a ``fipp run -o OUT`` folder against the baselines of a folder."""

    sessions: list[SessionComparison] = field(default_factory=list)
    current_dir: str = ""
    baseline_dir: str = ""

    @property
    def failed(self) -> list[SessionComparison]:
        return [s for s in self.sessions if not s.passed]

    @property
    def passed(self) -> bool:
        return not self.failed

    def to_dict(self) -> dict[str, Any]:
        return {"passed": self.passed, "current": self.current_dir, "baseline": self.baseline_dir,
                "sessions": [s.to_dict() for s in self.sessions]}


def recording_name(metrics_path: str | Path) -> str | None:
    """The recording a metrics.json was made from (its ``recording``, else ``labels.recording.name``)."""
    try:
        doc = json.loads(Path(metrics_path).read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return None
    if not isinstance(doc, dict):
        return None
    labels = doc.get("labels")
    name = doc.get("recording") or (labels.get("recording.name") if isinstance(labels, dict) else None)
    return Path(name).name if isinstance(name, str) and name and Path(name).name else None


def _session_dirs(current_dir: Path) -> list[Path]:
    """The sessions of a ``fipp run -o OUT`` folder: OUT itself for one recording, else OUT/<name>/."""
    if (current_dir / "metrics.json").is_file():
        return [current_dir]
    try:
        subs = sorted(p for p in current_dir.iterdir() if p.is_dir() and not p.name.startswith("."))
    except OSError as exc:
        raise BadInputError(f"cannot list the sessions: {exc.strerror or exc}", current_dir) from None
    return [p for p in subs if (p / "metrics.json").is_file() or (p / "session.json").is_file()]


def _baseline_for(session: Path, recording: str | None, baselines: dict[str, Path]) -> Path | None:
    """The gate's mapping: ``<recording name>.json`` (tests/regression/gate.py), else ``<session>.json``,
    else the one baseline whose recording's stem is the session's folder name (``fipp run`` names
    OUT/<name>/ after the recording without its extension)."""
    for cand in ([f"{recording}.json"] if recording else []) + [f"{session.name}.json"]:
        if cand in baselines:
            return baselines[cand]
    stems = [p for n, p in baselines.items() if Path(n[: -len(".json")]).stem == session.name]
    return stems[0] if len(stems) == 1 else None


def compare_folders(current_dir: str | Path, baseline_dir: str | Path,
                    overrides: Iterable[Rule] = ()) -> BatchComparison:
    """Compare every session of ``current_dir`` (OUT/<name>/metrics.json) with its baseline in
    ``baseline_dir`` (``<recording>.json``, the layout of tests/regression/baselines/). A session
    without a baseline, a baseline without a session and a session without metrics.json fail."""
    cur, base = Path(current_dir), Path(baseline_dir)
    overrides = list(overrides)
    try:
        baselines = {p.name: p for p in sorted(base.iterdir())
                     if p.suffix == ".json" and p.is_file() and not p.name.startswith(".")}
    except OSError as exc:
        raise BadInputError(f"cannot list the baselines: {exc.strerror or exc}", base) from None
    if not baselines:
        raise BadInputError("no baselines (<recording>.json files) in this folder", base)
    loaded = {p: read_metrics(p) for p in baselines.values()}  # a broken baseline is bad input, used or not
    sessions = _session_dirs(cur)
    if not sessions:
        raise BadInputError("no sessions (<name>/metrics.json) in this folder; is it a `fipp run -o OUT` folder?",
                            cur)
    out = BatchComparison(current_dir=str(cur), baseline_dir=str(base))
    used: set[Path] = set()
    for s in sessions:
        metrics = s / "metrics.json"
        rec = recording_name(metrics) if metrics.is_file() else None
        bpath = _baseline_for(s, rec, baselines)
        if bpath is not None:
            used.add(bpath)
        name = s.name
        if not metrics.is_file():
            out.sessions.append(SessionComparison(
                name, problem=f"session {name} has no metrics.json ({s}): did its run fail?", kind="no-metrics"))
        elif bpath is None:
            out.sessions.append(SessionComparison(
                name, problem=f"session {name} has no baseline in {base} (expected {rec or name}.json)",
                kind="no-baseline"))
        else:
            res = compare_metrics(read_metrics(metrics), loaded[bpath], overrides)
            res.current_path, res.baseline_path = str(metrics), str(bpath)
            out.sessions.append(SessionComparison(name, res))
    for n, p in baselines.items():
        if p not in used:
            stem = n[: -len(".json")]
            out.sessions.append(SessionComparison(
                stem, problem=f"baseline {n} has no session in {cur} (expected {cur}/{Path(stem).stem}/metrics.json)",
                kind="no-session"))
    return out
