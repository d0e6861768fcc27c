"""The strict Stage-2 bank validator (paper Sec. 4.2 and the Appendix Stage-2 prompts).

Each candidate formula is parsed with the kernel's :func:`video2stl.parse` and its tree is
checked against these rules; every violation names the candidate, the rule and the token:

``syntax``
    the text does not parse (position and token from :class:`video2stl.ParseError`);
``empty``
    the formula text is blank;
``disjunction`` / ``negation``
    ``OR`` or ``NOT`` anywhere (implication ``->`` is allowed, inside the response form);
``numeric_bound`` / ``lower_bound``
    an upper bound that is a number, a nonzero numeric lower bound, or a symbolic lower bound:
    the grammar's operators are ``F_[0,h]`` and ``G_[0,h]`` with ``h`` symbolic;
``grammar_form``
    a top-level conjunct whose shape is none of the domain's forms (:mod:`.grammar`);
``unknown_predicate`` / ``arity`` / ``argument_type`` / ``argument_role``
    an atom outside the domain ontology or with wrongly typed arguments (:mod:`.ontology`);
``unsupported``
    with a trace: an atom the trace does not support (:func:`.trace_checks.supported_atoms`);
``ungrounded``
    with a ``groundable`` set: a predicate the grounding layer gives no margin for
    (the paper rejects GPT-5.6's phi11, ``Periodic_leg_motion``, for this reason);
``reference``
    with a trace: a supporting or excluded id that the trace does not have (or an excluded id
    that is not an incidental event);
``predicates_used`` / ``symbolic_parameters``
    the candidate's declared atoms or symbols differ from those of its formula.

Candidates of origin ``implementation_supplied`` may use the ontology's extension vocabulary
and are exempt from the grammar forms and from trace support; every other rule applies.
A rejected candidate stays in the report with its reasons (the paper reports its rejected
phi11 candidates).
"""

from __future__ import annotations

import re
from collections.abc import Collection
from dataclasses import dataclass, field
from typing import Literal

import video2stl as v2s
from video2stl.spec.bank_models import Bank, Candidate, LocomotionCandidate, bank_domain
from video2stl.spec.formula_tree import Tree, atom_args, preorder, render
from video2stl.spec.grammar import FORMS, conjuncts, matching_form
from video2stl.spec.ontology import Domain, Ontology, atom_text, ontology_for
from video2stl.spec.trace_checks import (
    AtomSyntaxError,
    parse_atom,
    supported_atoms,
    trace_domain,
)
from video2stl.spec.trace_models import LocomotionTrace, Trace

Rule = Literal[
    "syntax",
    "empty",
    "disjunction",
    "negation",
    "numeric_bound",
    "lower_bound",
    "grammar_form",
    "unknown_predicate",
    "arity",
    "argument_type",
    "argument_role",
    "unsupported",
    "ungrounded",
    "reference",
    "predicates_used",
    "symbolic_parameters",
]
Status = Literal["ok", "rejected"]


@dataclass(frozen=True)
class Violation:
    """One broken rule: which rule, the offending token, and a sentence saying what is wrong
    (the verdict it belongs to names the candidate)."""

    rule: Rule
    token: str
    message: str


@dataclass(frozen=True)
class CandidateVerdict:
    """The validator's verdict on one candidate; ``formula`` is ``None`` when it did not parse."""

    candidate_id: str
    formula_text: str
    origin: str
    violations: tuple[Violation, ...]
    formula: v2s.Formula | None = field(default=None, compare=False)

    @property
    def status(self) -> Status:
        return "rejected" if self.violations else "ok"

    @property
    def reason(self) -> str | None:
        """All violation messages joined by ``"; "``, or ``None`` for an accepted candidate."""
        if not self.violations:
            return None
        return "; ".join(v.message for v in self.violations)

    @property
    def rules(self) -> tuple[Rule, ...]:
        return tuple(v.rule for v in self.violations)


@dataclass(frozen=True)
class ValidationReport:
    """Verdicts for every candidate of a bank, in bank order."""

    domain: Domain
    ontology_version: str
    verdicts: tuple[CandidateVerdict, ...]

    @property
    def accepted(self) -> tuple[CandidateVerdict, ...]:
        return tuple(v for v in self.verdicts if v.status == "ok")

    @property
    def rejected(self) -> tuple[CandidateVerdict, ...]:
        return tuple(v for v in self.verdicts if v.status == "rejected")

    def verdict(self, candidate_id: str) -> CandidateVerdict:
        for verdict in self.verdicts:
            if verdict.candidate_id == candidate_id:
                return verdict
        raise KeyError(f"no candidate {candidate_id!r} in this report")

    def to_json(self) -> list[dict[str, str | None]]:
        """``[{"candidate_id", "status", "reason"}]``, the ``validate --json`` output."""
        return [
            {"candidate_id": v.candidate_id, "status": v.status, "reason": v.reason}
            for v in self.verdicts
        ]


