"""``pivot vlm-noise``: the simulated VLM's score noise for a given R^2 over the simulated route.

Asks the simulated VLM about every distance window along the taught path of each world
(:mod:`pivot_nav.sim.vlm_noise`) and bisects the noise per score until the R^2 of its answers
against the noise-free scores is the target. Prints the noise, the R^2 it gives on the
derivation worlds and on ``--check`` worlds, and the same for the configured noise; writes
``noise.json`` into the run directory.
"""

from __future__ import annotations

import json
from typing import Annotated, Any

import typer

from pivot_nav.cli.common import (
    EXIT_BAD_INPUT,
    console,
    exit_on_error,
    load_cli_config,
    make_run,
    parse_floats,
    print_json,
)
from pivot_nav.cli.options import (
    ConfigOption,
    JsonOption,
    OutOption,
    SegmentChoice,
    SegmentOption,
    SetOption,
    examples,
)

__all__ = ["register", "vlm_noise"]


def _r(v: Any) -> list[float]:
    return [round(float(x), 4) for x in v]


def vlm_noise(
    r2: Annotated[
        str | None,
        typer.Option(help="Target R^2 of power,vibration,slip (default sim.vlm.score_r2, the paper's)."),
    ] = None,
    seeds: Annotated[
        str, typer.Option("--seeds", help="Worlds the noise is derived over, e.g. 0-9 or 0,3,5.")
    ] = "0-9",
    check: Annotated[
        str | None, typer.Option(help="Worlds to check the derived noise on (e.g. 10-19).")
    ] = None,
    segment: SegmentOption = SegmentChoice.ALL,
    out: OutOption = None,
    config: ConfigOption = None,
    overrides: SetOption = None,
    json_out: JsonOption = False,
) -> None:
    """Score noise of the simulated VLM whose window predictions have the given R^2.

    The R^2 is that of the answers about the route's distance windows (the teach drive's,
    confusions and clipping included) against the noise-free scores, which the simulator's
    measurements follow closely; set the result as sim.vlm.noise. The noise is a property of
    the route's worlds, not of one: it is derived over --seeds (default worlds 0-9, the
    shipped noise's), and the run directory (--out) gets noise.json.
    """
    import numpy as np
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from pivot_nav.grounding.correlation import MODALITIES
    from pivot_nav.sim.errors import SimError
    from pivot_nav.sim.scenario import make_route
    from pivot_nav.sim.study import parse_seeds
    from pivot_nav.sim.vlm import score_noise
    from pivot_nav.sim.vlm_noise import RouteParts, noise_for_r2, route_parts, route_r2

    with exit_on_error(json_out, EXIT_BAD_INPUT):
        cfg = load_cli_config(config, overrides)
        target = parse_floats(r2, 3, "--r2") if r2 is not None else list(cfg.sim.vlm.score_r2)
        if not all(0.0 < x <= 1.0 for x in target):
            raise SimError(f"--r2 values must lie in (0, 1], got {r2!r}")
        derive = parse_seeds(seeds)
        held = parse_seeds(check) if check is not None else []
        scenarios = {s: make_route(s, segment.value, cfg) for s in dict.fromkeys(derive + held)}
        run = make_run(cfg, "vlm-noise", out)
    parts: dict[int, RouteParts] = {}
    with Progress(
        TextColumn("[bold]windows[/]"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("worlds"),
        TimeElapsedColumn(),
        console=console,
        disable=json_out,
        transient=True,
    ) as bar:
        task = bar.add_task("worlds", total=len(scenarios))
        for s, sc in scenarios.items():
            parts[s] = route_parts(sc, cfg, seed=s)
            bar.advance(task)
    with exit_on_error(json_out, EXIT_BAD_INPUT):
        pool = RouteParts.concat([parts[s] for s in derive])
        if pool.windows < 3:
            raise SimError(
                f"segment {segment.value!r} of worlds {seeds} has {pool.windows} windows; need 3 or more"
            )
    rel = cfg.sim.vlm.noise_relative
    sigma = noise_for_r2(pool, target, relative=rel)
    materials = scenarios[derive[0]].world.materials  # the table only: no teach world to build
    configured = score_noise(cfg.sim.vlm, materials, mass=cfg.robot.mass)
    weights = np.asarray(cfg.semantic.weights, dtype=np.float64)
    weights = weights / weights.sum()
    result: dict[str, Any] = {
        "segment": segment.value,
        "target_r2": _r(target),
        "seeds": derive,
        "windows": pool.windows,
        "skipped_windows": pool.skipped,
        "noise": _r(sigma),
        "r2": _r(route_r2(pool, sigma, rel)),
        "tau_noise": round(float(np.linalg.norm(weights * sigma)), 4),
        "configured_noise": _r(configured),
        "configured_r2": _r(route_r2(pool, configured, rel)),
        "configured_tau_noise": round(float(np.linalg.norm(weights * configured)), 4),
        "notes": [
            f"{name}: R^2 {result_r2:.3f} is at or below the target without noise (the confusions, "
            "sim.vlm.confusion_rate, alone), so its noise is 0"
            for name, sig, result_r2 in zip(MODALITIES, sigma, route_r2(pool, np.zeros(3), rel), strict=True)
            if sig == 0.0
        ],
        "run_dir": str(run.path),
    }
    if held:
        hp = RouteParts.concat([parts[s] for s in held])
        result["check"] = {
            "seeds": held,
            "windows": hp.windows,
            "r2": _r(route_r2(hp, sigma, rel)),
            "configured_r2": _r(route_r2(hp, configured, rel)),
            "r2_per_seed": {str(s): _r(route_r2(parts[s], sigma, rel)) for s in held},
        }
    run.file("noise.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    if json_out:
        print_json(result)
        return
    console.print(
        f"[bold]simulated VLM noise[/] for R^2 {tuple(result['target_r2'])} over {segment.value} of worlds "
        f"{seeds} ({pool.windows} windows)"
    )
    console.print(
        f"  noise {tuple(result['noise'])} -> R^2 {tuple(result['r2'])}, tau noise {result['tau_noise']}"
    )
    if held:
        console.print(f"  on worlds {check}: R^2 {tuple(result['check']['r2'])}")
    console.print(
        f"  configured noise {tuple(result['configured_noise'])} -> R^2 {tuple(result['configured_r2'])}"
        + (f" (worlds {check}: {tuple(result['check']['configured_r2'])})" if held else "")
        + f", tau noise {result['configured_tau_noise']}"
    )
    for note in result["notes"]:
        console.print(f"  note: {note}")
    console.print(f"  set: --set 'sim.vlm.noise=[{', '.join(f'{x:g}' for x in result['noise'])}]'")
    console.print(f"  outputs: {run.path}")


EXAMPLES = examples(
    "pivot vlm-noise --check 10-19                   # the paper's R^2 over worlds 0-9, checked on 10-19",
    "pivot vlm-noise --r2 0.6,0.5,0.4 --segment woods --json   # your VLM's R^2 (from pivot ground)",
)


def register(app: typer.Typer) -> None:
    """Add ``pivot vlm-noise`` to the app."""
    app.command("vlm-noise", epilog=EXAMPLES)(vlm_noise)
