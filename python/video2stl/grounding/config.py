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
    * ``upright_ends``: ``one`` — the tilt of the axis's positive direction from world +z, so an
      object standing on its other end is 180 deg off (default); ``either`` — the tilt of the
      axis line from the vertical, either end up, for objects whose task counts both (e.g.
      LiftPegUpright-v1's peg, whose success test accepts either end up).
    * ``static_samples``: where ``Static``'s motion threshold is taken from — ``settled``: the
      steps of each trajectory after the object was last moved at handling speed (the last step
      above the Otsu split of its per-step motion; default), or ``terminal``: the whole terminal
      phase (the first rule, which also samples the object still sliding out of the push, so
      Static came out looser than Engaged; docs/GROUNDING.md "Choices").
    * ``support_samples``: where ``On_support``'s height tolerance is taken from — ``resting``:
      each trajectory's largest offset while the object rests on its support, i.e. after the
      last grasped step, or over the whole trajectory if it was never grasped (default), or
      ``trajectory``: over the whole trajectory (the first rule; the same for PushCube, but on
      StackCube it admits cube A anywhere up to its lift height above cube B).
    * ``support_min``: a least ``On_support`` tolerance (m), for data whose resting height is
      exact to the simulator's contact precision: LiftPegUpright's experts rest to 0.03 mm, and
      a tolerance that tight fails held-out experts by a fraction of a millimetre
      (docs/GROUNDING.md "Choices"). ``None`` (default): the data's quantile alone.
    * ``upright_quantile`` / ``upright_max``: a tighter ``Upright`` tolerance — the quantile of
      the tilt for ``delta_upright`` (default ``upper_quantile``) and a cap (rad) on it, e.g. the
      object's tipping angle (paper Sec. 5.2 traces LiftPegUpright's failures to a tolerance of
      15.9 deg above the 11.8 deg tipping angle).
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
    upright_ends: Literal["one", "either"] = "one"
    static_samples: Literal["settled", "terminal"] = "settled"
    support_samples: Literal["resting", "trajectory"] = "resting"
    upright_quantile: float | None = Field(default=None, ge=0.0, le=1.0)
    upright_max: float | None = Field(default=None, gt=0.0, le=3.141592653589793)
    support_min: float | None = Field(default=None, gt=0.0)

    @model_validator(mode="after")
    def _ordered_phase(self) -> GroundingConfig:
        if self.interaction_start >= self.interaction_end:
            raise ValueError(
                f"interaction_start ({self.interaction_start}) must be below "
                f"interaction_end ({self.interaction_end})"
            )
        return self
