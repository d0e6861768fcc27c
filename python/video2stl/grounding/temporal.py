"""Temporal grounding: every symbolic time bound from event delays observed in ``D_ground``.

Paper Sec. 4.3 (last paragraph): "event delays observed in successful trajectories are
summarized with empirical quantiles to obtain embodiment-specific temporal bounds". Each
occurrence of a symbol is observed on every grounding trajectory from the *hard* truth of the
grounded atoms (margins ``>= 0``, evaluated by the kernel):

* ``F_[a,h](c)`` — a deadline. At each time ``t`` the formula needs it (the episode start at the
  top of a manipulation formula; every step after the warm-up at the top of a locomotion
  formula, since the rolling monitor evaluates it at every step; every step of a ``G``'s window;
  every step where the premise of ``p -> F...`` holds; the witness of the enclosing stage),
  the witness is the first time ``w >= t + a`` at which the *stage* of ``c`` holds — ``c``
  itself if it has no temporal operator, else the conjunction of its non-temporal conjuncts
  (the ordered-sequence reading: stage ``k+1`` after stage ``k``) — and the observed delay is
  ``w - t``. The operand is then visited from ``w``. Times with no witness are *unreached*:
  no bound could satisfy them, so they are counted but not part of the quantile.
* ``F_[a,H](G_[b,h](mu))`` — terminal stability: the witness is the onset of the longest run of
  ``mu`` after ``t + a``; ``H`` observes the delay to it and ``h`` the run's length.
* ``G_[a,h](c)`` — a persistence: the largest ``h`` for which ``c`` holds on ``[t+a, t+h]``. A
  run that reaches the end of the trajectory satisfies every ``h`` under finite-trace clipping
  and counts as unbounded; a time where ``c`` fails at ``t + a`` is *violated* (counted, not
  part of the quantile). If ``c`` has temporal operators, their bounds are grounded first and
  ``c`` is evaluated with them; its truth in the last ``span(c)`` samples depends on the
  clipping, so a run reaching that part counts as unbounded too.

A symbol with at least one deadline occurrence takes the largest of its deadline occurrences'
``deadline_quantile`` (default 0.95) delays, rounded up, so that each formula it bounds is met
by that share of the observations; a symbol only ever bounding ``G`` takes the smallest of its
occurrences' ``persistence_quantile`` (default 0.05) durations, rounded down.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

import video2stl as v2s
from video2stl.grounding.artifact import BoundRecord
from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.quantiles import FloatArray, GroundingError, extended_quantile
from video2stl.spec.formula_tree import Tree, children, render

IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
Kind = Literal["deadline", "persistence"]


def is_temporal_free(node: Tree) -> bool:
    """Whether ``node`` contains no ``F``/``G`` operator."""
    return node[0] not in ("F", "G") and all(is_temporal_free(c) for c in children(node))


def symbols_of(node: Tree) -> set[str]:
    """The symbolic bounds used anywhere in ``node``."""
    own = {str(b) for b in node[1:3] if isinstance(b, str)} if node[0] in ("F", "G") else set()
    return own.union(*(symbols_of(c) for c in children(node)))


def next_true(holds: BoolArray) -> IntArray:
    """``out[t]`` = first ``t' >= t`` with ``holds[t']`` (``-1`` if none); length ``T + 1``."""
    out = np.full(holds.size + 1, -1, dtype=np.int64)
    for t in range(holds.size - 1, -1, -1):
        out[t] = t if holds[t] else out[t + 1]
    return out


def run_lengths(holds: BoolArray) -> IntArray:
    """``out[t]`` = number of consecutive true samples starting at ``t``."""
    out = np.zeros(holds.size + 1, dtype=np.int64)
    for t in range(holds.size - 1, -1, -1):
        out[t] = out[t + 1] + 1 if holds[t] else 0
    return out[:-1]


@dataclass
class _Occurrence:
    """Observations of one occurrence of a symbol in one candidate."""

    symbol: str
    where: str
    kind: Kind
    parts: list[FloatArray] = field(default_factory=list)
    excluded: int = 0

    def add(self, values: FloatArray, excluded: int) -> None:
        self.parts.append(np.asarray(values, dtype=np.float64))
        self.excluded += int(excluded)

    @property
    def values(self) -> FloatArray:
        return np.concatenate(self.parts) if self.parts else np.empty(0)

    @property
    def n_trajectories(self) -> int:
        return sum(1 for p in self.parts if p.size)


@dataclass
class _Deferred:
    """A ``G`` whose operand has temporal operators: observed once the operand's bounds exist."""

    occurrence: _Occurrence
    node: Tree
    trajectory: int
    triggers: IntArray


