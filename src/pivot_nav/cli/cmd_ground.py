"""``pivot ground``: physical metrics, correlations, weights and figures from robot logs.

Inputs are ROS 1 / ROS 2 bags (topics found automatically, ``--topics`` to name them) or
CSV/Parquet logs; ``--calibration`` reuses the scalers and weights of an earlier grounding.
The examples are in ``EXAMPLES`` (the end of ``pivot ground --help``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from pivot_nav.cli.common import (
    console,
    err_console,
    exit_on_error,
    load_cli_config,
    make_run,
    parse_floats,
    print_json,
    print_thresholds,
)
from pivot_nav.cli.options import (
    ConfigOption,
    JsonOption,
    OutOption,
    SchedulerOption,
    SetOption,
    TimeSourceOption,
    WorkersOption,
    examples,
)

__all__ = ["register"]


def _parse_topics(text: str | None) -> dict[str, str]:
    if not text:
        return {}
    out: dict[str, str] = {}
    for item in text.split(","):
        key, sep, topic = item.partition("=")
        key = key.strip()
        if not sep or key not in ("battery", "imu", "cmd", "odom") or not topic.strip():
            err_console.print(
                f"[red]error:[/] --topics entries look like battery=/b,imu=/i,cmd=/c,odom=/o; got {item!r}"
            )
            raise typer.Exit(2)
        out[key] = topic.strip()
    return out


def ground_cmd(
    inputs: Annotated[list[Path], typer.Argument(help="Bags (ROS 1 .bag, ROS 2 dirs) or CSV/Parquet logs.")],
    topics: Annotated[
        str | None, typer.Option("--topics", help="Topic per signal: battery=/b,imu=/i,cmd=/c,odom=/o.")
    ] = None,
    window: Annotated[float | None, typer.Option("--window", help="Window length (m).")] = None,
    stride: Annotated[
        float | None, typer.Option("--stride", help="Distance between window centres (m).")
    ] = None,
    band: Annotated[str | None, typer.Option("--band", help="Vibration band f_min,f_max (Hz).")] = None,
    predictions: Annotated[
        Path | None,
        typer.Option("--predictions", help="CSV/JSONL with d, power, vibration, slip [, geometry]."),
    ] = None,
    calibration: Annotated[
        Path | None, typer.Option("--calibration", help="Apply this calibration's scalers and weights.")
    ] = None,
    costmap: Annotated[
        list[Path] | None, typer.Option("--costmap", help="Costmap .npz for geometry scores (repeatable).")
    ] = None,
    time_source: TimeSourceOption = None,
    workers: WorkersOption = 1,
    scheduler: SchedulerOption = None,
    plots: Annotated[bool, typer.Option("--plots/--no-plots", help="Write the PNG figures.")] = True,
    out: OutOption = None,
    config: ConfigOption = None,
    set_: SetOption = None,
    json_out: JsonOption = False,
) -> None:
    """Power, vibration and slip per distance window; correlations and weights with predictions.

    The run directory (--out) gets windows.csv, calibration.yaml, summary.json and the figures.
    With several bags and --workers N (or --scheduler) each bag is one Dask task, merged.
    """
    from pivot_nav.grounding import Calibration, FilePredictions
    from pivot_nav.grounding.geometry import geometry_from_costmaps

    with exit_on_error(json_out):
        cfg = load_cli_config(config, set_)
        g = cfg.grounding
        if window is not None:
            g.window_m = window
            if stride is None:
                g.stride_m = window
        if stride is not None:
            g.stride_m = stride
        if band is not None:
            lo, hi = parse_floats(band, 2, "--band")
            g.band_hz = (lo, hi)
        if time_source is not None:
            g.time_source = time_source.value
        topic_map = _parse_topics(topics)
        if topic_map:
            g.topics = {**g.topics, **topic_map}
        cal = Calibration.load(calibration) if calibration is not None else None
        preds = FilePredictions.load(predictions) if predictions is not None else None
        geometry: Any = None
        if costmap:
            from pivot_nav.costmap import Costmap

            geometry = geometry_from_costmaps(
                [Costmap.load(p) for p in costmap], half_width=cfg.robot.width / 2
            )
        result = _ground(inputs, cfg, preds, geometry, cal, workers, scheduler, json_out)
        run = make_run(cfg, "ground", out)
        result.write_csv(run.file("windows.csv"))
        result.calibration.sources["inputs"] = [str(p) for p in inputs]
        result.calibration.save(run.file("calibration.yaml"))
        figures: dict[str, Path] = {}
        if plots:
            from pivot_nav.grounding.plots import plot_all

            figures = plot_all(result, run.path)
        summary = result.summary()
        summary["out"] = str(run.path)
        summary["figures"] = {k: str(v) for k, v in figures.items()}
        run.write_json("summary.json", summary)
    if json_out:
        print_json(summary)
        return
    _print_report(summary)


def _ground(
    inputs: list[Path], cfg: Any, preds: Any, geometry: Any, cal: Any, workers: int, scheduler: str | None,
    json_out: bool,
) -> Any:  # fmt: skip
    """Logs: one data set. Bags: one task per bag (here or on Dask), merged into one grounding."""
    from pivot_nav.grounding import InsufficientDataError, ground
    from pivot_nav.grounding.fanout import map_bags
    from pivot_nav.grounding.pipeline import MeasureBag, attach, fit
    from pivot_nav.io.logs import is_log

    g = cfg.grounding
    if all(is_log(p) for p in inputs):
        signals = _read(inputs, cfg, json_out)

        def geom_fn(windows: Any, odom: Any) -> Any:
            if geometry is not None:
                return geometry(windows, odom)
            return preds.geometry(windows) if preds is not None else None

        return ground(signals, g, predictions=preds, geometry=geom_fn, calibration=cal)
    if len(inputs) > 1 and preds is not None and preds.bags is None:
        from pivot_nav.grounding import PredictionError

        raise PredictionError(
            f"{len(inputs)} bags but the predictions file {preds.path} has no 'bag' column saying which "
            "drive each row belongs to (pivot calibrate writes one)"
        )
    if workers > 1 or scheduler or len(inputs) > 1:
        outcomes = map_bags(MeasureBag(g), inputs, workers=workers, scheduler=scheduler)
    elif json_out:
        from pivot_nav.grounding.fanout import BagOutcome

        outcomes = [BagOutcome(str(inputs[0]), MeasureBag(g)(inputs[0]), None)]
    else:
        outcomes = [_read_one(inputs[0], g)]
    measured = [o.result for o in outcomes if o.result is not None]
    failures = {o.bag: f"{o.failure.error}: {o.failure.message}" for o in outcomes if o.failure is not None}
    if not measured:
        if len(outcomes) == 1 and outcomes[0].failure is not None:
            raise _reraise(outcomes[0].failure)
        raise InsufficientDataError(
            "no bag could be grounded: " + "; ".join(f"{b}: {w}" for b, w in failures.items())
        )
    for m in measured:
        p = preds.for_bag(m.name) if preds is not None else None

        attach(m, predictions=p, geometry=_geometry_of(geometry, p))
    result = fit(measured, g, calibration=cal)
    result.failures = failures
    return result


def _geometry_of(geometry: Any, preds: Any) -> Any:
    """Geometry scores from costmaps when given, else the predictions file's geometry column."""

    def fn(windows: Any, odom: Any) -> Any:
        if geometry is not None:
            return geometry(windows, odom)
        return preds.geometry(windows) if preds is not None else None

    return fn


