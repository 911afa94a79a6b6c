"""One recording on several cores: extract by time windows gives the serial frames bit for bit; the
``Mapper`` keeps order and bounds what is in flight; ``fipp run RECORDING --workers 2`` writes the serial
session; a worker lost in the middle fails that recording cleanly, and the others of a batch go on."""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from fipp_cli import layout
from fipp_cli.config import FippConfig
from fipp_cli.config.extract import ExtractConfig
from fipp_cli.flow import extract as ex
from fipp_cli.flow.grid import Grid
from fipp_cli.flow.store import FlowWriter
from fipp_cli.pipeline.batch import run_batch
from fipp_cli.pipeline.distributed import WorkerError
from fipp_cli.pipeline.split import Mapper
from fipp_cli.schema import VisibilityMap
from fipp_cli.session import Session
from fipp_cli.tracks import Tracks, finite_difference_velocities

DATA = Path(__file__).parent / "data"
GRID = Grid(0.0, 0.0, 0.5, 24, 16)


def _crowd(seconds: float = 24.0, rate: float = 10.0, people: int = 12, seed: int = 3) -> Tracks:
    """People walking across a 12 x 8 m area; some come late and leave early, some on their own clock."""
    rng = np.random.default_rng(seed)
    rows = []
    for pid in range(people):
        t0, t1 = sorted(rng.uniform(0, seconds, 2))
        if pid % 3 == 0:
            t0, t1 = 0.0, seconds
        step = 1.0 / rate * (1.0 if pid % 4 else 1.7)  # asynchronous clocks: fill_gaps interpolates
        t = np.arange(t0, t1, step).round(3)
        p = np.array([rng.uniform(1, 11), rng.uniform(1, 7)])
        v = rng.normal(0, 1.0, 2)
        for tt in t:
            p = np.clip(p + v * step + rng.normal(0, 0.02, 2), 0.2, [11.8, 7.8])
            rows.append((tt, pid, p[0], p[1]))
    tab = pd.DataFrame(rows, columns=["t", "id", "x", "y"]).sort_values(["t", "id"], kind="stable")
    tab = tab.reset_index(drop=True)
    vel = finite_difference_velocities(tab)
    return Tracks(tab.assign(frame=0, vx=vel[:, 0] * 1.1, vy=vel[:, 1] * 0.9), "world", "table")


def _visibility(tracks: Tracks) -> VisibilityMap:
    """A sensor seeing a random two thirds of the cells, at 3 Hz (not the tracks' clock)."""
    rng = np.random.default_rng(7)
    g = Grid(-1.0, -1.0, 0.25, 56, 40)
    stamps = np.arange(0.05, float(tracks.table["t"].max()) + 1, 1 / 3)
    seen = rng.random((len(stamps), g.ny * g.nx)) < 0.67
    return VisibilityMap((g.x0, g.y0), g.resolution, (g.ny, g.nx), stamps, np.packbits(seen, axis=1),
                         np.ones((g.ny, g.nx), bool), np.zeros((g.ny, g.nx), bool), np.zeros((g.ny, g.nx), np.float32))


def _small_windows(monkeypatch: pytest.MonkeyPatch) -> None:
    """Windows of a few frames (the real ones are ~100 MB of frames)."""
    monkeypatch.setattr(ex, "WINDOW_MB", 0.01)
    monkeypatch.setattr(ex, "MIN_WINDOW_MEMORIES", 1.5)


def _bytes(field: Any) -> tuple[bytes, bytes, bytes, bytes]:
    return (np.asarray(field.u).tobytes(), np.asarray(field.v).tobytes(), np.asarray(field.known).tobytes(),
            np.asarray(field.times).tobytes())


CASES = [
    {},
    {"model": "paper", "empty_cells": "zero"},
    {"model": "kernel", "kernel_weighting": "agreement", "memory_s": 0.0},
    {"empty_cells": "zero", "fill_gaps_s": 0.0, "velocities": "tracks", "memory_s": 2.5},
    {"output_rate_hz": 2.0, "memory_s": 1.0},
    {"max_speed_mps": 0.3, "force_gain_s": 5.0, "model": "paper"},  # diverges: the capped frames are counted once
]


@pytest.mark.parametrize("settings", CASES)
@pytest.mark.parametrize("seen", [False, True])
def test_windows_concatenated_are_the_serial_frames_bit_for_bit(monkeypatch: pytest.MonkeyPatch,
                                                                 settings: dict[str, Any], seen: bool) -> None:
    _small_windows(monkeypatch)
    tracks = _crowd()
    vis = _visibility(tracks) if seen else None
    cfg = dataclasses.replace(ExtractConfig(resolution_m=0.5, memory_s=2.0), **settings)
    serial = ex.compute_field(tracks, GRID, cfg, vis)
    windows = ex.plan_windows(np.unique(tracks.table["t"]), serial.times, cfg, GRID.nx * GRID.ny)
    assert len(windows) >= 3  # the split happens
    split = ex.compute_field(tracks, GRID, cfg, vis, mapper=Mapper())
    assert _bytes(split) == _bytes(serial)  # -0.0 and +0.0 included
    assert split.meta == serial.meta  # frames processed, frames where the model diverged
    assert np.abs(np.asarray(serial.u)).max() > 0.1 and np.asarray(serial.known).any()


