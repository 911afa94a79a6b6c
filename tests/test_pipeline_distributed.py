"""fipp run on a local Dask cluster: the same sessions as a serial run, failures listed, bad options refused."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from fipp_cli.cli.main import cli
from fipp_cli.config import FippConfig
from fipp_cli.errors import BadInputError
from fipp_cli.pipeline.batch import run_batch

DATA = Path(__file__).parent / "data"


def _fast() -> FippConfig:
    cfg = FippConfig()
    return dataclasses.replace(
        cfg,
        ingest=dataclasses.replace(cfg.ingest, dt_s=0.4),
        extract=dataclasses.replace(cfg.extract, resolution_m=0.3),
        validate=dataclasses.replace(cfg.validate, loo_max_tracks=3, horizons_s=(4.8,), forecast_stride_s=20.0),
        report=dataclasses.replace(cfg.report, compare_planners=(), mcap=False),
    )


def _untimed(doc: Any) -> Any:
    """metrics.json without what measures time (seconds, milliseconds) or names the folder."""
    if isinstance(doc, dict):
        return {k: _untimed(v) for k, v in doc.items()
                if not (k.endswith(("seconds", "_ms")) or k == "session")}
    if isinstance(doc, list):
        return [_untimed(v) for v in doc]
    return doc


def test_a_dask_batch_gives_the_serial_sessions_and_lists_a_failed_recording(tmp_path: Path) -> None:
    recs = []
    for name in ("a.txt", "b.txt"):
        shutil.copy(DATA / "zara01_head.txt", tmp_path / name)
        recs.append(str(tmp_path / name))
    (tmp_path / "bad.txt").write_text("not a table\n")
    recs.append(str(tmp_path / "bad.txt"))
    cfg = _fast()
    serial = run_batch(tuple(recs), tmp_path / "serial", cfg, fmt="eth-ucy")
    seen: list[tuple[int, int]] = []
    dask = run_batch(tuple(recs), tmp_path / "dask", cfg, fmt="eth-ucy", workers=2,
                     on_progress=lambda done, running, total, rec, err: seen.append((done, total)))
    assert [p.name for p, _ in dask.failures] == [p.name for p, _ in serial.failures] == ["bad.txt"]
    assert len(dask.results) == len(serial.results) == 2
    for name in ("a", "b"):
        one = json.loads((tmp_path / "serial" / name / "metrics.json").read_text())
        two = json.loads((tmp_path / "dask" / name / "metrics.json").read_text())
        assert _untimed(one) == _untimed(two)
    assert seen[-1] == (3, 3)
    index = (tmp_path / "dask" / "index.html").read_text()
    assert "bad.txt" in index and "FAILED" in index  # the failed recording is listed
    with pytest.raises(BadInputError, match="1 of 3 recordings failed"):
        dask.raise_for_failures()
    again = run_batch(tuple(recs[:2]), tmp_path / "dask", cfg, fmt="eth-ucy", workers=2)
    assert all(s.status == "skipped" for r in again.results for s in r.stages)  # a rerun skips what is done


@pytest.mark.parametrize(("option", "cause"), [(("--workers", "0"), "--workers must be at least 1"),
                                                (("--scheduler", "tcp://127.0.0.1:9"), "cannot reach the Dask "
                                                                                      "scheduler")])
def test_bad_cluster_options_are_one_line_errors(tmp_path: Path, option: tuple[str, str], cause: str) -> None:
    shutil.copy(DATA / "zara01_head.txt", tmp_path / "a.txt")
    res = CliRunner().invoke(cli, ["run", str(tmp_path / "a.txt"), "--format", "eth-ucy", "--dt", "0.4", "-o",
                                   str(tmp_path / "out"), *option])
    assert res.exit_code == 2, res.output
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("fipp: error: ") and cause in lines[0], res.stderr
    assert not (tmp_path / "out" / "session.json").exists()


def _worker_settings() -> dict[str, Any]:
    import os

    import dask

    return {"trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"), "omp": os.environ.get("OMP_NUM_THREADS"),
            "profile": dask.config.get("distributed.worker.profile.enabled")}


def test_fipps_local_workers_keep_glibcs_adaptive_allocator_and_run_no_profiler() -> None:
    """Dask sets MALLOC_TRIM_THRESHOLD_ in its workers, which cost a leave-one-out 18 % more CPU there
    than in the main process; its stack sampler cost an idle cluster a tenth of a core."""
    from fipp_cli.pipeline.distributed import client_for

    with client_for(1, None) as client:
        (seen,) = client.run(_worker_settings).values()
    assert seen == {"trim": None, "omp": "1", "profile": False}  # Dask's thread settings stay


def _flat(doc: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in doc.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def test_the_dask_settings_shipped_for_a_cluster_of_ones_own_are_the_local_clusters() -> None:
    import yaml

    from fipp_cli.pipeline.distributed import QUIET

    shipped = yaml.safe_load((Path(__file__).parents[1] / "configs" / "dask" / "fipp.yaml").read_text())
    assert _flat(shipped) == QUIET
