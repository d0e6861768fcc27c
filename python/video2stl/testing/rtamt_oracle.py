"""RTAMT's discrete-time offline monitor as an outside oracle for the hard semantics.

RTAMT (``rtamt`` in the ``test`` extra) implements the same bounded, finite-trace-clipped
robustness as the kernel for the operators it shares with it (paper Sec. 3.2; the
anchor-libraries notes found its offline path correct), so agreeing with it checks the kernel
and :mod:`video2stl.reference` against code neither was written from. It needs ``T >= 2``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from video2stl.reference import Tree


def rtamt_text(node: Tree) -> str:
    """The tree in RTAMT's specification language, every atom ``(name>=0)``."""
    kind = node[0]
    if kind == "pred":
        return f"({node[1]}>=0)"
    if kind == "not":
        return f"(not {rtamt_text(_node(node[1]))})"
    if kind in ("and", "or"):
        operands = node[1]
        assert isinstance(operands, tuple)
        return "(" + f" {kind} ".join(rtamt_text(_node(op)) for op in operands) + ")"
    if kind == "implies":
        return f"({rtamt_text(_node(node[1]))} implies {rtamt_text(_node(node[2]))})"
    operator = "eventually" if kind == "F" else "always"
    return f"({operator}[{node[1]},{node[2]}]{rtamt_text(_node(node[3]))})"


def rtamt_robustness(tree: Tree, x: npt.ArrayLike, predicates: Sequence[str]) -> npt.NDArray[np.float64]:
    """RTAMT's robustness signal of ``tree`` over the trace ``x[T, P]`` (columns named by
    ``predicates``, atoms without arguments)."""
    import rtamt

    margins = np.asarray(x, dtype=np.float64)
    spec = rtamt.StlDiscreteTimeSpecification()
    for name in predicates:
        spec.declare_var(name, "float")
    spec.declare_var("out", "float")
    spec.spec = "out = " + rtamt_text(tree)
    spec.parse()
    data = {"time": list(range(margins.shape[0])), **{n: margins[:, i].tolist() for i, n in enumerate(predicates)}}
    return np.array([value for _, value in spec.evaluate(data)], dtype=np.float64)


def _node(value: object) -> Tree:
    assert isinstance(value, tuple)
    return value
