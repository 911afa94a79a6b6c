"""fipp.mcap and experiment.mcap against Foxglove's published JSON schemas (tests/data/foxglove_schemas,
npm @foxglove/schemas 2.1.0): every message validates, and every schema fipp declares agrees with
the published one in every field it declares (same types, titles, enum values and bounds)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from fipp_cli.experiment.episode import EpisodeResult, EpisodeSpec
from fipp_cli.experiment.foxglove import write_experiment_mcap
from fipp_cli.pipeline import RunResult
from fipp_cli.report import foxglove as fx
from fipp_cli.report.metrics import collect, metrics_document

from .conftest import fast_config

PUBLISHED = Path(__file__).resolve().parents[1] / "data" / "foxglove_schemas"
#: the keywords fipp's schemas may use; each is compared with the published schema's
_COMPARED = ("type", "title", "minimum", "maximum", "contentEncoding", "const")
_KNOWN = {*_COMPARED, "description", "properties", "items", "oneOf"}


def published(name: str) -> dict[str, Any]:
    return json.loads((PUBLISHED / f"{name}.json").read_text())


def disagreements(declared: dict[str, Any], pub: dict[str, Any], where: str = "") -> list[str]:
    """Where ``declared`` says something the published schema does not (empty when it agrees)."""
    out = [f"{where}: keyword {k} not checked" for k in sorted(set(declared) - _KNOWN)]
    for k in _COMPARED:
        if k in declared and declared[k] != pub.get(k):
            out.append(f"{where}: {k} {declared[k]!r} != published {pub.get(k)!r}")
    if "oneOf" in declared:
        mine = [(o.get("title"), o.get("const")) for o in declared["oneOf"]]
        theirs = [(o.get("title"), o.get("const")) for o in pub.get("oneOf", [])]
        if mine != theirs:
            out.append(f"{where}: oneOf {mine} != published {theirs}")
    for name, sub in declared.get("properties", {}).items():
        if name not in pub.get("properties", {}):
            out.append(f"{where}.{name}: not a published field")
        else:
            out += disagreements(sub, pub["properties"][name], f"{where}.{name}")
    if "items" in declared:
        out += disagreements(declared["items"], pub.get("items", {}), f"{where}[]")
    return out


def undeclared(doc: Any, declared: dict[str, Any], where: str = "") -> set[str]:
    """Fields of a message that its channel's declared schema does not describe."""
    if isinstance(doc, dict):
        props = declared.get("properties", {})
        out = {f"{where}.{k}" for k in doc if k not in props}
        for k, v in doc.items():
            if k in props:
                out |= undeclared(v, props[k], f"{where}.{k}")
        return out
    if isinstance(doc, list):
        return set().union(*(undeclared(v, declared.get("items", {}), f"{where}[]") for v in doc))
    return set()


