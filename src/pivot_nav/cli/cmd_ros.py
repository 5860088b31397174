"""``pivot ros run|teach|sim``: the ROS 2 node, the teach recorder and the simulator as a robot.

Needs the optional extra ``pivot-nav[ros]``; without it every command says how to install it
and exits 2. Arguments after ``--ros-args`` go to rclpy (remapping, parameters, node name).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from pivot_nav.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    console,
    err_console,
    exit_on_error,
    load_cli_config,
    make_run,
    print_json,
)
from pivot_nav.cli.options import (
    AssessorOption,
    ConfigOption,
    JsonOption,
    OutOption,
    Scene,
    SeedOption,
    SetOption,
    examples,
    resolve_seed,
)

__all__ = ["register", "ros_app"]

_RUN_EXAMPLES = examples(
    "pivot ros run --config robot.yaml --taught-path taught.csv",
    "pivot ros run --taught-path taught.csv --ros-args -r points:=/ouster/points -p use_sim_time:=true",
    "pivot ros run --assessor sim --scene grass --seed 1 --ros-args -p use_sim_time:=true",
)
_TEACH_EXAMPLES = examples(
    "pivot ros teach --out runs/teach        # writes runs/teach/taught_path.csv",
    "pivot ros teach --path-csv taught.csv --step 0.5 --ros-args -r odom:=/warthog/odom",
)
_SIM_EXAMPLES = examples(
    "pivot ros sim --scene grass --seed 1",
    "pivot ros sim --scene hedge-manikin --set ros.sim_rate=2 --json",
)

ros_app = typer.Typer(
    name="ros",
    help="ROS 2: run PIVOT on a robot, record a taught path, or put the simulator on the bus.",
    no_args_is_help=True,
    epilog=examples(
        "pivot ros teach --path-csv taught.csv   # drive the route once",
        "pivot ros run --taught-path taught.csv  # then let PIVOT repeat it",
        "pivot ros sim --scene grass             # or put the simulator on the bus",
    ),
)

_ROS_CONTEXT = {"allow_extra_args": True, "ignore_unknown_options": True}
RosArgs = Annotated[
    list[str] | None, typer.Argument(help="--ros-args ... passed to rclpy.", show_default=False)
]


def _require_ros() -> None:
    try:
        import pivot_nav.ros  # noqa: F401
    except ImportError as exc:
        hint = "pip install 'pivot-nav[ros]'"
        msg = (
            str(exc) if hint in str(exc) else f"the ROS 2 node needs rclpy ({exc}); install the extra: {hint}"
        )
        from rich.markup import escape

        err_console.print(f"[red]error (RosUnavailableError):[/] {escape(msg)}")
        raise typer.Exit(EXIT_BAD_INPUT) from None


def _ros_args(ctx: typer.Context, extra: list[str] | None) -> list[str]:
    """The arguments for rclpy: everything from ``--ros-args`` on; anything before it is a mistake."""
    args = [*(extra or []), *ctx.args]
    if args and args[0] != "--ros-args":
        from rich.markup import escape

        err_console.print(
            f"[red]error:[/] unexpected arguments {escape(' '.join(args))!s}; "
            "ROS arguments go after --ros-args (e.g. --ros-args -r points:=/ouster/points)"
        )
        raise typer.Exit(EXIT_BAD_INPUT)
    return args


@ros_app.command("run", context_settings=_ROS_CONTEXT, epilog=_RUN_EXAMPLES)
def run(
    ctx: typer.Context,
    taught_path: Annotated[
        Path | None,
        typer.Option(
            "--taught-path", help="Taught path CSV (x,y); without it the latched taught_path topic."
        ),
    ] = None,
    assessor: AssessorOption = None,
    geometry_only: Annotated[bool, typer.Option("--geometry-only", help="No semantic level.")] = False,
    scene: Annotated[
        Scene | None,
        typer.Option(
            "--scene",
            help="With --assessor sim: the simulated scene whose ground truth it reads (see ros sim).",
        ),
    ] = None,
    seed: SeedOption = None,
    out: OutOption = None,
    config: ConfigOption = None,
    overrides: SetOption = None,
    json_out: JsonOption = False,
    ros_args: RosArgs = None,
) -> None:
    """Start node pivot_navigator: points + odom in; cmd_vel, ~/costmap, ~/plan, ~/regions, ~/events out.

    The run directory (--out) gets the config and events.jsonl. With --assessor sim the
    simulated VLM reads the ground truth of --scene (built from --seed, as `pivot ros sim` does).
    """
    _require_ros()
    args = _ros_args(ctx, ros_args)
    from pivot_nav.ros.node import run_node

    with exit_on_error(json_out, EXIT_BAD_INPUT):
        cfg = load_cli_config(config, overrides)
        path = None
        if taught_path is not None:
            from pivot_nav.planning import TaughtPath

            path = TaughtPath.from_csv(taught_path)
        engine = _make_assessor(
            cfg,
            None if assessor is None else assessor.value,
            geometry_only=geometry_only,
            scene=None if scene is None else scene.value,
            seed=resolve_seed(seed, cfg.sim.seed),
        )
        run_dir = make_run(cfg, "ros-run", out)
    if json_out:
        print_json({"run_dir": str(run_dir.path), "node": cfg.ros.node_name, "assessor": _name(engine)})
    else:
        console.print(
            f"[bold]{cfg.ros.node_name}[/] assessor {_name(engine)}; events -> {run_dir.path}/events.jsonl"
        )
    with exit_on_error(json_out, EXIT_FAILED):
        from pivot_nav.navigation.warmup import warm_up_kernels

        # Before the node exists, so its first scan is not spent compiling (numba, first run only).
        took = warm_up_kernels(cfg)
        if not json_out:
            console.print(f"kernels ready in {took:.1f} s")
        run_node(
            cfg,
            path=path,
            assessor=engine,
            ros_args=args,
            events_path=run_dir.file("events.jsonl"),
        )


def _name(engine: Any) -> str:
    return "none (geometry-only)" if engine is None else str(getattr(engine, "name", type(engine).__name__))


def _make_assessor(cfg: Any, name: str | None, *, geometry_only: bool, scene: str | None, seed: int) -> Any:
    if geometry_only or not cfg.navigation.semantic:
        return None
    from pivot_nav.semantic import make_assessor

    name = name or cfg.semantic.assessor
    if name == "sim":
        from pivot_nav.ros import RosError
        from pivot_nav.sim.scenario import make_scene

        if scene is None:
            raise RosError(
                "--assessor sim reads the ground truth of a simulated scene: give --scene (and --seed)"
            )
        sc = make_scene(scene, seed, cfg)
        return make_assessor("sim", cfg.semantic, world=sc.world, sim_cfg=cfg.sim, seed=cfg.sim.seed)
    return make_assessor(name, cfg.semantic)


@ros_app.command("teach", context_settings=_ROS_CONTEXT, epilog=_TEACH_EXAMPLES)
def teach(
    ctx: typer.Context,
    path_csv: Annotated[
        Path | None,
        typer.Option("--path-csv", help="Taught path CSV to write (x,y; default taught_path.csv in --out)."),
    ] = None,
    out: OutOption = None,
    step: Annotated[
        float | None, typer.Option(help="Metres between recorded points (default ros.teach_step_m).")
    ] = None,
    config: ConfigOption = None,
    overrides: SetOption = None,
    json_out: JsonOption = False,
    ros_args: RosArgs = None,
) -> None:
    """Record the taught path from odometry while a person drives; Ctrl-C ends the drive.

    The run directory (--out) gets the config, taught_path.csv (unless --path-csv names
    another file) and summary.json; `pivot ros run --taught-path` reads the CSV.
    """
    _require_ros()
    args = _ros_args(ctx, ros_args)
    from pivot_nav.ros.teach import run_teach_node

    with exit_on_error(json_out, EXIT_BAD_INPUT):
        cfg = load_cli_config(config, overrides)
        spacing = cfg.ros.teach_step_m if step is None else step
        if not spacing > 0:
            from pivot_nav.ros import RosError

            raise RosError(f"--step must be positive, got {spacing}")
        if path_csv is not None and path_csv.is_dir():
            from pivot_nav.ros import RosError

            raise RosError(
                f"--path-csv {path_csv} is a directory; it names the CSV file (--out is the run directory)"
            )
        run_dir = make_run(cfg, "ros-teach", out)
        csv_path = run_dir.file("taught_path.csv") if path_csv is None else path_csv
    if not json_out:
        console.print(f"recording odometry every {spacing} m to {csv_path}; Ctrl-C to finish")
    with exit_on_error(json_out, EXIT_FAILED):
        rec = run_teach_node(cfg, out=csv_path, step=spacing, ros_args=args)
    summary = {
        "run_dir": str(run_dir.path),
        "path_csv": str(csv_path),
        "points": len(rec.points),
        "length_m": round(rec.length_m, 3),
        "step_m": spacing,
    }
    run_dir.write_json("summary.json", summary)
    if json_out:
        print_json(summary)
    else:
        console.print(f"taught path: {summary['points']} points, {summary['length_m']} m -> {csv_path}")


@ros_app.command("sim", context_settings=_ROS_CONTEXT, epilog=_SIM_EXAMPLES)
def sim(
    ctx: typer.Context,
    scene: Annotated[
        Scene,
        typer.Option(
            "--scene",
            "--segment",
            help="Scene: a route segment, hedge-manikin, or a one-feature test stretch.",
        ),
    ] = Scene.GRASS,
    seed: SeedOption = None,
    wait: Annotated[float, typer.Option(help="Seconds to wait for the navigator on the bus.")] = 30.0,
    max_time: Annotated[
        float | None, typer.Option("--max-time", help="Stop after this much simulated time (s).")
    ] = None,
    out: OutOption = None,
    config: ConfigOption = None,
    overrides: SetOption = None,
    json_out: JsonOption = False,
    ros_args: RosArgs = None,
) -> None:
    """Run the simulator as a robot on the bus (points, odom, /clock, imu, battery; cmd_vel in).

    Start the navigator with the same scene for the simulated VLM and simulated time
    (`pivot ros run --assessor sim --scene grass --ros-args -p use_sim_time:=true`). The run
    directory (--out) gets the config and summary.json.
    """
    _require_ros()
    args = _ros_args(ctx, ros_args)
    from pivot_nav.ros.simrobot import run_sim_robot
    from pivot_nav.sim.scenario import make_scene

    with exit_on_error(json_out, EXIT_BAD_INPUT):
        cfg = load_cli_config(config, overrides)
        s = resolve_seed(seed, cfg.sim.seed)
        scenario = make_scene(scene.value, s, cfg)
        run_dir = make_run(cfg, "ros-sim", out)
    with exit_on_error(json_out, EXIT_FAILED):
        outcome = run_sim_robot(scenario, cfg, seed=s, ros_args=args, wait_s=wait, max_time_s=max_time)
    summary = {"run_dir": str(run_dir.path), **outcome.to_dict()}
    run_dir.write_json("summary.json", summary)
    if json_out:
        print_json(summary)
    else:
        console.print(
            f"[bold]{scene.value}[/] (seed {s}): {'completed' if outcome.completed else outcome.reason}, "
            f"{outcome.progress_m:.1f}/{outcome.route_m:.1f} m in {outcome.sim_time_s:.1f} s simulated "
            f"({outcome.wall_s:.1f} s wall), {len(outcome.interventions)} interventions, "
            f"{len(outcome.queries)} queries, {outcome.collisions} collisions"
        )
    if not outcome.completed:
        raise typer.Exit(EXIT_FAILED)


def register(app: typer.Typer) -> None:
    """Add ``pivot ros`` to the app."""
    app.add_typer(ros_app, name="ros")
