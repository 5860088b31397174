"""C-BIT* planner parameters (paper section III-D; Sehn, Wu and Barfoot 2023)."""

from __future__ import annotations

from pydantic import Field

from pivot_nav.config.base import Section


class PlannerConfig(Section):
    """Curvilinear BIT* settings; lengths in metres along (p, q) of the taught path."""

    window_length: float = Field(12.0, gt=0, description="Planning window along p ahead of the robot.")
    q_max: float = Field(2.5, gt=0, description="Corridor half-width (m).")
    initial_samples: int = Field(300, ge=1, description="Samples in the first batch.")
    batch_size: int = Field(150, ge=1, description="Samples per later batch.")
    alpha: float = Field(0.5, ge=0, description="Weight of the lateral term alpha*q^2.")
    beta: float = Field(2.0, ge=0, description="Weight of the costmap term beta*c(x,y).")
    connection_radius: float = Field(1.5, gt=0, description="Neighbour radius in (p,q) (m).")
    edge_step: float = Field(0.05, gt=0, description="Edge discretisation for cost checks (m).")
    budget_ms: float = Field(200.0, gt=0, description="Time budget of one plan/update (ms).")
    unknown_is_lethal: bool = Field(False, description="Treat unknown cells as lethal.")
    unknown_cost: float = Field(0.5, ge=0, le=1, description="Cost of unknown cells when not lethal.")
    seed: int = Field(0, description="Seed of the planner's random generator.")
