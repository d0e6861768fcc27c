"""Settings of the grounding step (paper Sec. 4.3), recorded verbatim in every grounded bank."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator


class GroundingConfig(BaseModel):
    """Quantiles, phase rules and split of the grounding step; defaults follow the paper.

    * ``upper_quantile`` / ``lower_quantile``: the quantile of the signal on successful
      behaviour for upper-bound (``rho = delta - f``) and lower-bound (``rho = f - delta``)
      conditions (Sec. 4.3: "the 95th percentile" for error-type quantities, a low quantile for
      floor-type ones).
    * ``deadline_quantile`` / ``persistence_quantile``: the quantile of observed event delays
      (bounds of ``F``) and of observed hold durations (bounds of ``G`` that never bound an
      ``F``), Sec. 4.3 last paragraph.
    * ``interaction_start`` / ``interaction_end``: the manipulated entity's interaction phase
      runs from the first step its displacement from the start reaches ``interaction_start`` of
      its final displacement to the first step it reaches ``interaction_end``; the terminal
      phase runs from there to the last step (docs/GROUNDING.md).
    * ``warmup_steps``: locomotion samples before this step are ignored when fitting (the
      paper's filters discard the first 50 steps, Appendix "Reward Construction").
    * ``split_fraction`` / ``split_seed``: the D_ground / D_filter split of the successful
      trajectories (Sec. 4.3, 70/30).
    * ``upright_axis``: the object body axis whose tilt from world z ``Upright`` bounds.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    upper_quantile: float = Field(default=0.95, ge=0.0, le=1.0)
    lower_quantile: float = Field(default=0.05, ge=0.0, le=1.0)
    deadline_quantile: float = Field(default=0.95, ge=0.0, le=1.0)
    persistence_quantile: float = Field(default=0.05, ge=0.0, le=1.0)
    interaction_start: float = Field(default=0.05, gt=0.0, lt=1.0)
    interaction_end: float = Field(default=0.95, gt=0.0, le=1.0)
    warmup_steps: int = Field(default=50, ge=0)
    split_fraction: float = Field(default=0.7, gt=0.0, lt=1.0)
    split_seed: int = Field(default=0, ge=0)
    upright_axis: Literal["x", "y", "z"] = "z"

    @model_validator(mode="after")
    def _ordered_phase(self) -> GroundingConfig:
        if self.interaction_start >= self.interaction_end:
            raise ValueError(
                f"interaction_start ({self.interaction_start}) must be below "
                f"interaction_end ({self.interaction_end})"
            )
        return self
