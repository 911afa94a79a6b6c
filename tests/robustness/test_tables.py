"""Trajectory tables and times you can trust (issue #19, items 1, 3, 4, 5, 6): an ETH/UCY frame off
the table's step never rescales its time, ``--dt`` out of range is blamed on ``--dt``, a negative
THOR speed never reverses a velocity, UTM-scale coordinates keep their precision, and times before
0 (relative to an event, or before 1970) go through to the report's MCAP."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from fipp_cli.flow.field import FlowField
from fipp_cli.report.foxglove import clock_offset_ns
from fipp_cli.session import Session
from tests.robustness.classes import assert_refused, assert_warned, fipp
from tests.robustness.derive import TEST_DATA

ZARA = TEST_DATA / "zara01_head.txt"  # 879 rows, frames 0, 10, ..., 1200 (0.4 s per 10 frames: 48 s)
THOR = TEST_DATA / "thor1_head.csv"  # 408 rows


def _zara(tmp_path: Path, frames: dict[int, str], name: str = "zara.txt") -> Path:
    """zara01_head with the frame number of some rows (0-based) replaced."""
    rows = [ln.split() for ln in ZARA.read_text().splitlines() if ln.strip()]
    for r, v in frames.items():
        rows[r][0] = v
    p = tmp_path / name
    p.write_text("\n".join(" ".join(r) for r in rows) + "\n")
    return p


def _times(session: Path) -> np.ndarray:
    return np.unique(Session(session).read_tracks().table["t"].to_numpy())


@pytest.mark.parametrize("frame", ["403.0", "400.5"])
def test_one_eth_ucy_frame_off_the_step_is_dropped_naming_its_line_and_time_is_not_rescaled(
        tmp_path: Path, frame: str) -> None:
    p = _zara(tmp_path, {100: frame})
    r = fipp("ingest", p, "-o", tmp_path / "s", "--dt", "0.4")
    assert_warned(r, str(p), "1 of 879 rows", "off the table's frame step of 10", "line(s) 101",
                  f"frame {float(frame):g}", "dropped")
    t = _times(tmp_path / "s")
    assert t[-1] - t[0] == pytest.approx(48.0, abs=1e-9)  # not 480 s (step 1) nor 960 s (step 0.5)
    np.testing.assert_allclose(np.diff(t), 0.4, atol=1e-9)
    assert len(Session(tmp_path / "s").read_tracks().table) == 878


def test_eth_ucy_lines_are_counted_with_comments_and_blank_lines(tmp_path: Path) -> None:
    rows = ZARA.read_text().splitlines()
    rows[5] = "403.0 " + " ".join(rows[5].split()[1:])
    p = tmp_path / "zara.txt"
    p.write_text("# frame ped x y\n\n" + "\n".join(rows) + "\n")
    r = fipp("ingest", p, "-o", tmp_path / "s", "--dt", "0.4", "--format", "eth-ucy")
    assert_warned(r, "line(s) 8 ", "frame 403")


def test_many_eth_ucy_frames_off_the_step_are_refused_with_count_step_and_lines(tmp_path: Path) -> None:
    rows = [ln.split() for ln in ZARA.read_text().splitlines() if ln.strip()]
    p = _zara(tmp_path, {i: f"{float(rows[i][0]) + 3:.1f}" for i in range(0, 879, 50)})  # 18 rows, 2 %
    r = fipp("ingest", p, "-o", tmp_path / "s", "--dt", "0.4")
    assert_refused(r, p, "18 of 879 rows", "frame step of 10", "line(s) 1, 51, 101, 151, 201 and 13 more",
                   "follow no one step", "more than 1% of the rows")
    assert not (tmp_path / "s").exists()


def test_one_row_in_nine_a_frame_late_keeps_the_step_of_ten_and_is_refused_not_rescaled(tmp_path: Path) -> None:
    """Frame numbers present then come 1 and 9 apart as often as 10: the step is read from each
    pedestrian's own spacing (9 and 11 around a late row, never 1), so the table is refused with the
    step it has, not taken at step 1 (every time 10x) nor at a step rounded to 0.999999."""
    from fipp_cli.recordings.tables import frame_grid

    rows = [ln.split() for ln in ZARA.read_text().splitlines() if ln.strip()]
    late = {i: f"{float(rows[i][0]) + 1:g}" for i in range(3, 879, 9)}
    p = _zara(tmp_path, late)
    table = np.array([[float(v) for v in ln.split()] for ln in p.read_text().splitlines() if ln.strip()])
    step, phase, on = frame_grid(table[:, 0], table[:, 1])
    assert step == 10.0 and phase == 0.0 and int((~on).sum()) == len(late)
    r = fipp("ingest", p, "-o", tmp_path / "s", "--dt", "0.4")
    assert_refused(r, p, f"{len(late)} of 879 rows", "frame step of 10,", "follow no one step")


def test_the_sample_eth_ucy_tables_have_no_frame_off_their_step(tmp_path: Path) -> None:
    for table in (ZARA, Path(__file__).resolve().parents[2] / "sample_data" / "trajectories"
                  / "zara01_frames5000-5500.txt"):
        r = fipp("ingest", table, "-o", tmp_path / table.stem, "--dt", "0.4")
        assert r.exit_code == 0 and not r.stderr.strip(), r.stderr


@pytest.mark.parametrize("dt", ["1e-9", "1e300", "5000"])
def test_dt_out_of_range_names_the_option_and_its_range_not_the_table(tmp_path: Path, dt: str) -> None:
    r = fipp("ingest", ZARA, "-o", tmp_path / "s", "--dt", dt)
    line = assert_refused(r, None, "--dt", "ingest.dt_s", "between 0.0001 and 3600 s", f"got {float(dt):g}")
    assert "positions" not in line and "cannot be used" not in line


@pytest.mark.parametrize("dt", [1e-9, 1e300])
def test_dt_out_of_range_given_to_the_reader_names_dt_and_the_table(dt: float) -> None:
    from fipp_cli.errors import UsageError
    from fipp_cli.recordings.tables import read_table

    with pytest.raises(UsageError, match=r"--dt .* \(ingest\.dt_s\) is outside the allowed range 0\.0001 to 3600 s") \
            as err:
        read_table(ZARA, "eth-ucy", dt)
    assert str(ZARA) in str(err.value)


@pytest.mark.parametrize("dt", ["-1", "0", "nan"])
def test_dt_not_positive_names_the_option(tmp_path: Path, dt: str) -> None:
    r = fipp("ingest", ZARA, "-o", tmp_path / "s", "--dt", dt)
    assert_refused(r, None, "--dt", "ingest.dt_s")


def _thor(tmp_path: Path, negate: range | list[int]) -> Path:
    rows = [ln.split(",") for ln in THOR.read_text().splitlines() if ln.strip()]
    for i in negate:
        rows[i][4] = f"{-abs(float(rows[i][4])) or -0.5:g}"
    p = tmp_path / "thor.csv"
    p.write_text("\n".join(",".join(r) for r in rows) + "\n")
    return p


def test_one_negative_thor_speed_is_dropped_with_its_count_and_no_velocity_is_reversed(tmp_path: Path) -> None:
    p = _thor(tmp_path, [10])
    r = fipp("ingest", p, "-o", tmp_path / "s")
    assert_warned(r, str(p), "dropped 1 of 408 positions", "1 a negative speed")
    raw = np.loadtxt(THOR, delimiter=",")
    tt = Session(tmp_path / "s").read_tracks().table
    assert len(tt) == 401  # 408 less the negative speed, less 6 one-row tracks (ingest.min_track_points)
    assert not ((np.isclose(tt["t"], raw[10, 0]) & (tt["id"] == int(raw[10, 1]))).any())
    # every velocity kept is the table's speed along its angle (none reversed)
    key = {(round(t, 3), int(i)): (s * math.cos(a), s * math.sin(a)) for t, i, _, _, s, a in raw}
    want = np.array([key[(round(t, 3), int(i))] for t, i in zip(tt["t"], tt["id"], strict=True)])
    np.testing.assert_allclose(tt[["vx", "vy"]].to_numpy(), want, atol=1e-12)


def test_many_negative_thor_speeds_are_refused_with_the_count(tmp_path: Path) -> None:
    p = _thor(tmp_path, range(0, 408, 4))  # 102 rows, 25 %
    r = fipp("ingest", p, "-o", tmp_path / "s")
    assert_refused(r, p, "102 of 408 positions", "a negative speed", "ingest.max_dropped_share")


def _csv(tmp_path: Path, name: str, dt_s: float = 0.0, dx: float = 0.0, dy: float = 0.0, rows: int = 408) -> Path:
    """thor1_head as a generic CSV (velocities from speed and angle), times and positions shifted."""
    raw = np.loadtxt(THOR, delimiter=",")[:rows]
    p = tmp_path / name
    lines = ["t,id,x,y,vx,vy"] + [
        f"{t + dt_s:.3f},{int(i)},{x + dx:.4f},{y + dy:.4f},{s * math.cos(a):.6f},{s * math.sin(a):.6f}"
        for t, i, x, y, s, a in raw]
    p.write_text("\n".join(lines) + "\n")
    return p


FAST = "validate:\n  loo_max_tracks: 2\n  horizons_s: [4.8]\nextract:\n  model: kernel\n"


@pytest.mark.parametrize("shift_s", [-30.0, -1e9])  # relative to an event; before 1970
def test_times_before_zero_go_through_to_the_report_mcap_shifted_by_a_stated_offset(
        tmp_path: Path, shift_s: float) -> None:
    p = _csv(tmp_path, "neg.csv", dt_s=shift_s, rows=200)
    cfg = tmp_path / "fast.yaml"
    cfg.write_text(FAST)
    s = tmp_path / "s"
    for args in (("ingest", p, "-o", s), ("extract", s, "--no-figures"),
                 ("validate", s, "--protocol", "reconstruction", "--no-figures"), ("report", s)):
        r = fipp(*args, "--config", cfg)
        assert r.exit_code == 0, (args[0], r.exit_code, r.stderr)
    t = _times(s)
    assert t[0] == pytest.approx(0.02 + shift_s, abs=1e-6)
    offset_s = -math.floor(t[0])
    with open(s / "fipp.mcap", "rb") as fh:
        reader = make_reader(fh)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["fipp"]["time_offset_s"] == str(offset_s)
        people = [(m.log_time, json.loads(m.data)) for _, ch, m in reader.iter_messages(topics=["/fipp/people"])]
    assert people, "no /fipp/people messages"
    # log time = the recording's time + the stated offset; the stamp inside agrees with it
    assert people[0][0] == pytest.approx((t[0] + offset_s) * 1e9, abs=1e3)
    stamp = people[0][1]["entities"][0]["timestamp"]
    assert stamp["sec"] * 10**9 + stamp["nsec"] == people[0][0]
    assert stamp["sec"] >= 0


def test_clock_offset_is_zero_after_1970_and_whole_seconds_before() -> None:
    assert clock_offset_ns(0) == 0 and clock_offset_ns(1_700_000_000 * 10**9) == 0
    assert clock_offset_ns(-1) == 10**9
    assert clock_offset_ns(-30 * 10**9) == 30 * 10**9
    assert clock_offset_ns(-29_980_000_000) == 30 * 10**9


def test_table_at_utm_scale_gives_the_same_tracks_flow_and_validation(tmp_path: Path) -> None:
    """Shifted by (1e6, 5e6) m: the same tracks minus the shift within 1e-6 m, the same flow grid moved
    with them (``Grid.covering(local=True)``; 0.15 m cells do not divide 1e6 m), the same flow values
    within 1e-5 m/s on at least 99.9 % of the cells, and the same reconstruction error within 1e-6 m.

    The 0.1 %: THOR positions are millimetres and cells 0.15 m, so a cell centre can sit exactly on a
    pedestrian's neighbourhood radius; at 5e6 m the coordinates round by 1e-10 m, which decides it."""
    cfg = tmp_path / "fast.yaml"
    cfg.write_text(FAST)
    out = {}
    for name, dx, dy in (("near", 0.0, 0.0), ("utm", 1e6, 5e6)):
        p = _csv(tmp_path, f"{name}.csv", dx=dx, dy=dy, rows=250)
        s = tmp_path / name
        assert fipp("ingest", p, "-o", s, "--config", cfg).exit_code == 0
        assert fipp("extract", s, "--no-figures", "--config", cfg).exit_code == 0
        r = fipp("validate", s, "--protocol", "reconstruction", "--no-figures", "--json", "--config", cfg)
        assert r.exit_code == 0, r.stderr
        out[name] = (Session(s), json.loads(r.stdout), dx, dy)
    (a, va, _, _), (b, vb, dx, dy) = out["near"], out["utm"]
    ta, tb = a.read_tracks().table, b.read_tracks().table
    np.testing.assert_allclose(tb["x"] - dx, ta["x"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(tb["y"] - dy, ta["y"], atol=1e-6, rtol=0)
    np.testing.assert_allclose(tb[["vx", "vy"]], ta[["vx", "vy"]], atol=1e-6, rtol=0)
    fa, fb = (FlowField.load(x.path / "flow.npz") for x in (a, b))
    assert (fb.grid.nx, fb.grid.ny) == (fa.grid.nx, fa.grid.ny)
    assert fb.grid.x0 - dx == pytest.approx(fa.grid.x0, abs=1e-6)
    assert fb.grid.y0 - dy == pytest.approx(fa.grid.y0, abs=1e-6)
    ua = np.stack([np.asarray(fa.u[k]) for k in range(len(fa.times))])
    ub = np.stack([np.asarray(fb.u[k]) for k in range(len(fb.times))])
    assert ua.shape == ub.shape
    same = np.abs(ub - ua) <= 1e-5
    assert same.mean() >= 0.999, same.mean()
    assert vb["mean_error_m"] == pytest.approx(va["mean_error_m"], abs=1e-6)
    assert vb["tracks"] == va["tracks"]
