"""Issue #19, the command line: every refusal names what the user typed (the option and its value,
the recording, ``-o``), sizes are guarded before work, and every warning names the input.

Inputs: ``tests/data/zara01_head.txt`` (a session made from it once per module) and
``sample_data/single_flow.bag`` (read for its topics only); damaged paths live in ``tmp_path``.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fipp_cli import notices
from fipp_cli.plan.stage import sweep_times
from tests.robustness.classes import assert_refused, assert_warned, fipp

ROOT = Path(__file__).resolve().parents[2]
ZARA = ROOT / "tests" / "data" / "zara01_head.txt"
BAG = ROOT / "sample_data" / "single_flow.bag"


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A zara session with its flow field (0.5 m cells: quick)."""
    s = tmp_path_factory.mktemp("cli") / "zara"
    assert fipp("ingest", ZARA, "--dt", "0.4", "-o", s).exit_code == 0
    assert fipp("extract", s, "--model", "kernel", "--resolution", "0.5", "--no-figures").exit_code == 0
    return s


# -- options named as typed ---------------------------------------------------------------

@pytest.mark.parametrize("args, said, cause, setting", [
    (("extract", "{s}", "--resolution", "0"), "--resolution 0", "must be > 0", "extract.resolution_m"),
    (("extract", "{s}", "--radius", "-1"), "--radius -1", "must be > 0", "extract.radius_m"),
    (("extract", "{s}", "--resolution", "nan"), "--resolution nan", "expected a finite number", "extract.resolution_m"),
    (("experiment", "-o", "{d}/e", "--seeds", "0"), "--seeds 0", "must be >= 1", "experiment.seeds"),
])
def test_out_of_range_option_is_refused_naming_the_option_typed(session: Path, tmp_path: Path, args: tuple[str, ...],
                                                               said: str, cause: str, setting: str) -> None:
    argv = [a.replace("{s}", str(session)).replace("{d}", str(tmp_path)) for a in args]
    line = assert_refused(fipp(*argv), None, f"{said}: {cause}", f"({setting})")
    assert "config." not in line


def test_resolution_coarser_than_the_area_is_refused_naming_session_and_option(session: Path) -> None:
    before = (session / "flow.npz").stat().st_mtime_ns
    r = fipp("extract", session, "--resolution", "1e308", "--no-figures")
    line = assert_refused(r, session, "--resolution 1e+308", "fewer than 4 cells across", "(extract.resolution_m)")
    # the tracks' box plus the 2 m margin is about 19.6 x 15.0 m: at most a quarter of 15.0 m
    width, height = (float(v) for v in line.split("across the ")[1].split(" m area")[0].split(" x "))
    assert width == pytest.approx(19.57, abs=0.01) and height == pytest.approx(14.96, abs=0.01)
    assert float(line.split("use at most ")[1].split(" m")[0]) == pytest.approx(height / 4, rel=1e-3)
    assert (session / "flow.npz").stat().st_mtime_ns == before  # the field in place is untouched


# -- topics -------------------------------------------------------------------------------

@pytest.mark.parametrize("args, said, causes", [
    (("--tracker", "clouds", "--cloud-topic", "/tf"), "--cloud-topic /tf",
     ("is tf2_msgs/msg/TFMessage, not a point cloud type", "point cloud topics: /velodyne_points")),
    (("--tracker", "clouds", "--cloud-topic", "velodyne_points"), "--cloud-topic velodyne_points",
     ("no such topic; did you mean /velodyne_points?",)),
    (("--tracks-topic", "hdl_people_tracking_nodelet/tracks"), "--tracks-topic hdl_people_tracking_nodelet/tracks",
     ("no such topic; did you mean /hdl_people_tracking_nodelet/tracks?",)),
    (("--tracks-topic", "/velodyne_points"), "--tracks-topic /velodyne_points",
     ("is sensor_msgs/msg/PointCloud2, not a tracks type",)),
    (("--tracker", "scan", "--scan-topic", "/scan"), "--scan-topic /scan",
     ("no such topic", "the recording has no laser scan topic")),
])
def test_topic_refusal_names_recording_option_and_near_match(tmp_path: Path, args: tuple[str, ...], said: str,
                                                             causes: tuple[str, ...]) -> None:
    r = fipp("ingest", BAG, "-o", tmp_path / "s", *args)
    line = assert_refused(r, BAG, f"{BAG}: {said}: ", *causes)
    assert line.endswith(")") and "ingest." in line
    assert not (tmp_path / "s").exists()