class _Truth:
    """Hard truth of sub-formulas on the grounding trajectories, through the kernel."""

    def __init__(self, margins: Sequence[FloatArray], predicates: Sequence[str]) -> None:
        self.margins = margins
        self.predicates = list(predicates)
        self._banks: dict[tuple[str, tuple[tuple[str, int], ...]], v2s.Bank] = {}

    def holds(self, node: Tree, trajectory: int, params: Mapping[str, int]) -> BoolArray:
        needed = tuple(sorted((s, params[s]) for s in symbols_of(node)))
        key = (render(node), needed)
        if key not in self._banks:
            formula = v2s.parse(key[0], params=dict(needed))
            self._banks[key] = v2s.Bank([formula], predicates=self.predicates)
        robustness = self._banks[key].robustness(self.margins[trajectory])
        return np.asarray(robustness[:, 0] >= 0.0)


def _literal(bound: object, node: Tree, candidate: str) -> int:
    """A numeric lower bound (error for a symbolic one: only upper bounds are grounded)."""
    if isinstance(bound, int):
        return bound
    raise GroundingError(
        f"{candidate}: the lower bound {bound!r} of {render(node)} is symbolic; only upper "
        "bounds are grounded from event delays"
    )


def _stage(node: Tree) -> Tree | None:
    """The non-temporal part of an ``F`` operand (None if it has none)."""
    if is_temporal_free(node):
        return node
    if node[0] == "and":
        free = [c for c in children(node) if is_temporal_free(c)]
        if len(free) == 1:
            return free[0]
        if free:
            return ("and", tuple(free))
    return None


