"""open_or_ingest reuses a current session; ensure_flow recomputes only when inputs change."""

from __future__ import annotations

from pathlib import Path

from fipp_cli.config import FippConfig, replace_path
from fipp_cli.pipeline import ensure_flow, is_current, open_or_ingest

DATA = Path(__file__).resolve().parent / "data"


def test_session_is_reused_until_input_or_settings_change(tmp_path: Path) -> None:
    cfg = replace_path(FippConfig(), "ingest.dt_s", 0.4)
    s1 = open_or_ingest(DATA / "zara01_head.txt", tmp_path / "s", cfg)
    stamp = (tmp_path / "s" / "tracks.parquet").stat().st_mtime_ns
    open_or_ingest(DATA / "zara01_head.txt", tmp_path / "s", cfg)
    assert (tmp_path / "s" / "tracks.parquet").stat().st_mtime_ns == stamp
    open_or_ingest(DATA / "zara01_head.txt", tmp_path / "s", replace_path(cfg, "ingest.min_track_points", 3))
    assert (tmp_path / "s" / "tracks.parquet").stat().st_mtime_ns != stamp
    assert open_or_ingest(tmp_path / "s", None, cfg).path == s1.path


def test_flow_is_recomputed_when_its_settings_change(tmp_path: Path) -> None:
    cfg = replace_path(FippConfig(), "ingest.dt_s", 0.4)
    s = open_or_ingest(DATA / "zara01_head.txt", tmp_path / "s", cfg)
    assert not is_current(s, "extract", cfg)
    ensure_flow(s, cfg)
    assert is_current(s, "extract", cfg)
    assert not is_current(s, "extract", replace_path(cfg, "extract.model", "kernel"))
    assert is_current(s, "ingest", cfg)


def test_outputs_follow_the_umask(tmp_path: Path) -> None:
    import os
    import stat

    cfg = replace_path(FippConfig(), "ingest.dt_s", 0.4)
    old = os.umask(0o022)
    try:
        s = open_or_ingest(DATA / "zara01_head.txt", tmp_path / "s", cfg)
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "s" / "tracks.parquet").stat().st_mode) == 0o644
    assert stat.S_IMODE((tmp_path / "s").stat().st_mode) == 0o755
    assert s.exists()
