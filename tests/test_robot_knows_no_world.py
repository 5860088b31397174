"""What the robot runs never reads the simulator: no import of pivot_nav.sim, no ``material`` field.

The simulated scan carries each return's ground-truth material (the simulated VLM answers from
it); the navigator, the semantic level, the planner and the terrain analysis must never see it.
The check walks the syntax trees of those packages (docstrings and messages may name things).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import pivot_nav

ROBOT_PACKAGES = ("navigation", "semantic", "planning", "terrain")


def violations(source: str, where: str = "<source>") -> list[str]:
    """Imports of ``pivot_nav.sim`` and reads of a ``material`` field in ``source``."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [
                f"{where}:{node.lineno} import {a.name}"
                for a in node.names
                if a.name.startswith("pivot_nav.sim")
            ]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if mod.startswith("pivot_nav.sim") or (
                mod == "pivot_nav" and any(a.name == "sim" for a in node.names)
            ):
                out.append(f"{where}:{node.lineno} from {mod} import ...")
        elif isinstance(node, ast.Attribute) and node.attr == "material":
            out.append(f"{where}:{node.lineno} .material")
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and (node.value == "material" or node.value.startswith("pivot_nav.sim"))
        ):
            out.append(f"{where}:{node.lineno} {node.value!r}")
    return out


def _files() -> list[Path]:
    root = Path(pivot_nav.__file__).parent
    files = [p for pkg in ROBOT_PACKAGES for p in sorted((root / pkg).rglob("*.py"))]
    assert len(files) > 20, files  # the packages are where they are said to be
    return files


def test_robot_packages_neither_import_the_simulator_nor_read_materials() -> None:
    found = [v for p in _files() for v in violations(p.read_text(encoding="utf-8"), p.name)]
    assert found == []


@pytest.mark.parametrize(
    "snippet",
    [
        "import pivot_nav.sim.world",
        "from pivot_nav.sim.vlm import SimAssessor",
        "from pivot_nav import sim",
        "m = cloud.fields['material']",
        "m = getattr(obj, 'material')",
        "m = hit.material",
        "importlib.import_module('pivot_nav.sim')",
    ],
)
def test_the_check_finds_each_kind_of_violation(snippet: str) -> None:
    assert violations(snippet)
