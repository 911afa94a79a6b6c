"""Tampered sessions (issue #15): every session file is checked against the hash its stage record
holds before use; unreadable metadata, metrics and npz files are one-line refusals naming the file."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import numpy as np
import pytest

from fipp_cli.errors import BadInputError
from fipp_cli.flow.field import FlowField
from tests.robustness.classes import assert_refused, fipp
from tests.robustness.derive import EXTRACT


def test_report_refuses_a_session_whose_tracks_were_deleted(session: Path) -> None:
    (session / "tracks.parquet").unlink()
    assert_refused(fipp("report", session), session / "tracks.parquet", "missing", "fipp ingest")
    assert not (session / "metrics.json").exists()


@pytest.mark.parametrize("damage", ["cut", "empty", "other"])
def test_changed_tracks_are_refused_by_every_command(session: Path, damage: str) -> None:
    p = session / "tracks.parquet"
    data = p.read_bytes()
    p.write_bytes({"cut": data[: len(data) // 2], "empty": b"", "other": data[:-1] + b"\0"}[damage])
    for args in (("extract", session, *EXTRACT), ("report", session), ("validate", session)):
        assert_refused(fipp(*args), p, "changed since ingest")


def _npz_of(kind: str, path: Path) -> None:
    if kind == "object":
        np.savez(path, u=np.array([{"a": 1}], dtype=object))
    elif kind == "cut":
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 3])
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind == "zero-resolution":
        with np.load(path) as z:
            d = {k: z[k] for k in z.files}
        d["grid_resolution"] = np.array(0.0)
        np.savez(path, **d)
    elif kind == "huge-u":
        with np.load(path) as z:
            d = {k: z[k] for k in z.files}
        key = "u" if "u" in d else "u_00000"  # an old flow.npz, or the first chunk of a chunked one
        d[key] = np.full_like(d[key], 1e30)
        np.savez(path, **d)


@pytest.mark.parametrize("kind", ["object", "cut", "empty", "zero-resolution", "huge-u"])
def test_a_tampered_flow_npz_is_refused_by_report_and_recomputed_by_plan(session: Path, kind: str) -> None:
    flow = session / "flow.npz"
    _npz_of(kind, flow)
    assert_refused(fipp("report", session), flow, "changed since extract")
    _npz_of(kind, flow)
    with pytest.raises(BadInputError) as err:  # read directly: still a clear refusal, never unpickled
        FlowField.load(flow).frame(0)  # (a chunk is checked when first read)
    assert str(flow) in str(err.value) and "allow_pickle" not in str(err.value)


class _Bomb:
    loaded = False

    def __reduce__(self):  # what unpickling would call
        return (_Bomb._boom, ())

    @staticmethod
    def _boom() -> None:
        _Bomb.loaded = True


def test_a_pickled_object_in_an_npz_is_never_loaded(tmp_path: Path) -> None:
    p = tmp_path / "flow.npz"
    np.savez(p, u=np.array([_Bomb()], dtype=object))
    with pytest.raises(BadInputError, match="object array"):
        FlowField.load(p)
    assert not _Bomb.loaded
    assert pickle.dumps(_Bomb())  # the object is picklable: only fipp refused it


SESSION_JSON = {
    "random bytes": bytes(range(256)) * 4,
    "UTF-16": json.dumps({"schema_version": 2}).encode("utf-16"),
    "a list": b"[]",
    "null": b"null",
    "a string": b'"session"',
    "an empty object": b"{}",
    "deep nesting": b"[" * 100_000 + b"]" * 100_000,
    "NaN literal": b'{"schema_version": NaN}',
}


@pytest.mark.parametrize("case", sorted(SESSION_JSON))
def test_an_unreadable_session_json_is_refused_naming_it(session: Path, case: str) -> None:
    (session / "session.json").write_bytes(SESSION_JSON[case])
    for args in (("report", session), ("extract", session, *EXTRACT), ("plan", session, "--start", "1,1",
                                                                           "--goal", "5,5")):
        line = assert_refused(fipp(*args), None)
        assert "session.json" in line


def test_a_wrong_type_in_session_json_names_the_key(session: Path) -> None:
    doc = json.loads((session / "session.json").read_text())
    doc["tracks"]["rows"] = "many"
    (session / "session.json").write_text(json.dumps(doc))
    assert_refused(fipp("report", session), session / "session.json", "tracks.rows")


def test_a_plan_csv_without_its_record_is_not_taken_for_a_plan(session: Path) -> None:
    (session / "plan.csv").write_text("x,y\n0,0\n1,1\n")
    r = fipp("report", session)
    assert r.exit_code == 0, r.stderr
    metrics = json.loads((session / "metrics.json").read_text())["metrics"]
    assert not any(k.startswith("plan.") for k in metrics), [k for k in metrics if k.startswith("plan.")]


@pytest.mark.parametrize("text", ['{"metrics": {"a": NaN, "b": NaN}}', '{"metrics": {"a": null}}',
                                  "[" * 50_000 + "]" * 50_000, '{"metrics": {"a": Infinity}}'])
def test_compare_refuses_a_baseline_without_defined_metrics(session: Path, tmp_path: Path, text: str) -> None:
    assert fipp("report", session).exit_code == 0
    baseline = tmp_path / "baseline.json"
    baseline.write_text(text)
    assert_refused(fipp("compare", session / "metrics.json", baseline), baseline)