_IDENTIFIER_EDGE = r"(?<![A-Za-z0-9_])"
_IDENTIFIER_END = r"(?![A-Za-z0-9_])"
_TEMPORAL = re.compile(_IDENTIFIER_EDGE + r"[FG]_?\s*\[")
_KEYWORDS = {
    "OR": re.compile(_IDENTIFIER_EDGE + "OR" + _IDENTIFIER_END + "|\u2228"),
    "NOT": re.compile(_IDENTIFIER_EDGE + "NOT" + _IDENTIFIER_END + "|\u00ac"),
}


def _keyword_position(text: str, keyword: str) -> int:
    """Position of the first ``OR``/``NOT`` (or its symbol spelling) in ``text``."""
    match = _KEYWORDS[keyword].search(text)
    return match.start() if match else -1


class _Checker:
    def __init__(
        self,
        candidate_id: str,
        text: str,
        ontology: Ontology,
        implementation: bool,
        supported: frozenset[str] | None,
        groundable: Collection[str] | None,
    ) -> None:
        self.candidate_id = candidate_id
        self.text = text
        self.ontology = ontology
        self.implementation = implementation
        self.supported = supported
        self.groundable = groundable
        self.violations: list[Violation] = []

    def add(self, rule: Rule, token: str, detail: str) -> None:
        self.violations.append(
            Violation(rule, token, f"{rule}: {detail} (token {token!r})")
        )

    def check(self) -> v2s.Formula | None:
        if not self.text.strip():
            self.add("empty", "", "the formula is empty")
            return None
        try:
            formula = v2s.parse(self.text)
        except v2s.ParseError as error:
            self.add("syntax", str(error.token), str(error))
            return None
        except ValueError as error:
            self.add("syntax", self.text, f"the formula is not well formed: {error}")
            return None
        tree = formula.tree()
        nodes = list(preorder(tree))
        operator_ok = self._operators(nodes)
        self._bounds(nodes)
        self._atoms(nodes)
        if operator_ok and not self.implementation:
            self._forms(tree)
        return formula

    def _operators(self, nodes: list[Tree]) -> bool:
        kinds = {node[0] for node in nodes}
        if "or" in kinds:
            position = _keyword_position(self.text, "OR")
            self.add("disjunction", "OR", f"OR at position {position} is not in the allowed grammar")
        if "not" in kinds:
            position = _keyword_position(self.text, "NOT")
            self.add(
                "negation",
                "NOT",
                f"NOT at position {position} is not in the allowed grammar "
                "(negation appears only through ->)",
            )
        return not kinds & {"or", "not"}

    def _bounds(self, nodes: list[Tree]) -> None:
        positions = [m.start() for m in _TEMPORAL.finditer(self.text)]
        temporal = [node for node in nodes if node[0] in ("F", "G")]
        for index, node in enumerate(temporal):
            lo, hi = node[1], node[2]
            where = f"{node[0]}_[{lo},{hi}]"
            if index < len(positions):
                where += f" at position {positions[index]}"
            if isinstance(lo, int) and lo != 0:
                self.add("numeric_bound", str(lo), f"lower bound {lo} of {where} must be 0")
            elif isinstance(lo, str):
                self.add(
                    "lower_bound", lo, f"lower bound {lo} of {where} must be 0 (the grammar is F_[0,h])"
                )
            if isinstance(hi, int):
                self.add(
                    "numeric_bound",
                    str(hi),
                    f"upper bound {hi} of {where} must be a symbolic parameter, not a number",
                )

    def _atoms(self, nodes: list[Tree]) -> None:
        seen: set[str] = set()
        ungrounded: set[str] = set()
        for node in nodes:
            if node[0] != "pred":
                continue
            name, args = str(node[1]), atom_args(node)
            text = atom_text(name, args)
            if text in seen:
                continue
            seen.add(text)
            problems = self.ontology.check_atom(name, args, extension=self.implementation)
            for problem in problems:
                self.add(problem.rule, problem.token, problem.detail)
            if problems:
                continue
            if self.supported is not None and not self.implementation and text not in self.supported:
                self.add("unsupported", text, f"{text} is not supported by the source trace")
            grounded = self.groundable is None or name in self.groundable
            if not grounded and name not in ungrounded:
                ungrounded.add(name)
                self.add(
                    "ungrounded", name, f"{name} has no grounded margin in the reward implementation"
                )

    def _forms(self, tree: Tree) -> None:
        domain = self.ontology.domain
        allowed = ", ".join(form.text for form in FORMS[domain])
        for conjunct in conjuncts(tree):
            if matching_form(domain, conjunct) is None:
                text = render(conjunct)
                self.add(
                    "grammar_form",
                    text,
                    f"conjunct {text} has none of the allowed {domain} forms ({allowed})",
                )