def test_topic_from_the_config_file_names_file_line_and_key(tmp_path: Path) -> None:
    p = tmp_path / "topics.yaml"
    p.write_text("ingest:\n  tracker: clouds\n  cloud_topic: /velodyne\n")
    r = fipp("ingest", BAG, "-o", tmp_path / "s", "--config", p)
    assert_refused(r, BAG, f"ingest.cloud_topic = '/velodyne' (set in {p} line 3)",
                   "no such topic; did you mean /velodyne_points?")


# -- plan --time ----------------------------------------------------------------------------

@pytest.mark.parametrize("value", ["every:0", "every:-1", "every:nan", "every:inf", "every:x"])
def test_bad_time_step_is_refused_naming_time_and_its_grammar(session: Path, value: str) -> None:
    r = fipp("plan", session, "--start", "2,2", "--goal", "10,5", "--time", value)
    assert_refused(r, None, f"--time {value}: the step must be a finite number of seconds > 0",
                   "'all' or 'every:STEP'")
    assert not (session / "plan.json").exists()


@pytest.mark.parametrize("value", ["nan", "inf", "soon"])
def test_bad_time_is_refused_naming_time(session: Path, value: str) -> None:
    r = fipp("plan", session, "--start", "2,2", "--goal", "10,5", "--time", value)
    assert_refused(r, None, f"--time {value}: not a finite time in seconds", "'all' or 'every:STEP'")


def test_tiny_time_step_is_refused_by_the_count_guard_before_work(session: Path) -> None:
    r = fipp("plan", session, "--start", "2,2", "--goal", "10,5", "--time", "every:1e-9")
    line = assert_refused(r, None, "--time every:1e-09", "more than plan.max_sweep_times = 1000")
    span = float(line.split("over the field's ")[1].split(" s")[0])
    count = float(line.split("every:1e-09: ")[1].split(" plan times")[0])
    assert count == pytest.approx(span / 1e-9 + 1, rel=1e-3)
    assert float(line.split("at least ")[1].split(" s")[0]) == pytest.approx(span / 999, rel=1e-3)
    assert not (session / "plan.json").exists()


def test_sweep_times_pick_the_nearest_frame_of_each_step_like_argmin() -> None:
    rng = np.random.default_rng(3)
    times = np.sort(rng.uniform(0.0, 30.0, 200))
    field = SimpleNamespace(times=times)  # sweep_times reads the frame times only
    for step in (0.07, 0.4, 1.0, 7.5, 100.0):
        want = np.arange(times[0], times[-1] + 1e-9, step)
        expected = [float(times[i]) for i in np.unique(np.abs(times[None, :] - want[:, None]).argmin(axis=1))]
        assert sweep_times(field, step, 1000) == expected  # type: ignore[arg-type]


# -- -o -------------------------------------------------------------------------------------

def test_output_on_a_device_is_refused_naming_o() -> None:
    assert_refused(fipp("ingest", ZARA, "--dt", "0.4", "-o", "/dev/null"), "-o /dev/null",
                   "exists and is a character device, not a folder")
    assert_refused(fipp("simulate", "-o", "/dev/null", "--duration", "1"), "-o /dev/null",
                   "a character device, not a file fipp may replace")


def test_output_under_proc_is_refused_naming_o_not_a_temporary() -> None:
    line = assert_refused(fipp("ingest", ZARA, "--dt", "0.4", "-o", "/proc/self/x"), "-o /proc/self/x",
                          "cannot create files in /proc/self")
    assert ".fipp-tmp" not in line