class _Observer:
    """Walks one candidate's tree on one trajectory and records observations."""

    def __init__(
        self, candidate: str, truth: _Truth, trajectory: int, length: int,
        occurrences: dict[tuple[str, int], _Occurrence], deferred: list[_Deferred],
    ) -> None:
        self.candidate, self.truth, self.trajectory, self.length = (
            candidate, truth, trajectory, length)
        self.occurrences, self.deferred = occurrences, deferred
        self._counter = 0

    def holds(self, node: Tree) -> BoolArray:
        return self.truth.holds(node, self.trajectory, {})

    def occurrence(self, symbol: str, node: Tree, kind: Kind) -> _Occurrence:
        key = (self.candidate, self._counter)
        self._counter += 1
        if key not in self.occurrences:
            text = render(node)
            where = f"{self.candidate}: {text if len(text) <= 60 else text[:57] + '...'}"
            self.occurrences[key] = _Occurrence(symbol, where, kind)
        return self.occurrences[key]

    def visit(self, node: Tree, triggers: IntArray) -> None:
        kind = node[0]
        if is_temporal_free(node):
            return
        if kind in ("and", "or"):
            for sub in children(node):
                self.visit(sub, triggers)
        elif kind == "implies":
            premise, conclusion = children(node)
            if not is_temporal_free(premise):
                raise GroundingError(
                    f"{self.candidate}: the premise of {render(node)} has a temporal operator; "
                    "its bounds cannot be grounded from event delays"
                )
            self.visit(conclusion, triggers[self.holds(premise)[triggers]])
        elif kind == "F":
            self.eventually(node, triggers)
        elif kind == "G":
            self.always(node, triggers)
        else:
            raise GroundingError(
                f"{self.candidate}: cannot ground bounds under {str(kind).upper()} in "
                f"{render(node)}"
            )

    def eventually(self, node: Tree, triggers: IntArray) -> None:
        lo, hi, operand = _literal(node[1], node, self.candidate), node[2], children(node)[0]
        stage = _stage(operand)
        occurrence = self.occurrence(hi, node, "deadline") if isinstance(hi, str) else None
        if stage is None and operand[0] == "G" and is_temporal_free(children(operand)[0]):
            self.terminal(node, operand, triggers, occurrence)
            return
        if stage is None:
            raise GroundingError(
                f"{self.candidate}: cannot ground the bound of {render(node)}: its operand has "
                "no non-temporal stage and is not G_[a,h](atom)"
            )
        first = next_true(self.holds(stage))
        starts = np.minimum(triggers + lo, self.length)
        witnesses = first[starts]
        reached = witnesses >= 0
        delays = witnesses - triggers
        if occurrence is not None:
            occurrence.add(delays[reached].astype(np.float64), int(np.count_nonzero(~reached)))
        else:
            reached &= delays <= _literal(hi, node, self.candidate)
        self.visit(operand, witnesses[reached])

    def terminal(
        self, node: Tree, persistence: Tree, triggers: IntArray, deadline: _Occurrence | None
    ) -> None:
        lo = _literal(node[1], node, self.candidate)
        hold_lo, hold_hi = _literal(persistence[1], persistence, self.candidate), persistence[2]
        hold = self.occurrence(hold_hi, persistence, "persistence") if isinstance(
            hold_hi, str) else None
        runs = run_lengths(self.holds(children(persistence)[0]))
        delays, durations, missing = [], [], 0
        for t in triggers:
            start = int(t) + lo + hold_lo
            if start >= self.length or runs[start:].max() == 0:
                missing += 1
                continue
            onset = start + int(np.argmax(runs[start:]))
            delays.append(onset - hold_lo - int(t))
            reaches_end = onset + runs[onset] == self.length
            durations.append(math.inf if reaches_end else float(hold_lo + runs[onset] - 1))
        if deadline is not None:
            deadline.add(np.array(delays, dtype=np.float64), missing)
        if hold is not None:
            hold.add(np.array(durations, dtype=np.float64), missing)

    def always(self, node: Tree, triggers: IntArray) -> None:
        lo, hi, operand = _literal(node[1], node, self.candidate), node[2], children(node)[0]
        occurrence = self.occurrence(hi, node, "persistence") if isinstance(hi, str) else None
        if is_temporal_free(operand):
            if occurrence is not None:
                values, violated = persistence(self.holds(operand), triggers, lo, self.length)
                occurrence.add(values, violated)
            return
        start = int(triggers.min()) + lo if triggers.size else self.length
        self.visit(operand, np.arange(start, self.length, dtype=np.int64))
        if occurrence is not None:
            self.deferred.append(_Deferred(occurrence, node, self.trajectory, triggers))


def persistence(
    holds: BoolArray, triggers: IntArray, lo: int, horizon: int
) -> tuple[FloatArray, int]:
    """Largest satisfied ``h`` of ``G_[lo,h](c)`` at each trigger, and the number of triggers
    where ``c`` fails at ``t + lo``.

    ``horizon`` is the number of leading samples on which ``c``'s truth is not affected by the
    trace end (``T - span(c)``): a run reaching it is unbounded (``inf``), and triggers whose
    window starts beyond it carry no information and are skipped.
    """
    runs = run_lengths(holds[:horizon])
    values, violated = [], 0
    for t in triggers:
        start = int(t) + lo
        if start >= horizon:
            continue
        if runs[start] == 0:
            violated += 1
            continue
        values.append(math.inf if start + runs[start] == horizon else float(lo + runs[start] - 1))
    return np.array(values, dtype=np.float64), violated


def _root_triggers(domain: str, length: int, config: GroundingConfig) -> IntArray:
    if domain == "locomotion":
        return np.arange(min(config.warmup_steps, length), length, dtype=np.int64)
    return np.zeros(1, dtype=np.int64)


