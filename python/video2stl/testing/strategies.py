"""Hypothesis strategies for formula trees, formula texts and margin traces.

Trees use the ``Formula.tree()`` layout documented in :mod:`video2stl.reference`; :func:`render`
writes a tree as text in the kernel's grammar (issue 2: atoms ``Name`` or ``Name(arg, ...)``,
``NOT``, n-ary ``AND``/``OR`` chains, right-associative ``->``, ``F_[a,b](...)``/``G_[a,b](...)``),
so that ``parse(render(tree)).tree() == tree``. Margin traces mix ties, signed zeros, large
magnitudes and, on request, infinities, which is where robustness implementations go wrong.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from video2stl.reference import Tree, atom_text

__all__ = [
    "DEFAULT_ATOMS",
    "FormulaCase",
    "atom_nodes",
    "backbone_trees",
    "formula_cases",
    "formula_trees",
    "margin_arrays",
    "margin_values",
    "predicates_of",
    "render",
]

DEFAULT_ATOMS: tuple[Tree, ...] = (
    ("pred", "a", ()),
    ("pred", "b", ()),
    ("pred", "c", ()),
    ("pred", "Near", ("effector", "object")),
    ("pred", "At_goal", ("object",)),
)
"""Atoms drawn by default: bare names and argument lists, as the paper's predicates look."""


def atom_nodes(atoms: Sequence[Tree] = DEFAULT_ATOMS) -> st.SearchStrategy[Tree]:
    """One ``("pred", name, args)`` node from ``atoms``."""
    return st.sampled_from(tuple(atoms))


def predicates_of(tree: Tree) -> list[str]:
    """Canonical atom texts of ``tree`` in first-appearance order, as ``Formula.predicates``."""
    found: list[str] = []

    def visit(node: Tree) -> None:
        kind = node[0]
        if kind == "pred":
            text = atom_text(node)
            if text not in found:
                found.append(text)
        elif kind in ("and", "or"):
            operands = node[1]
            assert isinstance(operands, tuple)
            for operand in operands:
                visit(_node(operand))
        elif kind == "not":
            visit(_node(node[1]))
        elif kind == "implies":
            visit(_node(node[1]))
            visit(_node(node[2]))
        else:
            visit(_node(node[3]))

    visit(tree)
    return found


def _node(value: object) -> Tree:
    if not isinstance(value, tuple):
        raise TypeError(f"expected a tree node, got {value!r}")
    return value


@st.composite
def _interval(draw: st.DrawFn, max_bound: int, allow_lower: bool) -> tuple[int, int]:
    lo = draw(st.integers(0, max_bound)) if allow_lower else 0
    hi = draw(st.integers(lo, max_bound))
    return lo, hi


def formula_trees(
    atoms: Sequence[Tree] = DEFAULT_ATOMS,
    max_leaves: int = 6,
    max_bound: int = 6,
    allow_lower: bool = True,
) -> st.SearchStrategy[Tree]:
    """Random formula trees over ``atoms`` with every operator of the grammar.

    Temporal bounds are integers in ``[0, max_bound]`` with ``lo <= hi`` (``lo = 0`` unless
    ``allow_lower``). AND/OR chains have two or three operands.
    """

    def extend(children: st.SearchStrategy[Tree]) -> st.SearchStrategy[Tree]:
        temporal = st.tuples(
            st.sampled_from(("F", "G")), _interval(max_bound, allow_lower), children
        ).map(lambda parts: (parts[0], parts[1][0], parts[1][1], parts[2]))
        chains = st.tuples(
            st.sampled_from(("and", "or")), st.lists(children, min_size=2, max_size=3)
        ).map(lambda parts: (parts[0], tuple(parts[1])))
        return st.one_of(
            temporal,
            chains,
            children.map(lambda child: ("not", child)),
            st.tuples(children, children).map(lambda pair: ("implies", pair[0], pair[1])),
        )

    return st.recursive(atom_nodes(atoms), extend, max_leaves=max_leaves)


BoundNames = tuple[str | None, str | None]
"""Names to print instead of a temporal node's ``lo`` and ``hi`` (``None`` keeps the number)."""


def render(tree: Tree, bound_names: Sequence[BoundNames] = ()) -> str:
    """Text of ``tree`` in the kernel's grammar; binary operands are parenthesised.

    ``bound_names[i]`` renames the bounds of the ``i``-th temporal node in pre-order (left to
    right); :func:`formula_cases` uses it for symbolic bounds.
    """
    return _render(tree, iter(bound_names))