def test_windows_of_chosen_times_and_a_streamed_store_give_the_serial_file(monkeypatch: pytest.MonkeyPatch,
                                                                          tmp_path: Path) -> None:
    _small_windows(monkeypatch)
    tracks = _crowd(seconds=60.0)
    vis = _visibility(tracks)
    cfg = ExtractConfig(resolution_m=0.5, memory_s=3.0)
    times = np.r_[np.arange(-5.0, 20.0, 0.37), np.arange(20.0, 58.0, 0.1).round(3)]  # off the stamps, and on them
    files = {}
    for name, mapper in (("serial", None), ("threads", Mapper(threads=2))):
        writer = FlowWriter(tmp_path / f"{name}.npz", GRID, None, lambda: {"config": 1}, chunk_frames=7)
        ex.compute_field(tracks, GRID, cfg, vis, times=times, writer=writer, mapper=mapper)
        files[name] = (tmp_path / f"{name}.npz").read_bytes()
    assert files["threads"] == files["serial"]


def test_an_unbounded_memory_stays_serial() -> None:
    cfg = ExtractConfig(memory_s=float("inf"))
    stamps = np.arange(0, 600, 0.1)
    assert not ex.splittable(cfg)
    assert ex.plan_windows(stamps, stamps, cfg, 100) == []
    assert ex.plan_windows(stamps, stamps[:50], ExtractConfig(memory_s=10.0), 100) == []  # too short to split


def test_windows_cover_every_frame_once_and_warm_up_by_the_memory() -> None:
    cfg = ExtractConfig(memory_s=10.0)
    stamps = np.arange(0, 600, 0.1).round(3)
    ws = ex.plan_windows(stamps, stamps, cfg, 26_800)
    assert ws[0].k0 == 0 and ws[-1].k1 == len(stamps)
    assert all(a.k1 == b.k0 and a.hi == b.own for a, b in itertools.pairwise(ws))
    for w in ws[1:]:
        assert stamps[w.lo] >= stamps[w.k0] - 10.0 - 1e-6 and stamps[w.lo - 1] < stamps[w.k0] - 10.0
        assert (w.k1 - w.k0) * 26_800 * 9 <= ex.WINDOW_MB * 1e6 + 26_800 * 9 * 8 * 100  # ~WINDOW_MB
    warm = sum(w.own - w.lo for w in ws)
    assert warm <= 0.2 * len(stamps)  # the warm-ups computed twice stay a small share


def _square(x: int) -> int:
    return x * x


def _fail_on_3(x: int) -> int:
    if x == 3:
        raise WorkerError("bad task", "t.txt")
    return x


@pytest.mark.parametrize("mapper", [Mapper(), Mapper(threads=3, in_flight=2)])
def test_the_mapper_keeps_order_bounds_what_is_in_flight_and_passes_errors_on(mapper: Mapper) -> None:
    drawn: list[int] = []

    def tasks() -> Iterator[int]:
        for i in range(10):
            drawn.append(i)
            yield i

    it = mapper.map(_square, tasks())
    assert next(it) == 0
    assert len(drawn) <= 3  # at most in_flight (+ the one being taken) drawn before the first result
    assert list(it) == [i * i for i in range(1, 10)]
    with pytest.raises(WorkerError, match="bad task"):
        list(mapper.map(_fail_on_3, range(6)))


def test_a_call_may_keep_more_tasks_in_flight_than_the_mapper_and_still_yields_in_order() -> None:
    """``ahead``: a long task at the head no longer holds the others back (they were drawn and run)."""
    import threading

    gate = threading.Event()
    drawn: list[int] = []

    def slow_first(x: int) -> int:
        if x == 0:
            gate.wait(5.0)
        return x * x

    def tasks() -> Iterator[int]:
        for i in range(12):
            drawn.append(i)
            yield i

    mapper = Mapper(threads=2, in_flight=2)
    it = mapper.map(slow_first, tasks(), ahead=8)
    first = threading.Timer(0.2, gate.set)
    first.start()
    assert next(it) == 0
    assert len(drawn) >= 8  # eight drawn while the first one was held, not in_flight's two
    assert list(it) == [i * i for i in range(1, 12)]
    first.join()


def _fast() -> FippConfig:
    cfg = FippConfig()
    return dataclasses.replace(
        cfg,
        ingest=dataclasses.replace(cfg.ingest, dt_s=0.4),
        extract=dataclasses.replace(cfg.extract, resolution_m=0.3, memory_s=2.0),
        validate=dataclasses.replace(cfg.validate, loo_max_tracks=3, horizons_s=(4.8,), forecast_stride_s=20.0),
        report=dataclasses.replace(cfg.report, compare_planners=(), mcap=False),
    )


