"""The paper's embedded banks (Appendix): counts, parsing, round trips, the paper's verdicts."""

from __future__ import annotations

import json
import random

import pytest

import video2stl as v2s
from video2stl.spec.bank_models import LocomotionBank, ManipulationBank
from video2stl.spec.banks import EMBEDDED_BANKS, embedded_path, load_embedded
from video2stl.spec.formula_tree import SymbolicSpan, preorder, render, symbolic_span
from video2stl.spec.ontology import LOCOMOTION, MANIPULATION
from video2stl.spec.validator import validate_bank

COUNTS = {
    "pushcube": 8,
    "stackcube": 7,
    "liftpegupright": 7,
    "placesphere": 8,
    "locomotion_gpt": 11,
    "locomotion_qwen": 15,
    "locomotion_gemini": 10,
}


def test_all_seven_banks_are_embedded_with_the_paper_counts() -> None:
    assert set(EMBEDDED_BANKS) == set(COUNTS)
    for name, count in COUNTS.items():
        loaded = load_embedded(name)
        assert len(loaded.bank.candidate_specifications) == count, name
        ids = [c.candidate_id for c in loaded.bank.candidate_specifications]
        vlm_ids = [c.candidate_id for c in loaded.bank.candidate_specifications if c.origin == "vlm"]
        assert vlm_ids == [f"phi{i}" for i in range(1, len(vlm_ids) + 1)], name
        assert len(set(ids)) == len(ids)


def test_domains_and_models() -> None:
    for name in ("pushcube", "stackcube", "liftpegupright", "placesphere"):
        loaded = load_embedded(name)
        assert loaded.domain == "manipulation" and isinstance(loaded.bank, ManipulationBank)
    for name in ("locomotion_gpt", "locomotion_qwen", "locomotion_gemini"):
        loaded = load_embedded(name)
        assert loaded.domain == "locomotion" and isinstance(loaded.bank, LocomotionBank)


@pytest.mark.parametrize("name", EMBEDDED_BANKS)
def test_every_formula_parses_and_round_trips(name: str) -> None:
    for candidate in load_embedded(name).bank.candidate_specifications:
        formula = v2s.parse(candidate.formula)
        assert v2s.parse(str(formula)) == formula, candidate.candidate_id
        assert v2s.parse(render(formula.tree())).tree() == formula.tree()
        assert set(formula.predicates) == set(candidate.predicates_used)
        assert set(formula.symbols) == set(candidate.symbolic_parameters)
        assert all(not isinstance(bound, int) for bound in _upper_bounds(formula.tree()))


def _upper_bounds(tree: tuple[object, ...]) -> list[object]:
    return [node[2] for node in preorder(tree) if node[0] in ("F", "G")]


def test_paper_verdicts_are_reproduced() -> None:
    rejected = {
        name: {v.candidate_id: v.rules for v in load_embedded(name).report.rejected}
        for name in EMBEDDED_BANKS
    }
    assert rejected == {
        "pushcube": {},
        "stackcube": {},
        "liftpegupright": {},
        "placesphere": {},
        "locomotion_gpt": {"phi11": ("ungrounded",)},
        "locomotion_qwen": {"phi11": ("disjunction",)},
        "locomotion_gemini": {},
    }
    gpt = load_embedded("locomotion_gpt").report.verdict("phi11")
    assert gpt.violations[0].token == "Periodic_leg_motion"
    assert gpt.reason is not None and gpt.reason.startswith("ungrounded:")
    qwen = load_embedded("locomotion_qwen").report.verdict("phi11")
    assert qwen.violations[0].token == "OR"
    assert qwen.reason is not None and "position 29" in qwen.reason


def test_rejected_candidates_stay_in_the_bank_and_report() -> None:
    loaded = load_embedded("locomotion_qwen")
    assert [v.candidate_id for v in loaded.report.verdicts] == [f"phi{i}" for i in range(1, 16)]
    assert "phi11" not in loaded.formulas()
    assert len(loaded.formulas()) == 14


def test_groundable_controls_the_ungrounded_rule() -> None:
    everything = set(LOCOMOTION.predicate_names)
    assert load_embedded("locomotion_gpt", groundable=everything).report.rejected == ()
    narrow = load_embedded("locomotion_gpt", groundable={"Contact", "Swing"})
    assert "phi5" not in {v.candidate_id for v in narrow.report.rejected}
    assert "phi9" in {v.candidate_id for v in narrow.report.rejected}
    ungated = validate_bank(load_embedded("locomotion_gpt").bank)
    assert ungated.rejected == ()


def test_gemini_safety_and_tracking_rows_are_implementation_supplied() -> None:
    bank = load_embedded("locomotion_gemini").bank
    origins = {c.candidate_id: c.origin for c in bank.candidate_specifications}
    assert [i for i, o in origins.items() if o == "vlm"] == [f"phi{i}" for i in range(1, 7)]
    assert [i for i, o in origins.items() if o != "vlm"] == ["phi7", "phi8", "track_y", "track_yaw"]
    torque = v2s.parse(bank.candidate_specifications[6].formula)
    assert torque.predicates == [f"Torque_within_limit({j})" for j in range(1, 13)]


