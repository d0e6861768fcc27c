"""Empirical quantiles with provenance: every grounded number says what it was fitted from.

Paper Sec. 4.3: thresholds, time bounds and normalisation scales are empirical quantiles of
quantities observed on successful trajectories of ``D_ground`` — a high, non-extreme quantile
for error-type quantities (upper-bound conditions, default 0.95) and a low one for floor-type
quantities (lower-bound conditions, default 0.05). Quantiles use numpy's default linear
interpolation between order statistics (Hyndman–Fan type 7).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from video2stl.errors import Video2STLError

FloatArray = npt.NDArray[np.float64]


class GroundingError(Video2STLError, ValueError):
    """Grounding cannot proceed; the message names the predicate, signal, symbol or trajectory."""


@dataclass(frozen=True)
class Sample:
    """Values pooled from several trajectories, with the count of trajectories that contributed."""

    values: FloatArray
    n_trajectories: int

    @classmethod
    def pool(cls, parts: Sequence[FloatArray]) -> Sample:
        """Concatenate per-trajectory value arrays; empty parts do not count as contributors."""
        nonempty = [np.asarray(p, dtype=np.float64).ravel() for p in parts if np.size(p) > 0]
        values = np.concatenate(nonempty) if nonempty else np.empty(0, dtype=np.float64)
        return cls(values=values, n_trajectories=len(nonempty))

    @property
    def n_samples(self) -> int:
        return int(self.values.size)


def check_quantile(q: float, what: str) -> float:
    """``q`` as a float in ``[0, 1]``; a :class:`GroundingError` names ``what`` otherwise."""
    if isinstance(q, bool) or not isinstance(q, (int, float, np.floating)):
        raise GroundingError(f"{what} must be a number in [0, 1], got {q!r}")
    value = float(q)
    if not 0.0 <= value <= 1.0:
        raise GroundingError(f"{what} must lie in [0, 1], got {value}")
    return value


def empirical_quantile(sample: Sample, q: float, what: str) -> float:
    """The ``q``-quantile of ``sample``; errors name ``what`` for an empty or non-finite sample."""
    check_quantile(q, f"quantile of {what}")
    if sample.n_samples == 0:
        raise GroundingError(
            f"no samples to fit {what}: no trajectory of D_ground provides the phase it is "
            "fitted on"
        )
    if not np.all(np.isfinite(sample.values)):
        raise GroundingError(f"non-finite value among the samples of {what}")
    return float(np.quantile(sample.values, q))


def extended_quantile(values: FloatArray, q: float) -> float:
    """Linear-interpolation quantile of values that may be infinite, as the limit of finite ones.

    An interpolation that touches ``-inf`` gives ``-inf``, one that touches ``+inf`` (with a
    nonzero weight) gives ``+inf``; without infinities this equals :func:`numpy.quantile`.
    Non-empty, NaN-free input is required.
    """
    ordered = np.sort(np.asarray(values, dtype=np.float64).ravel())
    if ordered.size == 0 or np.isnan(ordered).any():
        raise GroundingError("a quantile needs a non-empty sample without NaN")
    position = (ordered.size - 1) * float(q)
    low, high = math.floor(position), math.ceil(position)
    weight = position - low
    if ordered[low] == -math.inf:
        return -math.inf
    if ordered[high] == math.inf and (weight > 0.0 or low == high):
        return math.inf
    if weight == 0.0:
        return float(ordered[low])
    return float(ordered[low] + (ordered[high] - ordered[low]) * weight)
