"""Products of a session (issue #19): scores against a truth table, the regression gate, the numbers
session.json echoes into the report, and the paper's flow model where it diverges. Each damaged
input is built here from the repository's own files; each test asserts the class and what it says."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fipp_cli import notices
from fipp_cli.config import config_from_dict
from fipp_cli.flow.field import FlowField
from fipp_cli.flow.store import MAX_FLOW_SPEED_MPS
from fipp_cli.pipeline import run_stages
from fipp_cli.session import Session
from tests.robustness.classes import assert_refused, assert_warned, fipp

ZARA_CROWD = Path(__file__).parents[2] / "sample_data" / "trajectories" / "zara01_frames5000-5500.txt"
FAST = {"ingest": {"dt_s": 0.4}, "extract": {"model": "kernel", "resolution_m": 0.5},
        "report": {"compare_planners": [], "mcap": False}}


def _truth(session: Path) -> pd.DataFrame:
    """The session's own tracks as a truth table t,id,x,y (perfect scores)."""
    return pd.read_parquet(session / "tracks.parquet").rename(columns={"track_id": "id"})[["t", "id", "x", "y"]]


def _write(df: pd.DataFrame, path: Path) -> Path:
    df.to_csv(path, index=False)
    return path


# --- fipp score: the truth table ------------------------------------------------------------------------------


def test_score_refuses_a_truth_with_every_stamp_and_id_twice_naming_the_first_duplicate_line(
        session: Path, tmp_path: Path) -> None:
    truth = _truth(session)
    csv = _write(pd.concat([truth, truth]), tmp_path / "twice.csv")
    line = assert_refused(fipp("score", session, "--truth", csv), csv, "repeating an id at a stamp",
                          f"{len(truth)} row(s)", f"line {len(truth) + 2}", "t = 0.000000 s", "id 1")
    assert "IDF1" not in line
    assert not (session / "track_scores.json").exists()