def test_implementation_rows_would_be_rejected_as_vlm_output() -> None:
    data = json.loads(embedded_path("locomotion_gemini").read_text(encoding="utf-8"))
    for candidate in data["candidate_specifications"]:
        candidate.pop("origin", None)
    report = validate_bank(LocomotionBank.model_validate(data))
    assert {v.candidate_id for v in report.rejected} == {"phi7", "phi8", "track_y", "track_yaw"}
    assert "unknown_predicate" in report.verdict("phi8").rules
    assert "grammar_form" in report.verdict("phi7").rules


@pytest.mark.parametrize(
    ("name", "candidate", "text"),
    [
        (
            "pushcube",
            "phi3",
            (
                "F_[0,H_task](Engaged(effector,object) AND F_[0,h_progress](Toward_goal(object) "
                "AND F_[0,h_goal](At_goal(object))))"
            ),
        ),
        (
            "pushcube",
            "phi8",
            (
                "F_[0,H_task](Toward_goal(object) AND F_[0,h_goal](At_goal(object))) "
                "AND G_[0,H_task](On_support(object,support))"
            ),
        ),
        ("stackcube", "phi3", "G_[0,H_task](Toward_goal(object) -> F_[0,h_goal](At_goal(object)))"),
        ("liftpegupright", "phi6", "F_[0,H_task](G_[0,h_persist](Upright(object)))"),
        (
            "placesphere",
            "phi8",
            (
                "F_[0,H_task](Near(object,receptacle) AND F_[0,h_enter](In_receptacle(object,receptacle) "
                "AND F_[0,h_release](Released(object))))"
            ),
        ),
        (
            "locomotion_gpt",
            "phi3",
            (
                "G_[0,H](F_[0,h_c](Touchdown(front_left) AND Touchdown(hind_right))) "
                "AND G_[0,H](F_[0,h_c](Touchdown(front_right) AND Touchdown(hind_left)))"
            ),
        ),
        ("locomotion_gpt", "phi10", "G_[0,H](Support_count_at_least(2))"),
        (
            "locomotion_qwen",
            "phi11",
            "G_[0,H](Contact(hind_right)) OR G_[0,H](Contact(hind_right))",
        ),
        (
            "locomotion_gemini",
            "phi5",
            "G_[0,H](Touchdown(hind_left) -> F_[0,h_p](Touchdown(front_left)))",
        ),
    ],
)
def test_selected_formulas_equal_the_paper(name: str, candidate: str, text: str) -> None:
    loaded = load_embedded(name)
    (found,) = [c for c in loaded.bank.candidate_specifications if c.candidate_id == candidate]
    assert v2s.parse(found.formula) == v2s.parse(text)


def _span_value(span: SymbolicSpan, values: dict[str, int]) -> int:
    return max(
        constant + sum(values[name] * count for name, count in symbols)
        for constant, symbols in span.alternatives
    )


@pytest.mark.parametrize("name", EMBEDDED_BANKS)
def test_symbolic_span_agrees_with_the_kernel(name: str) -> None:
    generator = random.Random(name)
    for verdict in load_embedded(name).report.verdicts:
        assert verdict.formula is not None
        values = {symbol: generator.randint(0, 60) for symbol in verdict.formula.symbols}
        span = symbolic_span(verdict.formula.tree())
        assert _span_value(span, values) == verdict.formula.bind(values).span


def test_symbolic_span_text() -> None:
    assert str(symbolic_span(v2s.parse("F_[0,H](a AND F_[0,h](b))").tree())) == "H + h"
    assert str(symbolic_span(v2s.parse("G_[0,H](a) AND F_[0,H](G_[0,g](b))").tree())) == "H + g"
    assert str(symbolic_span(v2s.parse("F_[0,3](a) AND F_[0,H](b)").tree())) == "max(H, 3)"
    assert str(symbolic_span(v2s.parse("a").tree())) == "0"
    assert str(symbolic_span(v2s.parse("F_[0,H](F_[0,H](a))").tree())) == "2*H"


def test_manipulation_ontology_covers_every_paper_predicate() -> None:
    used = {
        atom.split("(")[0]
        for name in ("pushcube", "stackcube", "liftpegupright", "placesphere")
        for candidate in load_embedded(name).bank.candidate_specifications
        for atom in candidate.predicates_used
    }
    assert used <= set(MANIPULATION.predicate_names)
    assert "Upright" in used


def test_unknown_embedded_name_lists_the_known_ones() -> None:
    with pytest.raises(KeyError, match="pushcube"):
        load_embedded("pushcubes")
