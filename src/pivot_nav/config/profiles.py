"""Shipped configuration profiles: partial configs selected by name (``--profile fast``).

A profile is a YAML file of sections and fields under ``pivot_nav/config/profiles/``; it is
applied on top of the defaults and under the user's ``--config`` and ``--set``, and, like every
setting, ends up in the run directory's ``config.yaml``.
"""

from __future__ import annotations

from importlib import resources
from typing import Any

import yaml

from pivot_nav.errors import ConfigError

__all__ = ["available_profiles", "profile_data", "profile_overrides"]


def available_profiles() -> list[str]:
    """Names of the shipped profiles."""
    root = resources.files("pivot_nav.config") / "profiles"
    return sorted(p.name[: -len(".yaml")] for p in root.iterdir() if p.name.endswith(".yaml"))


def profile_data(name: str) -> dict[str, Any]:
    """The profile ``name`` as a mapping of sections ("none": empty).

    Raises:
        ConfigError: no profile has that name (the message lists those that exist).
    """
    if name in ("none", ""):
        return {}
    res = resources.files("pivot_nav.config") / "profiles" / f"{name}.yaml"
    if not res.is_file():
        raise ConfigError(f"unknown profile {name!r}; available: none, {', '.join(available_profiles())}")
    data = yaml.safe_load(res.read_text(encoding="utf-8")) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"profile {name!r} is not a mapping of config sections")
    return data


def profile_overrides(name: str) -> list[str]:
    """The profile ``name`` as ``section.field=value`` overrides ("none": no overrides).

    Raises:
        ConfigError: no profile has that name (the message lists those that exist).
    """
    return [f"{key}={value}" for key, value in _flatten(profile_data(name), "")]


def _flatten(data: dict[str, Any], prefix: str) -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for key, value in data.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            out += _flatten(value, path + ".")
        else:
            out.append((path, value))
    return out
