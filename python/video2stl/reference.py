"""Pure-numpy reference semantics of the STL kernel: the oracle the Rust kernel is tested against.

Everything here is evaluated by brute force, straight from the definitions of issue 2 and the
paper, so that it is easy to check by reading; it is slow on purpose and never calls the kernel's
robustness code. Formulas are read from ``Formula.tree()`` (any object with ``tree()`` and
``params``) or from tree tuples built by hand::

    ("pred", name, (arg, ...)) | ("not", c) | ("and", (c1, c2, ...)) | ("or", (c1, ...))
    | ("implies", l, r) | ("F", lo, hi, c) | ("G", lo, hi, c)

with ``lo``/``hi`` an ``int`` or the name of a symbol bound through ``params``.

Semantics (paper Sec. 3.2 for the quantitative robustness, discrete time, inclusive intervals):

* atom: its margin column, ``rho(mu, t) = x[t, mu]``;
* ``NOT f = -rho(f)``; ``AND`` = min and ``OR`` = max over *all* operands of the n-ary chain;
  ``f -> g = max(-rho(f), rho(g))``;
* ``F_[a,b] f`` at ``t`` = max of ``rho(f)`` over ``[t+a, min(t+b, T-1)]`` (finite-trace clipping);
  ``G`` = min; an empty window gives ``-inf`` for ``F`` and ``+inf`` for ``G``;
* smooth semantics (paper Sec. 4.5): every min/max above becomes :func:`smin_sp`/:func:`smax_sp`,
  with ``beta_bool`` for AND/OR/-> (one reduction per n-ary chain; ``f -> g = smax_sp(-f, g)``) and
  ``beta_temporal`` for the F/G window reductions; NOT stays an exact negation;
* rolling window (paper Sec. 4.6.1): at step ``t`` the value is the robustness at the first
  sample of the trailing window ``x[max(0, t-H) .. t]``, taken as the whole trace (so the
  finite-trace clipping applies at ``t``);
* causal prefix progress (paper Sec. 4.6.2): see :func:`prefix_stages`.

Infinity rules of :func:`smin_sp` (those of :func:`smax_sp` are the mirror image, because
``smax_sp(z) = -smin_sp(-z)``): a ``-inf`` coordinate makes the result ``-inf``; in the
all-positive case ``+inf`` coordinates carry zero weight (the limit of their Boltzmann weight
``exp(-beta z) z``) unless every coordinate is ``+inf``, which gives ``+inf``. An empty
reduction gives ``+inf`` for smin and ``-inf`` for smax (the G/F empty-window values). NaN is
refused everywhere with a ``ValueError``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from video2stl.semantics import Hard

__all__ = [
    "SmoothSemantics",
    "Tree",
    "atom_text",
    "prefix_progress",
    "prefix_stages",
    "robustness",
    "rolling",
    "smax_sp",
    "smin_sp",
    "span",
]

Tree = tuple[object, ...]
"""A formula tree in the ``Formula.tree()`` layout described in the module docstring."""

FloatArray = npt.NDArray[np.float64]


@runtime_checkable
class SmoothSemantics(Protocol):
    """Anything with the two Boltzmann temperatures, e.g. ``video2stl.Boltzmann``."""

    @property
    def beta_bool(self) -> float: ...

    @property
    def beta_temporal(self) -> float: ...


class _HasTree(Protocol):
    @property
    def params(self) -> Mapping[str, int]: ...

    def tree(self) -> Tree: ...


FormulaLike = Tree | _HasTree
SemanticsLike = str | Hard | SmoothSemantics


def _check_beta(beta: float, name: str = "beta") -> float:
    if isinstance(beta, bool) or not isinstance(beta, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a real number, got {type(beta).__name__}")
    value = float(beta)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def _smin_sp_1d(z: FloatArray, beta: float) -> float:
    """Sign-preserving Boltzmann min of one vector (paper Sec. 4.5, BMin over a selected set).

    The weights are shifted by the minimum, ``exp(-beta (z_i - min z))``, so they lie in
    ``(0, 1]`` with weight 1 on the minimum: no overflow for any finite input.
    """
    if z.size == 0:
        return math.inf
    m = float(z.min())
    if m == 0.0:
        return 0.0
    if m == -math.inf or m == math.inf:
        return m
    # m < 0: BMin over the negative coordinates; m > 0: over all coordinates, where +inf
    # coordinates have zero weight (the all-+inf case returned above).
    selected = z[z < 0.0] if m < 0.0 else z[np.isfinite(z)]
    weights = np.exp(-beta * (selected - m))
    return float(np.sum(weights * selected) / np.sum(weights))


def _reduce_along(
    z: npt.ArrayLike, beta: float, axis: int, reduce_1d: Callable[[FloatArray, float], float]
) -> FloatArray:
    arr = np.asarray(z, dtype=np.float64)
    if arr.ndim == 0:
        raise ValueError("z must have at least one dimension, got a scalar")
    if np.isnan(arr).any():
        position = tuple(int(i) for i in np.argwhere(np.isnan(arr))[0])
        raise ValueError(f"z contains NaN at index {position}")
    checked_beta = _check_beta(beta)
    moved = np.moveaxis(arr, axis, -1)
    out = np.empty(moved.shape[:-1], dtype=np.float64)
    for index in np.ndindex(out.shape):
        out[index] = reduce_1d(moved[index], checked_beta)
    return out


def smin_sp(z: npt.ArrayLike, beta: float, axis: int = -1) -> FloatArray:
    """Sign-preserving smooth minimum along ``axis`` (paper Sec. 4.5, eq. ``signpreserve``).

    ``BMin_beta(z; A) = sum_{i in A} exp(-beta z_i) z_i / sum_{j in A} exp(-beta z_j)`` with
    ``A`` the negative coordinates when ``min z < 0``, all coordinates when ``min z > 0``, and
    the result 0 when ``min z == 0``; hence ``smin_sp(z) >= 0`` iff ``min z >= 0``.
    Infinities follow the rules in the module docstring.
    """
    return _reduce_along(z, beta, axis, _smin_sp_1d)


def _smax_sp_1d(z: FloatArray, beta: float) -> float:
    return -_smin_sp_1d(-z, beta)


def smax_sp(z: npt.ArrayLike, beta: float, axis: int = -1) -> FloatArray:
    """Sign-preserving smooth maximum along ``axis`` (paper Sec. 4.5): ``-smin_sp(-z)``.

    BMax over the positive coordinates when ``max z > 0``, over all when ``max z < 0``, and 0
    when ``max z == 0``; hence ``smax_sp(z) >= 0`` iff ``max z >= 0``.
    """
    return _reduce_along(z, beta, axis, _smax_sp_1d)


@dataclass(frozen=True)
class _Reductions:
    """The four reductions a semantics needs: operands stacked on axis 0, windows 1-D."""

    bool_min: Callable[[FloatArray], FloatArray]
    bool_max: Callable[[FloatArray], FloatArray]
    window_min: Callable[[FloatArray], float]
    window_max: Callable[[FloatArray], float]


_HARD = _Reductions(
    bool_min=lambda stack: np.min(stack, axis=0),
    bool_max=lambda stack: np.max(stack, axis=0),
    window_min=lambda window: float(np.min(window)),
    window_max=lambda window: float(np.max(window)),
)


def _smooth(beta_bool: float, beta_temporal: float) -> _Reductions:
    return _Reductions(
        bool_min=lambda stack: np.array(
            [_smin_sp_1d(stack[:, t], beta_bool) for t in range(stack.shape[1])], dtype=np.float64
        ),
        bool_max=lambda stack: np.array(
            [_smax_sp_1d(stack[:, t], beta_bool) for t in range(stack.shape[1])], dtype=np.float64
        ),
        window_min=lambda window: _smin_sp_1d(window, beta_temporal),
        window_max=lambda window: _smax_sp_1d(window, beta_temporal),
    )


def _reductions(semantics: SemanticsLike) -> _Reductions:
    if isinstance(semantics, Hard):
        return _HARD
    if isinstance(semantics, str):
        if semantics == "hard":
            return _HARD
        raise ValueError(
            f"unknown semantics {semantics!r}: expected 'hard', Hard() or an object with "
            "beta_bool and beta_temporal (e.g. video2stl.Boltzmann)"
        )
    if not isinstance(semantics, SmoothSemantics):
        raise TypeError(
            f"semantics must be 'hard', Hard() or have beta_bool and beta_temporal attributes, "
            f"got {type(semantics).__name__}"
        )
    return _smooth(
        _check_beta(semantics.beta_bool, "beta_bool"),
        _check_beta(semantics.beta_temporal, "beta_temporal"),
    )


def atom_text(node: Tree) -> str:
    """Canonical text of a ``("pred", name, args)`` node: ``Name`` or ``Name(arg1,arg2)``."""
    _, name, args = node
    if not isinstance(args, tuple) or not args:
        return str(name)
    return f"{name}({','.join(str(a) for a in args)})"


def _tree_and_params(
    formula: FormulaLike, params: Mapping[str, int] | None
) -> tuple[Tree, dict[str, int]]:
    if isinstance(formula, tuple):
        tree, bound = formula, {}
    elif callable(getattr(formula, "tree", None)):
        tree, bound = formula.tree(), dict(formula.params)
    else:
        raise TypeError(
            f"formula must be a tree tuple or have tree() and params, got {type(formula).__name__}"
        )
    bound.update(params or {})
    return tree, bound


def _bound(value: object, params: Mapping[str, int], node: Tree) -> int:
    if isinstance(value, str):
        if value not in params:
            raise KeyError(f"unbound symbol {value!r} in the interval of {node[0]}")
        value = params[value]
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"interval bound of {node[0]} must be an int or a symbol, got {value!r}")
    if value < 0:
        raise ValueError(f"interval bound of {node[0]} must be >= 0, got {value}")
    return int(value)


def _interval(node: Tree, params: Mapping[str, int]) -> tuple[int, int]:
    lo, hi = _bound(node[1], params, node), _bound(node[2], params, node)
    if lo > hi:
        raise ValueError(f"reversed interval {node[0]}_[{lo},{hi}]: lower bound exceeds upper")
    return lo, hi


@dataclass(frozen=True)
class _Evaluator:
    """Recursive, sample-by-sample evaluation of one tree over one trace ``x[T, P]``."""

    x: FloatArray
    columns: Mapping[str, int]
    params: Mapping[str, int]
    reduce: _Reductions

    def signal(self, node: Tree) -> FloatArray:
        kind = node[0]
        if kind == "pred":
            text = atom_text(node)
            if text not in self.columns:
                raise KeyError(f"predicate {text!r} is not among the columns {list(self.columns)}")
            return self.x[:, self.columns[text]].copy()
        if kind == "not":
            return -self.signal(_child(node, 1))
        if kind in ("and", "or"):
            operands = node[1]
            if not isinstance(operands, tuple) or len(operands) < 2:
                raise ValueError(f"{kind} node needs a tuple of at least two operands: {node!r}")
            stack = np.stack([self.signal(_as_tree(op)) for op in operands])
            return self.reduce.bool_min(stack) if kind == "and" else self.reduce.bool_max(stack)
        if kind == "implies":
            stack = np.stack([-self.signal(_child(node, 1)), self.signal(_child(node, 2))])
            return self.reduce.bool_max(stack)
        if kind in ("F", "G"):
            return self._temporal(node)
        raise ValueError(f"unknown node kind {kind!r} in {node!r}")

    def _temporal(self, node: Tree) -> FloatArray:
        lo, hi = _interval(node, self.params)
        child = self.signal(_child(node, 3))
        length = child.shape[0]
        out = np.empty(length, dtype=np.float64)
        for t in range(length):
            window = child[t + lo : min(t + hi, length - 1) + 1]
            if node[0] == "F":
                out[t] = self.reduce.window_max(window) if window.size else -math.inf
            else:
                out[t] = self.reduce.window_min(window) if window.size else math.inf
        return out


def _as_tree(value: object) -> Tree:
    if not isinstance(value, tuple) or not value:
        raise ValueError(f"expected a formula tree node, got {value!r}")
    return value


def _child(node: Tree, index: int) -> Tree:
    if len(node) <= index:
        raise ValueError(f"{node[0]} node is missing its operand: {node!r}")
    return _as_tree(node[index])


def _columns(predicates: Sequence[str]) -> dict[str, int]:
    columns: dict[str, int] = {}
    for index, name in enumerate(predicates):
        if name in columns:
            raise ValueError(f"predicate {name!r} appears twice in predicates")
        columns[name] = index
    return columns


def _margins(x: npt.ArrayLike, predicates: Sequence[str]) -> FloatArray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != 2:
        raise ValueError(f"x must be 2-D [T, P], got shape {arr.shape}")
    if arr.shape[1] != len(predicates):
        raise ValueError(
            f"x has {arr.shape[1]} predicate columns but {len(predicates)} predicates were given"
        )
    nan = np.argwhere(np.isnan(arr))
    if nan.size:
        t, p = (int(i) for i in nan[0])
        raise ValueError(f"NaN margin at time {t} for predicate {predicates[p]!r}")
    return arr


def robustness(
    formula: FormulaLike,
    x: npt.ArrayLike,
    predicates: Sequence[str],
    semantics: SemanticsLike = "hard",
    params: Mapping[str, int] | None = None,
) -> FloatArray:
    """The robustness signal ``rho(formula, t)`` for ``t = 0..T-1`` of a trace ``x[T, P]``.

    Column ``p`` of ``x`` is the margin of ``predicates[p]``; ``params`` (re)binds symbolic
    bounds on top of ``formula.params``. ``semantics`` is ``"hard"`` or any object with
    ``beta_bool`` and ``beta_temporal`` (paper Sec. 4.5).
    """
    tree, bound = _tree_and_params(formula, params)
    evaluator = _Evaluator(
        _margins(x, predicates), _columns(predicates), bound, _reductions(semantics)
    )
    return evaluator.signal(tree)


def rolling(
    formula: FormulaLike,
    x: npt.ArrayLike,
    predicates: Sequence[str],
    window: int,
    semantics: SemanticsLike = "hard",
    params: Mapping[str, int] | None = None,
) -> FloatArray:
    """Rolling-window robustness (paper Sec. 4.6.1): at each ``t``, the robustness at the first
    sample of the trailing window ``x[max(0, t-window) .. t]``, with ``t`` as the trace end."""
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)):
        raise TypeError(f"window must be an int, got {type(window).__name__}")
    if window < 0:
        raise ValueError(f"window must be >= 0, got {window}")
    tree, bound = _tree_and_params(formula, params)
    margins = _margins(x, predicates)
    columns, reduce = _columns(predicates), _reductions(semantics)
    out = np.empty(margins.shape[0], dtype=np.float64)
    for t in range(margins.shape[0]):
        trailing = margins[max(0, t - int(window)) : t + 1]
        out[t] = _Evaluator(trailing, columns, bound, reduce).signal(tree)[0]
    return out


def span(formula: FormulaLike, params: Mapping[str, int] | None = None) -> int:
    """Future steps a formula needs: ``span(F_[a,b] g) = b + span(g)``, Boolean nodes the
    maximum of their operands, atoms 0 (paper Sec. 4.6.1)."""
    tree, bound = _tree_and_params(formula, params)
    return _span(tree, bound)


def _span(node: Tree, params: Mapping[str, int]) -> int:
    kind = node[0]
    if kind == "pred":
        return 0
    if kind == "not":
        return _span(_child(node, 1), params)
    if kind in ("and", "or"):
        operands = node[1]
        if not isinstance(operands, tuple):
            raise ValueError(f"{kind} node needs a tuple of operands: {node!r}")
        return max(_span(_as_tree(op), params) for op in operands)
    if kind == "implies":
        return max(_span(_child(node, 1), params), _span(_child(node, 2), params))
    if kind in ("F", "G"):
        return _interval(node, params)[1] + _span(_child(node, 3), params)
    raise ValueError(f"unknown node kind {kind!r} in {node!r}")


@dataclass(frozen=True)
class _Stage:
    """One backbone stage: its state condition (no temporal operators), its deadline window
    relative to the previous stage's witness time (absolute from the start for stage 1), and,
    for a terminal ``G_[c,g](cond)`` stage, the hold interval ``(c, g)`` relative to the
    witness ``tau``."""

    condition: Tree
    lo: int
    hi: int
    hold: tuple[int, int] | None


def _is_temporal_free(node: Tree) -> bool:
    kind = node[0]
    if kind == "pred":
        return True
    if kind == "not":
        return _is_temporal_free(_child(node, 1))
    if kind in ("and", "or"):
        operands = node[1]
        return isinstance(operands, tuple) and all(
            _is_temporal_free(_as_tree(op)) for op in operands
        )
    if kind == "implies":
        return _is_temporal_free(_child(node, 1)) and _is_temporal_free(_child(node, 2))
    return False


def _backbone(tree: Tree, params: Mapping[str, int]) -> list[_Stage]:
    """Split ``F_[a,H](c1 AND F_[a1,b1](c2 AND ... F_[.,.](cK | G_[c,g](cK))))`` into stages.

    The stages are the levels of F nesting, whatever their bounds (``F_[0,0]`` is a stage
    reached at the same step as the one before). A stage condition ``c_k`` is a formula without
    temporal operators (an atom, or e.g. a conjunction of atoms); the operands of each AND are
    the condition's conjuncts plus exactly one ``F_[a,b](next stage)``, in any order.
    """
    if tree[0] != "F":
        raise ValueError(f"prefix backbone must be F_[a,H](...), got a {tree[0]!r} node at the top")
    stages: list[_Stage] = []
    node = tree
    while True:
        lo, hi = _interval(node, params)
        body = _child(node, 3)
        if _is_temporal_free(body):
            stages.append(_Stage(body, lo, hi, None))
            return stages
        if body[0] == "G" and _is_temporal_free(_child(body, 3)):
            stages.append(_Stage(_child(body, 3), lo, hi, _interval(body, params)))
            return stages
        operands = body[1] if body[0] == "and" and isinstance(body[1], tuple) else ()
        now = [_as_tree(op) for op in operands if _is_temporal_free(_as_tree(op))]
        later = [_as_tree(op) for op in operands if not _is_temporal_free(_as_tree(op))]
        if not now or len(later) != 1 or later[0][0] != "F":
            raise ValueError(
                f"prefix backbone stage {len(stages) + 1} must be a state condition, "
                f"G_[c,g](condition) or 'condition AND F_[a,b](next stage)', got {body!r}"
            )
        stages.append(_Stage(now[0] if len(now) == 1 else ("and", tuple(now)), lo, hi, None))
        node = later[0]


def _stages_reached(stages: Sequence[_Stage], holds: npt.NDArray[np.bool_]) -> int:
    """How many stages a valid witness chain completes within samples ``0..t``, where
    ``holds[s, k]`` says whether stage ``k``'s condition holds at sample ``s <= t``.

    Exhaustive over witness choices: ``witnesses`` holds every time at which some valid chain
    of the stages so far puts its latest witness; the next stage may use any time in the union
    of their deadline windows. Nothing beyond sample ``t`` is looked at.
    """
    end = holds.shape[0] - 1
    witnesses: list[int] | None = None
    for reached, stage in enumerate(stages):
        allowed = np.zeros(end + 1, dtype=bool)
        for origin in [0] if witnesses is None else witnesses:
            allowed[origin + stage.lo : min(origin + stage.hi, end) + 1] = True
        if stage.hold is None:
            witnesses = [int(t) for t in np.flatnonzero(allowed & holds[:, reached])]
        else:
            c, g = stage.hold
            witnesses = [
                int(tau)
                for tau in np.flatnonzero(allowed)
                if tau + g <= end and bool(holds[tau + c : tau + g + 1, reached].all())
            ]
        if not witnesses:
            return reached
    return len(stages)


def prefix_stages(
    formula: FormulaLike,
    x: npt.ArrayLike,
    predicates: Sequence[str],
    params: Mapping[str, int] | None = None,
) -> npt.NDArray[np.int64]:
    """Furthest valid prefix ``b_t`` of a nested-sequence backbone (paper Sec. 4.6.2), t = 0..T-1.

    Backbone ``F_[a,H](c1 AND F_[a1,b1](c2 AND ... F_[a_{K-1},b_{K-1}](cK)))``, where the
    innermost stage may instead be ``G_[c,g](cK)``; ``K`` counts the levels of F nesting. A
    condition (no temporal operators) holds at sample ``s`` when its hard robustness there is
    ``>= 0`` (for an atom: its margin is ``>= 0``).
    ``b_t`` is the largest ``k`` such that there are witness times ``t1 <= ... <= tk`` within
    ``0..t`` with ``t1`` in ``[a, H]``, ``t_{j+1}`` in ``[t_j + a_j, t_j + b_j]`` (the same step
    allowed when ``a_j = 0``) and each stage's condition holding at its witness; a terminal
    ``G_[c,g](cond)`` stage with witness ``tau`` in its window needs the condition on
    ``[tau + c, tau + g]`` and is reached at ``tau + g``. ``b_t`` is computed from ``x[0..t]``
    alone, so it is causal by construction.
    """
    tree, bound = _tree_and_params(formula, params)
    margins = _margins(x, predicates)
    stages = _backbone(tree, bound)
    columns = _columns(predicates)
    holds = np.array(
        [
            [
                _Evaluator(margins[s : s + 1], columns, bound, _HARD).signal(stage.condition)[0]
                >= 0.0
                for stage in stages
            ]
            for s in range(margins.shape[0])
        ],
        dtype=bool,
    ).reshape(margins.shape[0], len(stages))
    return np.array(
        [_stages_reached(stages, holds[: t + 1]) for t in range(margins.shape[0])], dtype=np.int64
    )


def prefix_progress(
    formula: FormulaLike,
    x: npt.ArrayLike,
    predicates: Sequence[str],
    params: Mapping[str, int] | None = None,
) -> FloatArray:
    """Progress reward ``(b_t - b_{t-1}) / K`` with ``b_{-1} = 0`` (paper Sec. 4.6.2)."""
    tree, bound = _tree_and_params(formula, params)
    num_stages = len(_backbone(tree, bound))
    stages = prefix_stages(tree, x, predicates, bound)
    return np.diff(stages, prepend=0).astype(np.float64) / num_stages
