"""Choice of quantitative semantics for the kernel's entry points."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, TypeAlias


def _check_beta(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value}")
    return value


@dataclass(frozen=True)
class Hard:
    """Classical min/max robustness (paper Sec. 3.2), the kernel's default.

    ``Hard()`` and the string ``"hard"`` select the same semantics.
    """


@dataclass(frozen=True, init=False)
class Boltzmann:
    """The paper's sign-preserving Boltzmann semantics (Sec. 4.5, eq. 3).

    Every min/max of the hard semantics (AND, OR, ->, F, G) is replaced by ``smin_sp``/``smax_sp``.
    ``beta`` sets both sharpness values; ``beta_bool`` (Boolean reductions) and
    ``beta_temporal`` (temporal reductions) override it individually.
    """

    beta: float = 10.0
    beta_bool: float = field(default=math.nan)
    beta_temporal: float = field(default=math.nan)

    def __init__(self, beta: float = 10.0, beta_bool: float | None = None, beta_temporal: float | None = None) -> None:
        b = _check_beta("beta", beta)
        object.__setattr__(self, "beta", b)
        object.__setattr__(self, "beta_bool", b if beta_bool is None else _check_beta("beta_bool", beta_bool))
        object.__setattr__(
            self, "beta_temporal", b if beta_temporal is None else _check_beta("beta_temporal", beta_temporal)
        )


Semantics: TypeAlias = Literal["hard"] | Hard | Boltzmann
