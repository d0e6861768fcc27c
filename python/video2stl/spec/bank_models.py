"""Pydantic models of the Stage-2 candidate bank of each domain (paper Sec. 4.2, Appendix prompts).

The fields are those of the paper's Stage-2 output formats; ``model_json_schema()`` is the
schema the VLM is asked to follow. Two optional fields extend the format and are left out of
that schema (the VLM never writes them):

* ``origin`` of a candidate: ``"vlm"`` (default) or ``"implementation_supplied"`` for terms the
  reward implementation adds itself, such as the Gemini bank's torque-safety and
  velocity-tracking rows (Appendix table ``tab:gemini_specs``);
* ``provenance`` of a bank: where an embedded bank comes from (paper table or section).
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator
from pydantic.json_schema import SkipJsonSchema

from video2stl.spec.ontology import Domain
from video2stl.spec.trace_models import Identifier, StrictModel, Text

Origin = Literal["vlm", "implementation_supplied"]
FormulaText = Annotated[
    str, Field(description="PSTL formula written only with the allowed textual grammar")
]
Symbol = Annotated[str, Field(pattern=r"^[A-Za-z_][A-Za-z0-9_]*$")]


class Provenance(StrictModel):
    """Where a bank comes from; set on the embedded paper banks, never by the VLM."""

    domain: Domain
    task: Text
    source: Text = Field(description="the paper section or table the formulas come from")
    generator: Text = Field(description="the model that produced the bank, as the paper names it")
    note: str = ""


class ManipulationCandidate(StrictModel):
    candidate_id: Identifier
    description: Text = Field(description="plain-language statement of what the formula requires")
    formula: FormulaText
    predicates_used: list[str] = Field(description="instantiated atoms, e.g. Grasped(object)")
    supporting_event_ids: list[Identifier]
    excluded_incidental_event_ids: list[Identifier]
    ordered_events: list[str] = Field(description="atoms of the ordered sequence, first to last")
    persistent_requirements: list[str]
    symbolic_parameters: list[Symbol]
    semantic_complexity: Literal["low", "moderate", "high"]
    rationale: Text
    origin: SkipJsonSchema[Origin] = "vlm"


class LocomotionCandidate(StrictModel):
    candidate_id: Identifier
    formula: FormulaText
    predicates_used: list[str] = Field(description="instantiated atoms, e.g. Contact(front_left)")
    supporting_event_ids: list[Identifier]
    supporting_relation_ids: list[Identifier]
    excluded_incidental_event_ids: list[Identifier]
    symbolic_parameters: list[Symbol]
    semantic_complexity: int = Field(ge=1)
    rationale: Text
    origin: SkipJsonSchema[Origin] = "vlm"


def _unique_candidates(ids: list[str]) -> None:
    seen: set[str] = set()
    for position, identifier in enumerate(ids):
        if identifier in seen:
            raise ValueError(
                f"candidate_specifications[{position}].candidate_id {identifier!r} is a duplicate"
            )
        seen.add(identifier)


class ManipulationBank(StrictModel):
    """The Stage-2 manipulation bank (Appendix, manipulation Stage-2 output format)."""

    ontology_sufficiency: Literal["sufficient", "partially_sufficient", "insufficient"]
    ontology_note: Text
    candidate_specifications: list[ManipulationCandidate]
    stage1_ambiguities_affecting_specification: list[str]
    provenance: SkipJsonSchema[Provenance | None] = None

    @model_validator(mode="after")
    def _ids(self) -> ManipulationBank:
        _unique_candidates([c.candidate_id for c in self.candidate_specifications])
        return self


class LocomotionBank(StrictModel):
    """The Stage-2 locomotion bank (Appendix, locomotion Stage-2 output format)."""

    candidate_specifications: list[LocomotionCandidate]
    stage1_ambiguities_affecting_specification: list[str]
    provenance: SkipJsonSchema[Provenance | None] = None

    @model_validator(mode="after")
    def _ids(self) -> LocomotionBank:
        _unique_candidates([c.candidate_id for c in self.candidate_specifications])
        return self


Bank = ManipulationBank | LocomotionBank
Candidate = ManipulationCandidate | LocomotionCandidate
BANK_MODELS: dict[str, type[ManipulationBank | LocomotionBank]] = {
    "manipulation": ManipulationBank,
    "locomotion": LocomotionBank,
}


def bank_domain(bank: Bank) -> Domain:
    """The domain a bank model belongs to."""
    return "manipulation" if isinstance(bank, ManipulationBank) else "locomotion"
