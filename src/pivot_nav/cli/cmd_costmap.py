"""``pivot costmap``: the geometric traversability costmap of one LiDAR scan, or of the last
scans of a bag fused over its odometry (the local map the navigator plans on)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from pivot_nav.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    console,
    err_console,
    exit_on_error,
    load_cli_config,
    make_run,
    parse_floats,
    print_json,
)
from pivot_nav.cli.options import ConfigOption, JsonOption, OutOption, SetOption, examples

if TYPE_CHECKING:
    from pivot_nav.costmap import Costmap

__all__ = ["costmap", "register"]


def costmap(
    cloud_path: Annotated[
        Path,
        typer.Argument(
            metavar="CLOUD",
            help="Point cloud file (any format `read_cloud` reads), or a ROS 2 bag directory / bag file.",
        ),
    ],
    pose: Annotated[
        str | None,
        typer.Option(help="Sensor pose in odom: x,y,z,roll,pitch,yaw or x,y,yaw (m, rad); default identity."),
    ] = None,
    topic: Annotated[str | None, typer.Option(help="PointCloud2 topic (bag files).")] = None,
    index: Annotated[
        int | None, typer.Option(help="Message index (bags; negative counts from the end; default the last).")
    ] = None,
    accumulate: Annotated[
        int | None,
        typer.Option(
            help="Fuse this many scans up to --index with the bag's odometry (the navigator's local map); "
            "a bag directory defaults to 1."
        ),
    ] = None,
    odom_topic: Annotated[
        str | None, typer.Option("--odom-topic", help="Odometry topic (bags; default: the only one).")
    ] = None,
    config: ConfigOption = None,
    overrides: SetOption = None,
    out: OutOption = None,
    npz: Annotated[
        Path | None, typer.Option("--npz", help="Also write the costmap .npz to this file.")
    ] = None,
    png: Annotated[
        Path | None, typer.Option("--png", help="Also write the costmap PNG to this file.")
    ] = None,
    json_out: JsonOption = False,
) -> None:
    """Build the geometric costmap (slope, roughness, step, clearance band) of one scan.

    The run directory (--out) gets costmap.npz, costmap.png, costmap_solid.png and
    summary.json; --npz and --png copy the map and its picture to files of your naming.
    """
    from pivot_nav.cloud import read_cloud
    from pivot_nav.costmap import render_costmap, render_solid_factor
    from pivot_nav.terrain import single_scan_map

    pose_vals = parse_floats(pose, (3, 6), "--pose") if pose is not None else None
    fused: dict[str, Any] = {}
    with exit_on_error(json_out, EXIT_BAD_INPUT):
        cfg = load_cli_config(config, overrides)
        for flag, dest in (("--npz", npz), ("--png", png)):
            if dest is not None and dest.is_dir():
                from pivot_nav.errors import CloudError

                raise CloudError(
                    f"{flag} {dest} is a directory; {flag} names a file (--out is the run directory)"
                )
        if accumulate is not None or cloud_path.is_dir():
            if pose_vals is not None:
                from pivot_nav.errors import CloudError

                raise CloudError(
                    "--pose cannot be given with a bag's scans: their poses come from its odometry"
                )
            cloud, cmap, fused = _fused(
                cloud_path, cfg, topic, index, 1 if accumulate is None else accumulate, odom_topic
            )
        else:
            if not cloud_path.is_file():
                from pivot_nav.errors import CloudError

                raise CloudError(
                    f"point cloud file {cloud_path} does not exist "
                    "(a cloud file, a bag file or a bag directory)"
                )
            cloud = read_cloud(cloud_path, topic=topic, index=index)
            cmap = single_scan_map(cloud, pose_vals, cfg.geometry, robot=cfg.robot)
        run = make_run(cfg, "costmap", out)
    with exit_on_error(json_out, EXIT_FAILED):
        npz_path = cmap.save(run.file("costmap.npz"))
        what = f"{fused['scans']} scans fused" if fused else "geometric costmap"
        png_path = render_costmap(
            cmap, run.file("costmap.png"), title=f"{what}: {cloud_path.name}", robot_xy=_sensor_xy(cmap)
        )
        copies = _copy_to([(npz_path, npz), (png_path, png)])
        solid_png = render_solid_factor(
            cmap,
            Path(png_path).with_name(Path(png_path).stem + "_solid.png"),
            title=f"solid factor: {cloud_path.name}",
            robot_xy=_sensor_xy(cmap),
        )
    warnings = _coverage_warnings(cloud, cmap, cfg.geometry)
    summary: dict[str, Any] = {
        **cmap.summary(),
        "points_in": cmap.meta["points_in"],
        "points_used": cmap.meta["points_used"],
        "dropped_nonfinite": cmap.meta["dropped_nonfinite"],
        "dropped_self": cmap.meta["dropped_self"],
        **fused,
        "elapsed_ms": round(float(cmap.meta["elapsed_ms"]), 3),
        # Per stage; in a fresh process the first call also loads the compiled kernels.
        "stages_ms": {k: round(float(v), 3) for k, v in cmap.meta.get("stages_ms", {}).items()},
        "cloud": str(cloud_path),
        "npz": str(npz_path),
        "png": str(png_path),
        "solid_png": str(solid_png),
        "copies": [str(c) for c in copies],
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
    solid = summary["median_solid_factor"]
    console.print(
        f"rays reached {100 * summary['observed_fraction']:.1f} % of the cells' clearance band, median solid "
        f"factor {'-' if solid is None else format(solid, '.2f')}"
        + (f"; {fused['scans']} scans fused ({fused['keyframes']} keyframes)" if fused else "")
    )
    for w in warnings:
        err_console.print(f"[yellow]warning:[/] {w}")
    console.print(
        f"points {summary['points_in']} in, {summary['points_used']} used "
        f"({summary['dropped_nonfinite']} non-finite"
        + (f", {summary['dropped_self']} inside geometry.self_crop" if summary["dropped_self"] else "")
        + f") in {summary['elapsed_ms']:.1f} ms"
    )
    console.print(f"wrote {npz_path}, {png_path} and {solid_png}" + "".join(f", {c}" for c in copies))


def _copy_to(copies: list[tuple[Path, Path | None]]) -> list[Path]:
    """Copy each written file to the path the user named for it (``--npz``, ``--png``)."""
    import shutil

    done = []
    for src, dest in copies:
        if dest is not None:
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dest)
            done.append(dest)
    return done


def _fused(
    bag: Path, cfg: Any, topic: str | None, index: int | None, count: int, odom_topic: str | None
) -> tuple[Any, Costmap, dict[str, Any]]:
    """The local map of the ``count`` scans up to ``index`` of a bag, posed by its odometry
    (interpolated at each scan's stamp) and the configured sensor mount (``ros.sensor_xyz``,
    ``ros.sensor_rpy``)."""
    import numpy as np

    from pivot_nav.cloud.bag import read_bag_scans
    from pivot_nav.errors import CloudError
    from pivot_nav.terrain import LocalMap
    from pivot_nav.transforms import pose_to_matrix

    if not bag.exists():
        raise CloudError(f"bag {bag} does not exist (a ROS 2 bag directory or a bag file)")
    clouds, t_odom, poses = read_bag_scans(bag, topic=topic, index=-1 if index is None else index,
                                           count=count, odom_topic=odom_topic)  # fmt: skip
    mount = pose_to_matrix(np.array([*cfg.ros.sensor_xyz, *cfg.ros.sensor_rpy], dtype=np.float64))
    stamps = [c.stamp_ns * 1e-9 if c.stamp_ns else None for c in clouds]
    if any(s is None for s in stamps):
        raise CloudError(f"{bag}: a scan has no header stamp, so no odometry pose can be found for it")
    times = np.asarray(stamps, dtype=np.float64)
    slack = 0.5
    outside = (times < t_odom[0] - slack) | (times > t_odom[-1] + slack)
    if outside.any():
        raise CloudError(
            f"{bag}: scans at t = {times[outside].round(3).tolist()} s lie outside the odometry's span "
            f"{t_odom[0]:.3f}..{t_odom[-1]:.3f} s (accepted: within {slack} s of it)"
        )
    angles = np.unwrap(poses[:, 3:], axis=0)
    geometry = cfg.geometry
    span = float(times[-1] - times[0])
    if count > 1:
        # The window holds every scan asked for, each a keyframe, however close together.
        geometry = geometry.model_copy(
            update={
                "accumulate_s": max(geometry.accumulate_s, span + 1.0),
                "accumulate_scans": max(geometry.accumulate_scans, count),
                "keyframe_m": 0.0,
                "keyframe_deg": 0.0,
            }
        )
    local = LocalMap(geometry, robot=cfg.robot, near_m=float(cfg.navigation.near_memory_m))
    cmap = None
    for cloud, ts in zip(clouds, times, strict=True):
        base = np.array([np.interp(ts, t_odom, poses[:, k]) for k in range(3)]
                        + [np.interp(ts, t_odom, angles[:, k]) for k in range(3)])  # fmt: skip
        cmap = local.update(cloud, pose_to_matrix(base) @ mount, t_s=float(ts))
    assert cmap is not None  # read_bag_scans returns at least one scan
    fused = {
        "scans": len(clouds),
        "span_s": round(span, 3),
        "keyframes": int(cmap.meta["keyframes"]),
        "points_remembered": int(cmap.meta["points_remembered"]),
        "points_cleared": int(cmap.meta["points_cleared"]),
    }
    return clouds[-1], cmap, fused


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


EXAMPLES = examples(
    "pivot costmap scan.pcd --json                      # one scan: npz, PNG, summary in runs/",
    "pivot costmap drive.mcap --topic /ouster/points --index 10 --pose 0,0,0.95,0,0,0 --out runs/map",
    "pivot costmap teach/bag --index 40 --accumulate 10 --npz map.npz   # a bag's last 10 scans fused",
)


def register(app: typer.Typer) -> None:
    """Add ``pivot costmap`` to the app."""
    app.command("costmap", epilog=EXAMPLES)(costmap)
