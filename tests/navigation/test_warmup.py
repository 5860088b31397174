"""``warm_up_kernels``: every numba kernel of a nominal tick is loaded before a node's first scan."""

from __future__ import annotations

import json
import subprocess
import sys

# A fresh interpreter: in this one other tests have already called the kernels.
_PROBE = """
import importlib, json
from numba.core.registry import CPUDispatcher
from pivot_nav.config import load_config
from pivot_nav.navigation.warmup import warm_up_kernels
mods = ["pivot_nav.terrain.kernels", "pivot_nav.terrain.raykernels", "pivot_nav.planning._kernels",
        "pivot_nav.planning._grid_kernels", "pivot_nav.planning._search_kernels",
        "pivot_nav.planning._raster_kernels"]
def loaded():
    out = {}
    for m in mods:
        for k, v in vars(importlib.import_module(m)).items():
            if isinstance(v, CPUDispatcher) and v.__module__ == m and not k.startswith("_"):
                out[m + "." + k] = len(v.signatures)
    return out
before = loaded()
took = warm_up_kernels(load_config())
print(json.dumps({"before": before, "after": loaded(), "took": took}))
"""

# Called by every nominal tick (the local map's update, then the planner); transform_finite only
# runs with geometry.voxel_size > 0, bin_scan only with accumulation off (geometry.accumulate_s=0).
TICK_KERNELS = {
    "pivot_nav.terrain.raykernels.prefilter",
    "pivot_nav.terrain.raykernels.voxel_centroids",
    "pivot_nav.terrain.raykernels.bin_points",
    "pivot_nav.terrain.raykernels.classify_voxels",
    "pivot_nav.terrain.raykernels.band_slices",
    "pivot_nav.terrain.raykernels.trace_rays",
    "pivot_nav.terrain.raykernels.mark_seen",
    "pivot_nav.terrain.raykernels.ray_layers",
    "pivot_nav.terrain.kernels.grey_opening",
    "pivot_nav.terrain.kernels.fit_planes",
    "pivot_nav.terrain.kernels.fuse_cells",
    "pivot_nav.planning._kernels.edge_cost",
    "pivot_nav.planning._kernels.edge_costs",
    "pivot_nav.planning._kernels.sample_edge",
    "pivot_nav.planning._grid_kernels.planning_grid",
    "pivot_nav.planning._grid_kernels.robot_component",
    "pivot_nav.planning._grid_kernels.sample_corridor",
    "pivot_nav.planning._search_kernels.expand_vertex",
    "pivot_nav.planning._search_kernels.search_edges",
    "pivot_nav.planning._raster_kernels.dijkstra_raster",
}


def test_warm_up_loads_every_kernel_a_nominal_tick_calls() -> None:
    res = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    got = json.loads(res.stdout.strip().splitlines()[-1])
    assert set(got["after"]) >= TICK_KERNELS, sorted(TICK_KERNELS - set(got["after"]))
    assert all(got["before"][k] == 0 for k in TICK_KERNELS)  # nothing is compiled at import
    missing = sorted(k for k in TICK_KERNELS if got["after"][k] == 0)
    assert not missing, f"not loaded by the warm-up: {missing}"
    assert got["took"] > 0.0
