"""``sim.scenario``: the stopper draws are config, saved with every run, reached by ``--set``."""

from __future__ import annotations

import numpy as np

from pivot_nav.config import PivotConfig, load_config, save_config
from pivot_nav.sim.scenario import make_route


def _cfg(*sets: str) -> PivotConfig:
    return load_config(None, list(sets))


def _objects(world) -> list[tuple[str, str, tuple[float, ...]]]:
    return [(o.name, o.material, tuple(np.round(o.polygon, 9).ravel())) for o in world.objects]


def test_stopper_config_reaches_the_scenario_and_the_saved_config(tmp_path) -> None:
    cfg = _cfg(
        "sim.scenario.building.manikin_p=1.0",
        "sim.scenario.woods.door_p=0.0",
        "sim.scenario.woods.branch_mean=4.0",
        "sim.scenario.grass.rocks_per_100m=3",
    )
    path = save_config(cfg, tmp_path / "config.yaml")
    text = path.read_text(encoding="utf-8")
    assert "rocks_per_100m: 3.0" in text and "manikin_p: 1.0" in text and "door_p: 0.0" in text
    back = load_config(path, [])
    assert back.sim.scenario == cfg.sim.scenario
    seed = 1
    default = make_route(seed, "all", PivotConfig())
    assert "door" in default.stoppers and not any(s.startswith("rock") for s in default.stoppers)
    changed = make_route(seed, "all", cfg)
    assert "door" not in changed.stoppers and "manikin" in changed.stoppers
    assert sum(s.startswith("branch") for s in changed.stoppers) > sum(
        s.startswith("branch") for s in default.stoppers
    )
    rocks = [o for o in changed.obstacles if o.name.startswith("rock")]
    grass = next(s for s in changed.segments if s.name == "grass")
    # Poisson with mean 3 per 100 m over the meadow's ~200 m: a handful, all on the path there,
    # stoppers to the evaluation (not traversable), solid and 0.3-0.5 m high.
    assert 2 <= len(rocks) <= 14, len(rocks)
    assert all(
        not r.traversable and r.kind == "stopper" and grass.start_m <= r.s_m <= grass.end_m for r in rocks
    )
    solid = {o.name: o for o in changed.world.objects if o.name.startswith("rock")}
    assert all(0.3 <= o.top <= 0.5 and o.density == 1.0 for o in solid.values())
    assert not changed.world.materials.get("rock").traversable
    assert changed.world.materials.get("rock").spec.porosity == 1.0


def test_rocks_leave_the_rest_of_the_meadow_as_it_was() -> None:
    base = make_route(3, "grass", PivotConfig())
    rocky = make_route(3, "grass", _cfg("sim.scenario.grass.rocks_per_100m=2"))
    others = [o for o in _objects(rocky.world) if not o[0].startswith("rock")]
    assert others == _objects(base.world)
    assert len(rocky.world.objects) > len(base.world.objects)
    assert np.array_equal(rocky.world.ground_z, base.world.ground_z)
    # The teach drive has no stoppers: its world is the meadow without rocks.
    assert _objects(rocky.teach_world()) == _objects(base.teach_world())
    assert np.array_equal(rocky.teach_world().obj_mat, base.teach_world().obj_mat)
