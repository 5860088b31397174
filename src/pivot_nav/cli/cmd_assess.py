"""``pivot assess``: ask the VLM about one region of interest of one scan.

The cloud is taken to be in the robot frame (x forward, y left, z up); the examples are in
``EXAMPLES`` (the end of ``pivot assess --help``).
"""

from __future__ import annotations

import time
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
    parse_floats,
    print_json,
)
from pivot_nav.cli.options import (
    ApiOption,
    Assessor,
    AssessorOption,
    ConfigOption,
    JsonOption,
    OutOption,
    SetOption,
    examples,
)
from pivot_nav.config import SemanticConfig
from pivot_nav.errors import ConfigError

__all__ = ["assess", "parse_roi", "register"]


def parse_roi(text: str) -> list[tuple[float, float]]:
    """Parse ``"x1,y1;x2,y2;x3,y3;..."`` (robot frame, metres); exit 2 when malformed."""
    vertices: list[tuple[float, float]] = []
    for chunk in text.split(";"):
        if not chunk.strip():
            continue
        x, y = parse_floats(chunk.strip(), 2, "each --roi vertex")
        vertices.append((x, y))
    if len(vertices) < 3:
        err_console.print(
            f"[red]error:[/] --roi needs at least three 'x,y' vertices separated by ';', got {text!r}"
        )
        raise typer.Exit(EXIT_BAD_INPUT)
    return vertices


