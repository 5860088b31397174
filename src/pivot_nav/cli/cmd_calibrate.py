"""``pivot calibrate``: VLM predictions along recorded drives, then correlations and weights.

For every distance window, the scan taken ``--lookahead`` metres before it is shown to the
assessor with the strip the robot later swept over the window as ROI (five views); the answers
go to ``predictions.csv`` and the grounding writes ``calibration.yaml``, ``windows.csv`` and the
figures (examples: ``EXAMPLES``, the end of ``pivot calibrate --help``).

An interrupted run continues where it stopped: answers already in the cache are not asked again.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from pivot_nav.cli.common import (
    EXIT_BAD_INPUT,
    console,
    err_console,
    exit_on_error,
    load_cli_config,
    make_run,
    print_json,
    print_thresholds,
)
from pivot_nav.cli.options import (
    ApiOption,
    Assessor,
    AssessorOption,
    ConfigOption,
    JsonOption,
    OutOption,
    SchedulerOption,
    SetOption,
    TimeSourceOption,
    WorkersOption,
    examples,
)
from pivot_nav.config import PivotConfig
from pivot_nav.io.rundir import RunDir

__all__ = ["RegistryAssessor", "calibrate_cmd", "register", "report", "write_calibration"]


class RegistryAssessor:
    """``factory(bag) -> assessor`` building a registry assessor from a semantic config (picklable)."""

    def __init__(self, name: str, cfg: PivotConfig) -> None:
        self.name = name
        self.cfg = cfg

    def __call__(self, bag: Path) -> Any:
        from pivot_nav.semantic import make_assessor

        return make_assessor(self.name, self.cfg.semantic)


def _sim_defaults(cfg: PivotConfig, bags: list[Path]) -> PivotConfig:
    """For a `pivot teach` drive: the LiDAR mount of the simulator it was recorded with."""
    if cfg.calibration.lidar_xyz is not None or not bags:
        return cfg
    teach_cfg = Path(bags[0]).resolve().parent / "config.yaml"
    if not teach_cfg.is_file():
        return cfg
    from pivot_nav.config import load_config

    t = load_config(teach_cfg)
    mx, my, mz = t.sim.lidar.mount_xyz
    cfg.calibration.lidar_xyz = (mx, my, mz + t.robot.lidar_height)
    return cfg


def calibrate_cmd(
    bags: Annotated[list[Path], typer.Argument(help="Bags with scans, odometry and signals.")],
    assessor: AssessorOption = None,
    lookahead: Annotated[
        float | None, typer.Option(help="Scan taken this far before each window (m, default 6).")
    ] = None,
    window: Annotated[float | None, typer.Option("--window", help="Window length (m).")] = None,
    scan_topic: Annotated[str | None, typer.Option("--scan-topic", help="PointCloud2 topic.")] = None,
    time_source: TimeSourceOption = None,
    model: Annotated[str | None, typer.Option(help="Model name.")] = None,
    base_url: Annotated[str | None, typer.Option("--base-url", help="OpenAI-compatible endpoint.")] = None,
    api: ApiOption = None,
    concurrency: Annotated[int | None, typer.Option(help="Requests in flight at once.")] = None,
    retries: Annotated[int | None, typer.Option(help="Retries on 429, 5xx and timeouts.")] = None,
    cache_dir: Annotated[Path | None, typer.Option("--cache-dir", help="Answer cache directory.")] = None,
    dry_run: Annotated[bool, typer.Option("--dry-run", help="Render and count; send nothing.")] = False,
    workers: WorkersOption = 1,
    scheduler: SchedulerOption = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Write the PNG figures.")] = True,
    out: OutOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    json_out: JsonOption = False,
) -> None:
    """Ask the assessor about the terrain ahead of every window of the drives, then ground it.

    The assessor is openai or replay for a real robot's drives, sim for a drive `pivot teach`
    recorded (its simulated VLM). With several bags and --workers N (or --scheduler) each bag
    is one Dask task; the groundings are merged.
    """
    from pivot_nav.calibration import calibrate
    from pivot_nav.cli.cmd_assess import _with_options
    from pivot_nav.sim.teach import TeachSimAssessor

    with exit_on_error(json_out, EXIT_BAD_INPUT):
        cfg = load_cli_config(config, set_)
        name = cfg.semantic.assessor if assessor is None else assessor.value
        if lookahead is not None:
            cfg.calibration.lookahead_m = lookahead
        if scan_topic is not None:
            cfg.calibration.scan_topic = scan_topic
        if window is not None:
            cfg.grounding.window_m = cfg.grounding.stride_m = window
        if time_source is not None:
            cfg.grounding.time_source = time_source.value
        changes = {
            "model": model,
            "base_url": base_url,
            "api": None if api is None else api.value,
            "concurrency": concurrency,
            "retries": retries,
            "cache_dir": str(cache_dir) if cache_dir is not None else None,
        }
        cfg.semantic = _with_options(cfg.semantic, {k: v for k, v in changes.items() if v is not None})
        if name == Assessor.SIM:
            cfg = _sim_defaults(cfg, bags)
        source: Any = None
        if not dry_run:
            source = TeachSimAssessor() if name == Assessor.SIM else RegistryAssessor(name, cfg)
            if workers == 1 and scheduler is None and name != Assessor.SIM:
                source = source(bags[0])  # one assessor (and one HTTP client) for every bag
        run_dir = make_run(cfg, "calibrate", out)
    with exit_on_error(json_out, EXIT_BAD_INPUT):  # unreadable bags, no scans, too few windows
        run = _run(calibrate, bags, source, cfg, workers, scheduler, dry_run, json_out)
        summary = write_calibration(run_dir, run, bags, assessor=name, dry_run=dry_run, plots=plots)
    if json_out:
        print_json(summary)
        return
    report(summary)


def write_calibration(
    run_dir: RunDir, run: Any, bags: list[Path], *, assessor: str, dry_run: bool = False, plots: bool = True
) -> dict[str, Any]:
    """Write a calibration run's outputs into ``run_dir`` and return its summary.

    ``predictions.csv``, and when the grounding ran ``windows.csv``, ``calibration.yaml`` (weights,
    scalers and the recommended thresholds) and the figures; ``summary.json`` always.
    """
    run.write_predictions(run_dir.file("predictions.csv"))
    summary: dict[str, Any] = {
        "dry_run": dry_run,
        "assessor": assessor,
        "simulated": assessor == "sim",
        **run.counts(),
        "failures": {f.bag: f"{f.error}: {f.message}" for f in run.failures},
        "notes": [n for b in run.bags for n in b.notes],
        "out": str(run_dir.path),
    }
    if run.result is not None:
        res = run.result
        res.write_csv(run_dir.file("windows.csv"))
        res.calibration.sources["inputs"] = [str(b) for b in bags]
        res.calibration.sources["predictions"] = f"pivot calibrate --assessor {assessor}"
        res.calibration.save(run_dir.file("calibration.yaml"))
        figures: dict[str, Path] = {}
        if plots:
            from pivot_nav.grounding.plots import plot_all

            figures = plot_all(res, run_dir.path)
        grounding = res.summary()
        keys = ["r", "r2", "p_value", "n", "weights", "weights_source", "tau_ref_corr", "thresholds"]
        keys += ["missing", "clock", "distance_m", "skipped"]
        summary.update({k: grounding[k] for k in keys})
        summary["notes"] = grounding["notes"]
        summary["figures"] = {k: str(v) for k, v in figures.items()}
    run_dir.write_json("summary.json", summary)
    return summary


def _run(
    calibrate: Any,
    bags: list[Path],
    source: Any,
    cfg: PivotConfig,
    workers: int,
    scheduler: str | None,
    dry_run: bool,
    quiet: bool,
) -> Any:
    if quiet:
        return calibrate(bags, source, cfg, workers=workers, scheduler=scheduler, dry_run=dry_run)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    what = "bags" if workers > 1 or scheduler else ("rendering" if dry_run else "queries")
    with Progress(
        TextColumn(what),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=True,
    ) as bar:
        task = bar.add_task(what, total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        return calibrate(
            bags, source, cfg, workers=workers, scheduler=scheduler, dry_run=dry_run, progress=progress
        )


def report(s: dict[str, Any]) -> None:
    """Print a calibration summary (:func:`write_calibration`) for a person."""
    verb = "would ask" if s["dry_run"] else "asked"
    console.print(
        f"[bold]{s['queries']}[/] queries over {s['windows']} windows of {s['bags']} bag(s): "
        f"{verb} {s['asked']}, cached {s['cached']}, failed {s['failed']}"
        + (f"; {s['request_bytes'] / 1e6:.1f} MB of requests" if s["dry_run"] else "")
    )
    for bag, why in s["failures"].items():
        console.print(f"[red]bag failed:[/] {bag}: {why}")
    if "r2" in s:
        for m in ("power", "vibration", "slip"):
            r2 = s["r2"][m]
            console.print(f"  {m:<10} R^2 {'-' if r2 is None else f'{r2:.3f}'}  weight {s['weights'][m]:.3f}")
    if "thresholds" in s:
        print_thresholds(s["thresholds"], Path(s["out"]) / "calibration.yaml")
    for note in s.get("notes", []):
        console.print(f"[dim]note: {note}[/]")
    console.print(f"outputs: {s['out']}")


EXAMPLES = examples(
    "pivot calibrate drive/ --dry-run                  # render and count the queries, ask nothing",
    "pivot calibrate drive/ --base-url http://localhost:8000/v1 --api chat --model qwen2.5-vl --out calib/",
    "pivot calibrate teach/bag --assessor sim          # a `pivot teach` drive, its simulated VLM",
    "pivot calibrate day1/*.mcap --workers 2           # one Dask task per bag, merged",
)


def register(app: typer.Typer) -> None:
    """Add ``pivot calibrate`` to the app."""
    app.command("calibrate", epilog=EXAMPLES)(calibrate_cmd)
