"""Ontology checks of a Stage-1 trace and the atoms it supports (paper Sec. 4.1–4.2).

Every predicate string of a trace must be one atom of the domain ontology, with typed arguments
(:meth:`Ontology.check_atom`). The atoms a trace *supports* — the only ones a Stage-2 candidate
may use (Sec. 4.2: "using only predicates supported by the trace") — are:

* the atoms of observed events whose class is not ``incidental``;
* the atoms of repeated states (locomotion) and persistent properties;
* for each locomotion inter-leg relation, the atom of its ``event_basis`` for both legs
  (``event_basis: touchdown`` between ``front_left`` and ``hind_right`` supports
  ``Touchdown(front_left)`` and ``Touchdown(hind_right)``).

An atom that only incidental events mention is not supported.
"""

from __future__ import annotations

from dataclasses import dataclass

import video2stl as v2s
from video2stl.errors import Video2STLError
from video2stl.spec.formula_tree import atom_args
from video2stl.spec.ontology import Domain, Ontology, atom_text, ontology_for
from video2stl.spec.trace_models import LocomotionTrace, ManipulationTrace, Trace


@dataclass(frozen=True)
class Atom:
    """A parsed atom: its predicate name and arguments."""

    name: str
    args: tuple[object, ...]

    @property
    def text(self) -> str:
        return atom_text(self.name, self.args)


class AtomSyntaxError(Video2STLError, ValueError):
    """A string that should hold exactly one atom does not."""


def parse_atom(text: str) -> Atom:
    """The single atom written in ``text``; :class:`AtomSyntaxError` says why when it is not one."""
    try:
        tree = v2s.parse(text).tree()
    except v2s.ParseError as error:
        raise AtomSyntaxError(
            f"{text!r} is not an atom: parse error at position {error.position} "
            f"(token {error.token!r})"
        ) from error
    if tree[0] != "pred":
        raise AtomSyntaxError(f"{text!r} is a formula, not a single atom Name(arg,...)")
    return Atom(str(tree[1]), atom_args(tree))


def trace_domain(trace: Trace) -> Domain:
    return "manipulation" if isinstance(trace, ManipulationTrace) else "locomotion"


def _atom_fields(trace: Trace) -> list[tuple[str, str, bool]]:
    """``(field path, atom string, counts as support)`` for every atom string of the trace."""
    if isinstance(trace, ManipulationTrace):
        fields = [
            (f"observed_events[{i}].state_or_event", e.state_or_event, e.event_class != "incidental")
            for i, e in enumerate(trace.observed_events)
        ]
        fields += [
            (f"persistent_properties[{i}].state_or_event", p.state_or_event, True)
            for i, p in enumerate(trace.persistent_properties)
        ]
        return fields
    fields = [
        (f"observed_events[{i}].predicate", e.predicate, e.event_class != "incidental")
        for i, e in enumerate(trace.observed_events)
    ]
    fields += [
        (f"repeated_states[{i}].predicate", s.predicate, True)
        for i, s in enumerate(trace.repeated_states)
    ]
    fields += [
        (f"persistent_properties[{i}].predicate", p.predicate, True)
        for i, p in enumerate(trace.persistent_properties)
    ]
    return fields


def check_trace(trace: Trace) -> list[str]:
    """Every problem of the trace's atoms against its ontology, each naming the field and atom."""
    ontology = ontology_for(trace_domain(trace))
    problems = []
    for path, text, _ in _atom_fields(trace):
        try:
            atom = parse_atom(text)
        except AtomSyntaxError as error:
            problems.append(f"{path}: {error}")
            continue
        for problem in ontology.check_atom(atom.name, atom.args):
            problems.append(f"{path}: {problem.rule}: {problem.detail} (token {problem.token!r})")
    return problems


def supported_atoms(trace: Trace) -> frozenset[str]:
    """Canonical texts of the atoms the trace supports (see the module docstring).

    Raises ``ValueError`` listing the problems when the trace does not fit its ontology.
    """
    problems = check_trace(trace)
    if problems:
        raise ValueError("the trace does not fit its ontology:\n  " + "\n  ".join(problems))
    atoms = {parse_atom(text).text for _, text, counts in _atom_fields(trace) if counts}
    if isinstance(trace, LocomotionTrace):
        ontology: Ontology = ontology_for("locomotion")
        for relation in trace.inter_leg_relations:
            name = relation.event_basis.capitalize()
            assert ontology.predicate(name) is not None
            atoms.add(atom_text(name, (relation.leg_1,)))
            atoms.add(atom_text(name, (relation.leg_2,)))
    return frozenset(atoms)
