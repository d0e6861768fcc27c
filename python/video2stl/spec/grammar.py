"""The strict Stage-2 PSTL grammar of each domain (paper Sec. 4.2 and the Appendix Stage-2 prompts).

A candidate formula is a conjunction of one or more *conjuncts*; each conjunct must have the
shape of one of the domain's allowed forms, in which ``mu`` is an atom and every temporal
operator is ``F_[0,h]`` / ``G_[0,h]`` with ``h`` a symbolic parameter (the bounds themselves are
checked by :mod:`video2stl.spec.validator`; the shapes here ignore them). The forms are stored
as small patterns over the kernel's ``Formula.tree()`` tuples:

``("atom",)`` an atom, ``("F", p)`` / ``("G", p)`` a temporal operator over ``p``,
``("and", p, q)`` a two-operand conjunction in either order, ``("implies", p, q)``.

Each form also carries its display text, which the prompts print; a test checks that the text
parses to a formula of its own pattern, so prompt and validator cannot drift apart.
"""

from __future__ import annotations

from dataclasses import dataclass

from video2stl.spec.ontology import Domain

Pattern = tuple[object, ...]
Tree = tuple[object, ...]

_ATOM: Pattern = ("atom",)


@dataclass(frozen=True)
class GrammarForm:
    """One allowed formula shape: a name, its pattern and the text shown to the VLM."""

    name: str
    pattern: Pattern
    text: str


MANIPULATION_FORMS: tuple[GrammarForm, ...] = (
    GrammarForm("atomic predicate", _ATOM, "mu"),
    GrammarForm("bounded eventuality", ("F", _ATOM), "F_[0,H](mu)"),
    GrammarForm("bounded persistence", ("G", _ATOM), "G_[0,H](mu)"),
    GrammarForm(
        "response requirement",
        ("G", ("implies", _ATOM, ("F", _ATOM))),
        "G_[0,H](mu_1 -> F_[0,h](mu_2))",
    ),
    GrammarForm(
        "two-event ordered sequence",
        ("F", ("and", _ATOM, ("F", _ATOM))),
        "F_[0,H](mu_1 AND F_[0,h1](mu_2))",
    ),
    GrammarForm(
        "three-event ordered sequence",
        ("F", ("and", _ATOM, ("F", ("and", _ATOM, ("F", _ATOM))))),
        "F_[0,H](mu_1 AND F_[0,h1](mu_2 AND F_[0,h2](mu_3)))",
    ),
    GrammarForm("terminal stability", ("F", ("G", _ATOM)), "F_[0,H](G_[0,h](mu))"),
)

LOCOMOTION_FORMS: tuple[GrammarForm, ...] = (
    GrammarForm("atomic predicate", _ATOM, "mu"),
    GrammarForm("bounded eventuality", ("F", _ATOM), "F_[0,H](mu)"),
    GrammarForm("bounded persistence", ("G", _ATOM), "G_[0,H](mu)"),
    GrammarForm("repeated-event requirement", ("G", ("F", _ATOM)), "G_[0,H](F_[0,h](mu))"),
    GrammarForm(
        "response requirement",
        ("G", ("implies", _ATOM, ("F", _ATOM))),
        "G_[0,H](mu_1 -> F_[0,h](mu_2))",
    ),
    GrammarForm(
        "repeated paired-event requirement",
        ("G", ("F", ("and", _ATOM, _ATOM))),
        "G_[0,H](F_[0,h](mu_1 AND mu_2))",
    ),
)

FORMS: dict[Domain, tuple[GrammarForm, ...]] = {
    "manipulation": MANIPULATION_FORMS,
    "locomotion": LOCOMOTION_FORMS,
}


def matches(pattern: Pattern, node: Tree) -> bool:
    """Whether the tree ``node`` has the shape ``pattern`` (temporal bounds are not looked at)."""
    kind = pattern[0]
    if kind == "atom":
        return node[0] == "pred"
    if kind in ("F", "G"):
        return node[0] == kind and matches(_pattern(pattern[1]), _tree(node[3]))
    if kind == "implies":
        return (
            node[0] == "implies"
            and matches(_pattern(pattern[1]), _tree(node[1]))
            and matches(_pattern(pattern[2]), _tree(node[2]))
        )
    if kind == "and":
        if node[0] != "and":
            return False
        children = node[1]
        if not isinstance(children, tuple) or len(children) != 2:
            return False
        first, second = _pattern(pattern[1]), _pattern(pattern[2])
        left, right = _tree(children[0]), _tree(children[1])
        return (matches(first, left) and matches(second, right)) or (
            matches(first, right) and matches(second, left)
        )
    raise ValueError(f"unknown pattern kind {kind!r} in grammar pattern {pattern!r}")


def conjuncts(node: Tree) -> list[Tree]:
    """The top-level conjuncts of a formula tree (nested top-level ANDs flattened), left to
    right."""
    out: list[Tree] = []
    todo = [node]
    while todo:
        current = todo.pop()
        if current[0] != "and":
            out.append(current)
            continue
        children = current[1]
        assert isinstance(children, tuple)
        todo.extend(_tree(child) for child in reversed(children))
    return out


def matching_form(domain: Domain, node: Tree) -> GrammarForm | None:
    """The first allowed form of ``domain`` whose pattern the conjunct ``node`` has, if any."""
    for form in FORMS[domain]:
        if matches(form.pattern, node):
            return form
    return None


def _pattern(value: object) -> Pattern:
    assert isinstance(value, tuple)
    return value


def _tree(value: object) -> Tree:
    assert isinstance(value, tuple)
    return value
