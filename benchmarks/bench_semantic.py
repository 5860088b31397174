"""Semantic assessor benchmark: view rendering, request size, batch throughput.

Targets (issue): five views of a 131,072-point scan in a median <= 150 ms; request payload
<= 2 MB; 64 queries at concurrency 16 against a local server answering after 200 ms in <= 2 s.
Figures are printed, never asserted. Uses the monoforce forest scan (128 x 1024) from the sample
data when present, else a synthetic organised scan of the same size.

    python benchmarks/bench_semantic.py
"""

from __future__ import annotations

import glob
import math
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from pivot_nav.cloud import PointCloud
from pivot_nav.config import SemanticConfig
from pivot_nav.semantic import OpenAIAssessor, Query, assess_batch, prepare_request, render_views

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

from fakevlm import FakeVLM, Reply  # noqa: E402
from figures import figure  # noqa: E402


def scan_131k() -> tuple[PointCloud, str]:
    root = os.environ.get("PIVOT_SAMPLE_DATA") or str(REPO.parent / "shared" / "data")
    files = sorted(glob.glob(os.path.join(root, "monoforce", "*", "clouds", "*.npz")))
    if files:
        arr = np.load(files[0])["cloud"]
        xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=1)
        return PointCloud.from_columns(xyz, intensity=arr["intensity"], shape=(128, 1024)), Path(
            files[0]
        ).name
    h, w = 128, 1024
    el = np.radians(np.linspace(45.0, -45.0, h))[:, None] * np.ones((1, w))
    az = (math.pi - 2 * math.pi * (np.arange(w) + 0.5) / w)[None, :] * np.ones((h, 1))
    d = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    with np.errstate(divide="ignore"):
        t = np.where(d[..., 2] < 0, -1.0 / d[..., 2], 30.0)
    rng = np.random.default_rng(0)
    xyz = (d * np.minimum(t, 30.0)[..., None]).reshape(-1, 3)
    return PointCloud.from_columns(xyz, intensity=rng.uniform(0, 500, h * w), shape=(h, w)), "synthetic"


def main() -> None:
    cloud, source = scan_131k()
    roi = np.array([[1.5, -1.5], [6.0, -1.5], [6.0, 1.5], [1.5, 1.5]])
    q = Query(cloud, roi_polygon=roi)
    cfg = SemanticConfig()
    render_views(q, cfg)  # warm-up: numba kernel load
    times, cpu = [], []
    for _ in range(15):
        t0, c0 = time.perf_counter(), time.process_time()
        render_views(q, cfg)
        times.append(1000 * (time.perf_counter() - t0))
        cpu.append(1000 * (time.process_time() - c0))
    req = prepare_request(q, cfg)
    print(f"scan: {source}, {len(cloud)} points, {int(q.roi_points_mask().sum())} ROI points")
    print(
        f"five views (render + PNG encode): median {statistics.median(times):.1f} ms, "
        f"min {min(times):.1f} ms over {len(times)} runs, median CPU time {statistics.median(cpu):.1f} ms "
        f"(target median <= 150 ms; wall time grows when other processes share the cores)"
    )
    med = statistics.median(times)
    scan = "synthetic scan" if source == "synthetic" else "sample scan"
    figure(f"five views of a {len(cloud)}-point scan (render + PNG), median", round(med, 1), "ms",
           target="<= 150 ms", met=med <= 150.0, note=scan)  # fmt: skip
    shapes = [im.shape[:2] for im in req.views.images]
    print(f"image sizes {shapes}, encoded {[len(b) for b in req.views.encoded]} bytes")
    for api in ("responses", "chat"):
        mb = req.payload_bytes(api) / 1e6
        print(f"request payload ({api}): {mb:.3f} MB (target <= 2 MB)")
        figure(f"request payload ({api})", round(mb, 3), "MB", target="<= 2 MB", met=mb <= 2.0)

    os.environ.setdefault("OPENAI_API_KEY", "sk-benchmark-not-a-real-key")
    small = SemanticConfig(render_width=384, intensity_min_height=128)
    sub = cloud.finite().select(np.arange(len(cloud.finite())) % 4 == 0)
    queries = [Query(sub, roi_polygon=roi + np.array([0.05 * k, 0.0]), region_id=str(k)) for k in range(64)]
    with FakeVLM(
        default=Reply.answer(
            {
                "vibration score": 0.3,
                "power consumption score": 0.4,
                "wheel slip score": 0.2,
                "reasoning": "x",
            },
            delay_s=0.2,
        )
    ) as vlm:
        bcfg = small.model_copy(update={"base_url": vlm.url, "cache": False, "concurrency": 16})
        assessor = OpenAIAssessor(bcfg)
        t0 = time.perf_counter()
        assess_batch(assessor, [assessor.prepare(queries[0])], requests_per_minute=None)
        t_warm = time.perf_counter() - t0
        vlm.requests.clear()
        t0 = time.perf_counter()
        prepared = [assessor.prepare(x) for x in queries]
        t_prep = time.perf_counter() - t0
        t0 = time.perf_counter()
        out = assess_batch(assessor, prepared, requests_per_minute=None)
        t_send = time.perf_counter() - t0
        ok = sum(hasattr(r, "power") for r in out)
        figure("64 queries at concurrency 16, server answering after 200 ms", round(t_send, 2), "s",
               target="<= 2 s", met=t_send <= 2.0 and ok == 64, note=f"{ok}/64 ok")  # fmt: skip
        print(
            f"batch: 64 queries, concurrency 16, server delay 200 ms: sent and parsed in {t_send:.2f} s "
            f"(target <= 2 s), {ok}/64 ok, server saw {len(vlm.requests)} requests, "
            f"max {vlm.max_in_flight} in flight; rendering the 64 requests beforehand took {t_prep:.2f} s; "
            f"first request (SDK import, connection) {t_warm:.2f} s, not counted"
        )


if __name__ == "__main__":
    main()
