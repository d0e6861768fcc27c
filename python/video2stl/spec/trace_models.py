"""Pydantic models of the Stage-1 semantic trace of each domain (paper Sec. 4.1, Appendix prompts).

The fields are those of the paper's Stage-1 output formats. ``model_json_schema()`` of
:class:`ManipulationTrace` / :class:`LocomotionTrace` is the schema the VLM is asked to follow.
The models check structure and references (unique ids, relations naming existing events);
whether each predicate string is an atom of the ontology is checked by
:func:`video2stl.spec.trace_checks.check_trace`, which needs the kernel's parser.

One addition to the paper's locomotion format: ``missing_concepts`` (optional, default empty),
the field Sec. 4.1 asks of every trace so that a concept outside the ontology is reported rather
than invented; the paper's manipulation format has it and its locomotion format omits it.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

Confidence = Annotated[float, Field(ge=0.0, le=1.0, description="confidence in [0, 1]")]
Identifier = Annotated[str, Field(min_length=1, pattern=r"^[A-Za-z0-9_.\-]+$")]
Text = Annotated[str, Field(min_length=1)]
AtomString = Annotated[
    str, Field(min_length=1, description="one ontology atom, written Name(arg,...) with role names")
]
Leg = Literal["front_left", "front_right", "hind_left", "hind_right"]


class StrictModel(BaseModel):
    """Base of every spec model: unknown fields are an error, never silently dropped."""

    model_config = ConfigDict(extra="forbid")


def _unique(ids: list[str], what: str) -> None:
    seen: set[str] = set()
    for position, identifier in enumerate(ids):
        if identifier in seen:
            raise ValueError(f"duplicate {what} {identifier!r} at position {position}")
        seen.add(identifier)


class MissingConcept(StrictModel):
    description: Text = Field(description="an important observed concept the ontology cannot express")
    importance: Literal["low", "medium", "high"]


class ManipulationContext(StrictModel):
    confidence: Confidence
    evidence: Text = Field(description="short visual justification of the overall task")


class EntityMapping(StrictModel):
    """What plays each role in the video, or null where the role is absent."""

    effector: str | None
    object: str | None
    receptacle: str | None
    handle: str | None
    articulated_part: str | None
    goal: str | None
    support: str | None


ManipulationVisibilityLevel = Literal["clear", "partial", "unclear", "n/a"]


class ManipulationVisibility(StrictModel):
    effector: ManipulationVisibilityLevel
    object: ManipulationVisibilityLevel
    receptacle: ManipulationVisibilityLevel
    handle: ManipulationVisibilityLevel
    articulated_part: ManipulationVisibilityLevel
    goal: ManipulationVisibilityLevel
    support: ManipulationVisibilityLevel


class ManipulationEvent(StrictModel):
    event_id: Identifier
    state_or_event: AtomString
    event_class: Literal["essential_candidate", "terminal_candidate", "incidental"]
    confidence: Confidence
    visual_evidence: Text


class ManipulationRelation(StrictModel):
    event_1: Identifier
    relation: Literal["before", "after", "overlaps", "persists_until"]
    event_2: Identifier
    confidence: Confidence


class ManipulationProperty(StrictModel):
    state_or_event: AtomString
    confidence: Confidence
    visual_evidence: Text


class ManipulationTrace(StrictModel):
    """The Stage-1 semantic manipulation trace (Appendix, manipulation Stage-1 output format)."""

    manipulation_context: ManipulationContext
    entity_mapping: EntityMapping
    visibility: ManipulationVisibility
    observed_events: list[ManipulationEvent]
    temporal_relations: list[ManipulationRelation]
    persistent_properties: list[ManipulationProperty]
    missing_concepts: list[MissingConcept]
    uncertainties: list[Text]

    @model_validator(mode="after")
    def _references(self) -> ManipulationTrace:
        _unique([e.event_id for e in self.observed_events], "event_id")
        known = {e.event_id for e in self.observed_events}
        for position, relation in enumerate(self.temporal_relations):
            for field_name in ("event_1", "event_2"):
                identifier = getattr(relation, field_name)
                if identifier not in known:
                    raise ValueError(
                        f"temporal_relations[{position}].{field_name} names unknown event "
                        f"{identifier!r}"
                    )
        return self

    def event_ids(self) -> set[str]:
        return {e.event_id for e in self.observed_events}


class LocomotionContext(StrictModel):
    type: Literal["overground", "treadmill", "uncertain"]
    confidence: Confidence
    evidence: Text = Field(description="short visual justification")


LocomotionVisibilityLevel = Literal["clear", "partial", "unclear"]


class LocomotionVisibility(StrictModel):
    trunk: LocomotionVisibilityLevel
    front_left: LocomotionVisibilityLevel
    front_right: LocomotionVisibilityLevel
    hind_left: LocomotionVisibilityLevel
    hind_right: LocomotionVisibilityLevel


class LocomotionEvent(StrictModel):
    event_id: Identifier
    predicate: AtomString
    event_class: Literal["essential_candidate", "persistent_candidate", "incidental"]
    confidence: Confidence
    visual_evidence: Text


class RepeatedState(StrictModel):
    predicate: AtomString
    confidence: Confidence
    visual_evidence: Text


class InterLegRelation(StrictModel):
    relation_id: Identifier
    leg_1: Leg
    relation: Literal[
        "before",
        "after",
        "overlaps",
        "alternates_with",
        "approximately_synchronous_with",
        "phase_shifted_from",
    ]
    leg_2: Leg
    event_basis: Literal["touchdown", "liftoff", "contact", "swing"]
    confidence: Confidence
    evidence: Text


class LocomotionProperty(StrictModel):
    predicate: AtomString
    confidence: Confidence
    evidence: Text


class LocomotionTrace(StrictModel):
    """The Stage-1 semantic locomotion trace (Appendix, locomotion Stage-1 output format)."""

    locomotion_context: LocomotionContext
    visibility: LocomotionVisibility
    observed_events: list[LocomotionEvent]
    repeated_states: list[RepeatedState]
    inter_leg_relations: list[InterLegRelation]
    persistent_properties: list[LocomotionProperty]
    missing_concepts: list[MissingConcept] = Field(default_factory=list)
    uncertainties: list[Text]

    @model_validator(mode="after")
    def _references(self) -> LocomotionTrace:
        _unique([e.event_id for e in self.observed_events], "event_id")
        _unique([r.relation_id for r in self.inter_leg_relations], "relation_id")
        for position, relation in enumerate(self.inter_leg_relations):
            if relation.leg_1 == relation.leg_2:
                raise ValueError(
                    f"inter_leg_relations[{position}] relates leg {relation.leg_1!r} to itself"
                )
        return self

    def event_ids(self) -> set[str]:
        return {e.event_id for e in self.observed_events}

    def relation_ids(self) -> set[str]:
        return {r.relation_id for r in self.inter_leg_relations}


Trace = ManipulationTrace | LocomotionTrace
TRACE_MODELS: dict[str, type[ManipulationTrace | LocomotionTrace]] = {
    "manipulation": ManipulationTrace,
    "locomotion": LocomotionTrace,
}
