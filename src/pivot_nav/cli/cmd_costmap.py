"""``pivot costmap``: the geometric traversability costmap of one LiDAR scan."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from pivot_nav.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    ConfigOption,
    JsonOption,
    SetOption,
    console,
    err_console,
    exit_on_error,
    load_cli_config,
    make_run,
    parse_floats,
    print_json,
)

if TYPE_CHECKING:
    from pivot_nav.costmap import Costmap

__all__ = ["costmap", "register"]


def costmap(
    cloud_path: Annotated[
        Path, typer.Argument(metavar="CLOUD", help="Point cloud file (any format `read_cloud` reads).")
    ],
    pose: Annotated[
        str | None,
        typer.Option(help="Sensor pose in odom: x,y,z,roll,pitch,yaw or x,y,yaw (m, rad); default identity."),
    ] = None,
    topic: Annotated[str | None, typer.Option(help="PointCloud2 topic (bag files).")] = None,
    index: Annotated[int | None, typer.Option(help="Message index (bag files).")] = None,
    config: ConfigOption = None,
    overrides: SetOption = None,
    out: Annotated[
        Path | None, typer.Option(help="Costmap .npz (default: costmap.npz in the run directory).")
    ] = None,
    png: Annotated[
        Path | None, typer.Option(help="PNG rendering (default: costmap.png in the run directory).")
    ] = None,
    run_dir: Annotated[
        Path | None, typer.Option("--run-dir", help="Run directory (default runs/<timestamp>-costmap).")
    ] = None,
    json_out: JsonOption = False,
) -> None:
    """Build the geometric costmap (slope, roughness, step, clearance band) of one scan.

    Examples:

        pivot costmap scan.bin --png map.png --json

        pivot costmap drive.mcap --topic /ouster/points --index 10 --pose 0,0,0.95,0,0,0

        pivot costmap scan.pcd --set geometry.resolution=0.1 --set geometry.max_slope_deg=25
    """
    from pivot_nav.cloud import read_cloud
    from pivot_nav.costmap import render_costmap
    from pivot_nav.terrain import assess_geometry

    pose_vals = parse_floats(pose, (3, 6), "--pose") if pose is not None else None
    with exit_on_error(json_out, EXIT_BAD_INPUT):
        cfg = load_cli_config(config, overrides)
        if not cloud_path.is_file():
            from pivot_nav.errors import CloudError

            raise CloudError(f"point cloud file {cloud_path} does not exist")
        cloud = read_cloud(cloud_path, topic=topic, index=index)
        cmap = assess_geometry(cloud, pose_vals, cfg.geometry, robot=cfg.robot)
    with exit_on_error(json_out, EXIT_FAILED):
        run = make_run(cfg, "costmap", run_dir)
        npz = cmap.save(out if out is not None else run.file("costmap.npz"))
        png_path = render_costmap(
            cmap,
            png if png is not None else run.file("costmap.png"),
            title=f"geometric costmap: {cloud_path.name}",
            robot_xy=_sensor_xy(cmap),
        )
    warnings = _coverage_warnings(cloud, cmap, cfg.geometry)
    summary: dict[str, Any] = {
        **cmap.summary(),
        "points_in": cmap.meta["points_in"],
        "points_used": cmap.meta["points_used"],
        "dropped_nonfinite": cmap.meta["dropped_nonfinite"],
        "dropped_self": cmap.meta["dropped_self"],
        "elapsed_ms": round(float(cmap.meta["elapsed_ms"]), 3),
        # Per stage; in a fresh process the first call also loads the compiled kernels.
        "stages_ms": {k: round(float(v), 3) for k, v in cmap.meta.get("stages_ms", {}).items()},
        "cloud": str(cloud_path),
        "npz": str(npz),
        "png": str(png_path),
        "run_dir": str(run.path),
        "warnings": warnings,
    }
    run.write_json("summary.json", summary)
    if json_out:
        print_json(summary)
        return
    mean_cost = summary["mean_cost"]
    console.print(
        f"[bold]costmap[/] {summary['shape'][0]}x{summary['shape'][1]} cells at {summary['resolution']} m: "
        f"lethal {100 * summary['lethal_fraction']:.1f} %, "
        f"unknown {100 * summary['unknown_fraction']:.1f} %, "
        f"mean cost {'-' if mean_cost is None else format(mean_cost, '.3f')}"
    )
    for w in warnings:
        err_console.print(f"[yellow]warning:[/] {w}")
    console.print(
        f"points {summary['points_in']} in, {summary['points_used']} used "
        f"({summary['dropped_nonfinite']} non-finite"
        + (f", {summary['dropped_self']} inside geometry.self_crop" if summary["dropped_self"] else "")
        + f") in {summary['elapsed_ms']:.1f} ms"
    )
    console.print(f"wrote {npz} and {png_path}")


def _coverage_warnings(cloud: Any, cmap: Costmap, cfg: Any) -> list[str]:
    """Why a costmap came out empty, in terms the user can act on (empty list when it did not)."""
    import numpy as np

    if cmap.meta["points_used"] > 0:
        return []
    xyz = np.asarray(cloud.xyz, dtype=np.float64)
    xyz = xyz[np.isfinite(xyz).all(axis=1)]
    if not xyz.shape[0]:
        return ["the cloud has no finite point: every cell is unknown"]
    r = np.linalg.norm(xyz, axis=1)
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    return [
        f"no point was used: the cloud's {xyz.shape[0]} finite points lie {r.min():.1f}-{r.max():.1f} m "
        f"from the sensor (median {np.median(r):.1f} m; x {lo[0]:.1f}..{hi[0]:.1f}, "
        f"y {lo[1]:.1f}..{hi[1]:.1f} in the cloud's frame), and points are used between "
        f"geometry.min_range {cfg.min_range:g} m and geometry.max_range {cfg.max_range:g} m inside "
        f"the {cfg.size_x:g} x {cfg.size_y:g} m grid centred on the sensor; every cell is unknown. "
        "Give the sensor pose (--pose) or widen those settings "
        "(--set geometry.max_range=..., geometry.size_x=..., geometry.size_y=...)"
    ]


def _sensor_xy(cmap: Costmap) -> tuple[float, float]:
    """The grid centre: where the sensor was."""
    x0, x1, y0, y1 = cmap.extent
    return (0.5 * (x0 + x1), 0.5 * (y0 + y1))


def register(app: typer.Typer) -> None:
    """Add ``pivot costmap`` to the app."""
    app.command("costmap")(costmap)
