"""VLM terrain assessor parameters (paper section III-B)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Literal

from pydantic import Field, model_validator

from pivot_nav.config.base import Section
from pivot_nav.errors import ConfigError

__all__ = ["SemanticConfig", "read_thresholds"]


class ReuseConfig(Section):
    """The descriptor cache: a new region whose answered neighbours look like it reuses their answer."""

    enabled: bool = Field(
        True,
        description="Reuse the answer of the k nearest answered regions when all are within "
        "max_distance, clear or caution, of one class, and none is contradicted by solid evidence.",
    )
    k: int = Field(3, ge=1, description="Answered neighbours that must agree.")
    max_distance: float | None = Field(
        None,
        gt=0,
        description="Descriptor distance within which an answered region is a neighbour (None: "
        "navigation.propagate.max_distance, whose rule it shares).",
    )
    across_runs: bool = Field(
        False,
        description="Also reuse answers of earlier runs of this robot (descriptors.jsonl in "
        "semantic.cache_dir), and add this run's.",
    )


class SemanticConfig(Section):
    """Prompt, views, endpoint, cache and fusion settings of the semantic assessor."""

    # Assessor and prompt.
    assessor: str = Field("openai", description="Assessor backend name in the registry.")
    platform: str = Field("an unmodified Clearpath Warthog", description="Platform text of the prompt.")
    sensor: str = Field("Ouster", description="LiDAR name in the prompt.")

    # Endpoint.
    model: str = Field("gpt-5", description="Model name sent to the endpoint.")
    base_url: str | None = Field(None, description="OpenAI-compatible endpoint (None: SDK default).")
    api: str = Field("responses", pattern="^(responses|chat)$", description="responses or chat.")
    api_key_env: str = Field("OPENAI_API_KEY", description="Environment variable holding the key.")
    reasoning_effort: Literal["minimal", "low", "medium", "high"] | None = Field(
        None, description="Reasoning effort sent to reasoning models (None: the endpoint's default)."
    )
    image_detail: Literal["auto", "low", "high"] = Field(
        "high", description="Image detail of each image part."
    )
    max_output_tokens: int | None = Field(None, gt=0, description="Output token cap (None: no cap).")
    timeout_s: float = Field(60.0, gt=0, description="Timeout of one request (s).")
    retries: int = Field(3, ge=0, description="Retries on 429, 5xx and timeouts.")
    deadline_s: float = Field(180.0, gt=0, description="Total deadline of one query (s).")
    backoff_base_s: float = Field(1.0, gt=0, description="First retry delay before jitter (s); doubles.")
    backoff_max_s: float = Field(30.0, gt=0, description="Cap of one retry delay (s).")
    seed: int = Field(0, description="Seed of the retry-jitter generator.")

    # Batch mode.
    concurrency: int = Field(8, ge=1, description="Requests in flight at once in batch mode.")
    requests_per_minute: float | None = Field(
        500.0, gt=0, description="At most this many requests start in any 60 s window (None: no limit)."
    )

    # Cache, recording, replay.
    cache: bool = Field(True, description="Content-addressed answer cache on disk.")
    cache_dir: str | None = Field(None, description="Cache directory (None: the user cache directory).")
    reuse: ReuseConfig = Field(default_factory=ReuseConfig, description="The descriptor cache.")
    record_path: str | None = Field(None, description="Append every live answer to this JSONL (for replay).")
    replay_path: str | None = Field(
        None, description="JSONL of recorded answers read by the replay assessor."
    )

    # Views: encoding.
    image_format: Literal["png", "jpeg"] = Field("png", description="Encoding of the five images.")
    png_compress_level: int = Field(3, ge=0, le=9, description="zlib level of PNG encoding.")
    png_zlib_strategy: Literal["default", "filtered", "rle"] = Field(
        "rle", description="zlib strategy of PNG encoding (rle: faster, a little larger, lossless)."
    )
    jpeg_quality: int = Field(90, ge=1, le=95, description="JPEG quality.")

    # Views 1-2: intensity image.
    intensity_rings: int = Field(
        64, ge=4, description="Rows of the spherical projection (unorganised clouds)."
    )
    intensity_columns: int = Field(1024, ge=16, description="Columns of the spherical projection.")
    intensity_percentiles: tuple[float, float] = Field(
        (1.0, 99.0), description="Contrast stretch: these intensity percentiles map to black and white."
    )
    intensity_gamma: float = Field(0.5, gt=0, description="Gamma applied after the stretch (<1 brightens).")
    intensity_min_height: int = Field(
        256, ge=1, description="Rows are repeated until the image is this tall."
    )
    center_forward: bool = Field(True, description="Roll organised images so +x is the centre column.")

    # Views 3-5: point-cloud renderings.
    view_angles_deg: tuple[tuple[float, float], tuple[float, float], tuple[float, float]] = Field(
        ((90.0, -90.0), (20.0, 180.0), (10.0, 90.0)),
        description="(elevation, azimuth) of the top-down, forward and left-side renderings (deg).",
    )
    render_width: int = Field(
        768, ge=64, description="Width of each rendering (px); height follows the view."
    )
    render_radius_m: float = Field(15.0, gt=0, description="Horizontal radius of the rendered scene (m).")
    render_point_px: int = Field(2, ge=1, le=8, description="Side of each point's square splat (px).")
    render_shading: Literal["height", "intensity"] = Field("height", description="Colour of non-ROI points.")
    render_clip_behind_m: float | None = Field(
        1.0, description="Side views drop points nearer the camera than this behind the robot (None: keep)."
    )
    render_background: tuple[int, int, int] = Field((255, 255, 255), description="Background RGB.")
    triad_length_m: float = Field(2.0, gt=0, description="Length of each axis of the robot triad (m).")

    # Fusion.
    weights: tuple[float, float, float] = Field(
        (0.37, 0.34, 0.29), description="Fusion weights (power, vibration, slip); the paper's."
    )
    # The defaults are the threshold rule (pivot_nav.grounding.thresholds, docs/calibration.md)
    # applied to the simulated teach drive of world 90, outside every study set:
    #   pivot teach --segment all --seed 90 --calibrate
    # (636 windows: median tau 0.143, 99th percentile 0.659, residual sd 0.078).
    clear_max_tau: float = Field(
        0.246,
        ge=0,
        le=1,
        description="tau at or below: clear. Default: the calibration rule (median tau of the drive + one "
        "residual sd) on the simulated teach drive of world 90 (`pivot teach --segment all --seed 90 "
        "--calibrate`); on a robot, calibrate and use thresholds_from.",
    )
    caution_max_tau: float = Field(
        0.828,
        ge=0,
        le=1,
        description="tau at or below: caution; above: no-go. Default: the calibration rule (99th "
        "percentile of the drive's tau + one residual sd) on the simulated teach drive of world 90 "
        "(`pivot teach --segment all --seed 90 --calibrate`); on a robot, calibrate and use thresholds_from.",
    )
    thresholds_from: str | None = Field(
        None,
        description="A calibration.yaml (pivot calibrate, or pivot ground with predictions) whose thresholds "
        "(clear, no_go) set clear_max_tau and caution_max_tau when the config is loaded, over the config "
        "file's; a --set of either threshold (or a study's --vary) still wins. None: the two fields.",
    )

    @model_validator(mode="after")
    def _check(self) -> SemanticConfig:
        if self.clear_max_tau > self.caution_max_tau:
            raise ValueError("clear_max_tau must not exceed caution_max_tau")
        lo, hi = self.intensity_percentiles
        if not 0.0 <= lo < hi <= 100.0:
            raise ValueError("intensity_percentiles must satisfy 0 <= low < high <= 100")
        if any(w < 0 for w in self.weights) or sum(self.weights) <= 0:
            raise ValueError("weights must be non-negative with a positive sum")
        return self


def read_thresholds(path: str | Path) -> tuple[float, float]:
    """``(clear, no_go)`` from the ``thresholds`` block of a calibration YAML (semantic.thresholds_from).

    Raises:
        ConfigError: the file is missing or not YAML, or has no ``thresholds`` with numbers
            ``clear <= no_go`` in [0, 1] (a file written before thresholds existed, or from a
            drive the rule could not use: its ``thresholds_note`` says why).
    """
    from pivot_nav.config import read_yaml

    p = Path(path)
    data = read_yaml(p, what="semantic.thresholds_from: calibration file")
    block = data.get("thresholds") if isinstance(data, dict) else None
    if not isinstance(block, dict):
        why = data.get("thresholds_note") if isinstance(data, dict) else None
        raise ConfigError(
            f"semantic.thresholds_from: calibration file {p} has no 'thresholds' with clear and no_go"
            + (f" ({why})" if why else " (written before thresholds existed, or not a calibration file)")
            + "; run pivot calibrate (or pivot ground --predictions) on a drive to get them, or set "
            "semantic.thresholds_from=null and semantic.clear_max_tau / caution_max_tau by hand"
        )
    where = f"semantic.thresholds_from: calibration file {p}"
    out = []
    for key in ("clear", "no_go"):
        v = block.get(key)
        try:
            f = float(v)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: thresholds.{key} must be a number, got {v!r}") from None
        if not (math.isfinite(f) and 0.0 <= f <= 1.0):
            raise ConfigError(f"{where}: thresholds.{key} must lie in [0, 1], got {f}")
        out.append(f)
    if out[0] > out[1]:
        raise ConfigError(f"{where}: thresholds.clear {out[0]} exceeds no_go {out[1]}")
    return out[0], out[1]
