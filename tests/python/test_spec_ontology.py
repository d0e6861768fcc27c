"""The two ontologies of paper Sec. 4.1: vocabulary, arities, argument typing; grammar forms."""

from __future__ import annotations

import pytest

import video2stl as v2s
from video2stl.grounding.registry import groundable_predicates
from video2stl.spec.grammar import FORMS, conjuncts, matches, matching_form
from video2stl.spec.ontology import (
    LEGS,
    LOCOMOTION,
    MANIPULATION,
    IntegerArgument,
    Ontology,
    RoleArgument,
    as_domain,
    ontology_for,
)


def test_manipulation_vocabulary_is_the_issue_list_with_arities() -> None:
    assert MANIPULATION.role_names == (
        "effector",
        "object",
        "receptacle",
        "handle",
        "articulated_part",
        "goal",
        "support",
    )
    arities = {p.name: p.arity for p in MANIPULATION.predicates}
    assert arities == {
        "Near": 2,
        "Engaged": 2,
        "Grasped": 1,
        "Released": 1,
        "Displaced": 1,
        "Toward_goal": 1,
        "Upright": 1,
        "At_goal": 1,
        "On_support": 2,
        "In_receptacle": 2,
        "Static": 1,
        "Open": 1,
    }
    assert MANIPULATION.relation_names == ("before", "after", "overlaps", "persists_until")
    assert MANIPULATION.event_class_names == (
        "essential_candidate",
        "terminal_candidate",
        "incidental",
    )


def test_locomotion_vocabulary_is_the_issue_list_with_arities() -> None:
    assert LOCOMOTION.role_names == ("trunk", *LEGS, "support")
    arities = {p.name: p.arity for p in LOCOMOTION.predicates}
    assert arities == {
        "Contact": 1,
        "Swing": 1,
        "Touchdown": 1,
        "Liftoff": 1,
        "Support_count_at_least": 1,
        "Trunk_height_stable": 1,
        "Trunk_pitch_stable": 1,
        "Trunk_roll_stable": 1,
        "Periodic_leg_motion": 1,
    }
    k = LOCOMOTION.predicate("Support_count_at_least")
    assert k is not None and isinstance(k.arguments[0], IntegerArgument)
    assert (k.arguments[0].minimum, k.arguments[0].maximum) == (1, 4)
    contact = LOCOMOTION.predicate("Contact")
    assert contact is not None and isinstance(contact.arguments[0], RoleArgument)
    assert contact.arguments[0].roles == LEGS
    assert set(LOCOMOTION.relation_names) >= {
        "alternates_with",
        "approximately_synchronous_with",
        "phase_shifted_from",
    }


def test_default_groundable_leaves_out_only_periodic_leg_motion() -> None:
    assert MANIPULATION.default_groundable == frozenset(MANIPULATION.predicate_names)
    assert set(LOCOMOTION.predicate_names) - LOCOMOTION.default_groundable == {"Periodic_leg_motion"}
    assert {p.name for p in LOCOMOTION.extension_predicates} <= LOCOMOTION.default_groundable


@pytest.mark.parametrize(
    ("ontology", "name", "args"),
    [
        (MANIPULATION, "Near", ("effector", "object")),
        (MANIPULATION, "Near", ("object", "receptacle")),
        (MANIPULATION, "Engaged", ("effector", "handle")),
        (MANIPULATION, "On_support", ("object", "support")),
        (MANIPULATION, "Open", ("articulated_part",)),
        (MANIPULATION, "Static", ("goal",)),
        (LOCOMOTION, "Touchdown", ("hind_right",)),
        (LOCOMOTION, "Support_count_at_least", ("2",)),
        (LOCOMOTION, "Support_count_at_least", (4,)),
        (LOCOMOTION, "Trunk_roll_stable", ("trunk",)),
    ],
)
def test_well_typed_atoms_pass(ontology: Ontology, name: str, args: tuple[object, ...]) -> None:
    assert ontology.check_atom(name, args) == []