def test_output_below_a_file_is_refused_naming_o_and_the_file(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("a file, not a folder\n")
    out = tmp_path / "file" / "sub"
    assert_refused(fipp("ingest", ZARA, "--dt", "0.4", "-o", out), f"-o {out}",
                   f"{tmp_path / 'file'} is a file, not a folder")
    assert_refused(fipp("simulate", "-o", out / "x.bag", "--duration", "1"), f"-o {out / 'x.bag'}",
                   "is a file, not a folder")


def test_output_on_an_existing_file_is_refused_for_a_session(tmp_path: Path) -> None:
    f = tmp_path / "taken"
    f.write_text("x\n")
    assert_refused(fipp("ingest", ZARA, "--dt", "0.4", "-o", f), f"-o {f}", "exists and is a file, not a folder")
    assert f.read_text() == "x\n"


# -- experiment sizes -----------------------------------------------------------------------

@pytest.mark.parametrize("args, said, causes", [
    (("--people", "100000", "--seeds", "1"), "--people 100000", ("must be <= max_people = 200", "got 100000")),
    (("--seeds", "100000"), "--seeds 100000", ("must be <= 625 here", "1.6e+06 episodes", "max_episodes = 10000")),
    (("--seeds", "99999999999999999999"), "--seeds 99999999999999999999", ("expected an integer of at most",)),
])
def test_experiment_sizes_are_refused_before_work_naming_option_and_limit(tmp_path: Path, args: tuple[str, ...],
                                                                         said: str, causes: tuple[str, ...]) -> None:
    r = fipp("experiment", "-o", tmp_path / "e", *args)
    assert_refused(r, None, said, *causes)
    assert not (tmp_path / "e").exists()


def test_experiment_crowd_denser_than_bodies_allow_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "small.yaml"
    p.write_text("simulate:\n  crowd:\n    area_length_m: 6.0\n    area_width_m: 6.0\n")
    r = fipp("experiment", "-o", tmp_path / "e", "--people", "200", "--config", p, "--seeds", "1")
    # 36 m^2 holds 144 bodies of 2 x 0.25 m side by side
    assert_refused(r, None, "--people 200: 200 people do not fit in the 6 x 6 m area", "at most 144 bodies of 0.5 m")
    assert not (tmp_path / "e").exists()


def test_experiment_time_limit_beyond_the_step_guard_is_refused(tmp_path: Path) -> None:
    p = tmp_path / "long.yaml"
    p.write_text("experiment:\n  time_limit_s: 1.0e9\n")
    r = fipp("experiment", "-o", tmp_path / "e", "--config", p)
    assert_refused(r, p, "line 2", "experiment.time_limit_s must be <= 9995 s at step_s = 0.1 s",
                   "1e+10 steps per episode", "max_episode_steps = 100000")


# -- warnings and memory name the input -----------------------------------------------------

def test_python_and_fipp_warnings_name_the_input(monkeypatch: pytest.MonkeyPatch) -> None:
    import fipp_cli.cli.info as info_cmd

    original = info_cmd.recording_info

    def noisy(*args: object, **kwargs: object) -> object:
        warnings.warn("invalid value encountered in matmul", RuntimeWarning, stacklevel=1)
        notices.warn("a fipp notice without a file")
        return original(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(info_cmd, "recording_info", noisy)
    r = fipp("info", ZARA, "--dt", "0.4")
    line = assert_warned(r, f"fipp: warning: {ZARA}: RuntimeWarning: invalid value encountered in matmul")
    assert "(from " in line and "test_cli_messages.py" in line
    assert_warned(r, f"fipp: warning: {ZARA}: a fipp notice without a file")
    assert notices.current_input() is None  # reset after the command


def test_out_of_memory_names_the_input(monkeypatch: pytest.MonkeyPatch) -> None:
    import fipp_cli.cli.info as info_cmd

    def exhausted(*args: object, **kwargs: object) -> object:
        raise MemoryError()

    monkeypatch.setattr(info_cmd, "recording_info", exhausted)
    assert_refused(fipp("info", ZARA, "--dt", "0.4"), f"{ZARA}: out of memory", "guards in the configuration")
