"""Property tests: random valid banks of the strict grammar render, parse back equal, validate."""

from __future__ import annotations

import json
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import video2stl as v2s
from video2stl.spec.bank_models import Candidate
from video2stl.spec.formula_tree import Tree, atom_args, preorder, render
from video2stl.spec.grammar import FORMS, Pattern
from video2stl.spec.loading import bank_from_data
from video2stl.spec.ontology import (
    DOMAINS,
    Domain,
    IntegerArgument,
    Ontology,
    RoleArgument,
    atom_text,
    ontology_for,
)
from video2stl.spec.validator import check_formula, validate_bank

KEYWORDS = {"AND", "OR", "NOT"}
SYMBOLS = st.sampled_from(["H", "h", "H_task", "h_goal", "h_c", "W"]) | st.from_regex(
    r"[A-Za-z][A-Za-z0-9_]{0,7}", fullmatch=True
).filter(lambda name: name not in KEYWORDS)


@st.composite
def atoms(draw: st.DrawFn, ontology: Ontology) -> Tree:
    spec = draw(st.sampled_from(ontology.predicates))
    if spec.distinct:
        roles = {a.roles for a in spec.arguments if isinstance(a, RoleArgument)}
        assert len(roles) == 1, "distinct arguments are drawn from one shared role set"
        (shared,) = roles
        distinct = st.lists(st.sampled_from(shared), min_size=spec.arity, max_size=spec.arity, unique=True)
        return ("pred", spec.name, tuple(draw(distinct)))
    args: list[object] = []
    for argument in spec.arguments:
        if isinstance(argument, IntegerArgument):
            args.append(str(draw(st.integers(argument.minimum, argument.maximum))))
        else:
            args.append(draw(st.sampled_from(argument.roles)))
    return ("pred", spec.name, tuple(args))


@st.composite
def instances(draw: st.DrawFn, pattern: Pattern, ontology: Ontology) -> Tree:
    kind = pattern[0]
    if kind == "atom":
        return draw(atoms(ontology))
    if kind in ("F", "G"):
        inner = pattern[1]
        assert isinstance(inner, tuple)
        return (kind, 0, draw(SYMBOLS), draw(instances(inner, ontology)))
    first, second = pattern[1], pattern[2]
    assert isinstance(first, tuple) and isinstance(second, tuple)
    left, right = draw(instances(first, ontology)), draw(instances(second, ontology))
    if kind == "implies":
        return ("implies", left, right)
    if draw(st.booleans()):
        left, right = right, left
    return ("and", (left, right))


@st.composite
def formulas(draw: st.DrawFn, domain: Domain) -> Tree:
    ontology = ontology_for(domain)
    forms = draw(st.lists(st.sampled_from(FORMS[domain]), min_size=1, max_size=3))
    parts = [draw(instances(form.pattern, ontology)) for form in forms]
    return parts[0] if len(parts) == 1 else ("and", tuple(parts))


def _atoms_of(tree: Tree) -> list[str]:
    seen: list[str] = []
    for node in preorder(tree):
        if node[0] == "pred":
            text = atom_text(str(node[1]), atom_args(node))
            if text not in seen:
                seen.append(text)
    return seen


def _symbols_of(tree: Tree) -> list[str]:
    return list(dict.fromkeys(str(n[2]) for n in preorder(tree) if n[0] in ("F", "G")))


def _candidate(domain: Domain, index: int, tree: Tree) -> dict[str, Any]:
    common = {
        "candidate_id": f"phi{index}",
        "formula": render(tree),
        "predicates_used": _atoms_of(tree),
        "supporting_event_ids": [],
        "excluded_incidental_event_ids": [],
        "symbolic_parameters": _symbols_of(tree),
        "rationale": "generated",
    }
    if domain == "manipulation":
        return {
            **common,
            "description": "generated",
            "ordered_events": [],
            "persistent_requirements": [],
            "semantic_complexity": "low",
        }
    return {**common, "supporting_relation_ids": [], "semantic_complexity": 1}


@st.composite
def banks(draw: st.DrawFn) -> tuple[Domain, list[Tree], dict[str, Any]]:
    domain = draw(st.sampled_from(DOMAINS))
    trees = draw(st.lists(formulas(domain), min_size=1, max_size=4))
    document: dict[str, Any] = {
        "candidate_specifications": [_candidate(domain, i + 1, t) for i, t in enumerate(trees)],
        "stage1_ambiguities_affecting_specification": [],
    }
    if domain == "manipulation":
        document |= {"ontology_sufficiency": "sufficient", "ontology_note": "generated"}
    return domain, trees, document


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(banks())
def test_random_valid_banks_round_trip_and_validate(case: tuple[Domain, list[Tree], dict[str, Any]]) -> None:
    domain, trees, document = case
    bank = bank_from_data(json.loads(json.dumps(document)), "generated bank")
    assert bank_from_data(bank.model_dump(mode="json"), "dumped bank", domain) == bank
    candidates: list[Candidate] = list(bank.candidate_specifications)
    for tree, candidate in zip(trees, candidates, strict=True):
        formula = v2s.parse(candidate.formula)
        assert formula.tree() == tree
        assert v2s.parse(str(formula)) == formula
        assert v2s.parse(render(formula.tree())) == formula
    report = validate_bank(bank, groundable=ontology_for(domain).predicate_names)
    assert [v.status for v in report.verdicts] == ["ok"] * len(trees), [v.reason for v in report.rejected]


@settings(max_examples=60, deadline=None)
@given(st.sampled_from(DOMAINS).flatmap(lambda d: st.tuples(st.just(d), formulas(d))), st.data())
def test_a_numeric_upper_bound_is_always_named(case: tuple[Domain, Tree], data: st.DataObject) -> None:
    domain, tree = case
    temporal = [i for i, node in enumerate(preorder(tree)) if node[0] in ("F", "G")]
    if not temporal:
        return
    target = data.draw(st.sampled_from(temporal))
    number = data.draw(st.integers(1, 500))
    counter = iter(range(10**6))

    def replace(node: Tree) -> Tree:
        position = next(counter)
        kind = node[0]
        if kind in ("F", "G"):
            child = node[3]
            assert isinstance(child, tuple)
            hi = number if position == target else node[2]
            return (kind, node[1], hi, replace(child))
        if kind == "and":
            operands = node[1]
            assert isinstance(operands, tuple)
            return ("and", tuple(replace(o) for o in operands))
        if kind == "implies":
            left, right = node[1], node[2]
            assert isinstance(left, tuple) and isinstance(right, tuple)
            return ("implies", replace(left), replace(right))
        return node

    verdict = check_formula(render(replace(tree)), ontology_for(domain), candidate_id="phi")
    assert [(v.rule, v.token) for v in verdict.violations] == [("numeric_bound", str(number))]
