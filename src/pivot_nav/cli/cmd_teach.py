"""``pivot teach``: record the simulated teach drive of the paper's route as a ROS 2 bag."""

from __future__ import annotations

import csv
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
    print_json,
)
from pivot_nav.cli.options import (
    ConfigOption,
    JsonOption,
    OutOption,
    SeedOption,
    SegmentChoice,
    SegmentOption,
    SetOption,
    examples,
    resolve_seed,
)
from pivot_nav.config import PivotConfig

__all__ = ["register", "teach"]


def teach(
    segment: SegmentOption = SegmentChoice.ALL,
    seed: SeedOption = None,
    out: OutOption = None,
    scan_spacing: Annotated[
        float | None,
        typer.Option("--scan-spacing", help="Metres between LiDAR scans (default sim.scan_spacing_m)."),
    ] = None,
    calibrate: Annotated[
        bool,
        typer.Option(
            "--calibrate",
            help="Then run `pivot calibrate BAG --assessor sim` on the drive into calibration/ "
            "(weights and the recommended clear / no-go thresholds in calibration/calibration.yaml).",
        ),
    ] = False,
    config: ConfigOption = None,
    overrides: SetOption = None,
    json_out: JsonOption = False,
) -> None:
    """Drive the taught path through everything traversable and record the calibration bag.

    Writes bag/ (ROS 2, mcap: /battery, /imu/data, /cmd_vel, /odom, /ouster/points, /tf),
    taught_path.csv, predictions.csv (the simulated VLM's window scores, labelled simulated)
    and summary.json. With --calibrate, also calibration/ as `pivot calibrate --assessor sim`
    writes it: the simulated VLM asked about every window from the scan taken before it, the
    grounding, and the thresholds of tau by the rule of docs/calibration.md (the simulator's
    defaults are this on world 90). The bag is what `pivot ground` and `pivot calibrate` read:
    `pivot ground teach/bag --predictions teach/predictions.csv`.
    """
    import json

    from pivot_nav.sim.scenario import make_route
    from pivot_nav.sim.teach import run_teach

    with exit_on_error(json_out, EXIT_BAD_INPUT):
        cfg = load_cli_config(config, overrides)
        if scan_spacing is not None and not scan_spacing > 0:
            from pivot_nav.sim.errors import SimError

            raise SimError(f"--scan-spacing must be positive, got {scan_spacing}")
        s = resolve_seed(seed, cfg.sim.seed)
        scenario = make_route(s, segment.value, cfg)
        run = make_run(cfg, "teach", out)
        bag = run.path / "bag"
        if bag.exists():
            from pivot_nav.sim.errors import SimError

            raise SimError(f"bag output {bag} already exists; choose a new --out")
    with exit_on_error(json_out, EXIT_FAILED):
        result = run_teach(
            scenario,
            cfg,
            seed=s,
            bag=bag,
            predictions=run.file("predictions.csv"),
            scan_spacing_m=scan_spacing,
        )
        path_csv = run.file("taught_path.csv")
        with path_csv.open("w", newline="", encoding="utf-8") as fh:
            wr = csv.writer(fh)
            wr.writerow(["x", "y"])
            wr.writerows([(f"{x:.3f}", f"{y:.3f}") for x, y in scenario.taught_path])
        summary = {
            "segment": segment.value,
            "seed": s,
            "run_dir": str(run.path),
            "taught_path": str(path_csv),
            "route_length_m": round(scenario.length, 3),
            "segments": [
                {"name": g.name, "start_m": round(g.start_m, 3), "end_m": round(g.end_m, 3)}
                for g in scenario.segments
            ],
            **result.summary(),
        }
        run.file("summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    if calibrate:
        with exit_on_error(json_out, EXIT_BAD_INPUT):
            summary["calibration"] = _calibrate(cfg, bag, run.path / "calibration", json_out)
        run.file("summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    if json_out:
        print_json(summary)
        return
    console.print(f"[bold]teach drive[/] {segment.value} (seed {s}) -> {bag}")
    console.print(
        f"  distance {result.distance_m:.1f} m, duration {result.duration_s:.1f} s, scans {result.scans}"
    )
    for topic, n in sorted(result.counts.items()):
        console.print(f"  {topic:<16} {n:>7} messages")
    console.print(f"  predictions (simulated VLM): {result.predictions_path}")
    if calibrate:
        from pivot_nav.cli.cmd_calibrate import report

        console.print("[bold]calibration[/] (pivot calibrate --assessor sim)")
        report(summary["calibration"])


def _calibrate(cfg: PivotConfig, bag: Path, out: Path, quiet: bool) -> dict[str, Any]:
    """`pivot calibrate BAG --assessor sim --out OUT` on the drive just recorded; its summary."""
    from pivot_nav.calibration import calibrate
    from pivot_nav.cli.cmd_calibrate import _run, _sim_defaults, write_calibration
    from pivot_nav.sim.teach import TeachSimAssessor

    cal_cfg = _sim_defaults(cfg.model_copy(deep=True), [bag])
    cal_dir = make_run(cal_cfg, "calibrate", out)
    run = _run(calibrate, [bag], TeachSimAssessor(), cal_cfg, 1, None, False, quiet)
    return write_calibration(cal_dir, run, [bag], assessor="sim")


EXAMPLES = examples(
    "pivot teach --segment grass --seed 1 --out teach/",
    "pivot teach --json --set sim.lidar_rings=32 --set sim.lidar_columns=512   # a lighter LiDAR",
    "pivot teach --seed 90 --calibrate --out runs/thresholds-90   # then the thresholds of tau",
)


def register(app: typer.Typer) -> None:
    """Add ``pivot teach`` to the app."""
    app.command("teach", epilog=EXAMPLES)(teach)
