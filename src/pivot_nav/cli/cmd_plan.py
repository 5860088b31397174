"""``pivot plan``: one C-BIT* plan on a saved costmap along a taught path."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from pivot_nav.cli.common import (
    EXIT_BAD_INPUT,
    EXIT_FAILED,
    console,
    exit_on_error,
    load_cli_config,
    make_run,
    parse_floats,
    print_json,
)
from pivot_nav.cli.options import ConfigOption, JsonOption, OutOption, SetOption, examples

__all__ = ["plan", "register"]


def plan(
    costmap_path: Annotated[
        Path, typer.Argument(metavar="COSTMAP", help="Costmap .npz (from `pivot costmap`).")
    ],
    path: Annotated[Path, typer.Option("--path", help="Taught path CSV: rows x,y[,yaw] (header optional).")],
    start: Annotated[str, typer.Option("--start", help="Robot pose x,y,yaw in the costmap frame (m, rad).")],
    budget_ms: Annotated[
        float | None, typer.Option("--budget-ms", help="Time budget (default planner.budget_ms).")
    ] = None,
    config: ConfigOption = None,
    overrides: SetOption = None,
    out: OutOption = None,
    png: Annotated[
        Path | None,
        typer.Option("--png", help="Draw the costmap with the plan or blocking region to this PNG."),
    ] = None,
    json_out: JsonOption = False,
) -> None:
    """Plan with C-BIT* from the robot to the end of the window along the taught path.

    The planner first plans the same problem once untimed (``warm_up_ms``), as a running
    navigator is warm, so ``first_solution_ms`` and ``elapsed_ms`` leave out process start-up
    and the loading of compiled kernels. ``source`` says whether BIT* or a fallback found the
    path. The run directory (--out) gets plan.json. Exit code 0 whether a path exists or not
    (``status`` says which); 2 for bad input.
    """
    from pivot_nav.costmap import Costmap, render_costmap
    from pivot_nav.planning import CBitStar, NoPath, TaughtPath

    pose = parse_floats(start, 3, "--start")
    with exit_on_error(json_out, EXIT_BAD_INPUT):
        cfg = load_cli_config(config, overrides)
        cmap = Costmap.load(costmap_path)
        taught = TaughtPath.from_csv(path)
        planner = CBitStar(taught, cfg.planner, robot=cfg.robot)
        warm = planner.plan(pose, cmap, budget_ms=budget_ms)
        planner.reset()
        result = planner.plan(pose, cmap, budget_ms=budget_ms)
        run = make_run(cfg, "plan", out)
    with exit_on_error(json_out, EXIT_FAILED):
        summary: dict[str, Any] = {
            "costmap": str(costmap_path),
            "path_file": str(path),
            "start": pose,
            "warm_up_ms": round(warm.elapsed_ms, 3),
        }
        if isinstance(result, NoPath):
            summary.update(
                status="no_path",
                reason=result.reason,
                cost=None,
                length=None,
                first_solution_ms=None,
                elapsed_ms=round(result.elapsed_ms, 3),
                path=[],
                blocking_cells=result.blocking_cells.tolist(),
                regions=[r.tolist() for r in result.regions],
            )
        else:
            summary.update(
                status="ok",
                source=str(result.source),
                cost=round(result.cost, 6),
                length=round(result.length, 6),
                first_solution_ms=round(result.first_solution_ms, 3),
                elapsed_ms=round(result.elapsed_ms, 3),
                iterations=result.iterations,
                edge_evaluations=result.edge_evaluations,
                path=result.xy.round(4).tolist(),
            )
        if png is not None:
            p0 = max(0.0, (planner.last_p or 0.0) - 1.0)
            ps = [p0 + 0.1 * k for k in range(int((cfg.planner.window_length + 2.0) / 0.1))]
            overlay = [(taught.to_xy(ps, 0.0), "tab:blue", "taught path")]
            regions: list[Any] = []
            if isinstance(result, NoPath):
                regions = result.regions
            else:
                overlay.append((result.xy, "magenta", "plan"))
            summary["png"] = str(
                render_costmap(
                    cmap, png, title="C-BIT* plan", robot_xy=pose[:2], paths=overlay, regions=regions
                )
            )
        summary["run_dir"] = str(run.path)
        run.write_json("plan.json", summary)
    if json_out:
        print_json(summary)
        return
    if summary["status"] == "ok":
        console.print(
            f"[bold green]path[/] ({summary['source']}) cost {summary['cost']:.3f}, "
            f"length {summary['length']:.2f} m, first solution {summary['first_solution_ms']:.1f} ms, "
            f"total {summary['elapsed_ms']:.1f} ms (after a {summary['warm_up_ms']:.1f} ms warm-up)"
        )
    else:
        console.print(
            f"[bold red]no path[/]: {summary['reason']}; {len(summary['blocking_cells'])} blocking cells "
            f"in {len(summary['regions'])} regions ({summary['elapsed_ms']:.1f} ms)"
        )
    console.print(f"run directory {run.path}")


EXAMPLES = examples(
    "pivot plan runs/latest/costmap.npz --path taught.csv --start 0,0,0 --json",
    "pivot plan map.npz --path taught.csv --start 2,0.5,0.1 --budget-ms 100 --png plan.png --out runs/plan",
    "pivot plan map.npz --path taught.csv --start 0,0,0 --set planner.q_max=2.0",
)


def register(app: typer.Typer) -> None:
    """Add ``pivot plan`` to the app."""
    app.command("plan", epilog=EXAMPLES)(plan)
