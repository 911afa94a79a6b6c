"""configs/default.yaml documents exactly the defaults in code, and bad configs are refused."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from fipp_cli.config import FippConfig, load_config
from fipp_cli.errors import BadInputError

ROOT = Path(__file__).resolve().parents[1]


def test_default_yaml_equals_code_defaults() -> None:
    data = yaml.safe_load((ROOT / "configs" / "default.yaml").read_text())
    code = FippConfig().to_dict()
    assert set(data) == set(code)
    for section, values in code.items():
        assert (data[section] or {}) == values, section


def test_partial_yaml_overlays_defaults(tmp_path: Path) -> None:
    p = tmp_path / "c.yaml"
    p.write_text("ingest:\n  visibility:\n    resolution_m: 0.5\n")
    cfg = load_config(p)
    assert cfg.ingest.visibility.resolution_m == 0.5
    assert cfg.ingest.visibility.max_range_m == FippConfig().ingest.visibility.max_range_m


@pytest.mark.parametrize(
    "text, needle",
    [
        ("ingest:\n  nope: 1\n", "unknown setting"),
        ("ingest:\n  dt_s: fast\n", "expected a number"),
        ("ingest:\n  dt_s: -1\n", "dt_s must be > 0"),
        ("ingest:\n  time_source: wall\n", "not one of"),
        ("[unclosed", "not valid YAML"),
    ],
)
def test_bad_config_names_file_and_cause(tmp_path: Path, text: str, needle: str) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(BadInputError) as err:
        load_config(p)
    assert needle in str(err.value)
    assert str(p) in str(err.value)


def test_yaml_tags_are_not_evaluated(tmp_path: Path) -> None:
    p = tmp_path / "evil.yaml"
    p.write_text("!!python/object/apply:os.system ['echo pwned']\n")
    with pytest.raises(BadInputError):
        load_config(p)


def test_effective_config_round_trips() -> None:
    from fipp_cli.config import config_from_dict

    cfg = FippConfig()
    assert config_from_dict(cfg.to_dict()) == cfg