def _untimed(doc: Any) -> Any:
    if isinstance(doc, dict):
        return {k: _untimed(v) for k, v in doc.items() if not (k.endswith(("seconds", "_ms")) or k == "session")}
    if isinstance(doc, list):
        return [_untimed(v) for v in doc]
    return doc


def _dying_window() -> Any:
    """``extract_window`` that kills its worker process on every window but the first (pickled by value: a
    closure)."""
    real = ex.extract_window

    def window(task: Any) -> Any:
        if task.window.k0 > 0:
            os._exit(3)
        return real(task)

    return window


def test_one_recording_on_two_workers_is_the_serial_session_and_a_lost_worker_fails_it_cleanly(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import dask

    _small_windows(monkeypatch)
    rec = tmp_path / "zara.txt"
    shutil.copy(DATA / "zara01_head.txt", rec)
    cfg = _fast()
    serial = run_batch((str(rec),), tmp_path / "serial", cfg, fmt="eth-ucy")
    calls: list[int] = []
    real_split = ex._split

    def counted(*args: Any) -> Any:
        calls.append(len(args[5]))
        return real_split(*args)

    monkeypatch.setattr(ex, "_split", counted)
    shared: list[str] = []
    real_share = Mapper.share

    def share(self: Mapper, obj: Any) -> Any:
        shared.append(getattr(obj, "__qualname__", type(obj).__name__))
        return real_share(self, obj)

    monkeypatch.setattr(Mapper, "share", share)
    split = run_batch((str(rec),), tmp_path / "split", cfg, fmt="eth-ucy", workers=2)
    assert calls and calls[0] >= 3  # the extract went by windows over the cluster
    # and validate's leave-one-out tracks and forecast origins too
    assert shared == ["leave_one_out.<locals>.<lambda>", "forecast.<locals>.one"]
    assert [s.status for s in split.results[0].stages] == [s.status for s in serial.results[0].stages]
    assert (tmp_path / "split" / layout.FLOW).read_bytes() == (tmp_path / "serial" / layout.FLOW).read_bytes()
    one, two = (json.loads((tmp_path / d / layout.METRICS).read_text()) for d in ("serial", "split"))
    assert _untimed(one) == _untimed(two)

    monkeypatch.setattr(ex, "extract_window", _dying_window())  # the first window comes back, then death
    dead = tmp_path / "dead"
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}), \
            pytest.raises(WorkerError, match="worker died") as err:
        run_batch((str(rec),), dead, cfg, fmt="eth-ucy", workers=2)
    assert err.value.path == str(rec)  # the recording is named
    assert not (dead / layout.FLOW).exists() and not list(dead.glob("*.tmp*")) and not list(dead.glob(".*flow*"))
    info = Session(dead).info
    assert info.stage("ingest") is not None and info.stage("extract") is None  # no half-written session


def test_a_worker_lost_in_validation_fails_the_recording_and_writes_no_validation(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import dask

    from fipp_cli.validate import protocols

    rec = tmp_path / "zara.txt"
    shutil.copy(DATA / "zara01_head.txt", rec)

    def dying(*args: Any) -> Any:  # a closure: sent to the workers by value, and kills them
        os._exit(3)

    monkeypatch.setattr(protocols, "_loo_one", dying)
    out = tmp_path / "dead"
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        res = run_batch((str(rec),), out, _fast(), fmt="eth-ucy", workers=2)
    [(path, err)] = res.failures  # the recording is listed as failed, naming the stage and the tasks
    assert path == rec and isinstance(err, WorkerError)
    assert str(err).startswith("validate: leave-one-out: task 1 did not complete") and "worker died" in str(err)
    info = Session(out).info
    record = info.stage("validate")  # recorded as failed, with no outputs
    assert info.stage("extract") is not None and record is not None
    assert record.outputs == {} and record.error is not None and "worker died" in record.error
    assert not (out / layout.VALIDATION).exists() and not list(out.glob("*.tmp*"))


def test_a_lost_worker_fails_its_recording_and_the_batch_goes_on(monkeypatch: pytest.MonkeyPatch,
                                                                 tmp_path: Path) -> None:
    import dask

    from fipp_cli.pipeline import distributed

    recs = []
    for name in ("a.txt", "b.txt", "c.txt"):
        shutil.copy(DATA / "zara01_head.txt", tmp_path / name)
        recs.append(str(tmp_path / name))
    real = distributed.run_one

    def run_one(recording: str, *args: Any) -> Any:
        if recording.endswith("b.txt"):
            os._exit(3)
        return real(recording, *args)

    monkeypatch.setattr(distributed, "run_one", run_one)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        res = run_batch(tuple(recs), tmp_path / "out", _fast(), fmt="eth-ucy", workers=2)
    assert [p.name for p, _ in res.failures] == ["b.txt"]
    assert "worker died" in str(res.failures[0][1])
    assert {r.session.path.name for r in res.results} == {"a", "c"}
    assert (tmp_path / "out" / "a" / layout.METRICS).is_file() and (tmp_path / "out" / "c" / layout.METRICS).is_file()
    assert "b.txt" in (tmp_path / "out" / "index.html").read_text()
