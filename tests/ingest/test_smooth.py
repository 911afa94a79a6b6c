"""Cleaning recorded tracks (fipp_cli/ingest/smooth.py): jumps rejected or split, RTS smoothing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from fipp_cli.ingest.smooth import RAW_COLUMNS, TrackSmoothingConfig, rts_smooth, smooth_tracks
from fipp_cli.tracks import FILTERED_COLUMNS, TRACK_COLUMNS, Tracks, make_table

DT = 0.4  # s, the ETH/UCY frame period
#: m: the cleaned position of a one-frame jump lies this close to where the person walked (a straight
#: line here; the smoother's fill between its neighbours is exact for it up to the other rows' noise)
JUMP_TOL_M = 0.05
#: m: a clean constant-velocity track with 2 cm noise per axis moves by at most this under smoothing
#: (three noise sigmas) and stays this close to its true line (measured 0.037 m and 0.040 m, the latter
#: at the last row, which only the past smooths)
CLEAN_TOL_M = 0.06
CLEAN_TRUTH_TOL_M = 0.05
#: m: the forward filter alone (no later rows) stays this close to that line after 5 rows (four noise
#: sigmas: it averages fewer rows than the smoother)
FILTER_TOL_M = 0.08


def _walk(tid: int, n: int, start: tuple[float, float], vel: tuple[float, float], t0: float = 0.0,
          noise: float = 0.0, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    t = t0 + DT * np.arange(n)
    x = start[0] + vel[0] * (t - t0) + rng.normal(0, noise, n) * (noise > 0)
    y = start[1] + vel[1] * (t - t0) + rng.normal(0, noise, n) * (noise > 0)
    return pd.DataFrame({"t": t, "id": tid, "x": x, "y": y})


def _tracks(*walks: pd.DataFrame) -> Tracks:
    df = pd.concat(walks, ignore_index=True)
    table, src = make_table(df["t"], df["id"], df["x"], df["y"])
    return Tracks(table, "world", src)


def _track(table: pd.DataFrame, tid: int) -> pd.DataFrame:
    return table[table["id"] == tid].sort_values("t").reset_index(drop=True)


def test_one_frame_jump_of_9_mps_is_rejected_and_filled() -> None:
    truth = _walk(7, 30, (0.0, 0.0), (1.2, 0.3), noise=0.005, seed=1)
    noisy = truth.copy()
    noisy.loc[12, "y"] += 9.0 * DT  # a 9 m/s step out and back
    cleaned, summary = smooth_tracks(_tracks(noisy, _walk(8, 20, (5.0, 5.0), (-1.0, 0.0))))
    got = _track(cleaned.table, 7)
    assert len(got) == 30
    assert bool(got.loc[12, "rejected"]) and int(got["rejected"].sum()) == 1
    err = np.hypot(got["x"] - truth["x"], got["y"] - truth["y"])
    assert err[12] < JUMP_TOL_M
    assert err.max() < JUMP_TOL_M
    # the jump is gone from the velocities too (re-derived from the cleaned positions)
    assert np.hypot(got["vx"], got["vy"]).max() < 2.0
    assert summary["rejected_rows"] == 1 and summary["tracks_touched"] == 1 and summary["splits"] == 0
    assert summary["tracks_in"] == summary["tracks_out"] == 2


def test_two_frame_jump_and_a_jump_at_the_start_are_rejected() -> None:
    truth = _walk(3, 25, (0.0, 0.0), (1.0, 0.0))
    noisy = truth.copy()
    noisy.loc[[10, 11], "x"] += 8.0 * DT
    noisy.loc[0, ["x", "y"]] = [-13.0, 4.0]  # a first row far away (THOR1's track 12024)
    cleaned, summary = smooth_tracks(_tracks(noisy), TrackSmoothingConfig(smooth=False))
    got = _track(cleaned.table, 3)
    assert got["rejected"].to_numpy().nonzero()[0].tolist() == [0, 10, 11]
    err = np.hypot(got["x"] - truth["x"], got["y"] - truth["y"])
    assert err.max() < 1e-9  # without smoothing a straight walk is filled exactly
    assert summary["rejected_rows"] == 3 and summary["tracks_touched"] == 1


def test_clean_constant_velocity_track_stays_put() -> None:
    truth = _walk(1, 40, (2.0, -1.0), (0.8, 0.9))
    noisy = _walk(1, 40, (2.0, -1.0), (0.8, 0.9), noise=0.02, seed=4)
    cleaned, summary = smooth_tracks(_tracks(noisy))
    got = _track(cleaned.table, 1)
    assert np.hypot(got["x"] - noisy["x"], got["y"] - noisy["y"]).max() < CLEAN_TOL_M
    # smoothing brings the positions closer to the true line than the noisy ones
    err_s = np.hypot(got["x"] - truth["x"], got["y"] - truth["y"])
    err_n = np.hypot(noisy["x"] - truth["x"], noisy["y"] - truth["y"])
    assert err_s.max() < CLEAN_TRUTH_TOL_M
    assert err_s.mean() < err_n.mean()
    assert summary["rejected_rows"] == 0 and summary["tracks_touched"] == 0
    exact, _ = smooth_tracks(_tracks(truth))
    # a noiseless line moves only by the velocity prior (0 +- 2 m/s) at its first rows: measured 2.1 mm
    assert np.abs(_track(exact.table, 1)[["x", "y"]].to_numpy() - truth[["x", "y"]].to_numpy()).max() < 0.005


def test_id_swap_splits_the_track_and_keeps_raw_values() -> None:
    a = _walk(5, 20, (0.0, 0.0), (1.0, 0.0))
    tail = _walk(5, 15, (8.0 + 7.0 * DT, 3.0), (1.0, 0.0), t0=20 * DT)  # goes on 3 m away: a 7 m/s+ step
    other = _walk(9, 10, (0.0, 5.0), (0.0, 1.0))
    raw = _tracks(a, tail, other)
    cleaned, summary = smooth_tracks(raw)
    table = cleaned.table
    assert list(table.columns) == [*TRACK_COLUMNS, *FILTERED_COLUMNS, *RAW_COLUMNS]
    assert sorted(np.unique(table["id"]).tolist()) == [5, 9, 10]  # the tail is a new track above the largest id
    assert (table.loc[table["id"] == 10, "id_raw"] == 5).all()
    assert (table.loc[table["id"] == 10, "t"] >= 20 * DT - 1e-9).all()
    assert (table["id"] == table["id_raw"]).sum() == len(a) + len(other)
    assert summary["splits"] == 1 and summary["rejected_rows"] == 0 and summary["tracks_out"] == 3
    # raw positions kept exactly, row for row
    key = raw.table.sort_values(["t", "id"])[["t", "x", "y"]].to_numpy()
    got = table.sort_values(["t", "id_raw"])[["t", "x_raw", "y_raw"]].to_numpy()
    assert np.array_equal(key, got)
    assert table["frame"].tolist() == np.unique(table["t"], return_inverse=True)[1].tolist()
    assert (np.diff(table["t"].to_numpy()) >= 0).all()


def test_without_split_the_ids_are_kept() -> None:
    a = _walk(5, 20, (0.0, 0.0), (1.0, 0.0))
    tail = _walk(5, 15, (8.0 + 7.0 * DT, 3.0), (1.0, 0.0), t0=20 * DT)
    cleaned, summary = smooth_tracks(_tracks(a, tail), TrackSmoothingConfig(split_jumps=False))
    assert np.array_equal(cleaned.table["id"], cleaned.table["id_raw"])
    assert summary["splits"] == 0 and summary["jumps_left"] == 1


def test_message_velocities_kept_on_kept_rows() -> None:
    w = _walk(2, 20, (0.0, 0.0), (1.0, 0.0))
    w.loc[8, "x"] += 9.0 * DT
    table, _ = make_table(w["t"], w["id"], w["x"], w["y"], np.full(20, 0.9), np.full(20, 0.1), given="message")
    cleaned, summary = smooth_tracks(Tracks(table, "map", "message"))
    got = _track(cleaned.table, 2)
    keep = ~got["rejected"].to_numpy()
    assert np.array_equal(got.loc[keep, "vx"], np.full(19, 0.9))
    assert abs(got.loc[8, "vx"] - 1.0) < 0.05  # the rejected row's from the smoothed curve
    assert cleaned.velocity_source == "message" and "message" in summary["velocities"]


def test_detector_tracks_pass_unchanged() -> None:
    raw = _tracks(_walk(1, 10, (0.0, 0.0), (1.0, 0.0)))
    det = Tracks(raw.table, "map", "detector")
    same, summary = smooth_tracks(det)
    assert same is det and summary["applied"] is False


def _rts_reference(t: np.ndarray, z: np.ndarray, r: float, q: float, v0: float) -> tuple[np.ndarray, np.ndarray]:
    """One track, one step at a time: the textbook smoother's and filter's states."""
    n = len(t)
    xf, pf, xp, pp = np.zeros((n, 4)), np.zeros((n, 4, 4)), np.zeros((n, 4)), np.zeros((n, 4, 4))
    h = np.eye(2, 4)
    xf[0, :2] = z[0]
    pf[0] = np.diag([r * r, r * r, v0 * v0, v0 * v0])
    xp[0], pp[0] = xf[0], pf[0]
    for k in range(1, n):
        dt = t[k] - t[k - 1]
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        g = np.array([[dt * dt / 2, 0], [0, dt * dt / 2], [dt, 0], [0, dt]])
        xp[k] = f @ xf[k - 1]
        pp[k] = f @ pf[k - 1] @ f.T + q * q * g @ g.T
        s = h @ pp[k] @ h.T + r * r * np.eye(2)
        gain = pp[k] @ h.T @ np.linalg.inv(s)
        xf[k] = xp[k] + gain @ (z[k] - h @ xp[k])
        pf[k] = (np.eye(4) - gain @ h) @ pp[k]
    xs = xf.copy()
    for k in range(n - 2, -1, -1):
        dt = t[k + 1] - t[k]
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        c = pf[k] @ f.T @ np.linalg.inv(pp[k + 1])
        xs[k] = xf[k] + c @ (xs[k + 1] - xp[k + 1])
    return xs, xf


@pytest.mark.parametrize("seed", [0, 1])
def test_vectorised_smoother_equals_per_track_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    parts, ts, zs = [], [], []
    for k, n in enumerate((1, 2, 7, 30, 13)):
        t = np.cumsum(rng.uniform(0.05, 0.7, n))  # uneven steps
        z = np.cumsum(rng.normal(0, 0.4, (n, 2)), axis=0)
        parts.append(np.full(n, k))
        ts.append(t)
        zs.append(z)
    seg, t, z = np.concatenate(parts), np.concatenate(ts), np.concatenate(zs)
    got, got_filtered = rts_smooth(t, z, seg, 0.05, 2.0, 2.0)
    ref = [_rts_reference(ti, zi, 0.05, 2.0, 2.0) for ti, zi in zip(ts, zs, strict=True)]
    assert np.abs(got - np.concatenate([r[0] for r in ref])).max() < 1e-9
    assert np.abs(got_filtered - np.concatenate([r[1] for r in ref])).max() < 1e-9


@pytest.mark.parametrize("smooth", [True, False])
def test_filtered_positions_do_not_see_later_rows(smooth: bool) -> None:
    """A forecast from a time may use x_filtered, y_filtered: a row's value does not change when the
    track's rows more than max_outlier_rows + 1 after it change (the smoothed x, y do)."""
    walk = _walk(3, 40, (0.0, 0.0), (1.0, 0.2), noise=0.02, seed=4)
    walk.loc[10, "x"] += 9.0 * DT  # a rejected one-row jump before the cut
    other = walk.copy()
    cut = 25
    other.loc[cut:, "y"] += np.linspace(0.5, 3.0, len(other) - cut)  # a turn after the cut
    cfg = TrackSmoothingConfig(smooth=smooth)
    a, _ = smooth_tracks(_tracks(walk), cfg)
    b, _ = smooth_tracks(_tracks(other), cfg)
    ta, tb = _track(a.table, 3), _track(b.table, 3)
    before = slice(0, cut - cfg.max_outlier_rows - 1)
    assert bool(ta.loc[10, "rejected"])
    np.testing.assert_array_equal(ta[["x_filtered", "y_filtered"]].to_numpy()[before],
                                  tb[["x_filtered", "y_filtered"]].to_numpy()[before])
    if smooth:  # the smoother does see them (a little, this far back)
        assert np.abs(ta["y"].to_numpy()[before] - tb["y"].to_numpy()[before]).max() > 1e-5
    # the filter follows the walk on kept rows, and the rejected row is where the walk went
    line = ta["t"].to_numpy() * 0.2
    kept = np.flatnonzero(~ta["rejected"].to_numpy())
    kept = kept[(kept >= 5) & (kept < cut)]
    assert np.abs(ta["y_filtered"].to_numpy()[kept] - line[kept]).max() < FILTER_TOL_M
    assert np.hypot(ta.loc[10, "x_filtered"] - ta.loc[10, "t"], ta.loc[10, "y_filtered"] - line[10]) < 2 * FILTER_TOL_M


