"""The building blocks of the predicate libraries: atoms, thresholded terms and sample rules.

Paper Sec. 4.3: each predicate ``p`` becomes a signed margin ``rho_p(x_t; theta_p)`` that is
``>= 0`` exactly when ``p`` holds. An upper-bound condition ``f_p(x) <= delta`` has margin
``delta - f_p(x)`` with ``delta`` a high quantile of ``f_p`` on successful behaviour; a
lower-bound condition ``f_p(x) >= delta`` has margin ``f_p(x) - delta`` with a low quantile.
A :class:`Term` is one such condition together with the rule saying *which* samples of a
successful trajectory its quantile is taken from (:class:`SampleRule`); a predicate's margin is
the minimum of its terms' margins (e.g. ``Engaged = min(Near, m - delta_engaged)``, Appendix
"Example Grounding - PushCube"). Terms may divide their margin by a scale (the locomotion tables
normalise contact and trunk margins).
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from video2stl.datasets import Trajectory
from video2stl.grounding.artifact import ParameterRecord
from video2stl.grounding.config import GroundingConfig
from video2stl.grounding.frames import SignalFrame
from video2stl.grounding.quantiles import (
    FloatArray,
    GroundingError,
    Sample,
    empirical_quantile,
)

Direction = Literal["upper", "lower"]
Domain = Literal["manipulation", "locomotion"]

_INTEGER = re.compile(r"^[0-9]+$")


@dataclass(frozen=True)
class Atom:
    """An instantiated predicate ``Name(arg, ...)`` as it appears in a formula."""

    name: str
    args: tuple[str, ...]

    @property
    def text(self) -> str:
        """Canonical atom text, the column name in the kernel's margin arrays."""
        return f"{self.name}({','.join(self.args)})" if self.args else self.name

    @classmethod
    def from_tree(cls, node: tuple[object, ...]) -> Atom:
        """The atom of a ``("pred", name, (arg, ...))`` node of ``Formula.tree()``."""
        if len(node) != 3 or node[0] != "pred" or not isinstance(node[2], tuple):
            raise GroundingError(f"not a predicate node: {node!r}")
        return cls(name=str(node[1]), args=tuple(str(a) for a in node[2]))

    def integer_arg(self, index: int) -> int:
        """Argument ``index`` as a non-negative integer (error naming the atom otherwise)."""
        value = self.args[index]
        if not _INTEGER.match(value):
            raise GroundingError(f"argument {index + 1} of {self.text} must be an integer")
        return int(value)


Feature = Callable[[SignalFrame, Atom], FloatArray]


class SampleRule(ABC):
    """Which values of a term's signal, on one successful trajectory, its quantile is taken from."""

    @abstractmethod
    def describe(self) -> str:
        """The rule in words, recorded with every threshold fitted by it."""

    @abstractmethod
    def select(
        self, trajectory: Trajectory, atom: Atom, values: FloatArray, config: GroundingConfig
    ) -> FloatArray:
        """The chosen values (possibly empty: the trajectory then does not contribute)."""


