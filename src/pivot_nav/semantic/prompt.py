"""The fixed prompt of the paper (figure ``fig:gpt5-prompt``), word for word.

Only the platform and the sensor name are parameters (``SemanticConfig.platform`` and
``.sensor``); with the defaults the text is exactly the paper's, LaTeX markup turned into
plain text.
"""

from __future__ import annotations

from pivot_nav.config import SemanticConfig

__all__ = ["PROMPT_TEMPLATE", "SCORE_KEYS", "build_prompt"]

#: The JSON keys the answer must hold, in the order of the paper's example.
SCORE_KEYS = ("vibration score", "power consumption score", "wheel slip score", "reasoning")

PROMPT_TEMPLATE = (
    "Role. You are an expert in analyzing terrain traversability for robot navigation.\n"
    "Inputs. You are given five images: (1) a raw {sensor} LiDAR-intensity image; (2) a "
    "LiDAR-intensity image with a cyan-masked region of interest; and (3-5) three renderings of "
    "the 3D LiDAR point cloud. The cyan mask in image 2 and the cyan points in images 3-5 "
    "correspond to the same region of interest, which should be the focus of the assessment. In "
    "the point-cloud renderings, the axes indicate the robot pose (red=+x forward, green=+y left, "
    "and blue=+z upward).\n"
    "Task. Given {platform}, assign three scores from 0 to 1 that summarize the expected "
    "vibration, power consumption, and wheel slip in the region of interest; a higher score "
    "indicates greater expected vibration, power consumption, and wheel slip. Provide a brief "
    "reason. Do not write code or perform numerical image analysis; base the assessment only on "
    "the visual and spatial properties of the images.\n"
    'Output. Respond using strict JSON only in the form {{"vibration score": 0.0, '
    '"power consumption score": 0.0, "wheel slip score": 0.0, "reasoning": "short explanation"}}.'
)


def build_prompt(cfg: SemanticConfig | None = None) -> str:
    """The prompt text for ``cfg`` (platform and sensor filled in)."""
    cfg = cfg or SemanticConfig()
    return PROMPT_TEMPLATE.format(platform=cfg.platform, sensor=cfg.sensor)