def check_file(path: Path) -> dict[str, int]:
    """Validate every message of ``path``; return the message count per topic."""
    validators = {n: jsonschema.validators.validator_for(published(n))(published(n))
                  for n in ("foxglove.Grid", "foxglove.SceneUpdate")}
    counts: dict[str, int] = {}
    checked: set[int] = set()
    with open(path, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages():
            assert schema is not None and schema.encoding == "jsonschema" and channel.message_encoding == "json"
            declared = json.loads(schema.data)
            if schema.id not in checked:  # each declared schema once
                checked.add(schema.id)
                assert declared["title"] == schema.name
                assert disagreements(declared, published(schema.name), schema.name) == []
            doc = json.loads(message.data)
            errors = [f"{'/'.join(map(str, e.absolute_path))}: {e.message[:200]}"
                      for e in validators[schema.name].iter_errors(doc)]
            assert errors == [], (channel.topic, errors[:5])
            assert undeclared(doc, declared) == set(), channel.topic
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


def test_fipp_schemas_agree_with_the_published_ones() -> None:
    assert disagreements(fx.GRID_SCHEMA, published("foxglove.Grid"), "Grid") == []
    assert disagreements(fx.SCENE_UPDATE_SCHEMA, published("foxglove.SceneUpdate"), "SceneUpdate") == []


def test_the_comparison_catches_a_wrong_schema() -> None:
    """A mistyped field, a field Foxglove does not know and a wrong enum value are each reported."""
    bad = json.loads(json.dumps(fx.GRID_SCHEMA))
    bad["properties"]["column_count"]["type"] = "number"
    bad["properties"]["colour"] = {"type": "string"}
    bad["properties"]["fields"]["items"]["properties"]["type"]["oneOf"][7]["const"] = 9
    found = disagreements(bad, published("foxglove.Grid"), "Grid")
    assert len(found) == 3 and any("colour" in f for f in found) and any("column_count" in f for f in found)


@pytest.mark.slow
def test_every_fipp_mcap_message_follows_the_published_schema(sample_run: RunResult, tmp_path: Path) -> None:
    """fipp.mcap of the sample session, rewritten with a few arrows per frame (the same builders; the
    published schemas' Python validator takes about 50 us per arrow, and a frame has hundreds)."""
    cfg = fast_config(report={"mcap_arrows_per_axis": 4})
    data = collect(sample_run.session, cfg)
    dest = fx.write_mcap(data, cfg, tmp_path / "fipp.mcap", metrics_document(data), fx.reconstruction_paths(data, cfg))
    counts = check_file(dest)
    assert set(counts) == {"/fipp/flow", "/fipp/flow_mean", "/fipp/flow_arrows", "/fipp/obstacles",
                           "/fipp/tracked_paths", "/fipp/predicted_paths", "/fipp/people", "/fipp/plan"}
    assert counts["/fipp/flow"] == counts["/fipp/flow_arrows"] == len(data.field.times) > 10
    assert counts["/fipp/people"] >= 100


def _episode(planner: str, steps: int) -> EpisodeResult:
    t = np.arange(steps) * 0.2
    robot = np.c_[np.linspace(1.0, 6.0, steps), np.full(steps, 2.0)]
    ped_step = np.repeat(np.arange(steps), 3)
    ped_xy = np.c_[np.tile([2.0, 4.0, 9.0], steps), np.full(3 * steps, 2.3)]
    return EpisodeResult(
        spec=EpisodeSpec("double-flow", planner, 0), people=3, start=(1.0, 2.0), goal=(6.0, 2.0), t=t,
        robot_xy=robot, ped_step=ped_step, ped_id=np.tile([0, 1, 2], steps), ped_xy=ped_xy, reached=True,
        time_to_goal_s=float(t[-1]), planning_ms=np.ones(3), expanded=10, cycles=3,
    )


def test_every_experiment_mcap_message_follows_the_published_schema(tmp_path: Path) -> None:
    from fipp_cli.config import config_from_dict

    cfg = config_from_dict({"experiment": {"scenarios": ["double-flow"], "planners": ["fipp", "tr"], "seeds": 1}})
    dest = write_experiment_mcap(cfg, tmp_path, [_episode("fipp", 12), _episode("tr", 5)])
    counts = check_file(dest)
    assert counts == {"/experiment/query": 1, "/experiment/robot": 12, "/experiment/people": 12}


def test_a_damaged_message_is_caught() -> None:
    """A message without a required field fails the published schema; one with an extra field is undeclared."""
    msg = fx.people_message(np.array([[1.0, 2.0]]), None, 5_000_000_000, "map")
    pub = published("foxglove.SceneUpdate")
    jsonschema.validate(msg, pub)
    del msg["entities"][0]["lifetime"]
    with pytest.raises(jsonschema.ValidationError, match="lifetime"):
        jsonschema.validate(msg, pub)
    msg["entities"][0]["spheres"][0]["radius"] = 0.3
    assert undeclared(msg, fx.SCENE_UPDATE_SCHEMA) == {".entities[].spheres[].radius"}
