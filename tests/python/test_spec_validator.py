"""The strict bank validator: a corpus of bad candidates, each rejected with the right reason."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from video2stl.spec.bank_models import LocomotionBank, ManipulationBank
from video2stl.spec.loading import SpecFormatError, bank_from_data
from video2stl.spec.ontology import LOCOMOTION, MANIPULATION, Ontology
from video2stl.spec.trace_checks import check_trace, supported_atoms
from video2stl.spec.trace_models import LocomotionTrace, ManipulationTrace
from video2stl.spec.validator import check_formula, validate_bank

MANIPULATION_TRACE: dict[str, Any] = {
    "manipulation_context": {"confidence": 0.9, "evidence": "a hand pushes a cube to a mark"},
    "entity_mapping": {
        "effector": "right hand",
        "object": "red cube",
        "receptacle": None,
        "handle": None,
        "articulated_part": None,
        "goal": "green mark on the table",
        "support": "table top",
    },
    "visibility": {
        "effector": "clear",
        "object": "clear",
        "receptacle": "n/a",
        "handle": "n/a",
        "articulated_part": "n/a",
        "goal": "partial",
        "support": "clear",
    },
    "observed_events": [
        {
            "event_id": "e1",
            "state_or_event": "Near(effector,object)",
            "event_class": "essential_candidate",
            "confidence": 0.9,
            "visual_evidence": "the hand reaches the cube",
        },
        {
            "event_id": "e2",
            "state_or_event": "Engaged(effector, object)",
            "event_class": "essential_candidate",
            "confidence": 0.85,
            "visual_evidence": "the fingers push the cube",
        },
        {
            "event_id": "e3",
            "state_or_event": "Toward_goal(object)",
            "event_class": "essential_candidate",
            "confidence": 0.8,
            "visual_evidence": "the cube slides toward the mark",
        },
        {
            "event_id": "e4",
            "state_or_event": "At_goal(object)",
            "event_class": "terminal_candidate",
            "confidence": 0.8,
            "visual_evidence": "the cube covers the mark",
        },
        {
            "event_id": "e5",
            "state_or_event": "Static(effector)",
            "event_class": "incidental",
            "confidence": 0.5,
            "visual_evidence": "the hand pauses at the end",
        },
    ],
    "temporal_relations": [
        {"event_1": "e1", "relation": "before", "event_2": "e2", "confidence": 0.9},
        {"event_1": "e3", "relation": "before", "event_2": "e4", "confidence": 0.8},
    ],
    "persistent_properties": [
        {
            "state_or_event": "On_support(object,support)",
            "confidence": 0.95,
            "visual_evidence": "the cube never leaves the table",
        }
    ],
    "missing_concepts": [],
    "uncertainties": ["the hand hides the mark for a moment"],
}

LOCOMOTION_TRACE: dict[str, Any] = {
    "locomotion_context": {"type": "treadmill", "confidence": 0.9, "evidence": "a moving belt"},
    "visibility": {
        "trunk": "clear",
        "front_left": "clear",
        "front_right": "partial",
        "hind_left": "partial",
        "hind_right": "clear",
    },
    "observed_events": [
        {
            "event_id": "e1",
            "predicate": "Touchdown(front_left)",
            "event_class": "essential_candidate",
            "confidence": 0.8,
            "visual_evidence": "the front-left paw lands each cycle",
        },
        {
            "event_id": "e2",
            "predicate": "Touchdown(hind_right)",
            "event_class": "essential_candidate",
            "confidence": 0.8,
            "visual_evidence": "lands with the front-left paw",
        },
        {
            "event_id": "e3",
            "predicate": "Liftoff(front_left)",
            "event_class": "incidental",
            "confidence": 0.4,
            "visual_evidence": "one stumble",
        },
    ],
    "repeated_states": [
        {"predicate": "Contact(front_left)", "confidence": 0.7, "visual_evidence": "stance phase"}
    ],
    "inter_leg_relations": [
        {
            "relation_id": "r1",
            "leg_1": "front_right",
            "relation": "alternates_with",
            "leg_2": "hind_left",
            "event_basis": "swing",
            "confidence": 0.6,
            "evidence": "diagonal pair swings out of phase",
        }
    ],
    "persistent_properties": [
        {"predicate": "Trunk_pitch_stable(trunk)", "confidence": 0.9, "evidence": "level back"},
        {"predicate": "Support_count_at_least(2)", "confidence": 0.8, "evidence": "two feet down"},
    ],
    "uncertainties": ["the far legs are partly hidden"],
}


def _check(text: str, ontology: Ontology = MANIPULATION, **kwargs: Any) -> list[tuple[str, str]]:
    verdict = check_formula(text, ontology, candidate_id="phi_x", **kwargs)
    return [(v.rule, v.token) for v in verdict.violations]


BAD_MANIPULATION = [
    ("", [("empty", "")]),
    ("   ", [("empty", "")]),
    ("F_[0,H_task](Near(effector,object)", [("syntax", "")]),
    ("F_[0,H_task](Near(effector,object)))", [("syntax", ")")]),
    ("F_[0,H_task)(Near(effector,object))", [("syntax", ")")]),
    ("F_[0,10](Grasped(object))", [("numeric_bound", "10")]),
    (
        "F_[0,H](Grasped(object) AND F_[0,5](Displaced(object)))",
        [("numeric_bound", "5")],
    ),
    ("F_[2,H](Grasped(object))", [("numeric_bound", "2")]),
    ("F_[a,H](Grasped(object))", [("lower_bound", "a")]),
    ("F_[0,H](Grasped(object)) OR F_[0,H](At_goal(object))", [("disjunction", "OR")]),
    ("G_[0,H](NOT Static(object))", [("negation", "NOT")]),
    ("F_[0,H](Grab(object))", [("unknown_predicate", "Grab")]),
    ("F_[0,H](Near(effector))", [("arity", "Near(effector)")]),
    ("G_[0,H](On_support(object,receptacle))", [("argument_role", "receptacle")]),
    ("G_[0,H](G_[0,h](Static(object)))", [("grammar_form", "G_[0,H](G_[0,h](Static(object)))")]),
    (
        "F_[0,H](Grasped(object) -> At_goal(object))",
        [("grammar_form", "F_[0,H](Grasped(object) -> At_goal(object))")],
    ),
    (
        "F_[0,H](Grasped(object) AND Released(object))",
        [("grammar_form", "F_[0,H](Grasped(object) AND Released(object))")],
    ),
]


@pytest.mark.parametrize(("text", "expected"), BAD_MANIPULATION)
def test_bad_manipulation_candidates(text: str, expected: list[tuple[str, str]]) -> None:
    assert _check(text) == expected


def test_several_violations_are_all_reported() -> None:
    found = _check("F_[0,10](Grab(object) AND F_[0,h](Near(effector)))")
    assert found == [
        ("numeric_bound", "10"),
        ("unknown_predicate", "Grab"),
        ("arity", "Near(effector)"),
    ]


def test_rejection_message_names_rule_token_and_position_once() -> None:
    verdict = check_formula(
        "F_[0,H](Grasped(object) AND F_[0,5](Displaced(object)))",
        MANIPULATION,
        candidate_id="phi3",
    )
    assert verdict.status == "rejected"
    assert verdict.reason == (
        "numeric_bound: upper bound 5 of F_[0,5] at position 28 must be a symbolic "
        "parameter, not a number (token '5')"
    )
    syntax = check_formula("F_[0,H](a AND ", MANIPULATION, candidate_id="phi9")
    assert syntax.formula is None
    assert syntax.reason is not None and syntax.reason.startswith("syntax: parse error at position 14 ")
    assert syntax.reason.count("position 14") == 1 and "phi9" not in syntax.reason
    assert syntax.candidate_id == "phi9"


def test_good_candidates_pass() -> None:
    for text in (
        "Near(effector,object)",
        "F_[0,H_task](Near(effector,object) AND F_[0,h](Engaged(effector,object)))",
        "F_[0,H](F_[0,h](Engaged(effector,object)) AND Near(effector,object))",
        "G_[0,H](Released(object) -> F_[0,h](Static(object)))",
        "F_[0,H](G_[0,h](In_receptacle(object,receptacle))) AND G_[0,H](On_support(object,support))",
        "F_[0,H](Open(articulated_part))",
    ):
        verdict = check_formula(text, MANIPULATION, candidate_id="ok")
        assert verdict.status == "ok" and verdict.reason is None, (text, verdict.reason)


BAD_LOCOMOTION = [
    ("G_[0,H](F_[0,h_c](Touchdown(front_paw)))", [("argument_role", "front_paw")]),
    ("G_[0,H](Support_count_at_least(k))", [("argument_type", "k")]),
    ("G_[0,H](support_count_at_least(2))", [("unknown_predicate", "support_count_at_least")]),
    (
        "F_[0,H](Contact(front_left) AND F_[0,h](Contact(hind_right)))",
        [("grammar_form", "F_[0,H](Contact(front_left) AND F_[0,h](Contact(hind_right)))")],
    ),
    ("G_[0,30](Trunk_height_stable(trunk))", [("numeric_bound", "30")]),
    ("G_[0,H](Contact(hind_right)) OR G_[0,H](Contact(hind_right))", [("disjunction", "OR")]),
    ("G_[0,H](Torque_within_limit(1))", [("unknown_predicate", "Torque_within_limit")]),
]


@pytest.mark.parametrize(("text", "expected"), BAD_LOCOMOTION)
def test_bad_locomotion_candidates(text: str, expected: list[tuple[str, str]]) -> None:
    assert _check(text, LOCOMOTION) == expected


def test_implementation_supplied_candidates_use_the_extension_vocabulary() -> None:
    text = "G_[0,H](Torque_within_limit(1) AND Torque_within_limit(2))"
    assert _check(text, LOCOMOTION, origin="implementation_supplied") == []
    assert _check("G_[0,5](Yaw_rate_tracked(trunk))", LOCOMOTION, origin="implementation_supplied") == [
        ("numeric_bound", "5")
    ]


def test_ungrounded_rule() -> None:
    text = "G_[0,H](Periodic_leg_motion(front_left)) AND G_[0,H](Periodic_leg_motion(hind_left))"
    assert _check(text, LOCOMOTION) == []
    assert _check(text, LOCOMOTION, groundable=LOCOMOTION.default_groundable) == [
        ("ungrounded", "Periodic_leg_motion")
    ]


def test_supported_atoms_of_a_manipulation_trace() -> None:
    trace = ManipulationTrace.model_validate(MANIPULATION_TRACE)
    assert check_trace(trace) == []
    assert supported_atoms(trace) == {
        "Near(effector,object)",
        "Engaged(effector,object)",
        "Toward_goal(object)",
        "At_goal(object)",
        "On_support(object,support)",
    }


def test_supported_atoms_of_a_locomotion_trace() -> None:
    trace = LocomotionTrace.model_validate(LOCOMOTION_TRACE)
    assert supported_atoms(trace) == {
        "Touchdown(front_left)",
        "Touchdown(hind_right)",
        "Contact(front_left)",
        "Swing(front_right)",
        "Swing(hind_left)",
        "Trunk_pitch_stable(trunk)",
        "Support_count_at_least(2)",
    }


def test_unsupported_rule_with_a_trace() -> None:
    supported = supported_atoms(ManipulationTrace.model_validate(MANIPULATION_TRACE))
    good = "F_[0,H](Near(effector,object) AND F_[0,h](Engaged(effector,object)))"
    assert _check(good, supported=supported) == []
    assert _check("F_[0,H](G_[0,h](Static(effector)))", supported=supported) == [
        ("unsupported", "Static(effector)")
    ]
    assert _check("F_[0,H](Grasped(object))", supported=supported) == [("unsupported", "Grasped(object)")]


def _manipulation_candidate(candidate_id: str, formula: str, **fields: Any) -> dict[str, Any]:
    candidate = {
        "candidate_id": candidate_id,
        "description": "test candidate",
        "formula": formula,
        "predicates_used": [],
        "supporting_event_ids": [],
        "excluded_incidental_event_ids": [],
        "ordered_events": [],
        "persistent_requirements": [],
        "symbolic_parameters": [],
        "semantic_complexity": "low",
        "rationale": "test",
    }
    candidate.update(fields)
    return candidate


def _manipulation_bank(*candidates: dict[str, Any]) -> ManipulationBank:
    return ManipulationBank.model_validate(
        {
            "ontology_sufficiency": "sufficient",
            "ontology_note": "test",
            "candidate_specifications": list(candidates),
            "stage1_ambiguities_affecting_specification": [],
        }
    )


def test_bank_level_rules() -> None:
    trace = ManipulationTrace.model_validate(MANIPULATION_TRACE)
    bank = _manipulation_bank(
        _manipulation_candidate(
            "phi1",
            "F_[0,H](Near(effector,object) AND F_[0,h](Engaged(effector,object)))",
            predicates_used=["Near(effector, object)", "Engaged(effector,object)"],
            symbolic_parameters=["H", "h"],
            supporting_event_ids=["e1", "e2"],
            excluded_incidental_event_ids=["e5"],
        ),
        _manipulation_candidate(
            "phi2",
            "G_[0,H](On_support(object,support))",
            predicates_used=["On_support(object,support)", "Static(object)"],
            symbolic_parameters=[],
            supporting_event_ids=["e9"],
            excluded_incidental_event_ids=["e1"],
        ),
        _manipulation_candidate(
            "phi3",
            "F_[0,H](At_goal(object))",
            predicates_used=["At_goal(object) AND Static(object)"],
            symbolic_parameters=["H", "h_goal"],
        ),
    )
    report = validate_bank(bank, trace=trace)
    assert report.verdict("phi1").status == "ok"
    phi2 = [(v.rule, v.token) for v in report.verdict("phi2").violations]
    assert phi2 == [
        ("predicates_used", "Static(object)"),
        ("symbolic_parameters", "H"),
        ("reference", "e9"),
        ("reference", "e1"),
    ]
    phi3 = [(v.rule, v.token) for v in report.verdict("phi3").violations]
    assert phi3 == [
        ("predicates_used", "At_goal(object) AND Static(object)"),
        ("predicates_used", "At_goal(object)"),
        ("symbolic_parameters", "h_goal"),
    ]
    assert report.to_json()[0] == {"candidate_id": "phi1", "status": "ok", "reason": None}
    assert report.to_json()[1]["status"] == "rejected"


def test_locomotion_relation_references() -> None:
    trace = LocomotionTrace.model_validate(LOCOMOTION_TRACE)
    candidate = {
        "candidate_id": "phi1",
        "formula": "G_[0,H](Swing(front_right) -> F_[0,h_s](Swing(hind_left)))",
        "predicates_used": ["Swing(front_right)", "Swing(hind_left)"],
        "supporting_event_ids": [],
        "supporting_relation_ids": ["r1", "r7"],
        "excluded_incidental_event_ids": ["e3"],
        "symbolic_parameters": ["H", "h_s"],
        "semantic_complexity": 2,
        "rationale": "diagonal alternation",
    }
    bank = LocomotionBank.model_validate(
        {"candidate_specifications": [candidate], "stage1_ambiguities_affecting_specification": []}
    )
    verdict = validate_bank(bank, trace=trace).verdict("phi1")
    assert [(v.rule, v.token) for v in verdict.violations] == [("reference", "r7")]


def test_a_trace_of_the_other_domain_is_refused() -> None:
    bank = _manipulation_bank(_manipulation_candidate("phi1", "Near(effector,object)"))
    with pytest.raises(ValueError, match="locomotion trace cannot support a manipulation bank"):
        validate_bank(bank, trace=LocomotionTrace.model_validate(LOCOMOTION_TRACE))


def test_a_trace_outside_the_ontology_is_refused() -> None:
    data = copy.deepcopy(MANIPULATION_TRACE)
    data["observed_events"][0]["state_or_event"] = "Grab(object)"
    trace = ManipulationTrace.model_validate(data)
    assert check_trace(trace) == [
        (
            "observed_events[0].state_or_event: unknown_predicate: 'Grab' is not a predicate of the "
            "manipulation ontology (manipulation-ontology/1) (token 'Grab')"
        )
    ]
    bank = _manipulation_bank(_manipulation_candidate("phi1", "Near(effector,object)"))
    with pytest.raises(ValueError, match="observed_events\\[0\\]"):
        validate_bank(bank, trace=trace)


def test_duplicate_candidate_ids_make_the_bank_malformed() -> None:
    data = _manipulation_bank().model_dump(mode="json")
    data["candidate_specifications"] = [
        _manipulation_candidate("phi1", "Near(effector,object)"),
        _manipulation_candidate("phi1", "Grasped(object)"),
    ]
    with pytest.raises(SpecFormatError, match="'phi1' is a duplicate"):
        bank_from_data(data, "bank under test", "manipulation")
