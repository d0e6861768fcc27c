"""The kernel's rolling-window robustness in JAX, over a ring buffer per environment.

Paper Sec. 4.5 (sign-preserving Boltzmann semantics, eq. 3) and Sec. 4.6.1 (rolling window):
at every step the last ``window + 1`` margin rows of an env are kept, and each formula is
evaluated at the first sample of the trailing window ``x[max(0, t - window) ..= t]``, the end of
the window taken as the end of the trace (F/G windows are cut there; an empty F window is
``-inf``, an empty G window ``+inf``). ``t`` counts from the env's last reset, so right after a
reset the window starts at the episode's first sample. This is exactly what
``video2stl.RollingMonitor.push`` / ``Bank.rolling`` compute (README "Semantics"); the tests
check it against the kernel with Hypothesis. One difference is XLA's, not this module's: XLA
flushes float32 subnormals (|x| < 1.2e-38) to zero, so such a margin reads as 0 here, where the
kernel keeps its sign.

A formula bank is compiled once, at construction, from ``Formula.tree()`` into a flat list of
operations (an explicit stack, no Python recursion). Each operation is evaluated on the static
range of window positions its parent needs, so one step costs a fixed number of ``jnp`` ops of
fixed shape: jit- and vmap-friendly, one env per call (no batch axis; vmap for a batch).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple, TypeVar

import jax
import jax.numpy as jnp
import numpy as np

import video2stl as v2s

Array = jax.Array

_BOOLEAN = ("and", "or")
_TEMPORAL = ("F", "G")


class RollingState(NamedTuple):
    """One env's ring buffer: ``rows[capacity, P]``, the next slot to write, the number of
    samples held (the trailing window's length)."""

    rows: Array
    head: Array
    length: Array


@dataclass(frozen=True)
class Smooth:
    """Sharpness of the sign-preserving reductions (``v2s.Boltzmann``'s two betas)."""

    beta_bool: float
    beta_temporal: float


Semantics = Smooth | None
"""``None`` is the hard min/max semantics."""


def semantics_of(semantics: str | v2s.Boltzmann | None) -> Semantics:
    """The kernel's semantics argument (``None``/``"hard"`` or ``Boltzmann``) as :data:`Semantics`."""
    if semantics is None or semantics == "hard":
        return None
    if isinstance(semantics, v2s.Boltzmann):
        return Smooth(beta_bool=semantics.beta_bool, beta_temporal=semantics.beta_temporal)
    raise ValueError(f"semantics must be 'hard', None or video2stl.Boltzmann, got {semantics!r}")


def smax_sp(z: Array, beta: float, axis: int) -> Array:
    """Sign-preserving soft maximum along ``axis`` (paper eq. 3), relative to the maximum.

    ``BMax`` over the positive entries when ``max z > 0``, over all entries when ``max z < 0``,
    ``0`` when ``max z = 0``; a ``+inf`` entry gives ``+inf``, ``-inf`` entries weigh nothing
    unless all are ``-inf`` (then ``-inf``, also for an empty axis). A mean that rounds to the
    wrong sign is replaced by the smallest normal number of that sign, as the kernel does.
    """
    top = jnp.max(z, axis=axis, keepdims=True, initial=-jnp.inf)
    use = jnp.where(top > 0, z > 0, True)
    ref = jnp.where(jnp.isfinite(top), top, jnp.zeros_like(top))
    weight = jnp.where(use & jnp.isfinite(z), jnp.exp(beta * (jnp.where(jnp.isfinite(z), z, ref) - ref)), 0.0)
    finite = jnp.where(jnp.isfinite(z), z, 0.0)
    den = jnp.sum(weight, axis=axis, keepdims=True)
    mean = jnp.sum(weight * finite, axis=axis, keepdims=True) / jnp.where(den > 0, den, 1.0)
    tiny = float(np.finfo(z.dtype).tiny)
    value = jnp.where(top > 0, jnp.maximum(mean, tiny), jnp.where(top < 0, jnp.minimum(mean, -tiny), 0.0))
    value = jnp.where(jnp.isinf(top), top, value)
    return jnp.squeeze(value, axis=axis)


def smin_sp(z: Array, beta: float, axis: int) -> Array:
    """Sign-preserving soft minimum: ``-smax_sp(-z)``."""
    return -smax_sp(-z, beta, axis)


def _reduce(z: Array, is_max: bool, beta: float | None, axis: int) -> Array:
    if beta is None:
        return jnp.max(z, axis=axis, initial=-jnp.inf) if is_max else jnp.min(z, axis=axis, initial=jnp.inf)
    return smax_sp(z, beta, axis) if is_max else smin_sp(z, beta, axis)


@dataclass(frozen=True)
class _Op:
    """One node of a compiled formula, evaluated at window positions ``lo ..= hi``."""

    kind: str
    children: tuple[int, ...]
    lo: int
    hi: int
    column: int = -1
    a: int = 0
    b: int = 0


def _bound(value: object, params: dict[str, int], formula: v2s.Formula) -> int:
    if isinstance(value, int):
        return value
    if str(value) not in params:
        raise KeyError(f"symbol {value!r} of {formula} is unbound")
    return int(params[str(value)])


def compile_formula(formula: v2s.Formula, columns: dict[str, int], capacity: int) -> list[_Op]:
    """The operations of ``formula``, parents before children (index 0 is the root)."""
    params = formula.params
    ops: list[_Op] = []
    pending: list[tuple[tuple[object, ...], int, int, int]] = [(formula.tree(), 0, 0, -1)]
    links: list[tuple[int, int]] = []
    while pending:
        node, lo, hi, parent = pending.pop()
        index = len(ops)
        if parent >= 0:
            links.append((parent, index))
        kind = str(node[0])
        if kind == "pred":
            text = _atom_text(node)
            if text not in columns:
                raise KeyError(f"predicate {text!r} of {formula} is not a margin column; columns: {list(columns)}")
            ops.append(_Op("atom", (), lo, hi, column=columns[text]))
            continue
        if kind in _TEMPORAL:
            a, b = _bound(node[1], params, formula), _bound(node[2], params, formula)
            if a > b:
                raise ValueError(f"reversed interval [{a},{b}] in {formula}")
            ops.append(_Op(kind, (), lo, hi, a=a, b=b))
            subs: tuple[object, ...] = (node[3],)
            sub_lo, sub_hi = min(lo + a, capacity - 1), min(hi + b, capacity - 1)
        elif kind in _BOOLEAN:
            ops.append(_Op(kind, (), lo, hi))
            subs, sub_lo, sub_hi = tuple(node[1]), lo, hi  # type: ignore[arg-type]
        elif kind == "not":
            ops.append(_Op(kind, (), lo, hi))
            subs, sub_lo, sub_hi = (node[1],), lo, hi
        elif kind == "implies":
            ops.append(_Op(kind, (), lo, hi))
            subs, sub_lo, sub_hi = (node[1], node[2]), lo, hi
        else:
            raise ValueError(f"unknown formula tree node {kind!r} in {formula}")
        for sub in reversed(subs):
            if not isinstance(sub, tuple):
                raise TypeError(f"malformed formula tree under {kind!r} in {formula}")
            pending.append((sub, sub_lo, sub_hi, index))
    children: dict[int, list[int]] = {}
    for parent, index in links:
        children.setdefault(parent, []).append(index)
    return [
        _Op(op.kind, tuple(children.get(i, ())), op.lo, op.hi, op.column, op.a, op.b)
        for i, op in enumerate(ops)
    ]


def _atom_text(node: tuple[object, ...]) -> str:
    args = node[2]
    if not isinstance(args, tuple):
        raise TypeError(f"predicate node {node[1]!r} has no argument tuple")
    return f"{node[1]}({','.join(str(a) for a in args)})" if args else str(node[1])


class RollingProgram:
    """A formula bank compiled to ``jnp`` for the trailing-window monitor.

    ``formulas`` are kernel formulas (or text) over the margin columns ``predicates``;
    ``window`` is the local horizon ``H`` (the buffer holds ``H + 1`` rows); ``semantics`` as
    for the kernel (``"hard"``/``None`` or ``video2stl.Boltzmann``).
    """

    def __init__(
        self,
        formulas: Sequence[v2s.Formula | str],
        predicates: Sequence[str],
        window: int,
        semantics: str | v2s.Boltzmann | None = None,
    ) -> None:
        if isinstance(window, bool) or not isinstance(window, int) or window < 0:
            raise ValueError(f"window must be an int >= 0, got {window!r}")
        self.predicates = list(predicates)
        if len(set(self.predicates)) != len(self.predicates):
            raise ValueError(f"predicates contain duplicates: {self.predicates}")
        self.formulas = [f if isinstance(f, v2s.Formula) else v2s.parse(f) for f in formulas]
        if not self.formulas:
            raise ValueError("a rolling program needs at least one formula")
        self.window = window
        self.capacity = window + 1
        self.semantics = semantics_of(semantics)
        columns = {p: i for i, p in enumerate(self.predicates)}
        self._programs = [compile_formula(f, columns, self.capacity) for f in self.formulas]

    @property
    def num_formulas(self) -> int:
        return len(self.formulas)

    def init(self, dtype: jnp.dtype | type = jnp.float32) -> RollingState:
        """An empty buffer (no sample since the reset)."""
        return RollingState(
            rows=jnp.zeros((self.capacity, len(self.predicates)), dtype=dtype),
            head=jnp.zeros((), dtype=jnp.int32),
            length=jnp.zeros((), dtype=jnp.int32),
        )

    def push(self, state: RollingState, row: Array) -> RollingState:
        """Appends one margin row ``[P]``."""
        if row.shape != (len(self.predicates),):
            raise ValueError(f"margin row must have shape ({len(self.predicates)},), got {row.shape}")
        rows = state.rows.at[state.head].set(row.astype(state.rows.dtype))
        return RollingState(
            rows=rows,
            head=(state.head + 1) % self.capacity,
            length=jnp.minimum(state.length + 1, self.capacity),
        )

    def window_rows(self, state: RollingState) -> tuple[Array, Array]:
        """The trailing window oldest first ``[capacity, P]`` (rows past ``length`` are stale)
        and its length."""
        start = (state.head - state.length) % self.capacity
        order = (start + jnp.arange(self.capacity)) % self.capacity
        return state.rows[order], state.length

    def evaluate(self, state: RollingState) -> Array:
        """``[F]`` robustness of each formula at the start of the trailing window."""
        window, length = self.window_rows(state)
        return self.evaluate_window(window, length)

    def evaluate_window(self, window: Array, length: Array) -> Array:
        """``[F]`` robustness at position 0 of ``window[:length]`` (oldest first)."""
        return jnp.stack([self._run(ops, window, length) for ops in self._programs])

    def step(self, state: RollingState, row: Array) -> tuple[RollingState, Array]:
        """``push`` then ``evaluate``: the online monitor's ``push``."""
        state = self.push(state, row)
        return state, self.evaluate(state)

    def reset_where(self, done: Array, state: RollingState) -> RollingState:
        """Empties the buffers where ``done`` (a scalar, or the batch axes of ``state``)."""
        return reset_where(done, state, self.init(state.rows.dtype))

    def _run(self, ops: list[_Op], window: Array, length: Array) -> Array:
        beta_bool = None if self.semantics is None else self.semantics.beta_bool
        beta_temporal = None if self.semantics is None else self.semantics.beta_temporal
        values: dict[int, Array] = {}
        for index in range(len(ops) - 1, -1, -1):
            op = ops[index]
            if op.kind == "atom":
                out = window[op.lo : op.hi + 1, op.column]
            elif op.kind == "not":
                out = -values[op.children[0]]
            elif op.kind in _BOOLEAN:
                out = _reduce(jnp.stack([values[c] for c in op.children]), op.kind == "or", beta_bool, 0)
            elif op.kind == "implies":
                left, right = (values[c] for c in op.children)
                out = _reduce(jnp.stack([-left, right]), True, beta_bool, 0)
            else:
                out = self._temporal(op, ops[op.children[0]], values[op.children[0]], length, beta_temporal)
            values[index] = out
            for c in op.children:
                del values[c]
        return values[0][0]

    @staticmethod
    def _temporal(op: _Op, child: _Op, vals: Array, length: Array, beta: float | None) -> Array:
        positions = jnp.arange(op.lo, op.hi + 1)[:, None] + jnp.arange(op.a, op.b + 1)[None, :]
        index = jnp.clip(positions - child.lo, 0, child.hi - child.lo)
        is_max = op.kind == "F"
        empty = -jnp.inf if is_max else jnp.inf
        gathered = jnp.where(positions < length, vals[index], jnp.asarray(empty, vals.dtype))
        return _reduce(gathered, is_max, beta, 1)


State = TypeVar("State")


def reset_where(done: Array, state: State, fresh: State) -> State:
    """``state`` with the leaves of ``fresh`` wherever ``done``; ``done`` is a scalar or has the
    leading (batch) axes of every leaf, and ``fresh`` broadcasts against each leaf."""
    done = jnp.asarray(done, dtype=bool)

    def pick(old: Array, new: Array) -> Array:
        mask = done.reshape(done.shape + (1,) * (old.ndim - done.ndim))
        return jnp.where(mask, jnp.asarray(new, old.dtype), old)

    out: State = jax.tree_util.tree_map(pick, state, fresh)
    return out