def _fit(symbol: str, found: Sequence[_Occurrence], config: GroundingConfig,
         longest: int) -> BoundRecord:
    deadlines = [o for o in found if o.kind == "deadline"]
    used = deadlines or list(found)
    kind: Kind = "deadline" if deadlines else "persistence"
    q = config.deadline_quantile if deadlines else config.persistence_quantile
    per_occurrence: list[float] = []
    lines = []
    for o in used:
        values = o.values
        label = "unreached" if o.kind == "deadline" else "violated at onset"
        if values.size == 0:
            lines.append(f"{o.where} — no observations ({o.excluded} {label})")
            continue
        value = extended_quantile(values, q)
        per_occurrence.append(value)
        shown = "unbounded" if math.isinf(value) else f"{value:g}"
        lines.append(f"{o.where} — Q{q:g} = {shown} over {values.size} observations in "
                     f"{o.n_trajectories} trajectories ({o.excluded} {label})")
    lines.extend(f"{o.where} — persistence occurrence, not used: the symbol is a deadline"
                 for o in found if o.kind == "persistence" and deadlines)
    record = BoundRecord(symbol=symbol, value=0, kind=kind, quantile=q,
                         n_trajectories=max((o.n_trajectories for o in used), default=0),
                         n_samples=sum(o.values.size for o in used), occurrences=lines,
                         source="data")
    if not per_occurrence:
        return record.model_copy(update={
            "value": longest, "source": "unobserved",
            "note": f"no occurrence was observed on D_ground; set to the longest grounding "
                    f"trajectory minus one ({longest} steps)"})
    chosen = max(per_occurrence) if deadlines else min(per_occurrence)
    if math.isinf(chosen):
        return record.model_copy(update={
            "value": longest,
            "note": f"never violated on D_ground: set to the longest grounding trajectory "
                    f"minus one ({longest} steps)"})
    steps = math.ceil(chosen - 1e-9) if deadlines else math.floor(chosen + 1e-9)
    return record.model_copy(update={"value": max(int(steps), 0)})


def ground_bounds(
    formulas: Mapping[str, v2s.Formula],
    margins: Sequence[FloatArray],
    predicates: Sequence[str],
    domain: str,
    config: GroundingConfig,
    fixed: Mapping[str, BoundRecord] | None = None,
) -> list[BoundRecord]:
    """Ground every symbol of ``formulas`` (candidate id -> Formula) on the grounding
    trajectories' margins ``[T, P]`` (columns ``predicates``); ``fixed`` bounds (a preset's)
    are taken as given. Returns the records in order of first appearance."""
    fixed = dict(fixed or {})
    if not margins:
        raise GroundingError("temporal grounding needs at least one grounding trajectory")
    truth = _Truth(margins, predicates)
    occurrences: dict[tuple[str, int], _Occurrence] = {}
    deferred: list[_Deferred] = []
    order: list[str] = []
    for candidate, formula in formulas.items():
        order.extend(s for s in formula.symbols if s not in order)
        for index, trajectory_margins in enumerate(margins):
            length = int(trajectory_margins.shape[0])
            observer = _Observer(candidate, truth, index, length, occurrences, deferred)
            observer.visit(formula.tree(), _root_triggers(domain, length, config))
    longest = max(int(m.shape[0]) for m in margins) - 1
    by_symbol: dict[str, list[_Occurrence]] = {s: [] for s in order}
    for occurrence in occurrences.values():
        by_symbol[occurrence.symbol].append(occurrence)
    values = {s: r.value for s, r in fixed.items()}
    records = dict(fixed)
    pending = {id(d.occurrence) for d in deferred}
    while True:
        for symbol in order:
            if symbol in records:
                continue
            found = by_symbol[symbol]
            if any(o.kind == "deadline" for o in found) or not any(id(o) in pending for o in found):
                records[symbol] = _fit(symbol, found, config, longest)
                values[symbol] = records[symbol].value
        ready = [d for d in deferred
                 if symbols_of(children(d.node)[0]) <= set(values)
                 and d.occurrence.symbol not in records]
        if not ready:
            break
        for item in ready:
            lo = _literal(item.node[1], item.node, item.occurrence.where)
            operand = children(item.node)[0]
            holds = truth.holds(operand, item.trajectory, values)
            span = v2s.parse(render(operand), params=values).span
            horizon = max(int(margins[item.trajectory].shape[0]) - span, 0)
            observed, violated = persistence(holds, item.triggers, lo, horizon)
            item.occurrence.add(observed, violated)
            deferred.remove(item)
        pending = {id(d.occurrence) for d in deferred}
    missing = [s for s in order if s not in records]
    if missing:
        raise GroundingError(
            f"cannot ground {missing}: each bounds a G whose operand needs another of them "
            "(a cyclic dependency between persistence bounds)"
        )
    return [records[s] for s in order]