def assess(
    cloud: Annotated[
        Path, typer.Argument(help="Point-cloud file in the robot frame (any format read_cloud reads).")
    ],
    roi: Annotated[
        str, typer.Option("--roi", help='ROI polygon "x1,y1;x2,y2;x3,y3;..." in metres, robot frame.')
    ],
    assessor: AssessorOption = None,
    model: Annotated[str | None, typer.Option(help="Model name (default gpt-5).")] = None,
    base_url: Annotated[
        str | None, typer.Option("--base-url", help="OpenAI-compatible endpoint URL.")
    ] = None,
    api: ApiOption = None,
    timeout: Annotated[float | None, typer.Option(help="Timeout of one request (s).")] = None,
    retries: Annotated[int | None, typer.Option(help="Retries on 429, 5xx and timeouts.")] = None,
    calibration: Annotated[
        Path | None, typer.Option(help="Calibration YAML from `pivot ground` (fusion weights).")
    ] = None,
    views_dir: Annotated[
        Path | None, typer.Option("--views-dir", help="Also write the five images here.")
    ] = None,
    cache_dir: Annotated[Path | None, typer.Option("--cache-dir", help="Answer cache directory.")] = None,
    no_cache: Annotated[bool, typer.Option("--no-cache", help="Bypass the answer cache.")] = False,
    dry_run: Annotated[
        bool, typer.Option("--dry-run", help="Render and size the request; send nothing.")
    ] = False,
    pose: Annotated[
        str | None, typer.Option(help="Robot pose x,y,yaw in odom (recorded with the answer).")
    ] = None,
    config: ConfigOption = None,
    overrides: SetOption = None,
    out: OutOption = None,
    json_out: JsonOption = False,
) -> None:
    """Render the five LiDAR views of a region, ask the assessor, fuse the scores into tau.

    The run directory (--out) gets the five views, request.json and assessment.json.
    """
    import numpy as np

    from pivot_nav.cloud import read_cloud
    from pivot_nav.semantic import (
        classify,
        fuse,
        load_weights,
        make_assessor,
        prepare_request,
    )
    from pivot_nav.semantic.query import Query

    polygon = parse_roi(roi)
    pose_xyyaw = parse_floats(pose, 3, "--pose") if pose else None
    with exit_on_error(json_out, EXIT_BAD_INPUT):
        cfg = load_cli_config(config, overrides)
        sem = cfg.semantic
        changes: dict[str, Any] = {
            "assessor": None if assessor is None else assessor.value,
            "model": model,
            "base_url": base_url,
            "api": None if api is None else api.value,
            "timeout_s": timeout,
            "retries": retries,
            "cache_dir": str(cache_dir) if cache_dir is not None else None,
        }
        if no_cache:
            changes["cache"] = False
        sem = _with_options(sem, {k: v for k, v in changes.items() if v is not None})
        weights = load_weights(calibration) if calibration is not None else sem.weights
        pc = read_cloud(cloud)
        query = Query(
            pc,
            roi_polygon=np.asarray(polygon, dtype=np.float64),
            pose=None if pose_xyyaw is None else (pose_xyyaw[0], pose_xyyaw[1], pose_xyyaw[2]),
            region_id=cloud.name,
        )
        t0 = time.perf_counter()
        req = prepare_request(query, sem)
        render_ms = 1000.0 * (time.perf_counter() - t0)
        run = make_run(cfg, "assess", out)
        req.views.save(run.path / "views")
        if views_dir is not None:
            req.views.save(views_dir)
        n_roi = int(req.views.roi_mask.sum())
        request_bytes = req.payload_bytes(sem.api)
        request_info: dict[str, Any] = {
            "request_hash": req.key,
            "request_bytes": request_bytes,
            "image_bytes": [len(b) for b in req.views.encoded],
            "image_shapes": [list(im.shape[:2]) for im in req.views.images],
            "roi_points": n_roi,
            "render_ms": round(render_ms, 1),
            "model": sem.model,
            "api": sem.api,
        }
        run.write_json("request.json", {**request_info, "prompt": req.prompt})
    if dry_run:
        summary = {"dry_run": True, **request_info, "run_dir": str(run.path)}
        if views_dir is not None:
            summary["views_dir"] = str(views_dir)
        if json_out:
            print_json(summary)
        else:
            console.print(
                f"request {req.key[:12]}: {request_bytes / 1e6:.2f} MB, five images "
                f"{request_info['image_shapes']}, {n_roi} ROI points, rendered in {render_ms:.0f} ms; "
                f"views in {run.path / 'views'} (not sent: --dry-run)"
            )
        return
    with exit_on_error(json_out, EXIT_BAD_INPUT):
        if sem.assessor == Assessor.SIM:
            raise ConfigError(
                "the simulated VLM (assessor sim) answers about a simulated world, and pivot assess asks "
                "about a recorded scan: use --assessor openai or replay"
            )
        backend = make_assessor(sem.assessor, sem)
    with exit_on_error(json_out, EXIT_FAILED):
        prepared = getattr(backend, "assess_prepared", None)
        result = prepared(req) if prepared is not None else backend.assess(query)
    tau = fuse(result, weights)
    label = classify(tau, sem)
    summary = {
        "scores": result.scores,
        "tau": round(tau, 6),
        "class": label,
        "reasoning": result.reasoning,
        "model": result.model,
        "latency_s": round(result.latency_s, 3),
        "cached": result.cached,
        "simulated": result.simulated,
        "request_id": result.request_id,
        "attempts": result.attempts,
        "weights": list(weights),
        "run_dir": str(run.path),
    }
    run.write_json("assessment.json", {**summary, "raw": result.raw, "usage": result.usage})
    if json_out:
        print_json(summary)
        return
    s = result.scores
    console.print(
        f"[bold]{label}[/]  tau={tau:.3f}  power={s['power']:.2f} vibration={s['vibration']:.2f} "
        f"slip={s['slip']:.2f}  ({result.model}{', cached' if result.cached else ''}, "
        f"{result.latency_s:.1f} s)"
    )
    console.print(f"reasoning: {result.reasoning}")
    console.print(f"run directory: {run.path}")


def _with_options(sem: SemanticConfig, changes: dict[str, Any]) -> SemanticConfig:
    """The semantic section with command-line options applied (validated)."""
    from pydantic import ValidationError

    try:
        return SemanticConfig.model_validate({**sem.model_dump(), **changes})
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}" for e in exc.errors())
        raise ConfigError(f"invalid assess option: {problems}") from None


EXAMPLES = examples(
    'pivot assess scan.bin --roi "4,-1;7,-1;7,1;4,1" --dry-run --views-dir views/   # render, ask nothing',
    'pivot assess scan.pcd --roi "3,-1;6,-1;6,1;3,1" --base-url http://localhost:8000/v1 --api chat '
    "--model qwen2.5-vl --json",
    'pivot assess scan.bin --roi "4,-1;7,-1;7,1" --assessor replay --set semantic.replay_path=answers.jsonl',
)


def register(app: typer.Typer) -> None:
    """Add ``pivot assess`` to the app."""
    app.command("assess", epilog=EXAMPLES)(assess)
