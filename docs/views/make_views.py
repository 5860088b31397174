"""Regenerate the example views in this folder from the BSD-licensed sample scans.

    python docs/views/make_views.py            # sample data from $PIVOT_SAMPLE_DATA or ../shared/data

monoforce scans are moved into the robot's base_link with the transform shipped beside them;
the Ouster recording is used in its sensor frame (x forward).
"""

from __future__ import annotations

import glob
import os
from pathlib import Path

import numpy as np
import yaml

from pivot_nav.cloud import PointCloud, read_cloud
from pivot_nav.config import SemanticConfig
from pivot_nav.semantic import Query, render_views

HERE = Path(__file__).resolve().parent
ROI = np.array([[2.0, -1.5], [7.0, -1.5], [7.0, 1.5], [2.0, 1.5]])


def monoforce(root: Path, robot: str) -> PointCloud:
    arr = np.load(sorted(glob.glob(str(root / "monoforce" / robot / "clouds" / "*.npz")))[0])["cloud"]
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=1)
    cloud = PointCloud.from_columns(xyz, intensity=arr["intensity"], shape=(128, 1024), frame_id="os_sensor")
    tf = yaml.safe_load((root / "monoforce" / robot / "transformations.yaml").read_text())
    T = np.array([float(v) for v in tf["T_base_link__os_sensor"]["data"]]).reshape(4, 4)
    return cloud.transformed(T[:3, :3], T[:3, 3], frame_id="base_link")


def main() -> None:
    root = Path(os.environ.get("PIVOT_SAMPLE_DATA") or HERE.parents[2] / "shared" / "data")
    cfg = SemanticConfig(png_compress_level=9)
    scans = {"forest_marv": monoforce(root, "marv")}
    try:
        folder = root / "ouster"
        scans["street_os1"] = read_cloud(
            folder / "OS-1-128_v2.3.0_1024x10_lb_n3.pcap", meta=str(folder / "OS-1-128_v2.3.0_1024x10.json")
        )
    except Exception as exc:  # ouster-sdk is optional
        print(f"skipping the Ouster scan: {exc}")
    for name, cloud in scans.items():
        views = render_views(Query(cloud, roi_polygon=ROI), cfg)
        for path in views.save(HERE / name):
            print(path.relative_to(HERE), path.stat().st_size)


if __name__ == "__main__":
    main()
