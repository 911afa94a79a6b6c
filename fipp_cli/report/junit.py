"""``fipp compare --junit FILE``: the regression gate as JUnit XML, which CI systems display.

One ``<testsuite>`` per comparison (a session against its baseline), one ``<testcase>`` per
metric: ``classname`` is the metric's group (``plan.astar_vs_shortest``), ``name`` its key. A
metric worse than its baseline beyond its tolerance, or missing or undefined, is a
``<failure>`` whose message names value, baseline, delta, allowed tolerance and direction;
what the gate does not judge (``info`` metrics such as timings, metrics new since the
baseline) is ``<skipped>``. A session without a baseline, or a baseline without a session, is
a suite with one failing case naming it. Built with :mod:`xml.etree.ElementTree`; the shape
follows the common JUnit schema (Jenkins' ``junit-10.xsd``; ``tests/data/junit.xsd``).
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .compare import Change, Comparison, show

#: what the gate fails and what it does not judge (compare.Comparison.worse)
_FAILED = ("worse", "missing", "undefined")
_DIRECTION_TEXT = {"lower": "lower is better", "higher": "higher is better",
                   "match": "should match the baseline", "info": "info, not gated"}
#: characters XML 1.0 cannot hold (a metric key is any JSON string)
_NOT_XML = re.compile("[^\t\n\r\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


def _text(s: str) -> str:
    return _NOT_XML.sub("?", s)


def _show(v: Any) -> str:
    return show(v, "null")


def group_of(key: str) -> str:
    """The metric's group, its key without the last part (``plan.astar.flow_cost`` -> ``plan.astar``)."""
    head, sep, _ = key.rpartition(".")
    return head if sep and head else key


def failure_message(c: Change) -> str:
    """One line: what the metric is, what it was, by how much it moved and what was allowed."""
    direction = _DIRECTION_TEXT.get(c.direction, c.direction)
    if c.status == "missing":
        return f"{c.key}: missing from the current metrics (baseline {_show(c.baseline)}; {direction})"
    if c.status == "undefined":
        return f"{c.key}: undefined (null) now, baseline {_show(c.baseline)} ({direction})"
    delta = "-" if c.delta is None else f"{c.delta:+.6g}"
    allowed = "-" if c.allowed is None else f"{c.allowed:.6g}"
    return (f"{c.key}: value {_show(c.current)}, baseline {_show(c.baseline)}, delta {delta}, "
            f"allowed tolerance {allowed} ({direction})")


def _skip_message(c: Change) -> str | None:
    """Why the gate does not judge this metric, or None when it does."""
    if c.direction == "info":
        return f"info metric, not gated: baseline {_show(c.baseline)}, current {_show(c.current)}"
    if c.status == "added":
        return f"not in the baseline (new or newly defined): current {_show(c.current)}"
    return None


def comparison_suite(res: Comparison, name: str) -> ET.Element:
    """The ``<testsuite>`` of one comparison."""
    suite = ET.Element("testsuite")
    props = ET.SubElement(suite, "properties")
    for pname, value in (("current", res.current_path), ("baseline", res.baseline_path)):
        ET.SubElement(props, "property", name=pname, value=_text(value))
    failures = skipped = 0
    for c in res.changes:
        case = ET.SubElement(suite, "testcase", name=_text(c.key), classname=_text(group_of(c.key)), time="0.000")
        skip = _skip_message(c)
        if c.status in _FAILED:
            failures += 1
            msg = _text(failure_message(c))
            fail = ET.SubElement(case, "failure", message=msg, type=c.status)
            fail.text = f"{msg}\ncurrent: {_text(res.current_path)}\nbaseline: {_text(res.baseline_path)}"
        elif skip is not None:
            skipped += 1
            ET.SubElement(case, "skipped", message=_text(skip))
    _counts(suite, name, len(res.changes), failures, skipped)
    return suite


def problem_suite(name: str, case: str, kind: str, message: str) -> ET.Element:
    """A ``<testsuite>`` with one failing case: a session without a baseline or the reverse."""
    suite = ET.Element("testsuite")
    tc = ET.SubElement(suite, "testcase", name=_text(case), classname="fipp.compare", time="0.000")
    ET.SubElement(tc, "failure", message=_text(message), type=kind).text = _text(message)
    _counts(suite, name, 1, 1, 0)
    return suite


def _counts(el: ET.Element, name: str, tests: int, failures: int, skipped: int, time: float = 0.0) -> None:
    el.set("name", _text(name))
    el.set("tests", str(tests))
    el.set("failures", str(failures))
    el.set("errors", "0")
    el.set("skipped", str(skipped))
    el.set("time", f"{time:.3f}")


def junit_document(suites: Sequence[ET.Element], name: str = "fipp compare") -> bytes:
    """``<testsuites>`` holding ``suites``, with the totals, as UTF-8 XML."""
    root = ET.Element("testsuites")
    totals = {"tests": 0, "failures": 0, "skipped": 0}
    for s in suites:
        for k in totals:
            totals[k] += int(s.get(k, "0"))
    _counts(root, name, totals["tests"], totals["failures"], totals["skipped"])
    root.extend(suites)
    ET.indent(root)
    data: bytes = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    return data + b"\n"


def write_junit(dest: str | Path, suites: Sequence[ET.Element], name: str = "fipp compare") -> None:
    """Write the JUnit file atomically (a temporary file beside ``dest``, then renamed)."""
    from ..session import write_bytes_atomic

    write_bytes_atomic(dest, junit_document(suites, name))
