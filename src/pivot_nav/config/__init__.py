"""One typed configuration tree for the whole system, loadable from YAML.

``PivotConfig`` has one section per part (``robot``, ``geometry``, ``planner``, ``semantic``,
``grounding``, ``navigation``, ``sim``). ``load_config`` reads YAML, ``apply_overrides``
takes ``section.field=value`` strings from the command line, ``save_config`` writes what a
run actually used.

``semantic.thresholds_from`` names a calibration file whose recommended thresholds become
``semantic.clear_max_tau`` and ``caution_max_tau`` here, when the config is loaded: layered
shipped profile < config file < ``thresholds_from`` < ``--set`` (a threshold given by
``--set``, or a study's ``--vary``, wins over the file). The thresholds a run used are
therefore always the two fields of its saved ``config.yaml``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError

from pivot_nav.config.base import Section
from pivot_nav.config.geometry import GeometryConfig
from pivot_nav.config.grounding import CalibrationConfig, GroundingConfig
from pivot_nav.config.navigation import NavigationConfig
from pivot_nav.config.planner import PlannerConfig
from pivot_nav.config.robot import RobotConfig
from pivot_nav.config.ros import RosConfig
from pivot_nav.config.semantic import SemanticConfig, read_thresholds
from pivot_nav.config.sim import SimConfig
from pivot_nav.errors import ConfigError

__all__ = [
    "CalibrationConfig",
    "GeometryConfig",
    "GroundingConfig",
    "NavigationConfig",
    "PivotConfig",
    "PlannerConfig",
    "RobotConfig",
    "RosConfig",
    "Section",
    "SemanticConfig",
    "SimConfig",
    "apply_overrides",
    "load_config",
    "read_thresholds",
    "read_yaml",
    "resolve_thresholds",
    "save_config",
]

_THRESHOLD_KEYS = {"semantic.clear_max_tau": "clear_max_tau", "semantic.caution_max_tau": "caution_max_tau"}


class PivotConfig(Section):
    """The root of the configuration tree."""

    robot: RobotConfig = Field(default_factory=RobotConfig)
    geometry: GeometryConfig = Field(default_factory=GeometryConfig)
    planner: PlannerConfig = Field(default_factory=PlannerConfig)
    semantic: SemanticConfig = Field(default_factory=SemanticConfig)
    grounding: GroundingConfig = Field(default_factory=GroundingConfig)
    navigation: NavigationConfig = Field(default_factory=NavigationConfig)
    sim: SimConfig = Field(default_factory=SimConfig)
    calibration: CalibrationConfig = Field(default_factory=CalibrationConfig)
    ros: RosConfig = Field(default_factory=RosConfig)


def _validate(data: dict[str, Any], source: str) -> PivotConfig:
    try:
        return PivotConfig.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(str(p) for p in err['loc'])}: {err['msg']}" for err in exc.errors())
        raise ConfigError(f"invalid configuration in {source}: {problems}") from None


def read_yaml(path: str | Path, *, what: str, error: type[Exception] = ConfigError) -> Any:
    """Parse a YAML file; a missing file or invalid YAML raises ``error`` naming ``what`` and the path."""
    p = Path(path)
    if not p.is_file():
        raise error(f"{what} {p} does not exist")
    try:
        return yaml.safe_load(p.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise error(f"{what} {p} is not valid YAML: {exc}") from None


def load_config(
    path: str | Path | None = None, overrides: list[str] | None = None, *, profile: str | None = None
) -> PivotConfig:
    """Load a config from YAML (defaults when ``path`` is None) and apply overrides.

    Args:
        path: YAML file whose keys are section names; missing keys keep their defaults.
        overrides: ``section.field=value`` strings, values parsed as YAML scalars.
        profile: a shipped profile (``pivot_nav.config.profiles``) applied under the file and
            the overrides; None or "none": no profile.

    Raises:
        ConfigError: the file is missing, not YAML, not a mapping, or fails validation, or the
            profile does not exist.
    """
    from pivot_nav.config.profiles import profile_data

    data: dict[str, Any] = {}
    source = "defaults"
    if path is not None:
        p = Path(path)
        source = str(p)
        loaded = read_yaml(p, what="config file")
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"config file {p} must hold a mapping of sections, got {type(loaded).__name__}")
        data = loaded
    if profile and profile != "none":
        data = _deep_merge(profile_data(profile), data)
        source = f"{source} over profile {profile!r}"
    cfg = _validate(data, source)
    if overrides:
        cfg = _apply(cfg, overrides)
    return resolve_thresholds(cfg, keep=_threshold_overrides(overrides or []))


def _deep_merge(base: dict[str, Any], top: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in top.items():
        both = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = _deep_merge(out[key], value) if both else value
    return out


def apply_overrides(cfg: PivotConfig, overrides: list[str]) -> PivotConfig:
    """Return a copy of ``cfg`` with ``section.field=value`` overrides applied.

    An override of ``semantic.thresholds_from`` reads that file's thresholds (see
    :func:`resolve_thresholds`); thresholds given in the same overrides win over it.

    Raises:
        ConfigError: an override is malformed, names an unknown key or fails validation, or
            ``semantic.thresholds_from`` names a file without valid thresholds.
    """
    out = _apply(cfg, overrides)
    if any(item.partition("=")[0].strip() == "semantic.thresholds_from" for item in overrides):
        out = resolve_thresholds(out, keep=_threshold_overrides(overrides))
    return out


def resolve_thresholds(cfg: PivotConfig, *, keep: set[str] | frozenset[str] = frozenset()) -> PivotConfig:
    """``cfg`` with ``semantic.clear_max_tau`` / ``caution_max_tau`` from ``semantic.thresholds_from``.

    The file's ``thresholds.clear`` and ``thresholds.no_go`` replace the two fields, except those
    named in ``keep`` (field names, e.g. ``{"caution_max_tau"}``: set on the command line). ``cfg``
    itself when ``thresholds_from`` is None. :func:`load_config` calls this.

    Raises:
        ConfigError: the file is missing, not YAML or has no valid thresholds, or the result
            has clear_max_tau above caution_max_tau.
    """
    src = cfg.semantic.thresholds_from
    if src is None:
        return cfg
    clear, no_go = read_thresholds(src)
    data = cfg.model_dump(mode="python")
    if "clear_max_tau" not in keep:
        data["semantic"]["clear_max_tau"] = clear
    if "caution_max_tau" not in keep:
        data["semantic"]["caution_max_tau"] = no_go
    return _validate(data, f"semantic.thresholds_from {src} (clear {clear:.4g}, no_go {no_go:.4g})")


def _threshold_overrides(overrides: list[str]) -> set[str]:
    """The threshold fields that ``overrides`` set."""
    return {
        _THRESHOLD_KEYS[k] for item in overrides if (k := item.partition("=")[0].strip()) in _THRESHOLD_KEYS
    }


def _apply(cfg: PivotConfig, overrides: list[str]) -> PivotConfig:
    """``cfg`` with ``overrides`` applied (thresholds_from not read: see :func:`apply_overrides`)."""
    data = cfg.model_dump(mode="python")
    for item in overrides:
        key, sep, raw = item.partition("=")
        parts = key.strip().split(".")
        if not sep or len(parts) < 2 or not all(parts):
            raise ConfigError(f"override {item!r} must look like section.field=value")
        node: Any = data
        for part in parts[:-1]:
            if not isinstance(node, dict) or part not in node:
                raise ConfigError(f"override {item!r}: unknown section {part!r}")
            node = node[part]
        if not isinstance(node, dict) or parts[-1] not in node:
            raise ConfigError(f"override {item!r}: unknown field {parts[-1]!r}")
        try:
            node[parts[-1]] = yaml.safe_load(raw)
        except yaml.YAMLError:
            node[parts[-1]] = raw
    return _validate(data, "overrides")


def save_config(cfg: PivotConfig, path: str | Path) -> Path:
    """Write ``cfg`` as YAML to ``path`` and return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False), encoding="utf-8")
    return p
