"""The grounded bank artifact: every number of Video2STL's grounding with its provenance.

Algorithm 1 lines 4-8 of the paper turn a symbolic bank into numbers fitted on ``D_ground``
(Sec. 4.3), filter verdicts on ``D_filter`` (Sec. 4.4, eq. 4) and the reward's local set,
backbone and normalisation scales (Sec. 4.6). :class:`GroundedBank` records all of them: for
each threshold, scale and time bound its value, the signal it was fitted on, the sample rule,
the quantile and how many trajectories and samples it came from. It is written as JSON
(infinite robustness values as the strings ``"Infinity"`` / ``"-Infinity"``), atomically.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.quantiles import GroundingError
from video2stl.spec.atomic_io import write_text_atomic

FORMAT_NAME: Literal["video2stl-grounded-bank"] = "video2stl-grounded-bank"
FORMAT_VERSION: Literal[1] = 1

_MODEL = ConfigDict(extra="forbid", ser_json_inf_nan="strings")


class ParameterRecord(BaseModel):
    """A predicate threshold or margin scale.

    ``source`` is ``data`` (an empirical quantile over ``D_ground``), ``preset`` (a constant of
    a paper table, named in ``preset``) or ``fixed`` (a constant of the definition itself).
    """

    model_config = _MODEL

    name: str
    value: float
    signal: str
    direction: Literal["upper", "lower"] | None
    rule: str
    quantile: float | None
    n_trajectories: int = Field(ge=0)
    n_samples: int = Field(ge=0)
    source: Literal["data", "preset", "fixed"]
    preset: str | None = None


class PredicateRecord(BaseModel):
    """One grounded atom: its margin definition and parameters."""

    model_config = _MODEL

    atom: str
    name: str
    args: list[str]
    margin: str
    parameters: list[ParameterRecord]

    def values(self) -> dict[str, float]:
        return {p.name: p.value for p in self.parameters}


class BoundRecord(BaseModel):
    """A symbolic time bound in steps.

    ``kind`` is ``deadline`` (a bound of ``F``: the ``quantile`` of observed delays, rounded up)
    or ``persistence`` (a bound only of ``G``: the ``quantile`` of observed hold durations,
    rounded down). ``occurrences`` lists where the symbol appears and the per-occurrence
    quantiles; ``source`` ``unobserved`` means no trajectory showed the event, and the value is
    the longest trajectory (a formula needing it fails the filter).
    """

    model_config = _MODEL

    symbol: str
    value: int = Field(ge=0)
    kind: Literal["deadline", "persistence"]
    quantile: float | None
    n_trajectories: int = Field(ge=0)
    n_samples: int = Field(ge=0)
    occurrences: list[str]
    source: Literal["data", "preset", "unobserved"]
    preset: str | None = None
    note: str | None = None


class FilterRecord(BaseModel):
    """One candidate's expert-consistency test (Sec. 4.4)."""

    model_config = _MODEL

    value: float
    kept: bool
    n_trajectories: int = Field(ge=0)
    n_samples: int = Field(ge=0)


class FormulaRecord(BaseModel):
    """A candidate of the bank: symbolic text, its bound symbols, status, filter verdict."""

    model_config = _MODEL

    candidate_id: str
    formula: str
    params: dict[str, int] = Field(default_factory=dict)
    span: int | None = None
    predicates: list[str] = Field(default_factory=list)
    status: Literal["grounded", "rejected"]
    reason: str | None = None
    filter: FilterRecord | None = None


class FilterSummary(BaseModel):
    """The filter rule applied (Sec. 4.4 for manipulation; Appendix for locomotion)."""

    model_config = _MODEL

    rule: Literal["trajectory", "pooled_steps"]
    alpha: float
    semantics: str
    warmup_steps: int = Field(ge=0)
    window: int | None = None
    n_trajectories: int = Field(ge=0)


class ScaleRecord(BaseModel):
    """Normalisation scale ``s_i = Q_alpha(|rho_sp(W_t)|)`` over ``D_ground`` (Sec. 4.6.1)."""

    model_config = _MODEL

    value: float = Field(gt=0.0)
    quantile: float
    n_trajectories: int = Field(ge=0)
    n_samples: int = Field(ge=0)
    source: Literal["data", "preset"]
    note: str | None = None