def test_score_of_the_tracks_against_themselves_is_perfect(session: Path, tmp_path: Path) -> None:
    r = fipp("score", session, "--truth", _write(_truth(session), tmp_path / "t.csv"), "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["idf1"] == pytest.approx(1.0, abs=1e-9) and doc["mota"] == pytest.approx(1.0, abs=1e-9)


def test_score_refuses_tracks_repeating_an_id_at_a_stamp_naming_tracks_parquet(tmp_path: Path) -> None:
    from fipp_cli.detect.truth import check_unique_per_stamp
    from fipp_cli.errors import BadInputError

    tab = pd.DataFrame({"t": [0.0, 0.0, 0.4], "id": [3, 3, 3], "x": [0.0, 1.0, 2.0], "y": [0.0, 0.0, 0.0]})
    with pytest.raises(BadInputError, match=r"tracks.parquet has 1 row\(s\) repeating an id .*row 1, t = 0.000000 s, "
                                            r"id 3"):
        check_unique_per_stamp(tab, "tracks.parquet", tmp_path / "tracks.parquet")


def test_score_refuses_a_truth_of_only_a_header(session: Path, tmp_path: Path) -> None:
    csv = tmp_path / "empty.csv"
    csv.write_text("t,id,x,y\n")
    assert_refused(fipp("score", session, "--truth", csv), csv, "holds no rows", "only its header")


def test_score_refuses_a_truth_outside_the_recording_saying_both_time_spans(session: Path, tmp_path: Path) -> None:
    truth = _truth(session)
    csv = _write(truth.assign(t=truth["t"] + 1000.0), tmp_path / "late.csv")
    assert_refused(fipp("score", session, "--truth", csv), csv, "no truth row within the tracks' time span",
                   "0.000-48.000 s", "1000.000-1048.000 s")


def test_score_suggests_a_truth_timed_from_zero_is_relative(tmp_path: Path) -> None:
    from fipp_cli.detect.stage import _overlapping
    from fipp_cli.errors import BadInputError

    truth = pd.DataFrame({"t": [0.0, 5.0, 9.5], "id": [1, 1, 1], "x": 0.0, "y": 0.0})
    with pytest.raises(BadInputError, match=r"1700000000.000-1700000010.000 s \(the truth spans 0.000-9.500 s\); "
                                            r"the truth looks relative .* \(add 1700000000.000 s\)"):
        _overlapping(truth, 1.7e9, 1.7e9 + 10.0, "truth.csv")


@pytest.mark.parametrize(("column", "value", "cause"), [
    ("x", 1e308, "|x| beyond 1e+08 m (first: line 5, x = 1e+308)"),
    ("t", 1e300, "|t| beyond 1e+11 s (first: line 5, t = 1e+300)"),
    ("id", 1e30, "not integers within +-2**53 (first: line 5, id = 1e+30)"),
    ("id", 2.5, "not integers within +-2**53 (first: line 5, id = 2.5)"),
])
def test_score_refuses_a_truth_value_no_place_clock_or_id_can_have(session: Path, tmp_path: Path, column: str,
                                                                    value: float, cause: str) -> None:
    truth = _truth(session)
    truth[column] = truth[column].astype(np.float64)
    truth.loc[3, column] = value
    csv = _write(truth, tmp_path / "bad.csv")
    assert_refused(fipp("score", session, "--truth", csv), csv, "truth table has 1", cause)


def test_score_maps_string_ids_to_integers(session: Path, tmp_path: Path) -> None:
    truth = _truth(session)
    csv = _write(truth.assign(id="ped-" + truth["id"].astype(str)), tmp_path / "names.csv")
    r = fipp("score", session, "--truth", csv, "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["truth_people"] == truth["id"].nunique() and doc["idf1"] == pytest.approx(1.0, abs=1e-9)


def test_score_with_a_gate_nothing_passes_writes_null_motp_never_nan(session: Path, tmp_path: Path) -> None:
    truth = _truth(session)
    csv = _write(truth.assign(x=truth["x"] + 0.1), tmp_path / "off.csv")
    r = fipp("score", session, "--truth", csv, "--gate", "1e-300", "--json")
    assert r.exit_code == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["motp_m"] is None and doc["misses"] == len(truth) and doc["false_positives"] == len(truth)
    assert doc["mota"] == pytest.approx(-1.0, abs=1e-9)
    text = (session / "track_scores.json").read_text()
    assert "NaN" not in text and json.loads(text)["motp_m"] is None
    r = fipp("score", session, "--truth", csv, "--gate", "1e-300")
    assert r.exit_code == 0 and "MOTP n/a" in r.stdout


# --- fipp compare --------------------------------------------------------------------------------------------


def test_compare_refuses_a_metric_beyond_the_double_range_naming_file_and_key(tmp_path: Path) -> None:
    good = tmp_path / "good.json"
    good.write_text(json.dumps({"metrics": {"flow.frames": 10, "validate.reconstruction.mean_error_m": 0.05}}))
    huge = tmp_path / "huge.json"
    huge.write_text('{"metrics": {"flow.frames": 10, "validate.reconstruction.mean_error_m": 1e400}}')
    for args in ((huge, good), (good, huge)):
        assert_refused(fipp("compare", *args), huge, "'validate.reconstruction.mean_error_m'",
                       "beyond the range of a double")


# --- session.json: the summaries the report echoes ----------------------------------------------------------


def _edit(session: Path, change) -> None:
    p = session / "session.json"
    doc = json.loads(p.read_text())
    change(doc)
    p.write_text(json.dumps(doc, indent=2))


def _config(tmp_path: Path) -> Path:
    p = tmp_path / "fast.json"
    p.write_text(json.dumps(FAST))
    return p


@pytest.mark.parametrize(("where", "change"), [
    ("ingest", lambda d: d["tracks"].__setitem__("people", 999)),
    ("ingest", lambda d: d["time"].__setitem__("start_s", 5.0)),
    ("ingest", lambda d: d["stages"]["ingest"]["summary"].__setitem__("people", 999)),
    ("extract", lambda d: d["stages"]["extract"]["summary"].__setitem__("known_share", 0.99)),
])
def test_report_refuses_a_session_json_number_edited_since_its_stage_recorded_it(
        session: Path, tmp_path: Path, where: str, change) -> None:
    _edit(session, change)
    line = assert_refused(fipp("report", session, "--config", _config(tmp_path)), session / "session.json",
                          f"stages.{where}", "changed since", "summary_hash", f"fipp {where} ")
    assert str(session) in line.split("run '")[1]  # what to rerun names the session (and, for ingest, the recording)
    assert not (session / "metrics.json").exists() and not (session / "report.html").exists()


def test_report_refuses_a_nan_summary_value_naming_the_key(session: Path, tmp_path: Path) -> None:
    p = session / "session.json"
    text = p.read_text()
    doc = json.loads(text)
    share = doc["stages"]["extract"]["summary"]["known_share"]
    p.write_text(text.replace(f'"known_share": {json.dumps(share)}', '"known_share": NaN', 1))
    assert_refused(fipp("report", session, "--config", _config(tmp_path)), session / "session.json",
                   "stages.extract.summary.known_share", "nan", "run the extract stage again")


def _extract(session: Path):
    """run_stages up to extract with the settings and request the base session was made with."""
    from fipp_cli.flow.stage import ExtractRequest

    cfg = config_from_dict({"extract": {"model": "kernel", "resolution_m": 0.5}})
    return run_stages(session, cfg, until="extract", params={"extract": ExtractRequest(figures=False)})


def test_a_record_without_summary_hash_is_stale_and_reruns_not_an_error(session: Path) -> None:
    assert _extract(session).status("extract") == "skipped"  # as made: current
    _edit(session, lambda d: d["stages"]["extract"].pop("summary_hash"))
    assert _extract(session).status("extract") == "ran"  # stale: an older fipp's record
    assert Session(session).info.summary_matches("extract") is True


def test_report_reruns_an_upstream_record_without_summary_hash_first(session: Path, tmp_path: Path) -> None:
    _edit(session, lambda d: d["stages"]["extract"].pop("summary_hash"))
    r = fipp("report", session, "--config", _config(tmp_path))
    assert r.exit_code == 0 and "fipp: error" not in r.stderr, r.stderr
    assert Session(session).info.summary_matches("extract") is True and (session / "metrics.json").is_file()


def test_an_ingest_record_without_summary_hash_is_taken_with_one_warning(session: Path, tmp_path: Path) -> None:
    _edit(session, lambda d: d["stages"]["ingest"].pop("summary_hash"))
    r = fipp("score", session, "--truth", _write(_truth(session), tmp_path / "t.csv"))
    assert_warned(r, "session.json", "stages.ingest", "predates summary hashes", "not verified", "fipp ingest ",
                  f"-o {session}")
    assert r.stderr.count("predates summary hashes") == 1, r.stderr


def test_fipp_run_reruns_a_stage_whose_summary_was_edited_and_says_so(session: Path) -> None:
    before = Session(session).info.summary("extract")["known_share"]
    _edit(session, lambda d: d["stages"]["extract"]["summary"].__setitem__("known_share", 0.99))
    with notices.collect() as said:
        res = _extract(session)
    assert res.status("extract") == "ran"
    assert any("stages.extract: its summary changed" in w and "running extract again" in w for w in said), said
    assert Session(session).info.summary("extract")["known_share"] == pytest.approx(before, abs=1e-9)


# --- fipp extract --model paper on a real crowd --------------------------------------------------------------


def test_paper_model_on_a_real_crowd_is_capped_with_one_warning_and_its_field_loads(tmp_path: Path) -> None:
    s = tmp_path / "crowd"
    r = fipp("extract", ZARA_CROWD, "--dt", "0.4", "-o", s, "--model", "paper", "--no-figures", "--json")
    line = assert_warned(r, str(s / "flow.npz"), "the paper model diverged in", "of 51 frames", "first at t = ",
                         f"capped at {MAX_FLOW_SPEED_MPS:g} m/s", "--model langevin")
    frames = int(line.split("diverged in ")[1].split(" ")[0])
    assert 1 <= frames <= 51
    assert len([ln for ln in r.stderr.splitlines() if "diverged" in ln]) == 1
    field = FlowField.load(s / "flow.npz")  # the field it wrote is one it reads back
    speed = np.hypot(np.stack([field.u.frame(k) for k in range(len(field.times))]),
                     np.stack([field.v.frame(k) for k in range(len(field.times))]))
    assert speed.max() <= MAX_FLOW_SPEED_MPS * (1 + 1e-6) and speed.max() > 50.0
    capped = Session(s).info.summary("extract")["capped"]
    assert capped["frames"] == frames and capped["peak_mps"] > MAX_FLOW_SPEED_MPS


def test_paper_model_caps_speeds_keeping_direction_and_counts_the_cells() -> None:
    from fipp_cli.config.extract import ExtractConfig
    from fipp_cli.flow.grid import Grid
    from fipp_cli.flow.models import neighbours, paper

    grid = Grid.covering(0.0, 3.0, 0.0, 3.0, 0.15)
    rng = np.random.default_rng(5)
    pos = rng.uniform(0.5, 2.5, (40, 2))
    vel = np.column_stack([np.where(np.arange(40) % 2 == 0, 1.3, -1.3), np.zeros(40)])  # two-way: v_avg ~ 0
    vel[0, 0] += 0.01
    res = paper(neighbours(grid, pos, vel, 1.0), ExtractConfig(model="paper"))
    speed = np.hypot(res.vel[:, 0], res.vel[:, 1])
    assert res.capped > 0 and res.peak_mps > MAX_FLOW_SPEED_MPS
    assert speed.max() == pytest.approx(MAX_FLOW_SPEED_MPS, rel=1e-9)
    assert int(np.count_nonzero(speed > MAX_FLOW_SPEED_MPS * (1 - 1e-9))) == res.capped