def _reraise(failure: Any) -> Exception:
    """A single bag's failure as a typed error (the CLI's exit code follows it)."""
    from pivot_nav.grounding import GroundingError

    return GroundingError(f"{failure.bag}: {failure.error}: {failure.message}")


def _read_one(bag: Path, g: Any) -> Any:
    """Measure one bag here with a progress bar on stderr; errors propagate with their type."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from pivot_nav.grounding.fanout import BagOutcome
    from pivot_nav.grounding.pipeline import MeasureBag

    with Progress(
        TextColumn("reading"), BarColumn(), MofNCompleteColumn(), TextColumn("messages"),
        TimeRemainingColumn(), console=err_console, transient=True,
    ) as bar:  # fmt: skip
        task = bar.add_task("read", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        return BagOutcome(str(bag), MeasureBag(g, progress)(bag), None)


def _read(inputs: list[Path], cfg: Any, json_out: bool) -> Any:
    from pivot_nav.grounding import read_signals

    if json_out:
        return read_signals(inputs, cfg.grounding)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    with Progress(
        TextColumn("reading"), BarColumn(), MofNCompleteColumn(), TextColumn("messages"),
        TimeRemainingColumn(), console=err_console, transient=True,
    ) as bar:  # fmt: skip
        task = bar.add_task("read", total=None)

        def progress(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        return read_signals(inputs, cfg.grounding, progress=progress)


def _fmt(v: Any, spec: str = ".3f") -> str:
    return "-" if v is None else format(v, spec)


def _print_report(s: dict[str, Any]) -> None:
    from rich.table import Table

    console.print(
        f"[bold]{s['windows']}[/] windows over {s['distance_m']:.1f} m, {s['skipped']} skipped"
        + (f" ({', '.join(f'{k}: {n}' for k, n in s['skipped_reasons'].items())})" if s["skipped"] else "")
    )
    for name, src in s["sources"].items():
        # Signals are dicts (topic or files, count, decode); "inputs" lists what was read, and
        # underscored entries (clock, bag topics) are reported elsewhere.
        if name.startswith("_"):
            continue
        # Paths stay on one line (soft wrap), so they can be copied whole.
        if isinstance(src, dict):
            where = src.get("topic") or ", ".join(src.get("files", []))
            line = f"  {name}: {where} ({src.get('count')} samples, decode: {src.get('decode')})"
        elif isinstance(src, (list, tuple)):
            line = f"  {name}: {', '.join(str(x) for x in src)}"
        else:
            line = f"  {name}: {src}"
        console.print(line, soft_wrap=True, markup=False, highlight=False)
    missing = s["missing"]
    if missing["metrics"]:
        console.print(
            f"[yellow]missing:[/] signals {', '.join(missing['signals']) or '-'}; "
            f"cannot compute {', '.join(missing['metrics'])}"
        )
    t = Table(title="grounding")
    for col in ("modality", "mean", "R", "R^2", "p", "n", "weight"):
        t.add_column(col, justify="right" if col != "modality" else "left")
    means = {
        "power": s["means"]["power_w"],
        "vibration": s["means"]["vibration"],
        "slip": s["means"]["slip_mps"],
    }
    for m in ("power", "vibration", "slip"):
        t.add_row(
            m, _fmt(means[m]), _fmt(s["r"][m]), _fmt(s["r2"][m]), _fmt(s["p_value"][m], ".2g"),
            _fmt(s["n"][m], "d"), f"{s['weights'][m]:.3f}",
        )  # fmt: skip
    console.print(t)
    console.print(f"weights: {s['weights_source']}")
    if s["tau_ref_corr"]:
        c = s["tau_ref_corr"]
        console.print(f"tau vs tau_ref: R = {c['r']:.3f}, R^2 = {c['r2']:.3f}, n = {c['n']}")
    if s["predictions"]:
        print_thresholds(s["thresholds"], Path(s["out"]) / "calibration.yaml")
    for bag, why in s.get("failures", {}).items():
        console.print(f"[red]bag failed:[/] {bag}: {why}")
    for note in s["notes"]:
        console.print(f"[dim]note: {note}[/]")
    console.print(f"outputs: {s['out']}")


EXAMPLES = examples(
    "pivot ground drive/ --window 2.0 --band 1,15 --json        # a ROS 2 bag, topics found automatically",
    "pivot ground drive/ --topics battery=/bms,cmd=/cmd_vel --predictions preds.csv --out grounding/",
    "pivot ground day1/*.mcap --workers 2                        # one Dask task per bag, merged",
)


def register(app: typer.Typer) -> None:
    """Add ``pivot ground`` to the app."""
    app.command("ground", epilog=EXAMPLES)(ground_cmd)
