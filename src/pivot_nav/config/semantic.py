"""VLM terrain assessor parameters (paper section III-B)."""

from __future__ import annotations

from pydantic import Field

from pivot_nav.config.base import Section


class SemanticConfig(Section):
    """Prompt, endpoint and fusion settings of the semantic assessor."""

    assessor: str = Field("openai", description="Assessor backend name in the registry.")
    platform: str = Field("an unmodified Clearpath Warthog", description="Platform text of the prompt.")
    sensor: str = Field("Ouster", description="LiDAR name in the prompt.")
    model: str = Field("gpt-5", description="Model name sent to the endpoint.")
    base_url: str | None = Field(None, description="OpenAI-compatible endpoint (None: SDK default).")
    api: str = Field("responses", pattern="^(responses|chat)$", description="responses or chat.")
    api_key_env: str = Field("OPENAI_API_KEY", description="Environment variable holding the key.")
    timeout_s: float = Field(60.0, gt=0, description="Timeout of one request (s).")
    retries: int = Field(3, ge=0, description="Retries on 429, 5xx and timeouts.")
    deadline_s: float = Field(180.0, gt=0, description="Total deadline of one query (s).")
    weights: tuple[float, float, float] = Field(
        (0.37, 0.34, 0.29), description="Fusion weights (power, vibration, slip); the paper's."
    )
    clear_max_tau: float = Field(0.45, ge=0, le=1, description="tau at or below: clear.")
    caution_max_tau: float = Field(0.65, ge=0, le=1, description="tau at or below: caution; above: no-go.")
