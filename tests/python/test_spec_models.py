"""Stage-1/Stage-2 pydantic models (paper Appendix output formats), schema export and loading."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest
from pydantic import BaseModel, ValidationError

from video2stl.spec import schemas
from video2stl.spec.bank_models import LocomotionBank, ManipulationBank
from video2stl.spec.banks import embedded_path
from video2stl.spec.loading import (
    SpecFormatError,
    bank_from_data,
    load_bank,
    load_trace,
    trace_from_data,
)
from video2stl.spec.trace_models import LocomotionTrace, ManipulationTrace

TRACE: dict[str, Any] = {
    "locomotion_context": {"type": "treadmill", "confidence": 0.9, "evidence": "belt moves"},
    "visibility": {
        "trunk": "clear",
        "front_left": "clear",
        "front_right": "clear",
        "hind_left": "partial",
        "hind_right": "clear",
    },
    "observed_events": [
        {
            "event_id": "e1",
            "predicate": "Touchdown(front_left)",
            "event_class": "essential_candidate",
            "confidence": 0.8,
            "visual_evidence": "paw lands",
        }
    ],
    "repeated_states": [],
    "inter_leg_relations": [
        {
            "relation_id": "r1",
            "leg_1": "front_left",
            "relation": "approximately_synchronous_with",
            "leg_2": "hind_right",
            "event_basis": "touchdown",
            "confidence": 0.7,
            "evidence": "diagonal pair lands together",
        }
    ],
    "persistent_properties": [],
    "uncertainties": [],
}


def _properties(model: type[BaseModel]) -> set[str]:
    return set(model.model_json_schema()["properties"])


def test_models_carry_every_field_of_the_paper_formats() -> None:
    assert _properties(ManipulationTrace) == {
        "manipulation_context",
        "entity_mapping",
        "visibility",
        "observed_events",
        "temporal_relations",
        "persistent_properties",
        "missing_concepts",
        "uncertainties",
    }
    assert _properties(LocomotionTrace) == {
        "locomotion_context",
        "visibility",
        "observed_events",
        "repeated_states",
        "inter_leg_relations",
        "persistent_properties",
        "missing_concepts",
        "uncertainties",
    }
    assert _properties(ManipulationBank) == {
        "ontology_sufficiency",
        "ontology_note",
        "candidate_specifications",
        "stage1_ambiguities_affecting_specification",
    }
    assert _properties(LocomotionBank) == {
        "candidate_specifications",
        "stage1_ambiguities_affecting_specification",
    }
    definitions = ManipulationBank.model_json_schema()["$defs"]
    assert set(definitions["ManipulationCandidate"]["properties"]) == {
        "candidate_id",
        "description",
        "formula",
        "predicates_used",
        "supporting_event_ids",
        "excluded_incidental_event_ids",
        "ordered_events",
        "persistent_requirements",
        "symbolic_parameters",
        "semantic_complexity",
        "rationale",
    }
    loco = LocomotionBank.model_json_schema()["$defs"]["LocomotionCandidate"]
    assert "supporting_relation_ids" in loco["properties"] and "origin" not in loco["properties"]
    assert loco["additionalProperties"] is False


def test_export_writes_the_four_schemas(tmp_path: Path) -> None:
    written = schemas.export(tmp_path / "schemas")
    assert sorted(p.name for p in written) == [
        "locomotion_bank.schema.json",
        "locomotion_trace.schema.json",
        "manipulation_bank.schema.json",
        "manipulation_trace.schema.json",
    ]
    assert sorted(p.name for p in (tmp_path / "schemas").iterdir()) == sorted(p.name for p in written)
    trace_schema = json.loads((tmp_path / "schemas" / "locomotion_trace.schema.json").read_text())
    assert trace_schema == LocomotionTrace.model_json_schema()
    assert schemas.main([str(tmp_path / "again")]) == 0
    assert schemas.main([]) == 2


def test_valid_trace_and_missing_concepts_default() -> None:
    trace = LocomotionTrace.model_validate(TRACE)
    assert trace.missing_concepts == []
    assert trace.relation_ids() == {"r1"}


@pytest.mark.parametrize(
    ("change", "location"),
    [
        (lambda d: d["observed_events"][0].update(confidence=1.5), "observed_events.0.confidence"),
        (lambda d: d["observed_events"][0].update(mood="calm"), "observed_events.0.mood"),
        (lambda d: d["locomotion_context"].update(type="water"), "locomotion_context.type"),
        (lambda d: d["inter_leg_relations"][0].update(leg_2="tail"), "inter_leg_relations.0.leg_2"),
        (lambda d: d.pop("uncertainties"), "uncertainties"),
        (lambda d: d["observed_events"][0].update(event_id=""), "observed_events.0.event_id"),
    ],
)
def test_schema_violations_name_the_field(change: Any, location: str) -> None:
    data = copy.deepcopy(TRACE)
    change(data)
    with pytest.raises(SpecFormatError) as raised:
        load_trace_data(data)
    assert location in str(raised.value)


def load_trace_data(data: dict[str, Any]) -> LocomotionTrace:
    trace = trace_from_data(data, "trace under test")
    assert isinstance(trace, LocomotionTrace)
    return trace


def test_reference_errors_in_traces() -> None:
    data = copy.deepcopy(TRACE)
    data["observed_events"].append(copy.deepcopy(data["observed_events"][0]))
    with pytest.raises(ValidationError, match="duplicate event_id 'e1' at position 1"):
        LocomotionTrace.model_validate(data)
    data = copy.deepcopy(TRACE)
    data["inter_leg_relations"][0]["leg_2"] = "front_left"
    with pytest.raises(ValidationError, match="relates leg 'front_left' to itself"):
        LocomotionTrace.model_validate(data)


def test_manipulation_relations_must_name_known_events() -> None:
    data = {
        "manipulation_context": {"confidence": 0.5, "evidence": "x"},
        "entity_mapping": dict.fromkeys(
            ("effector", "object", "receptacle", "handle", "articulated_part", "goal", "support")
        ),
        "visibility": dict.fromkeys(
            ("effector", "object", "receptacle", "handle", "articulated_part", "goal", "support"),
            "n/a",
        ),
        "observed_events": [],
        "temporal_relations": [{"event_1": "e1", "relation": "before", "event_2": "e2", "confidence": 0.5}],
        "persistent_properties": [],
        "missing_concepts": [],
        "uncertainties": [],
    }
    with pytest.raises(ValidationError, match="temporal_relations\\[0\\].event_1 names unknown event 'e1'"):
        ManipulationTrace.model_validate(data)


def test_domain_detection_and_malformed_files(tmp_path: Path) -> None:
    assert isinstance(load_bank(embedded_path("pushcube")), ManipulationBank)
    bare = json.loads(embedded_path("locomotion_gpt").read_text())
    bare.pop("provenance")
    assert isinstance(bank_from_data(bare, "bare bank"), LocomotionBank)
    broken = tmp_path / "broken.json"
    broken.write_text('{"candidate_specifications": [\n  {"candidate_id": "phi1",}\n]}')
    with pytest.raises(SpecFormatError, match="not valid JSON: .* at line 2 column 27"):
        load_bank(broken)
    with pytest.raises(SpecFormatError, match="cannot read bank"):
        load_bank(tmp_path / "missing.json")
    with pytest.raises(SpecFormatError, match="valid bank of neither domain"):
        bank_from_data({"candidate_specifications": "none"}, "odd bank")
    with pytest.raises(SpecFormatError, match="must be a JSON object"):
        bank_from_data([1, 2], "list bank")
    with pytest.raises(SpecFormatError, match="cannot tell the domain"):
        load_trace_file(tmp_path, {"observed_events": []})
    with pytest.raises(SpecFormatError, match="unknown domain 'kitchen'"):
        bank_from_data(bare, "bank", "kitchen")


def load_trace_file(directory: Path, data: dict[str, Any]) -> None:
    path = directory / "trace.json"
    path.write_text(json.dumps(data))
    load_trace(path)
