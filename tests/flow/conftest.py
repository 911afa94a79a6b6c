"""Fixtures for the flow tests: a real track table cut and a session made from it."""

from __future__ import annotations

from pathlib import Path

import pytest

from fipp_cli.recordings.tables import read_table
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
    s.write_info({"fixed_frame": tracks.frame_id, "tracks": {"velocity_source": tracks.velocity_source}})
    return s


@pytest.fixture()
def zara_session(tmp_path: Path, zara_tracks: Tracks) -> Session:
    return make_session(tmp_path / "zara", zara_tracks)