def test_settings_are_checked() -> None:
    with pytest.raises(ValueError, match="max_step_mps"):
        TrackSmoothingConfig(max_step_mps=0.0).validate()
    with pytest.raises(ValueError, match="max_outlier_rows"):
        TrackSmoothingConfig(max_outlier_rows=-1).validate()


def test_a_session_reads_the_raw_values_only_when_asked(tmp_path: Path) -> None:
    from fipp_cli.config import FippConfig
    from fipp_cli.ingest.ingest import ingest

    rows = [f"{0.1 * k:.1f},1,{0.1 * k:.3f},0" for k in range(20)]
    rows += [f"{0.1 * k:.1f},2,0,{0.1 * k:.3f}" for k in range(20)]
    (tmp_path / "t.csv").write_text("t,id,x,y\n" + "\n".join(rows) + "\n")
    res = ingest(tmp_path / "t.csv", tmp_path / "s", FippConfig())
    assert not set(RAW_COLUMNS) & set(res.session.read_tracks().table.columns)  # the stages' view
    raw = res.session.read_tracks(raw=True).table
    assert set(RAW_COLUMNS) <= set(raw.columns)
    # a straight walk at 1 m/s is returned as read (diffuse start: no pull towards standing)
    assert np.abs(raw["x"].to_numpy() - raw["x_raw"].to_numpy()).max() < 1e-6


def test_ingest_says_what_cleaning_did(tmp_path: Path) -> None:
    from click.testing import CliRunner

    from fipp_cli.cli.main import cli

    # person 1 walks at 1 m/s and jumps 1 m sideways for one row (10 m/s at 10 Hz): one row rejected
    rows = [f"{0.1 * k:.1f},1,{0.1 * k:.3f},{1.0 if k == 10 else 0.0}" for k in range(20)]
    rows += [f"{0.1 * k:.1f},2,0,{0.1 * k:.3f}" for k in range(20)]
    (tmp_path / "t.csv").write_text("t,id,x,y\n" + "\n".join(rows) + "\n")
    res = CliRunner().invoke(cli, ["ingest", str(tmp_path / "t.csv"), "-o", str(tmp_path / "s")])
    assert res.exit_code == 0, res.output
    (line,) = [ln for ln in res.stdout.splitlines() if ln.startswith("cleaned")]
    assert "1 jump rows rejected" in line and "0 tracks split" in line and "x_raw" in line
    js = CliRunner().invoke(cli, ["ingest", str(tmp_path / "t.csv"), "-o", str(tmp_path / "s"), "--json"])
    assert json.loads(js.stdout)["smoothing"]["rejected_rows"] == 1
