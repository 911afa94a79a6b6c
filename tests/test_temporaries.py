"""Temporaries left by a killed run (SIGKILL, power loss) are removed by the next run; those of a
live process are not."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.session import sweep_stale_temporaries, tmp_prefix

DATA = Path(__file__).resolve().parent / "data"


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_a_killed_runs_temporaries_are_swept_and_a_live_ones_kept(tmp_path: Path) -> None:
    host = socket.gethostname()
    dead = tmp_path / f".fipp-tmp-{_dead_pid()}@{host}~flow.npz.abc123"
    dead.write_bytes(b"half a file")
    dead_dir = tmp_path / f".fipp-tmp-{_dead_pid()}@{host}~zara.x1y2"
    dead_dir.mkdir()
    (dead_dir / "tracks.parquet").write_bytes(b"partial")
    live = tmp_path / f"{tmp_prefix('plan.json')}zz"
    other_host = tmp_path / f".fipp-tmp-{_dead_pid()}@not-{host}~flow.npz.q"
    unrelated = tmp_path / "notes.txt"
    for p in (live, other_host, unrelated):
        p.write_text("x")
    removed = sweep_stale_temporaries(tmp_path)
    assert sorted(p.name for p in removed) == sorted([dead.name, dead_dir.name])
    assert not dead.exists() and not dead_dir.exists()
    assert live.exists() and other_host.exists() and unrelated.exists()
    assert live.name.startswith(f".fipp-tmp-{os.getpid()}@{host}~plan.json.")


def test_a_run_sweeps_its_session_folder_and_says_so(tmp_path: Path) -> None:
    out = tmp_path / "zara"
    runner = CliRunner()
    res = runner.invoke(cli, ["ingest", str(DATA / "zara01_head.txt"), "--dt", "0.4", "-o", str(out)])
    assert res.exit_code == 0, res.output
    stale = out / f".fipp-tmp-{_dead_pid()}@{socket.gethostname()}~flow.npz.k1"
    stale.write_bytes(b"\x00" * 10)
    res = runner.invoke(cli, ["extract", str(out), "--no-figures"])
    assert res.exit_code == 0, res.output
    assert not stale.exists()
    assert f"removed {stale.name}, left by a killed run" in res.stderr
