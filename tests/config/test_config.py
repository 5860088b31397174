"""The config tree: defaults, YAML round trip, overrides and their errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from pivot_nav.config import PivotConfig, apply_overrides, load_config, save_config
from pivot_nav.errors import ConfigError


def test_defaults_are_warthog_sized() -> None:
    cfg = load_config()
    assert cfg.robot.length == pytest.approx(1.52)
    assert cfg.robot.width == pytest.approx(1.38)
    assert cfg.robot.inscribed_radius == pytest.approx(0.69)
    assert cfg.geometry.resolution == pytest.approx(0.2)
    assert cfg.semantic.weights == pytest.approx((0.37, 0.34, 0.29))


def test_yaml_round_trip_keeps_every_value(tmp_path: Path) -> None:
    cfg = apply_overrides(PivotConfig(), ["geometry.resolution=0.1", "robot.name=Husky"])
    path = save_config(cfg, tmp_path / "cfg.yaml")
    again = load_config(path)
    assert again == cfg
    assert again.geometry.resolution == pytest.approx(0.1)
    assert again.robot.name == "Husky"


def test_partial_yaml_keeps_defaults(tmp_path: Path) -> None:
    p = tmp_path / "partial.yaml"
    p.write_text("geometry:\n  size_x: 20\n", encoding="utf-8")
    cfg = load_config(p)
    assert cfg.geometry.size_x == pytest.approx(20.0)
    assert cfg.geometry.size_y == pytest.approx(40.0)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("geometry.resolution", "section.field=value"),
        ("nosuch.field=1", "unknown section"),
        ("geometry.nosuch=1", "unknown field"),
        ("geometry.resolution=-1", "geometry.resolution"),
        ("semantic.api=grpc", "semantic.api"),
    ],
)
def test_bad_overrides_name_the_problem(override: str, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.")):
        load_config(overrides=[override])


def test_bad_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("geometry: [1, 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)
    lst = tmp_path / "list.yaml"
    lst.write_text("- 1\n- 2\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="mapping"):
        load_config(lst)
    typo = tmp_path / "typo.yaml"
    typo.write_text("geometry:\n  resolutoin: 0.1\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="resolutoin"):
        load_config(typo)