@dataclass(frozen=True)
class Term:
    """One thresholded condition of a predicate.

    ``margin = (delta - f)/s`` (upper) or ``(f - delta)/s`` (lower), where ``delta`` is the
    parameter ``parameter`` and ``s`` the parameter ``scale`` (1 when ``scale`` is None). A term
    with ``fixed`` set has a constant threshold that is recorded but not fitted (the midpoint of
    a 0/1 flag). ``quantile`` overrides the config's quantile for this term's direction, and an
    upper-bound term's fitted threshold is capped at ``cap`` when given and raised to ``floor``
    when given (either is recorded in the parameter's rule).
    """

    parameter: str
    feature: Feature
    signal: str
    direction: Direction
    rule: SampleRule
    scale: str | None = None
    fixed: float | None = None
    quantile: float | None = None
    cap: float | None = None
    floor: float | None = None

    def margin(self, frame: SignalFrame, atom: Atom, values: Mapping[str, float]) -> FloatArray:
        f = self.feature(frame, atom)
        delta = values[self.parameter]
        raw = delta - f if self.direction == "upper" else f - delta
        return raw / values[self.scale] if self.scale is not None else raw

    def default_quantile(self, config: GroundingConfig) -> float:
        if self.quantile is not None:
            return self.quantile
        return config.upper_quantile if self.direction == "upper" else config.lower_quantile

    def fit(
        self, atom: Atom, trajectories: Sequence[Trajectory], config: GroundingConfig
    ) -> ParameterRecord:
        """The threshold of this term fitted on ``trajectories`` (D_ground, successful only)."""
        if self.fixed is not None:
            return ParameterRecord(
                name=self.parameter, value=self.fixed, signal=self.signal,
                direction=self.direction, rule="fixed: the midpoint of a 0/1 flag",
                quantile=None, n_trajectories=0, n_samples=0, source="fixed",
            )
        parts = []
        for trajectory in trajectories:
            values = self.feature(SignalFrame.from_trajectory(trajectory), atom)
            parts.append(self.rule.select(trajectory, atom, values, config))
        sample = Sample.pool(parts)
        q = self.default_quantile(config)
        value = empirical_quantile(sample, q, f"{self.parameter} of {atom.text}")
        rule = self.rule.describe()
        if self.direction == "upper" and (self.cap is not None or self.floor is not None):
            data = value
            if self.cap is not None:
                rule += f"; capped at {self.cap:.6g}"
                value = min(value, self.cap)
            if self.floor is not None:
                rule += f"; at least {self.floor:.6g}"
                value = max(value, self.floor)
            rule += f" (Q{q:g} of the data: {data:.6g})"
        return ParameterRecord(
            name=self.parameter, value=value, signal=self.signal, direction=self.direction,
            rule=rule, quantile=q, n_trajectories=sample.n_trajectories,
            n_samples=sample.n_samples, source="data",
        )

    def fit_scale(
        self, atom: Atom, trajectories: Sequence[Trajectory], config: GroundingConfig
    ) -> ParameterRecord:
        """A data scale for this term: the central 90 % range ``Q0.95(f) - Q0.05(f)`` of its
        signal over all post-warm-up samples (robust for bimodal signals such as clearance)."""
        if self.scale is None:
            raise GroundingError(f"term {self.parameter} of {atom.text} has no scale")
        parts = []
        for trajectory in trajectories:
            values = self.feature(SignalFrame.from_trajectory(trajectory), atom)
            parts.append(values[config.warmup_steps :])
        sample = Sample.pool(parts)
        what = f"{self.scale} of {atom.text}"
        value = empirical_quantile(sample, 0.95, what) - empirical_quantile(sample, 0.05, what)
        if not value > 0.0:
            raise GroundingError(
                f"{what} is {value}: the signal {self.signal} is constant on D_ground, so no "
                "scale can be fitted"
            )
        return ParameterRecord(
            name=self.scale, value=value, signal=self.signal, direction=None,
            rule=f"Q0.95 - Q0.05 over all samples after the first {config.warmup_steps} steps",
            quantile=None, n_trajectories=sample.n_trajectories, n_samples=sample.n_samples,
            source="data",
        )


class PredicateDefinition(ABC):
    """How one ontology predicate becomes a margin: argument rules, parameters, margin."""

    name: str
    domain: Domain
    meaning: str

    @abstractmethod
    def check(self, atom: Atom) -> None:
        """Raise :class:`GroundingError` naming the argument ``atom`` cannot use."""

    @abstractmethod
    def terms(self, atom: Atom) -> Sequence[Term]:
        """The thresholded terms whose parameters must be fitted or preset."""

    @abstractmethod
    def margin(self, atom: Atom, frame: SignalFrame, values: Mapping[str, float]) -> FloatArray:
        """The signed margin per row of ``frame`` given the parameter values."""

    @abstractmethod
    def describe(self, atom: Atom) -> str:
        """The margin as a formula over named signals, for reports and docs."""


class TermPredicate(PredicateDefinition):
    """A predicate whose margin is the minimum over its terms' margins."""

    def margin(self, atom: Atom, frame: SignalFrame, values: Mapping[str, float]) -> FloatArray:
        margins = [term.margin(frame, atom, values) for term in self.terms(atom)]
        return np.minimum.reduce(margins) if len(margins) > 1 else margins[0]


def check_roles(atom: Atom, allowed: Sequence[Sequence[str]]) -> None:
    """Arity and per-position role names of ``atom``; errors name the position and token."""
    if len(atom.args) != len(allowed):
        raise GroundingError(
            f"{atom.text}: {atom.name} takes {len(allowed)} argument(s), got {len(atom.args)}"
        )
    for index, (value, roles) in enumerate(zip(atom.args, allowed, strict=True)):
        if value not in roles:
            raise GroundingError(
                f"{atom.text}: argument {index + 1} is {value!r}, expected one of {list(roles)}"
            )