def check_formula(
    text: str,
    ontology: Ontology,
    *,
    candidate_id: str,
    origin: str = "vlm",
    supported: frozenset[str] | None = None,
    groundable: Collection[str] | None = None,
) -> CandidateVerdict:
    """Check one formula text against every formula rule of the module docstring.

    ``supported`` (canonical atom texts) enables the ``unsupported`` rule, ``groundable``
    (predicate names) the ``ungrounded`` rule; ``None`` skips the rule.
    """
    checker = _Checker(
        candidate_id, text, ontology, origin == "implementation_supplied", supported, groundable
    )
    formula = checker.check()
    return CandidateVerdict(candidate_id, text, origin, tuple(checker.violations), formula)


def _declared(checker: _Checker, candidate: Candidate, formula: v2s.Formula) -> None:
    actual_atoms = {atom_text(str(n[1]), atom_args(n)) for n in preorder(formula.tree()) if n[0] == "pred"}
    declared_atoms: set[str] = set()
    for text in candidate.predicates_used:
        try:
            declared_atoms.add(parse_atom(text).text)
        except AtomSyntaxError as error:
            checker.add("predicates_used", text, str(error))
    for atom in sorted(actual_atoms - declared_atoms):
        checker.add("predicates_used", atom, f"the formula uses {atom} but predicates_used omits it")
    for atom in sorted(declared_atoms - actual_atoms):
        checker.add("predicates_used", atom, f"predicates_used lists {atom}, which the formula does not use")
    actual_symbols = set(formula.symbols)
    declared_symbols = set(candidate.symbolic_parameters)
    for symbol in sorted(actual_symbols - declared_symbols):
        checker.add(
            "symbolic_parameters", symbol, f"the formula uses {symbol} but symbolic_parameters omits it"
        )
    for symbol in sorted(declared_symbols - actual_symbols):
        checker.add(
            "symbolic_parameters",
            symbol,
            f"symbolic_parameters lists {symbol}, which the formula does not use",
        )


def _references(checker: _Checker, candidate: Candidate, trace: Trace) -> None:
    events = {e.event_id: e.event_class for e in trace.observed_events}
    for identifier in candidate.supporting_event_ids:
        if identifier not in events:
            checker.add("reference", identifier, f"supporting event {identifier} is not in the trace")
    for identifier in candidate.excluded_incidental_event_ids:
        if identifier not in events:
            checker.add("reference", identifier, f"excluded event {identifier} is not in the trace")
        elif events[identifier] != "incidental":
            checker.add(
                "reference",
                identifier,
                f"excluded event {identifier} is {events[identifier]}, not incidental",
            )
    if isinstance(candidate, LocomotionCandidate) and isinstance(trace, LocomotionTrace):
        relations = trace.relation_ids()
        for identifier in candidate.supporting_relation_ids:
            if identifier not in relations:
                checker.add(
                    "reference", identifier, f"supporting relation {identifier} is not in the trace"
                )


def validate_bank(
    bank: Bank,
    *,
    trace: Trace | None = None,
    groundable: Collection[str] | None = None,
) -> ValidationReport:
    """Validate every candidate of ``bank``; a trace enables the support and reference rules.

    ``groundable`` is the set of predicate names the grounding layer provides margins for
    (for the project's grounding layer, :attr:`Ontology.default_groundable`); ``None`` skips
    the ``ungrounded`` rule. A trace of the other domain is a ``ValueError``.
    """
    domain = bank_domain(bank)
    ontology = ontology_for(domain)
    supported: frozenset[str] | None = None
    if trace is not None:
        if trace_domain(trace) != domain:
            raise ValueError(f"a {trace_domain(trace)} trace cannot support a {domain} bank")
        supported = supported_atoms(trace)
    verdicts = []
    for candidate in bank.candidate_specifications:
        checker = _Checker(
            candidate.candidate_id,
            candidate.formula,
            ontology,
            candidate.origin == "implementation_supplied",
            supported,
            groundable,
        )
        formula = checker.check()
        if formula is not None:
            _declared(checker, candidate, formula)
        if trace is not None:
            _references(checker, candidate, trace)
        verdicts.append(
            CandidateVerdict(
                candidate.candidate_id,
                candidate.formula,
                candidate.origin,
                tuple(checker.violations),
                formula,
            )
        )
    return ValidationReport(domain, ontology.version, tuple(verdicts))