class RewardRecord(BaseModel):
    """The two-timescale reward built from the kept formulas (Sec. 4.6, eqs. 5-6)."""

    model_config = _MODEL

    local_horizon: int = Field(ge=0)
    local_horizon_rule: str
    local: list[str]
    backbone: str | None
    backbone_rule: str
    num_stages: int | None
    scales: dict[str, ScaleRecord]
    weights: dict[str, float]
    lambda_local: float
    lambda_progress: float
    beta_bool: float = Field(gt=0.0)
    beta_temporal: float = Field(gt=0.0)
    excluded: dict[str, str] = Field(default_factory=dict)
    """Kept candidates left out of ``local`` by a rule, with the reason (e.g. initially
    satisfied, :func:`video2stl.reward.build_reward`)."""


class DatasetRecord(BaseModel):
    """The trajectories the bank was grounded on and the recorded split."""

    model_config = _MODEL

    path: str
    fingerprint: str
    n_trajectories: int
    n_successful: int
    split: dict[str, Any]
    meta: dict[str, Any] = Field(default_factory=dict)


class PresetRecord(BaseModel):
    """The locomotion preset whose constants were used (Appendix parameter tables)."""

    model_config = _MODEL

    name: Literal["gpt", "qwen", "gemini"]
    mode: Literal["walk", "trot", "bound"]
    table: str


class GroundedBank(BaseModel):
    """The grounded (and, once filtered, reward-ready) bank; see the module docstring."""

    model_config = _MODEL

    format: Literal["video2stl-grounded-bank"] = FORMAT_NAME
    format_version: Literal[1] = FORMAT_VERSION
    domain: Literal["manipulation", "locomotion"]
    bank: str
    dataset: DatasetRecord
    config: GroundingConfig
    preset: PresetRecord | None = None
    predicates: list[PredicateRecord]
    bounds: list[BoundRecord]
    formulas: list[FormulaRecord]
    filter: FilterSummary | None = None
    reward: RewardRecord | None = None

    def formula(self, candidate_id: str) -> FormulaRecord:
        for record in self.formulas:
            if record.candidate_id == candidate_id:
                return record
        raise KeyError(
            f"no candidate {candidate_id!r}; candidates: {[f.candidate_id for f in self.formulas]}"
        )

    @property
    def grounded(self) -> list[FormulaRecord]:
        """Candidates that were grounded (not rejected), in bank order."""
        return [f for f in self.formulas if f.status == "grounded"]

    @property
    def kept(self) -> list[FormulaRecord]:
        """Grounded candidates that passed the filter (error if the bank was not filtered)."""
        if self.filter is None:
            raise GroundingError("the bank has not been filtered yet (run `video2stl filter`)")
        return [f for f in self.grounded if f.filter is not None and f.filter.kept]

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write as indented JSON, atomically."""
        write_text_atomic(path, self.model_dump_json(indent=2) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> GroundedBank:
        """Read and validate; errors name the file and the offending field."""
        source = Path(path)
        if not source.exists():
            raise FileNotFoundError(f"grounded bank {str(source)!r} does not exist")
        text = source.read_text(encoding="utf-8")
        try:
            head = json.loads(text)
        except json.JSONDecodeError as exc:
            raise GroundingError(f"{source}: not JSON ({exc})") from exc
        if not isinstance(head, dict) or head.get("format") != FORMAT_NAME:
            found = head.get("format") if isinstance(head, dict) else type(head).__name__
            raise GroundingError(f"{source}: format is {found!r}, expected {FORMAT_NAME!r}")
        try:
            return cls.model_validate_json(text)
        except ValidationError as exc:
            first = exc.errors()[0]
            where = ".".join(str(p) for p in first["loc"])
            raise GroundingError(
                f"{source}: invalid grounded bank at {where}: {first['msg']}"
                f" ({exc.error_count()} error(s))"
            ) from exc
