"""Issue #19, configuration files: duplicate keys, YAML 1.1 number spellings, encodings.

Every hostile ``--config`` is refused in one line naming the file (and the line and key when
the text is YAML); decimal spellings are read as the numbers they say. Inputs are written in
``tmp_path``; the recording is ``tests/data/zara01_head.txt``.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from click.testing import Result

from fipp_cli.config import FippConfig, load_config
from fipp_cli.errors import BadInputError
from tests.robustness.classes import assert_refused, fipp

ROOT = Path(__file__).resolve().parents[2]
ZARA = ROOT / "tests" / "data" / "zara01_head.txt"


def _ingest_with(tmp_path: Path, data: bytes | str) -> tuple[Path, Result]:
    """``fipp ingest zara --config FILE`` with ``data`` as the file; (the file, the result)."""
    p = tmp_path / "c.yaml"
    p.write_bytes(data.encode() if isinstance(data, str) else data)
    return p, fipp("ingest", ZARA, "--dt", "0.4", "-o", tmp_path / "s", "--config", p)


def test_duplicate_key_is_refused_naming_file_line_and_key(tmp_path: Path) -> None:
    p, r = _ingest_with(tmp_path, "extract:\n  resolution_m: 0.5\n  resolution_m: 0.25\n")
    assert_refused(r, p, "duplicate key 'resolution_m'", "first given at line 2", "line 3")
    assert not (tmp_path / "s").exists()


def test_duplicate_section_is_refused_not_merged(tmp_path: Path) -> None:
    p, r = _ingest_with(tmp_path, "extract:\n  radius_m: 1.5\ningest:\n  dt_s: 0.4\nextract:\n  radius_m: 2\n")
    assert_refused(r, p, "duplicate key 'extract'", "first given at line 1", "line 5")


@pytest.mark.parametrize("text, yaml11", [
    ("1:30", "90 in YAML 1.1"),
    ("1:30:00", "5400"),
    ("0x10", "16"),
    ("0o17", "15"),
    ("017", "15 in YAML 1.1, 17 in 1.2"),
    ("1_000", "1000"),
    ("0b11", "3"),
])
def test_yaml11_number_spelling_is_refused_naming_file_line_key_and_text(tmp_path: Path, text: str,
                                                                         yaml11: str) -> None:
    p, r = _ingest_with(tmp_path, f"ingest:\n  tf_tolerance_s: {text}\n")
    assert_refused(r, p, "line 2", "ingest.tf_tolerance_s", f"expected a number, got '{text}'",
                   "decimal numbers only")
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("text, value", [(".5", 0.5), ("+1", 1.0), ("1e3", 1000.0), ("1.", 1.0),
                                         ("2.5E-3", 0.0025), ("-0.0", 0.0), ("12", 12.0)])
def test_decimal_spellings_are_read_as_the_numbers_they_say(tmp_path: Path, text: str, value: float) -> None:
    p = tmp_path / "c.yaml"
    p.write_text(f"ingest:\n  tf_tolerance_s: {text}\n")
    assert math.isclose(load_config(p).ingest.tf_tolerance_s, value, rel_tol=1e-12, abs_tol=1e-15)


def test_integer_setting_takes_decimal_integers_only(tmp_path: Path) -> None:
    p = tmp_path / "c.yaml"
    p.write_text("ingest:\n  min_track_points: +3\n")
    assert load_config(p).ingest.min_track_points == 3
    p.write_text("ingest:\n  min_track_points: 0o3\n")
    with pytest.raises(BadInputError, match=r"line 2: ingest.min_track_points: expected an integer, got '0o3'"):
        load_config(p)


def test_yaml11_booleans_are_strings_and_refused_for_a_flag(tmp_path: Path) -> None:
    p, r = _ingest_with(tmp_path, "ingest:\n  salvage: yes\n")
    assert_refused(r, p, "line 2", "ingest.salvage", "expected true or false, got 'yes'")


def test_explicit_int_tag_does_not_read_sexagesimal(tmp_path: Path) -> None:
    p, r = _ingest_with(tmp_path, "ingest:\n  min_track_points: !!int '1:30'\n")
    assert_refused(r, p, "not valid YAML", "'1:30' is not a decimal integer", "line 2")


def test_nan_spelled_in_yaml_is_refused_as_not_finite(tmp_path: Path) -> None:
    p, r = _ingest_with(tmp_path, "ingest:\n  tf_tolerance_s: .NaN\n")
    assert_refused(r, p, "ingest.tf_tolerance_s", "expected a finite number, got nan")


def test_utf16_config_is_refused_naming_the_encoding(tmp_path: Path) -> None:
    p, r = _ingest_with(tmp_path, "ingest:\n  dt_s: 0.4\n".encode("utf-16"))
    assert_refused(r, p, "UTF-16 text", "a config must be UTF-8 text")
    assert not (tmp_path / "s").exists()


def test_binary_config_is_refused_naming_the_nul_byte(tmp_path: Path) -> None:
    p, r = _ingest_with(tmp_path, b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR")
    assert_refused(r, p, "binary data", "NUL byte at offset 8", "UTF-8")


def test_latin1_config_is_refused_naming_line_and_byte(tmp_path: Path) -> None:
    p, r = _ingest_with(tmp_path, "# caf\u00e9 settings\ningest:\n  dt_s: 0.4\n".encode("latin-1"))
    assert_refused(r, p, "not UTF-8 text", "byte 0xe9 at line 1")


def test_utf8_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    p = tmp_path / "bom.yaml"
    p.write_bytes(b"\xef\xbb\xbfingest:\n  tf_tolerance_s: 0.25\n")
    assert load_config(p).ingest.tf_tolerance_s == pytest.approx(0.25, abs=1e-12)


def test_oversized_config_is_refused_before_parsing(tmp_path: Path) -> None:
    p, r = _ingest_with(tmp_path, "# padding\n" * 120_000)
    assert_refused(r, p, "more than 1024 KiB", "not a config file")


def test_device_as_config_is_refused_without_reading_it(tmp_path: Path) -> None:
    r = fipp("ingest", ZARA, "--dt", "0.4", "-o", tmp_path / "s", "--config", "/dev/zero")
    assert_refused(r, "/dev/zero", "not a regular file")


def test_default_yaml_reads_as_the_code_defaults_under_the_strict_loader() -> None:
    assert load_config(ROOT / "configs" / "default.yaml") == FippConfig()


def test_value_from_the_file_refused_later_names_file_line_and_key(tmp_path: Path) -> None:
    session = tmp_path / "s"
    assert fipp("ingest", ZARA, "--dt", "0.4", "-o", session).exit_code == 0
    p = tmp_path / "coarse.yaml"
    p.write_text("extract:\n  resolution_m: 50.0\n")
    r = fipp("extract", session, "--no-figures", "--config", p)
    line = assert_refused(r, session, f"extract.resolution_m = 50.0 (set in {p} line 2)", "fewer than 4 cells")
    assert "use at most 3.7" in line  # the tracks' 19.6 x 15.0 m box (margin included) / 4
    assert not (session / "flow.npz").exists()


def test_visibility_resolution_whose_stencil_exceeds_the_cell_guard_is_refused_before_work(tmp_path: Path) -> None:
    """0.001 m cells over 30 m ran out of memory building the sensor's 60001 x 60001 stencil: now a guard."""
    from fipp_cli.config import load_config
    from fipp_cli.errors import BadInputError

    p = tmp_path / "v.yaml"
    p.write_text("ingest:\n  visibility:\n    resolution_m: 0.001\n")
    with pytest.raises(BadInputError) as err:
        load_config(p)
    msg = str(err.value)
    assert str(p) in msg and "line 3" in msg and "60001 x 60001" in msg and "max_cells = 16000000" in msg
    assert "use resolution_m >= 0.01501 m" in msg
    ok = tmp_path / "ok.yaml"
    ok.write_text("ingest:\n  visibility:\n    resolution_m: 0.01501\n")
    assert load_config(ok).ingest.visibility.resolution_m == pytest.approx(0.01501)
