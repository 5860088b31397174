"""The material table: ids, names and per-material physical arrays for the ray marcher and the robot."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pivot_nav.config.sim import DEFAULT_MATERIALS, MaterialSpec
from pivot_nav.sim.errors import SimError

__all__ = ["MATERIALS", "NO_MATERIAL", "Material", "MaterialTable"]

NO_MATERIAL = 255
"""Material id of an empty object cell and of a LiDAR no-return."""


@dataclass(frozen=True)
class Material:
    """One material with its id in the table."""

    id: int
    name: str
    spec: MaterialSpec

    @property
    def traversable(self) -> bool:
        """Can the robot drive over or through it."""
        return bool(self.spec.traversable)


class MaterialTable:
    """Materials by id and by name, with (M,) arrays of their parameters indexed by id."""

    def __init__(self, specs: Mapping[str, MaterialSpec]) -> None:
        if not specs:
            raise SimError("the material table is empty; configure sim.materials")
        if len(specs) >= NO_MATERIAL:
            raise SimError(f"at most {NO_MATERIAL - 1} materials are supported, got {len(specs)}")
        # Default materials keep their ids whatever the config order; extra ones follow.
        names = [n for n in DEFAULT_MATERIALS if n in specs] + [
            n for n in specs if n not in DEFAULT_MATERIALS
        ]
        self.materials: tuple[Material, ...] = tuple(Material(i, n, specs[n]) for i, n in enumerate(names))
        self._by_name = {m.name: m for m in self.materials}

        def col(attr: str) -> NDArray[np.float64]:
            return np.array([float(getattr(m.spec, attr)) for m in self.materials], dtype=np.float64)

        self.traversable: NDArray[np.bool_] = np.array([m.traversable for m in self.materials], dtype=bool)
        self.rolling_resistance = col("rolling_resistance")
        self.roughness = col("roughness")
        self.slip = col("slip")
        self.friction = col("friction")
        self.reflectivity = col("reflectivity")
        self.porosity = col("porosity")
        self.drag = col("drag")
        #: (materials, 4) what the wheels feel, the columns footprint averages are taken of.
        self.surface_props = np.ascontiguousarray(
            np.stack([self.rolling_resistance, self.roughness, self.slip, self.friction], axis=1)
        )
        # Optical depth per metre (Poisson stop rate) of porous materials; solid: inf.
        with np.errstate(divide="ignore"):
            self.stop_rate = np.where(
                self.porosity >= 1.0, np.inf, -np.log1p(-np.minimum(self.porosity, 0.999999))
            )

    @classmethod
    def from_config(cls, specs: Mapping[str, MaterialSpec]) -> MaterialTable:
        """Build the table from ``cfg.sim.materials``."""
        return cls(specs)

    def __len__(self) -> int:
        return len(self.materials)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    @property
    def names(self) -> list[str]:
        """Material names ordered by id."""
        return [m.name for m in self.materials]

    def id(self, name: str) -> int:
        """Id of the material called ``name``.

        Raises:
            SimError: no such material.
        """
        m = self._by_name.get(name)
        if m is None:
            raise SimError(f"unknown material {name!r}; known: {', '.join(self.names)}")
        return m.id

    def get(self, key: str | int) -> Material:
        """The material by name or id."""
        if isinstance(key, str):
            return self.materials[self.id(key)]
        if not 0 <= int(key) < len(self.materials):
            raise SimError(f"material id {key} out of range 0..{len(self.materials) - 1}")
        return self.materials[int(key)]

    def name(self, mid: int) -> str:
        """Name of material id ``mid`` (``"none"`` for :data:`NO_MATERIAL`)."""
        if int(mid) == NO_MATERIAL:
            return "none"
        return self.get(int(mid)).name


MATERIALS = MaterialTable({n: MaterialSpec.model_validate(kw) for n, kw in DEFAULT_MATERIALS.items()})
"""The default material table."""
