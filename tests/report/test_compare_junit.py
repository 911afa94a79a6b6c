"""fipp compare --junit and folder mode: JUnit XML valid against the common schema, counts,
failure messages, sessions without baselines and baselines without sessions, atomic writes."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import xmlschema  # the test extra (pyproject.toml): a real XSD validator, not a structural look-alike
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.report.compare import compare_folders, compare_metrics
from fipp_cli.report.junit import comparison_suite, group_of, junit_document

XSD = Path(__file__).resolve().parents[1] / "data" / "junit.xsd"
SCHEMA = xmlschema.XMLSchema(str(XSD))

BASE = {
    "validate.reconstruction.mean_error_m": 0.10,
    "validate.passed": True,
    "plan.astar.flow_cost": 10.0,
    "plan.astar.min_pedestrian_distance_m": 1.0,
    "plan.astar.planning_ms": 3.0,
    "plan.astar_vs_shortest.delta_flow_cost": -2.0,
    "recording.people": 96,
    "flow.mean_speed_mps": 1.3,
}
WORSE = {**BASE, "plan.astar.flow_cost": 12.0, "validate.passed": False, "plan.astar.planning_ms": 30.0}


def _write(path: Path, metrics: dict, recording: str | None = None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    doc: dict = {"schema": "fipp-metrics/1", "metrics": metrics}
    if recording is not None:
        doc["recording"] = recording
        doc["labels"] = {"recording.name": recording}
    path.write_text(json.dumps(doc))
    return path


def _validate(path: Path) -> ET.Element:
    """The JUnit file checked against tests/data/junit.xsd (xmlschema), then parsed."""
    SCHEMA.validate(str(path))
    root = ET.parse(path).getroot()
    _check_counts(root)
    return root


def _check_counts(root: ET.Element) -> None:
    """What a schema cannot say: every count attribute equals what the elements hold."""
    assert root.tag == "testsuites"
    total = {"tests": 0, "failures": 0, "skipped": 0}
    for suite in root.findall("testsuite"):
        cases = suite.findall("testcase")
        n = {"tests": len(cases), "failures": sum(c.find("failure") is not None for c in cases),
             "skipped": sum(c.find("skipped") is not None for c in cases)}
        assert {k: int(suite.get(k, "-1")) for k in n} == n
        assert suite.get("errors") == "0"
        assert float(suite.get("time", "x")) >= 0
        for c in cases:
            assert float(c.get("time", "x")) >= 0
            assert c.get("name") and c.get("classname")
        for k in total:
            total[k] += n[k]
    assert {k: int(root.get(k, "-1")) for k in total} == total


def _cases(root: ET.Element, suite: str | None = None) -> dict[str, ET.Element]:
    suites = root.findall("testsuite") if suite is None else [s for s in root.findall("testsuite")
                                                               if s.get("name") == suite]
    return {c.get("name", ""): c for s in suites for c in s.findall("testcase")}


def test_the_schema_rejects_what_ci_readers_would_not_read(tmp_path: Path) -> None:
    """The validator is not a rubber stamp: a non-numeric count or time, a missing name fail."""
    schema = SCHEMA
    good = ('<testsuites><testsuite name="s" tests="1" failures="0" time="0.5">'
            '<testcase name="a" classname="g" time="0"/></testsuite></testsuites>')
    assert schema.is_valid(good)
    for bad in (good.replace('tests="1"', 'tests="one"'), good.replace('time="0.5"', 'time="fast"'),
                good.replace('<testcase name="a"', '<testcase'), good.replace("<testcase", "<test")):
        assert not schema.is_valid(bad), bad


def test_pass_file(tmp_path: Path) -> None:
    base = _write(tmp_path / "base.json", BASE)
    cur = _write(tmp_path / "cur.json", BASE)
    out = tmp_path / "ci" / "junit.xml"
    r = CliRunner().invoke(cli, ["compare", str(cur), str(base), "--junit", str(out)])
    assert r.exit_code == 0, r.output
    root = _validate(out)
    (suite,) = root.findall("testsuite")
    assert suite.get("name") == "base"
    assert (suite.get("tests"), suite.get("failures"), suite.get("skipped")) == (str(len(BASE)), "0", "1")
    cases = _cases(root)
    assert set(cases) == set(BASE)
    assert cases["plan.astar_vs_shortest.delta_flow_cost"].get("classname") == "plan.astar_vs_shortest"
    assert cases["validate.passed"].get("classname") == "validate"
    # a timing is not judged by the gate: skipped, never failed
    assert cases["plan.astar.planning_ms"].find("skipped") is not None
    props = {p.get("name"): p.get("value") for p in suite.iter("property")}
    assert props == {"current": str(cur), "baseline": str(base)}
    assert [p.name for p in out.parent.iterdir()] == ["junit.xml"]  # no temporary file left


def test_fail_file_message_and_exit_code(tmp_path: Path) -> None:
    base = _write(tmp_path / "base.json", BASE)
    cur = _write(tmp_path / "cur.json", WORSE)
    out = tmp_path / "junit.xml"
    r = CliRunner().invoke(cli, ["compare", str(cur), str(base), "--junit", str(out)])
    assert r.exit_code == 1  # the exit code stays; the file is written in the fail case too
    root = _validate(out)
    assert root.get("failures") == "2" and root.get("tests") == str(len(BASE)) and root.get("skipped") == "1"
    cases = _cases(root)
    fail = cases["plan.astar.flow_cost"].find("failure")
    assert fail is not None and fail.get("type") == "worse"
    msg = fail.get("message", "")
    # value, baseline, delta, allowed tolerance (max(0.1, 5 % of 10) = 0.5) and direction
    for part in ("value 12", "baseline 10", "delta +2", "allowed tolerance 0.5", "lower is better"):
        assert part in msg, msg
    vmsg = cases["validate.passed"].find("failure").get("message", "")  # type: ignore[union-attr]
    assert "value false" in vmsg and "baseline true" in vmsg and "higher is better" in vmsg
    assert cases["plan.astar.planning_ms"].find("failure") is None  # 10x slower: not a regression
    assert str(cur) in (fail.text or "") and str(base) in (fail.text or "")


def test_missing_and_undefined_metrics_fail(tmp_path: Path) -> None:
    cur = {k: v for k, v in BASE.items() if k != "recording.people"}
    cur["flow.mean_speed_mps"] = None
    cur["plan.rollout.length_m"] = 12.0  # new: not judged
    data = junit_document([comparison_suite(compare_metrics(cur, BASE), "s")])
    assert SCHEMA.is_valid(data.decode())
    root = ET.fromstring(data)
    _check_counts(root)
    cases = _cases(root)
    miss = cases["recording.people"].find("failure")
    assert miss is not None and miss.get("type") == "missing" and "baseline 96" in miss.get("message", "")
    undef = cases["flow.mean_speed_mps"].find("failure")
    assert undef is not None and undef.get("type") == "undefined" and "baseline 1.3" in undef.get("message", "")
    added = cases["plan.rollout.length_m"].find("skipped")
    assert added is not None and "not in the baseline" in added.get("message", "")


def test_xml_escapes_and_drops_what_xml_cannot_hold(tmp_path: Path) -> None:
    key = 'recording.topic_messages./a<b>&"c"\x01'
    root = ET.fromstring(junit_document([comparison_suite(compare_metrics({key: 2}, {key: 1}), "s&<")]))
    (case,) = root.iter("testcase")
    assert case.get("name") == 'recording.topic_messages./a<b>&"c"?'
    assert case.get("classname") == "recording.topic_messages"
    assert root.find("testsuite").get("name") == "s&<"  # type: ignore[union-attr]
    assert group_of("nodots") == "nodots"


def _batch(tmp_path: Path) -> tuple[Path, Path]:
    """A `fipp run -o out` folder of three sessions and a folder of baselines named after recordings."""
    out, base = tmp_path / "out", tmp_path / "baselines"
    _write(out / "single_flow" / "metrics.json", BASE, "single_flow.bag")
    _write(out / "double_flow_ros2" / "metrics.json", WORSE, "double_flow_ros2")
    _write(out / "extra" / "metrics.json", BASE, "extra.mcap")  # no baseline
    (out / "index.html").write_text("<html></html>")
    _write(base / "single_flow.bag.json", BASE, "single_flow.bag")
    _write(base / "double_flow_ros2.json", BASE, "double_flow_ros2")
    _write(base / "chaotic.mcap.json", BASE, "chaotic.mcap")  # no session
    return out, base


def test_folders(tmp_path: Path) -> None:
    out, base = _batch(tmp_path)
    res = compare_folders(out, base)
    by = {s.name: s for s in res.sessions}
    assert set(by) == {"single_flow", "double_flow_ros2", "extra", "chaotic.mcap"}
    assert by["single_flow"].passed and by["single_flow"].comparison is not None
    assert by["single_flow"].comparison.baseline_path.endswith("single_flow.bag.json")
    assert not by["double_flow_ros2"].passed and by["double_flow_ros2"].problem is None
    assert by["extra"].kind == "no-baseline" and "extra.mcap.json" in (by["extra"].problem or "")
    assert by["chaotic.mcap"].kind == "no-session" and "chaotic.mcap.json" in (by["chaotic.mcap"].problem or "")
    assert not res.passed and len(res.failed) == 3

    junit = tmp_path / "fipp-junit.xml"
    r = CliRunner().invoke(cli, ["compare", str(out), str(base), "--junit", str(junit)])
    assert r.exit_code == 1
    assert "== single_flow" in r.output and "4 session(s): 1 passed, 3 failed" in r.output
    root = _validate(junit)
    suites = {s.get("name"): s for s in root.findall("testsuite")}
    assert set(suites) == set(by)
    assert suites["single_flow"].get("failures") == "0"
    assert suites["double_flow_ros2"].get("failures") == "2"
    for name, kind in (("extra", "no-baseline"), ("chaotic.mcap", "no-session")):
        (case,) = suites[name].findall("testcase")
        fail = case.find("failure")
        assert fail is not None and fail.get("type") == kind
        assert name.split(".")[0] in fail.get("message", "")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["baselines", "fipp-junit.xml", "out"]

    r = CliRunner().invoke(cli, ["compare", str(out), str(base), "--json"])
    assert r.exit_code == 1
    doc = json.loads(r.stdout.strip().splitlines()[0])
    assert doc["passed"] is False
    assert {s["name"]: s["passed"] for s in doc["sessions"]} == {
        "single_flow": True, "double_flow_ros2": False, "extra": False, "chaotic.mcap": False}


def test_folders_pass_and_a_single_session_folder(tmp_path: Path) -> None:
    out, base = tmp_path / "out", tmp_path / "baselines"
    _write(out / "a" / "metrics.json", BASE, "a.bag")
    _write(base / "a.bag.json", BASE)
    junit = tmp_path / "j.xml"
    r = CliRunner().invoke(cli, ["compare", str(out), str(base), "--junit", str(junit)])
    assert r.exit_code == 0, r.output
    assert _validate(junit).get("failures") == "0"
    # `fipp run one.bag -o out` makes out the session itself
    one = tmp_path / "one"
    _write(one / "metrics.json", BASE, "a.bag")
    r = CliRunner().invoke(cli, ["compare", str(one), str(base)])
    assert r.exit_code == 0, r.output
    # the session folder is named after the recording's stem even when metrics.json names no recording
    _write(out / "a" / "metrics.json", BASE)
    assert compare_folders(out, base).passed


def test_bad_input_is_one_line_exit_2(tmp_path: Path) -> None:
    out, base = _batch(tmp_path)
    f = _write(tmp_path / "m.json", BASE)
    runner = CliRunner()
    empty = tmp_path / "empty"
    empty.mkdir()
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "x.json").write_text("{not json")
    junit = tmp_path / "never.xml"
    for args in ([str(out), str(f)], [str(f), str(base)], [str(empty), str(base)], [str(out), str(empty)],
                 [str(out), str(tmp_path / "broken")], [str(tmp_path / "absent.json"), str(f)]):
        r = runner.invoke(cli, ["compare", *args, "--junit", str(junit)])
        assert r.exit_code == 2, (args, r.output)
        lines = [ln for ln in r.output.splitlines() if ln.strip()]
        assert len(lines) == 1 and "error:" in lines[0], r.output
    assert not junit.exists()  # bad input writes no JUnit file
    r = runner.invoke(cli, ["compare", str(out), str(f)])
    assert "not a folder" in r.output and str(out) in r.output
    r = runner.invoke(cli, ["compare", str(f), str(f), "--junit", str(tmp_path)])  # a folder as the file
    assert r.exit_code == 2