def _render(tree: Tree, names: Iterator[BoundNames]) -> str:
    kind = tree[0]
    if kind == "pred":
        return atom_text(tree)
    if kind == "not":
        return f"NOT {_operand(_node(tree[1]), names)}"
    if kind in ("and", "or"):
        operands = tree[1]
        assert isinstance(operands, tuple)
        return f" {kind.upper()} ".join(_operand(_node(op), names) for op in operands)
    if kind == "implies":
        left = _operand(_node(tree[1]), names)
        return f"{left} -> {_operand(_node(tree[2]), names)}"
    lo_name, hi_name = next(names, (None, None))
    lo = str(tree[1]) if lo_name is None else lo_name
    hi = str(tree[2]) if hi_name is None else hi_name
    return f"{kind}_[{lo},{hi}]({_render(_node(tree[3]), names)})"


def _operand(node: Tree, names: Iterator[BoundNames]) -> str:
    text = _render(node, names)
    return f"({text})" if node[0] in ("and", "or", "implies") else text


@dataclass(frozen=True)
class FormulaCase:
    """A formula as text with symbolic bounds, the values bound to them, and its concrete tree."""

    text: str
    params: dict[str, int]
    tree: Tree


def _temporal_nodes(tree: Tree) -> list[Tree]:
    kind = tree[0]
    if kind == "pred":
        return []
    if kind in ("and", "or"):
        operands = tree[1]
        assert isinstance(operands, tuple)
        return [n for op in operands for n in _temporal_nodes(_node(op))]
    if kind == "not":
        return _temporal_nodes(_node(tree[1]))
    if kind == "implies":
        return _temporal_nodes(_node(tree[1])) + _temporal_nodes(_node(tree[2]))
    return [tree, *_temporal_nodes(_node(tree[3]))]


@st.composite
def formula_cases(
    draw: st.DrawFn,
    atoms: Sequence[Tree] = DEFAULT_ATOMS,
    max_leaves: int = 6,
    max_bound: int = 6,
) -> FormulaCase:
    """A random formula rendered as text where some bounds are symbols (``H0``, ``h1``, ...)."""
    tree = draw(formula_trees(atoms, max_leaves=max_leaves, max_bound=max_bound))
    names: list[BoundNames] = []
    params: dict[str, int] = {}
    for index, node in enumerate(_temporal_nodes(tree)):
        lo_name = f"H{index}" if draw(st.booleans()) else None
        hi_name = f"h{index}" if draw(st.booleans()) else None
        if lo_name is not None:
            params[lo_name] = int(str(node[1]))
        if hi_name is not None:
            params[hi_name] = int(str(node[2]))
        names.append((lo_name, hi_name))
    return FormulaCase(render(tree, names), params, tree)


def backbone_trees(
    atoms: Sequence[Tree] = DEFAULT_ATOMS,
    max_stages: int = 3,
    max_bound: int = 8,
    allow_lower: bool = True,
    allow_terminal_g: bool = True,
) -> st.SearchStrategy[Tree]:
    """Nested-sequence backbones ``F_[a,H](mu1 AND F_[a1,b1](mu2 AND ...))`` (paper Sec. 4.6.2),
    optionally closed by a terminal ``G_[0,g](muK)`` stage; distinct atoms per stage."""

    @st.composite
    def build(draw: st.DrawFn) -> Tree:
        count = draw(st.integers(1, min(max_stages, len(atoms))))
        chosen = draw(st.permutations(tuple(atoms)))[:count]
        intervals = [draw(_interval(max_bound, allow_lower)) for _ in range(count)]
        terminal_g = allow_terminal_g and draw(st.booleans())
        last: Tree = chosen[-1]
        if terminal_g:
            last = ("G", 0, draw(st.integers(0, max_bound)), last)
        body = last
        for stage in range(count - 1, 0, -1):
            lo, hi = intervals[stage]
            body = ("and", (chosen[stage - 1], ("F", lo, hi, body)))
        return ("F", intervals[0][0], intervals[0][1], body)

    return build()


def margin_values(allow_infinity: bool = False, large: bool = True) -> st.SearchStrategy[float]:
    """Margins that stress robustness code: ties on a small grid, signed zeros, ordinary floats,
    ``±1e6`` when ``large`` and ``±inf`` when ``allow_infinity``."""
    grid = st.sampled_from((0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.0, -2.0))
    floats = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
    choices: list[st.SearchStrategy[float]] = [grid, floats]
    if large:
        choices.append(st.sampled_from((1e6, -1e6, 999_999.5, -999_999.5)))
    if allow_infinity:
        choices.append(st.sampled_from((math.inf, -math.inf)))
    return st.one_of(choices)


def margin_arrays(
    shape: int | tuple[int, ...] | st.SearchStrategy[int] | st.SearchStrategy[tuple[int, ...]],
    allow_infinity: bool = False,
    large: bool = True,
) -> st.SearchStrategy[npt.NDArray[np.float64]]:
    """float64 margin arrays of ``shape`` with elements from :func:`margin_values`."""
    return arrays(np.float64, shape, elements=margin_values(allow_infinity, large))
