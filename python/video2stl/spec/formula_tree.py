"""Reading the kernel's ``Formula.tree()`` tuples: traversal, text rendering, symbolic span.

Tree layout (the kernel's contract): ``("pred", name, (arg, ...))``, ``("not", c)``,
``("and", (c1, c2, ...))``, ``("or", (c1, ...))``, ``("implies", l, r)``, ``("F", lo, hi, c)``,
``("G", lo, hi, c)``, with ``lo``/``hi`` an ``int`` for a numeric literal and a ``str`` for a
symbolic bound. The rendered text uses the paper's textual grammar (Appendix Stage-2 prompts):
``F_[0,H](...)``, ``AND``, ``OR``, ``NOT``, ``->``, with the kernel's precedence
(NOT/F/G > AND > OR > ->).

Every walk here keeps its own stack instead of recursing, so a tree of any depth is safe; the
kernel's trees nest at most 256 operators (``video2stl.parse`` refuses deeper text).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TypeVar

from video2stl.spec.ontology import atom_text

Tree = tuple[object, ...]
_Value = TypeVar("_Value")


def child(node: Tree, index: int) -> Tree:
    """The sub-tree at position ``index`` of ``node``."""
    value = node[index]
    if not isinstance(value, tuple):
        raise TypeError(f"formula tree node {node[0]!r} has no sub-tree at position {index}")
    return value


def children(node: Tree) -> tuple[Tree, ...]:
    """The direct sub-formulas of ``node``, left to right."""
    kind = node[0]
    if kind == "pred":
        return ()
    if kind == "not":
        return (child(node, 1),)
    if kind in ("and", "or"):
        operands = node[1]
        if not isinstance(operands, tuple):
            raise TypeError(f"formula tree node {kind!r} has no operand tuple")
        return tuple(o for o in operands if isinstance(o, tuple))
    if kind == "implies":
        return (child(node, 1), child(node, 2))
    if kind in ("F", "G"):
        return (child(node, 3),)
    raise ValueError(f"unknown formula tree node {kind!r}")


def preorder(node: Tree) -> Iterator[Tree]:
    """Every node of the tree, parents first, children left to right (textual order)."""
    todo = [node]
    while todo:
        current = todo.pop()
        yield current
        todo.extend(reversed(children(current)))


def fold(node: Tree, combine: Callable[[Tree, list[_Value]], _Value]) -> _Value:
    """``combine(n, [value of each child of n])`` computed bottom-up for every node ``n``; the
    value of ``node`` itself."""
    values: list[_Value] = []
    todo: list[tuple[Tree, bool]] = [(node, False)]
    while todo:
        current, children_done = todo.pop()
        subs = children(current)
        if not children_done:
            todo.append((current, True))
            todo.extend((sub, False) for sub in reversed(subs))
            continue
        first = len(values) - len(subs)
        operands = values[first:]
        del values[first:]
        values.append(combine(current, operands))
    return values[0]


def atom_args(node: Tree) -> tuple[object, ...]:
    """The argument tuple of a ``("pred", name, args)`` node."""
    args = node[2]
    if not isinstance(args, tuple):
        raise TypeError(f"predicate node {node[1]!r} has no argument tuple")
    return args


def render(node: Tree) -> str:
    """The formula text of a tree, parenthesised so that it parses back to the same tree."""
    return fold(node, _render_node)


def _render_node(node: Tree, texts: list[str]) -> str:
    kind, subs = node[0], children(node)

    def wrap(index: int, needs_parentheses: tuple[str, ...]) -> str:
        return f"({texts[index]})" if subs[index][0] in needs_parentheses else texts[index]

    if kind == "pred":
        return atom_text(str(node[1]), atom_args(node))
    if kind == "not":
        return f"NOT {wrap(0, ('and', 'or', 'implies'))}"
    if kind == "and":
        return " AND ".join(wrap(i, ("and", "or", "implies")) for i in range(len(subs)))
    if kind == "or":
        return " OR ".join(wrap(i, ("or", "implies")) for i in range(len(subs)))
    if kind == "implies":
        return f"{wrap(0, ('implies',))} -> {texts[1]}"
    return f"{kind}_[{node[1]},{node[2]}]({texts[0]})"


@dataclass(frozen=True)
class SymbolicSpan:
    """``span(f)`` as a maximum over sums of bounds (span(F_[a,b] g) = b + span(g)).

    Each alternative is ``(constant, ((symbol, multiplicity), ...))``; alternatives dominated by
    another one are dropped, so a purely nested formula has exactly one.
    """

    alternatives: tuple[tuple[int, tuple[tuple[str, int], ...]], ...]

    def __str__(self) -> str:
        terms = [_sum_text(constant, symbols) for constant, symbols in self.alternatives]
        return terms[0] if len(terms) == 1 else f"max({', '.join(terms)})"


def _sum_text(constant: int, symbols: tuple[tuple[str, int], ...]) -> str:
    parts = [name if count == 1 else f"{count}*{name}" for name, count in symbols]
    if constant or not parts:
        parts.append(str(constant))
    return " + ".join(parts)


def symbolic_span(node: Tree) -> SymbolicSpan:
    """The number of future steps ``node`` needs, with symbolic bounds kept as names."""
    alternatives: set[_Alternative] = fold(node, _span_node)
    return SymbolicSpan(tuple(sorted(alternatives)))


_Alternative = tuple[int, tuple[tuple[str, int], ...]]


def _span_node(node: Tree, operands: list[set[_Alternative]]) -> set[_Alternative]:
    kind = node[0]
    if kind == "pred":
        return {(0, ())}
    if kind in ("F", "G"):
        return {_add_bound(alt, node[2]) for alt in operands[0]}
    return _undominated(set().union(*operands))


def _add_bound(alternative: _Alternative, bound: object) -> _Alternative:
    constant, symbols = alternative
    if isinstance(bound, int):
        return constant + bound, symbols
    counts = dict(symbols)
    counts[str(bound)] = counts.get(str(bound), 0) + 1
    return constant, tuple(sorted(counts.items()))


def _dominates(a: _Alternative, b: _Alternative) -> bool:
    counts_a = dict(a[1])
    return a[0] >= b[0] and all(counts_a.get(name, 0) >= n for name, n in b[1])


def _undominated(alternatives: set[_Alternative]) -> set[_Alternative]:
    return {
        alt
        for alt in alternatives
        if not any(other != alt and _dominates(other, alt) for other in alternatives)
    }
