"""Fixtures for the flow tests: a real track table cut and a session made from it."""

from __future__ import annotations

from pathlib import Path

import pytest

from fipp_cli.recordings.tables import read_table
from fipp_cli.schema import SessionInfo, SourceInfo, TimeSpan, TracksInfo
from fipp_cli.session import Session, write_parquet_atomic
from fipp_cli.tracks import Tracks

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="session")
def zara_tracks() -> Tracks:
    """UCY zara01, frames 0..1200 (48 s at 0.4 s)."""
    return read_table(DATA / "zara01_head.txt", "eth-ucy", 0.4)


def make_session(path: Path, tracks: Tracks) -> Session:
    """A minimal session folder (tracks.parquet + session.json), as ingest would write it."""
    s = Session(path)
    path.mkdir(parents=True, exist_ok=True)
    write_parquet_atomic(s.file("tracks.parquet"), tracks.table)
    s.write_info(minimal_info(tracks))
    return s


def minimal_info(tracks: Tracks) -> SessionInfo:
    """The session.json ingest would write for a table of these tracks."""
    df = tracks.table
    t0, t1 = float(df["t"].min()), float(df["t"].max())
    return SessionInfo(
        fipp_version="test", created_utc="2026-01-01T00:00:00+00:00",
        source=SourceInfo("zara01_head.txt", "eth-ucy", "table", "text", 1, "0" * 16),
        config={}, fixed_frame=tracks.frame_id, time=TimeSpan(t0, t1, t1 - t0, "table"),
        tracks=TracksInfo(None, None, "trajectory table", None, len(df), int(df["id"].nunique()),
                          int(df["frame"].max() + 1), tracks.frame_id, False, tracks.velocity_source),
        tf_source="none")


@pytest.fixture()
def zara_session(tmp_path: Path, zara_tracks: Tracks) -> Session:
    return make_session(tmp_path / "zara", zara_tracks)