@pytest.mark.parametrize(
    ("ontology", "name", "args", "rule", "token"),
    [
        (MANIPULATION, "Grab", ("object",), "unknown_predicate", "Grab"),
        (MANIPULATION, "near", ("effector", "object"), "unknown_predicate", "near"),
        (MANIPULATION, "Near", ("effector",), "arity", "Near(effector)"),
        (MANIPULATION, "Grasped", (), "arity", "Grasped"),
        (MANIPULATION, "Near", ("object", "object"), "argument_role", "Near(object,object)"),
        (MANIPULATION, "Grasped", ("effector",), "argument_role", "effector"),
        (MANIPULATION, "Engaged", ("object", "handle"), "argument_role", "object"),
        (MANIPULATION, "In_receptacle", ("object", "support"), "argument_role", "support"),
        (MANIPULATION, "Static", ("3",), "argument_type", "3"),
        (LOCOMOTION, "Contact", ("left_paw",), "argument_role", "left_paw"),
        (LOCOMOTION, "Contact", ("2",), "argument_type", "2"),
        (LOCOMOTION, "Support_count_at_least", ("two",), "argument_type", "two"),
        (LOCOMOTION, "Support_count_at_least", ("5",), "argument_type", "5"),
        (LOCOMOTION, "Support_count_at_least", ("0",), "argument_type", "0"),
        (LOCOMOTION, "Torque_within_limit", ("1",), "unknown_predicate", "Torque_within_limit"),
    ],
)
def test_ill_typed_atoms_name_rule_and_token(
    ontology: Ontology, name: str, args: tuple[object, ...], rule: str, token: str
) -> None:
    problems = ontology.check_atom(name, args)
    assert [(p.rule, p.token) for p in problems] == [(rule, token)]


def test_every_wrong_argument_is_reported() -> None:
    problems = MANIPULATION.check_atom("Engaged", ("object", "effector"))
    assert [(p.rule, p.token) for p in problems] == [
        ("argument_role", "object"),
        ("argument_role", "effector"),
    ]


def test_unknown_predicate_hints() -> None:
    (lowercase,) = LOCOMOTION.check_atom("support_count_at_least", ("2",))
    assert "did you mean Support_count_at_least" in lowercase.detail
    (extension,) = LOCOMOTION.check_atom("Yaw_rate_tracked", ("trunk",))
    assert "implementation-supplied" in extension.detail
    assert LOCOMOTION.check_atom("Torque_within_limit", ("12",), extension=True) == []
    (joint,) = LOCOMOTION.check_atom("Torque_within_limit", ("13",), extension=True)
    assert joint.rule == "argument_type"


def test_unknown_domain_is_named() -> None:
    with pytest.raises(ValueError, match="'kitchen'"):
        ontology_for("kitchen")
    with pytest.raises(ValueError, match="'Manipulation'"):
        as_domain("Manipulation")


@pytest.mark.parametrize("domain", ["manipulation", "locomotion"])
def test_each_form_text_parses_to_its_own_pattern(domain: str) -> None:
    forms = FORMS[as_domain(domain)]
    for form in forms:
        tree = v2s.parse(form.text).tree()
        assert matches(form.pattern, tree), form.name
        assert matching_form(as_domain(domain), tree) == form
    assert len({form.pattern for form in forms}) == len(forms)


def test_forms_distinguish_shapes() -> None:
    sequence = v2s.parse("F_[0,H](a AND F_[0,h](b AND F_[0,g](c)))").tree()
    assert matching_form("manipulation", sequence) is not None
    assert matching_form("locomotion", sequence) is None
    swapped = v2s.parse("F_[0,H](F_[0,h](b) AND a)").tree()
    form = matching_form("manipulation", swapped)
    assert form is not None and form.name == "two-event ordered sequence"
    assert matching_form("manipulation", v2s.parse("G_[0,H](G_[0,h](a))").tree()) is None
    assert matching_form("locomotion", v2s.parse("G_[0,H](F_[0,h](a AND b AND c))").tree()) is None
    assert matching_form("manipulation", v2s.parse("F_[0,H](a -> b)").tree()) is None
    conj = v2s.parse("G_[0,H](a) AND (F_[0,H](b) AND c)").tree()
    assert [node[0] for node in conjuncts(conj)] == ["G", "F", "pred"]


def test_default_groundable_matches_the_grounding_registry() -> None:
    for ontology in (MANIPULATION, LOCOMOTION):
        assert groundable_predicates(ontology.domain) == ontology.default_groundable
